//! The progress watchdog: a running formation that gains no distance along its route for the
//! stall timeout is blocked. Pure: fed the formation's arc position ([`formation_arc`] of its
//! members' arc positions) and the time.

use std::time::{Duration, Instant};

/// Less gain than this along the route (metres) is not progress: pose noise and a robot
/// turning on the spot move the projection by millimetres.
pub const MIN_GAIN_M: f64 = 0.05;

/// The formation's arc position for the watch: the sum of its members' arc positions along
/// the route (`arcs[0]` the leader's), each follower counted at most up to its slot, the
/// leader's arc plus its offset Δ (`offsets[k]`, negative behind, 4.4). A follower that runs
/// on past its slot while the leader stands is not the formation gaining ground; one that
/// closes up behind the leader is.
pub fn formation_arc(arcs: &[f64], offsets: &[f64]) -> f64 {
    let lead = arcs.first().copied().unwrap_or(0.0);
    arcs.iter()
        .zip(offsets)
        .enumerate()
        .map(|(k, (a, d))| if k == 0 { *a } else { a.min(lead + d) })
        .sum()
}

/// One formation's watch: the furthest arc position reached and when it was last beaten.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProgressWatch {
    best_m: Option<f64>,
    since: Instant,
}

impl ProgressWatch {
    /// A watch that starts counting at `now`.
    pub fn new(now: Instant) -> Self {
        Self {
            best_m: None,
            since: now,
        }
    }

    /// Starts counting again from `now` (the formation was started or resumed: the time it
    /// stood still on purpose is not a stall). The best arc position so far is kept.
    pub fn restart(&mut self, now: Instant) {
        self.since = now;
    }

    /// Takes the formation's arc position along the route (`None`: not known this tick) and
    /// says whether the formation has now gone `timeout` without gaining [`MIN_GAIN_M`].
    pub fn observe(&mut self, arc_m: Option<f64>, now: Instant, timeout: Duration) -> bool {
        if let Some(arc) = arc_m {
            match self.best_m {
                Some(best) if arc < best + MIN_GAIN_M => {}
                _ => {
                    self.best_m = Some(self.best_m.map_or(arc, |b| b.max(arc)));
                    self.since = now;
                }
            }
        }
        now.saturating_duration_since(self.since) >= timeout
    }

    /// How long the formation has gone without progress.
    pub fn stalled_for(&self, now: Instant) -> Duration {
        now.saturating_duration_since(self.since)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_follower_counts_up_to_its_slot_behind_the_leader() {
        let offsets = [0.0, -0.25, -0.5];
        // Closing up behind a leader at 2 m: every centimetre counts.
        assert_eq!(formation_arc(&[2.0, 1.0, 0.5], &offsets), 3.5);
        assert_eq!(formation_arc(&[2.0, 1.5, 1.0], &offsets), 4.5);
        // Past its slot (the leader stands at 2 m): the follower ahead gains nothing more.
        let past = formation_arc(&[2.0, 3.0, 1.5], &offsets);
        assert_eq!(past, formation_arc(&[2.0, 4.0, 1.5], &offsets));
        assert_eq!(past, 2.0 + 1.75 + 1.5);
        // The leader driving on still counts.
        assert!(formation_arc(&[2.5, 4.0, 1.5], &offsets) > past);
    }

    #[test]
    fn a_leader_that_gains_ground_is_never_stalled_and_one_that_stands_is_after_the_timeout() {
        let t0 = Instant::now();
        let at = |s: f64| t0 + Duration::from_secs_f64(s);
        let timeout = Duration::from_secs(10);
        let mut w = ProgressWatch::new(t0);
        // 5 cm/s for 20 s: a gain of MIN_GAIN_M every second.
        for k in 0..=100u32 {
            let t = 0.2 * f64::from(k);
            assert!(
                !w.observe(Some(0.05 * t), at(t), timeout),
                "moving at {t} s"
            );
        }
        // Stopped at 1.0 m (the last gain counted at 20 s); jitter below MIN_GAIN_M is no
        // progress, and the formation is stalled 10 s after the last gain.
        assert!(!w.observe(Some(1.03), at(29.9), timeout));
        assert!(w.observe(Some(1.01), at(30.0), timeout));
        assert_eq!(w.stalled_for(at(30.0)), timeout);
        // Resumed after a pause at 31 s: the clock restarts.
        w.restart(at(31.0));
        assert!(!w.observe(None, at(40.9), timeout));
        assert!(w.observe(None, at(41.0), timeout));
        // A real gain ends the stall.
        assert!(!w.observe(Some(1.2), at(42.0), timeout));
    }
}
