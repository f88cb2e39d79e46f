//! The phases of a delivery (to the pickup, to the drop-off, back) and how far along it is.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// One leg of a task's trip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// From where the leader stands to the pickup (`from`).
    ToPickup,
    /// From the pickup to the drop-off (`to`) along the reserved route.
    ToDropoff,
    /// Back from the drop-off to the pickup along the same reserved route, driven in reverse
    /// order (the thesis's delivery-and-return, §3 "a reserved route can be driven both ways").
    Return,
}

/// How far a task is: which phase, and how many of the phase's route points were reached.
///
/// `current` always indexes a phase: once every phase is done it stays on the last one,
/// with `done` set. `fraction` weights every phase equally (a phase counts `reached / total`
/// of its share); it is a display figure, not a distance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(from = "ProgressFields")]
pub struct Progress {
    phases: Vec<Phase>,
    /// The phase being driven (the last one once `done`).
    current: usize,
    reached: usize,
    total: usize,
    fraction: f64,
    /// Whether every phase is done.
    #[serde(default)]
    done: bool,
}

/// [`Progress`] as stored: records written before `done` existed said so with `current`
/// equal to the phase count.
#[derive(Deserialize)]
struct ProgressFields {
    phases: Vec<Phase>,
    current: usize,
    reached: usize,
    total: usize,
    fraction: f64,
    #[serde(default)]
    done: bool,
}

impl From<ProgressFields> for Progress {
    fn from(f: ProgressFields) -> Self {
        let done = f.done || f.current >= f.phases.len();
        Self {
            current: f.current.min(f.phases.len().saturating_sub(1)),
            done,
            phases: f.phases,
            reached: f.reached,
            total: f.total,
            fraction: f.fraction,
        }
    }
}

/// A progress update that does not fit the progress so far.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProgressError {
    /// More points reached than the phase has.
    #[error("{reached} route points reached of {total}")]
    TooManyReached {
        /// Points reached.
        reached: usize,
        /// Points in the phase.
        total: usize,
    },
    /// Every phase is already done.
    #[error("every phase of the task is already done")]
    AllPhasesDone,
}

impl Progress {
    /// The progress of a new task: at the start of [`Phase::ToPickup`]; a [`Phase::Return`]
    /// leg only with `return_trip`.
    pub fn new(return_trip: bool) -> Self {
        let mut phases = vec![Phase::ToPickup, Phase::ToDropoff];
        if return_trip {
            phases.push(Phase::Return);
        }
        Self {
            phases,
            current: 0,
            reached: 0,
            total: 0,
            fraction: 0.0,
            done: false,
        }
    }

    /// The planned legs, in order.
    pub fn phases(&self) -> &[Phase] {
        &self.phases
    }

    /// The leg being driven, or `None` when every leg is done.
    pub fn phase(&self) -> Option<Phase> {
        if self.done {
            return None;
        }
        self.phases.get(self.current).copied()
    }

    /// The current phase and those after it, in order (empty once every phase is done).
    pub fn remaining(&self) -> &[Phase] {
        if self.done {
            return &[];
        }
        self.phases.get(self.current..).unwrap_or(&[])
    }

    /// Route points reached in the current leg, and the leg's point count.
    pub fn waypoints(&self) -> (usize, usize) {
        (self.reached, self.total)
    }

    /// Overall progress in [0, 1].
    pub fn fraction(&self) -> f64 {
        self.fraction
    }

    /// Whether every leg is done.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Records that `reached` of the current leg's `total` route points were reached.
    pub fn set_waypoints(&mut self, reached: usize, total: usize) -> Result<(), ProgressError> {
        if self.is_done() {
            return Err(ProgressError::AllPhasesDone);
        }
        if reached > total {
            return Err(ProgressError::TooManyReached { reached, total });
        }
        self.reached = reached;
        self.total = total;
        self.update_fraction();
        Ok(())
    }

    /// Ends the current leg; returns the next one (`None` after the last).
    pub fn finish_phase(&mut self) -> Result<Option<Phase>, ProgressError> {
        if self.is_done() {
            return Err(ProgressError::AllPhasesDone);
        }
        if self.current + 1 < self.phases.len() {
            self.current += 1;
            self.reached = 0;
            self.total = 0;
        } else {
            // The last leg is done: `current` stays on it, every point of it reached.
            self.done = true;
            self.reached = self.total;
        }
        self.update_fraction();
        Ok(self.phase())
    }

    fn update_fraction(&mut self) {
        if self.done {
            self.fraction = 1.0;
            return;
        }
        let n = self.phases.len() as f64;
        let within = if self.total == 0 {
            0.0
        } else {
            self.reached as f64 / self.total as f64
        };
        self.fraction = ((self.current as f64 + within) / n).min(1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_follow_the_trip() {
        let mut p = Progress::new(true);
        assert_eq!(
            p.phases(),
            &[Phase::ToPickup, Phase::ToDropoff, Phase::Return]
        );
        assert_eq!(p.phase(), Some(Phase::ToPickup));
        p.set_waypoints(2, 4).unwrap();
        assert!((p.fraction() - 0.5 / 3.0).abs() < 1e-12);
        assert_eq!(p.finish_phase(), Ok(Some(Phase::ToDropoff)));
        p.set_waypoints(10, 10).unwrap();
        assert!((p.fraction() - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(p.finish_phase(), Ok(Some(Phase::Return)));
        assert_eq!(p.finish_phase(), Ok(None));
        assert!(p.is_done());
        assert_eq!(p.fraction(), 1.0);
        // Done, `current` still names a phase: the last one, fully reached.
        let json = serde_json::to_value(&p).unwrap();
        assert_eq!(
            (&json["current"], &json["done"]),
            (&serde_json::json!(2), &serde_json::json!(true))
        );
        assert_eq!(p.remaining(), &[] as &[Phase]);
        assert_eq!(serde_json::from_value::<Progress>(json).unwrap(), p);
        assert_eq!(p.finish_phase(), Err(ProgressError::AllPhasesDone));
        assert_eq!(p.set_waypoints(0, 1), Err(ProgressError::AllPhasesDone));
    }

    #[test]
    fn no_return_leg_without_return_trip_and_bad_counts_refused() {
        let mut p = Progress::new(false);
        assert_eq!(p.phases(), &[Phase::ToPickup, Phase::ToDropoff]);
        assert_eq!(
            p.set_waypoints(5, 4),
            Err(ProgressError::TooManyReached {
                reached: 5,
                total: 4
            })
        );
        assert_eq!(p.fraction(), 0.0);
        p.finish_phase().unwrap();
        assert_eq!(p.finish_phase(), Ok(None));
    }

    /// A record stored before `done` existed said "done" with `current` equal to the phase
    /// count; it reads as done, `current` on the last phase.
    #[test]
    fn a_progress_stored_the_earlier_way_reads_as_done_on_its_last_phase() {
        let old = serde_json::json!({
            "phases": ["to_pickup", "to_dropoff"], "current": 2, "reached": 0, "total": 0,
            "fraction": 1.0
        });
        let p: Progress = serde_json::from_value(old).unwrap();
        assert!(p.is_done());
        assert_eq!(p.phase(), None);
        assert_eq!(serde_json::to_value(&p).unwrap()["current"], 1);
        let running = serde_json::json!({
            "phases": ["to_pickup", "to_dropoff"], "current": 1, "reached": 3, "total": 9,
            "fraction": 0.66
        });
        let p: Progress = serde_json::from_value(running).unwrap();
        assert_eq!((p.is_done(), p.phase()), (false, Some(Phase::ToDropoff)));
    }
}
