//! Safety in the control loop: the per-tick stage that runs the barrier-certificate
//! [`SafetyFilter`] and then the collision [`Guard`] on the unicycle commands `(v, ω)` of
//! every robot, after the formation law and before the wheel commands go out.
//!
//! ```text
//! formation law → (v, ω) per robot → SafetyFilter → Guard → wheels (3.9)/(3.10) → serial
//! ```
//!
//! Every robot with a known pose takes part: robots outside a formation (or stopped) are
//! commanded `(0, 0)`, which the filter treats as held obstacles. Robots never seen are left
//! out (there is nothing to avoid). Pure: no I/O, no clocks; the runtime applies the result.

use crate::config::RobotConfig;
use crate::control::regulation::Velocity;
use crate::control::wheels::{Saturation, WheelParams};
use crate::fleet::ports::MemberStep;
use crate::fleet::telemetry::{EventKind, FaultCode, LinkStateView, WheelsView};
use crate::pose::Pose;
use crate::safety::{Guard, GuardTrip, SafetyConfig, SafetyError, SafetyFilter, Walls};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use utoipa::ToSchema;

/// How often the safety layers acted on a robot or a formation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
pub struct SafetyCounters {
    /// Times the collision guard stopped this robot (or a member of this formation) because
    /// two robots were closer than `1.25·D`. Counted once per trip, not per tick.
    pub guard_trips: u64,
    /// Control ticks in which the safety filter changed this robot's (or a member's) command.
    pub filter_interventions: u64,
}

/// One robot's input to the safety stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyInput {
    /// Robot id.
    pub robot_id: u32,
    /// Its latest pose (world frame).
    pub pose: Pose,
    /// The command `(v, ω)` the law produced (m/s, rad/s); `(0, 0)` for a robot not driving.
    pub command: (f64, f64),
}

/// What the safety stage decided in one tick.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SafetyOutcome {
    /// Final `(v, ω)` per input robot, same order as the input.
    pub commands: Vec<(f64, f64)>,
    /// Ids of robots whose command the filter changed.
    pub filtered: Vec<u32>,
    /// Pairs closer than the guard distance this tick (both robots stopped).
    pub trips: Vec<GuardTrip>,
    /// Pairs that newly tripped this tick (closer now, and not tripped before or since apart
    /// by more than [`GUARD_HYSTERESIS_M`] beyond the guard distance): the ones to
    /// raise a fault for and count.
    pub new_trips: Vec<GuardTrip>,
    /// Ids of robots the guard stopped this tick: they were driving their centre towards a
    /// robot too close. A robot of a tripped pair that drives away, turns in place or stands
    /// is not among them.
    pub guard_stopped: Vec<u32>,
}

/// How far beyond the guard distance a tripped pair must get before it can trip again,
/// metres (pose noise is a few millimetres).
pub const GUARD_HYSTERESIS_M: f64 = 0.01;

/// The per-tick safety stage: the filter and guard, plus the set of pairs currently tripped
/// (so a pair that stays close is counted and reported once).
#[derive(Debug, Clone)]
pub struct SafetyStage {
    filter: SafetyFilter,
    guard: Guard,
    tripped: BTreeSet<(u32, u32)>,
}

impl SafetyStage {
    /// A stage with validated parameters.
    pub fn new(config: SafetyConfig) -> Result<Self, SafetyError> {
        Ok(Self {
            filter: SafetyFilter::new(config)?,
            guard: Guard::new(config.robot_diameter_m)?,
            tripped: BTreeSet::new(),
        })
    }

    /// The parameters in use.
    pub fn config(&self) -> &SafetyConfig {
        self.filter.config()
    }

    /// Runs the filter, then the guard, on one tick's commands. Robots with a non-finite pose
    /// or command are stopped and left out of the pairwise checks (the filter and guard reject
    /// non-finite input; a bad sample must not disable safety for everyone else).
    pub fn apply(&mut self, inputs: &[SafetyInput]) -> SafetyOutcome {
        self.apply_with_walls(inputs, &Walls::none())
    }

