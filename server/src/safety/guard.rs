//! The collision guard: the hard last line of defence, run every control tick.

use super::config::{GUARD_FACTOR, SafetyError};
use super::neighbours::pairs_within;
use crate::pose::{Point, Pose};
use serde::{Deserialize, Serialize};

/// Two robots found closer than the guard distance `1.25·D`; the loop stops both and raises
/// a fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GuardTrip {
    /// Id of the first robot (earlier in the input slice).
    pub a: u32,
    /// Id of the second robot.
    pub b: u32,
    /// Centre-to-centre distance, in metres.
    pub distance_m: f64,
}

/// Checks pairwise centre distances against `1.25·D` (grid-bucketed, O(n log n)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guard {
    trip_distance_m: f64,
}

impl Guard {
    /// A guard for robots of diameter `robot_diameter_m` (metres, finite and positive).
    pub fn new(robot_diameter_m: f64) -> Result<Self, SafetyError> {
        if !(robot_diameter_m.is_finite() && robot_diameter_m > 0.0) {
            return Err(SafetyError::InvalidParameter {
                name: "robot_diameter_m",
                value: robot_diameter_m,
                reason: "must be finite and positive",
            });
        }
        Ok(Self {
            trip_distance_m: GUARD_FACTOR * robot_diameter_m,
        })
    }

    /// The trip distance `1.25·D`, in metres.
    pub fn trip_distance_m(&self) -> f64 {
        self.trip_distance_m
    }

    /// Every pair of robots whose centres are strictly closer than `1.25·D`, ordered by
    /// their positions in `poses`. Robots without a valid pose must be left out by the
    /// caller; a non-finite pose is an error.
    pub fn check(&self, poses: &[(u32, Pose)]) -> Result<Vec<GuardTrip>, SafetyError> {
        let points = finite_points(poses)?;
        Ok(pairs_within(&points, self.trip_distance_m)
            .into_iter()
            .map(|p| GuardTrip {
                a: poses[p.i].0,
                b: poses[p.j].0,
                distance_m: p.distance_m,
            })
            .collect())
    }

    /// [`Guard::check`], then holds both robots of every trip: each that drives its centre
    /// towards the other robot's (or sideways) gets `v = 0` and keeps its `ω`, turning in
    /// place (the centre, and so the distance, stays; the bodies are discs); one that drives
    /// away keeps its command. So a pair that came too close can turn and separate instead
    /// of standing locked for ever. `commands[k]` belongs to `poses[k]`.
    pub fn enforce(
        &self,
        poses: &[(u32, Pose)],
        commands: &mut [(f64, f64)],
    ) -> Result<Vec<GuardTrip>, SafetyError> {
        if poses.len() != commands.len() {
            return Err(SafetyError::LengthMismatch {
                poses: poses.len(),
                commands: commands.len(),
            });
        }
        let points = finite_points(poses)?;
        let pairs = pairs_within(&points, self.trip_distance_m);
        let mut stop = vec![false; poses.len()];
        for p in &pairs {
            for (me, other) in [(p.i, p.j), (p.j, p.i)] {
                let (s, c) = poses[me].1.theta.sin_cos();
                let away =
                    (points[me].x - points[other].x) * c + (points[me].y - points[other].y) * s;
                let v = commands[me].0;
                if v != 0.0 && v * away <= 0.0 {
                    stop[me] = true;
                }
            }
        }
        for (command, _) in commands.iter_mut().zip(&stop).filter(|(_, s)| **s) {
            command.0 = 0.0;
        }
        Ok(pairs
            .into_iter()
            .map(|p| GuardTrip {
                a: poses[p.i].0,
                b: poses[p.j].0,
                distance_m: p.distance_m,
            })
            .collect())
    }
}

/// Robot centres, or the first robot whose pose is not finite.
pub(crate) fn finite_points(poses: &[(u32, Pose)]) -> Result<Vec<Point>, SafetyError> {
    poses
        .iter()
        .map(|(id, pose)| {
            if pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite() {
                Ok(pose.point())
            } else {
                Err(SafetyError::NonFinitePose { robot: *id })
            }
        })
        .collect()
}