    /// As [`SafetyStage::apply`], keeping every robot off the map's walls and inside its
    /// edge too ([`crate::safety::walls`]).
    pub fn apply_with_walls(&mut self, inputs: &[SafetyInput], walls: &Walls) -> SafetyOutcome {
        let mut commands: Vec<(f64, f64)> = inputs.iter().map(|i| i.command).collect();
        let valid: Vec<usize> = (0..inputs.len())
            .filter(|&k| {
                let p = inputs[k].pose;
                let (v, w) = inputs[k].command;
                let ok = [p.x, p.y, p.theta, v, w].iter().all(|x| x.is_finite());
                if !ok {
                    commands[k] = (0.0, 0.0);
                }
                ok
            })
            .collect();
        let poses: Vec<(u32, Pose)> = valid
            .iter()
            .map(|&k| (inputs[k].robot_id, inputs[k].pose))
            .collect();
        let mut subset: Vec<(f64, f64)> = valid.iter().map(|&k| commands[k]).collect();
        let mut filtered = Vec::new();
        if subset.iter().any(|&(v, w)| v != 0.0 || w != 0.0) {
            match self.filter.apply_with_walls(&poses, &mut subset, walls) {
                Ok(report) => filtered = report.intervened_ids(),
                // Cannot happen with the finite, same-length input built above; if it did,
                // stopping everyone is the safe answer.
                Err(_) => subset.iter_mut().for_each(|c| *c = (0.0, 0.0)),
            }
        }
        let before = subset.clone();
        let trips = self.guard.enforce(&poses, &mut subset).unwrap_or_else(|_| {
            subset.iter_mut().for_each(|c| *c = (0.0, 0.0));
            Vec::new()
        });
        let guard_stopped = poses
            .iter()
            .zip(before.iter().zip(&subset))
            .filter(|(_, (was, now))| was.0 != 0.0 && now.0 == 0.0)
            .map(|((id, _), _)| *id)
            .collect();
        for (&k, c) in valid.iter().zip(&subset) {
            commands[k] = *c;
        }
        let now: BTreeSet<(u32, u32)> = trips.iter().map(|t| pair_key(t.a, t.b)).collect();
        let new_trips = trips
            .iter()
            .filter(|t| !self.tripped.contains(&pair_key(t.a, t.b)))
            .copied()
            .collect();
        // A pair stays tripped until it is clearly apart again: pose noise around the guard
        // distance must not raise a new trip (and pause a formation) every few ticks.
        let release_m = self.filter.config().guard_distance_m() + GUARD_HYSTERESIS_M;
        let at = |id: u32| poses.iter().find(|(r, _)| *r == id).map(|(_, p)| *p);
        let still: Vec<(u32, u32)> = self
            .tripped
            .iter()
            .copied()
            .filter(|&(a, b)| match (at(a), at(b)) {
                (Some(p), Some(q)) => (p.x - q.x).hypot(p.y - q.y) < release_m,
                _ => false,
            })
            .collect();
        self.tripped = now;
        self.tripped.extend(still);
        SafetyOutcome {
            commands,
            filtered,
            trips,
            new_trips,
            guard_stopped,
        }
    }
}

/// The event for a robot's link changing state: a `link_offline` fault when an online link
/// goes offline, `Recovered` when a lost link returns (`lost` remembers a fault was raised, so
/// the first connection at start-up is not reported as a recovery).
pub fn link_event(
    robot_id: u32,
    formation_id: Option<u64>,
    was: LinkStateView,
    now: LinkStateView,
    lost: &mut bool,
) -> Option<EventKind> {
    match (was, now) {
        (LinkStateView::Online, LinkStateView::Offline) => {
            *lost = true;
            Some(EventKind::Fault {
                code: FaultCode::LinkOffline,
                message: format!(
                    "robot {robot_id}: serial link lost, robot offline{}",
                    formation_id.map_or(String::new(), |f| format!(
                        ", formation {f} held until it returns"
                    ))
                ),
                robot_id: Some(robot_id),
                formation_id,
            })
        }
        (LinkStateView::Offline, LinkStateView::Online) if *lost => {
            *lost = false;
            Some(EventKind::Recovered {
                code: FaultCode::LinkOffline,
                robot_id,
            })
        }
        _ => None,
    }
}

fn pair_key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Replaces a law step's velocity by `(v, ω)` and recomputes its wheel speeds (3.9)/(3.10),
/// saturated as the law does (both wheels scaled by one factor, keeping the arc).
pub fn with_velocity(step: MemberStep, robot: &RobotConfig, command: (f64, f64)) -> MemberStep {
    let params = WheelParams {
        radius_m: robot.wheel_radius_m,
        track_m: robot.wheel_base_m,
        max_wheel_rad_s: robot.max_wheel_speed_rad_s,
        saturation: Saturation::Scale,
    };
    let (wheels, saturated) = params.saturated_wheels(Velocity {
        v: command.0,
        omega: command.1,
    });
    MemberStep {
        v: command.0,
        omega: command.1,
        wheels: WheelsView {
            left: wheels.left,
            right: wheels.right,
        },
        saturated: step.saturated || saturated,
        ..step
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(id: u32, x: f64, theta: f64, v: f64) -> SafetyInput {
        SafetyInput {
            robot_id: id,
            pose: Pose::new(x, 0.0, theta),
            command: (v, 0.0),
        }
    }

    #[test]
    fn robots_closing_in_are_slowed_before_the_guard() {
        let mut stage = SafetyStage::new(SafetyConfig::default()).unwrap();
        // Head-on at 0.25 m (above D_s = 0.195 m), closing at 0.4 m/s.
        let out = stage.apply(&[
            input(1, 0.0, 0.0, 0.2),
            input(2, 0.25, std::f64::consts::PI, 0.2),
        ]);
        assert!(out.trips.is_empty());
        assert_eq!(out.filtered, vec![1, 2]);
        assert!(
            out.commands[0].0 < 0.2 && out.commands[1].0 < 0.2,
            "{out:?}"
        );
    }

    #[test]
    fn guard_stops_both_and_reports_a_pair_once() {
        let mut stage = SafetyStage::new(SafetyConfig::default()).unwrap();
        let close = [
            input(1, 0.0, 0.0, 0.1),
            input(2, 0.15, 0.0, 0.1),
            input(3, 1.0, 0.0, 0.1),
        ];
        let out = stage.apply(&close);
        assert_eq!(out.trips.len(), 1);
        assert_eq!((out.new_trips[0].a, out.new_trips[0].b), (1, 2));
        // Robot 1 drives into robot 2: stopped. Robot 2 drives away from robot 1: it may.
        assert_eq!(out.commands[0], (0.0, 0.0));
        assert_eq!(out.commands[1], (0.1, 0.0));
        assert_eq!(out.commands[2], (0.1, 0.0));
        assert_eq!(out.guard_stopped, vec![1]);
        let mut facing = close;
        facing[1].pose.theta = std::f64::consts::PI;
        let both = SafetyStage::new(SafetyConfig::default())
            .unwrap()
            .apply(&facing);
        // Closing: neither centre moves (a robot may still turn in place).
        assert_eq!(both.commands[0].0, 0.0, "closing: stopped");
        assert_eq!(both.commands[1].0, 0.0, "closing: stopped");
        let again = stage.apply(&close);
        assert_eq!(again.trips.len(), 1);
        assert!(again.new_trips.is_empty());
    }

    #[test]
    fn pose_noise_around_the_guard_distance_trips_a_standing_pair_once() {
        let mut stage = SafetyStage::new(SafetyConfig::default()).unwrap();
        let guard = stage.config().guard_distance_m();
        let at = |d: f64| [input(1, 0.0, 0.0, 0.0), input(2, d, 0.0, 0.0)];
        assert_eq!(stage.apply(&at(guard - 0.0005)).new_trips.len(), 1);
        // Jitter of a few millimetres either side of the guard distance: no new trip.
        for d in [guard + 0.002, guard - 0.0005, guard + 0.004, guard - 0.001] {
            assert!(stage.apply(&at(d)).new_trips.is_empty(), "at {d}");
        }
        // Apart by more than the hysteresis, then close again: a new trip.
        assert!(
            stage
                .apply(&at(guard + GUARD_HYSTERESIS_M + 0.001))
                .trips
                .is_empty()
        );
        assert_eq!(stage.apply(&at(guard - 0.0005)).new_trips.len(), 1);
    }

    #[test]
    fn a_non_finite_pose_stops_that_robot_only() {
        let mut stage = SafetyStage::new(SafetyConfig::default()).unwrap();
        let out = stage.apply(&[
            SafetyInput {
                robot_id: 1,
                pose: Pose::new(f64::NAN, 0.0, 0.0),
                command: (0.1, 0.0),
            },
            input(2, 2.0, 0.0, 0.1),
        ]);
        assert_eq!(out.commands, vec![(0.0, 0.0), (0.1, 0.0)]);
    }

    #[test]
    fn with_velocity_recomputes_wheels() {
        let robot = RobotConfig::default();
        let step = with_velocity(MemberStep::default(), &robot, (0.07, 0.0));
        assert!((step.wheels.left - 2.0).abs() < 1e-9, "{step:?}");
        assert!((step.wheels.right - 2.0).abs() < 1e-9);
        let fast = with_velocity(MemberStep::default(), &robot, (1.0, 0.0));
        assert!(fast.saturated);
        assert!((fast.wheels.left - robot.max_wheel_speed_rad_s).abs() < 1e-9);
    }
}
