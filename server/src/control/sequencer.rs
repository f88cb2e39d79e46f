//! The waypoint sequencer: the robot regulates to one route point at a time, with the
//! thesis's two tolerances (§4.3): inside `tolerance_xy` (`cota_xy`) the point counts as
//! reached and the next one is assigned; inside `tolerance_theta` (`cota_θ`) the reference
//! heading is frozen at its last value.
//!
//! A *lead* (the leader's route offset `δ > 0`, "ahead of the route point") moves every
//! reference point forward along the route by that arc length, clamped to the route's end.
//!
//! The reference heading of a point is the bearing from the robot to it,
//! `θ_r = atan2(y_r − y, x_r − x)`, as in the thesis's regulation run
//! (`θ_r = atan2(2 − 0, 4 − 1)`); freezing it near the point avoids the bearing's
//! singularity at the point itself.

use crate::control::error::{RobotError, robot_frame_error};
use crate::pose::{Point, Pose};
use serde::{Deserialize, Serialize};

/// The sequencing tolerances (`cota_xy`, `cota_θ`), metres; both 10 cm in the thesis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tolerances {
    /// `cota_xy`: radius within which a point is reached.
    pub xy_m: f64,
    /// `cota_θ`: radius within which the reference heading is held.
    pub theta_m: f64,
}

impl Default for Tolerances {
    /// 0.10 m each (thesis §4.3).
    fn default() -> Self {
        Self {
            xy_m: 0.10,
            theta_m: 0.10,
        }
    }
}

/// Errors building a sequencer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SequencerError {
    /// The route has no points.
    #[error("the route has no waypoints")]
    EmptyRoute,
    /// A waypoint has a non-finite coordinate.
    #[error("waypoint {index} is not a finite point")]
    NonFiniteWaypoint {
        /// Index of the bad waypoint.
        index: usize,
    },
    /// A tolerance is not a positive finite radius.
    #[error("tolerance {name} = {value} m is invalid (must be positive and finite)")]
    InvalidTolerance {
        /// `xy_m` or `theta_m`.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
}

impl Tolerances {
    /// `Ok(())` when both radii are positive and finite.
    pub fn validate(&self) -> Result<(), SequencerError> {
        for (name, value) in [("xy_m", self.xy_m), ("theta_m", self.theta_m)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SequencerError::InvalidTolerance { name, value });
            }
        }
        Ok(())
    }
}

/// Heading of the bearing from `robot` to `target`, or `held` when closer than `hold_radius`.
pub(crate) fn bearing_or_hold(robot: &Pose, target: Point, held: f64, hold_radius: f64) -> f64 {
    let dx = target.x - robot.x;
    let dy = target.y - robot.y;
    if dx.hypot(dy) <= hold_radius {
        held
    } else {
        dy.atan2(dx)
    }
}

/// Steps a robot through a route's points.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequencer {
    waypoints: Vec<Point>,
    tolerances: Tolerances,
    index: usize,
    theta_ref: Option<f64>,
    /// Arc length of each waypoint from the first, metres.
    arc_m: Vec<f64>,
    lead_m: f64,
}

impl Sequencer {
    /// A sequencer at the first point of `waypoints`.
    pub fn new(waypoints: Vec<Point>, tolerances: Tolerances) -> Result<Self, SequencerError> {
        tolerances.validate()?;
        if waypoints.is_empty() {
            return Err(SequencerError::EmptyRoute);
        }
        if let Some(index) = waypoints
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(SequencerError::NonFiniteWaypoint { index });
        }
        let mut arc_m = Vec::with_capacity(waypoints.len());
        let mut along = 0.0;
        for (k, p) in waypoints.iter().enumerate() {
            if k > 0 {
                along += waypoints[k - 1].distance(*p);
            }
            arc_m.push(along);
        }
        Ok(Self {
            waypoints,
            tolerances,
            index: 0,
            theta_ref: None,
            arc_m,
            lead_m: 0.0,
        })
    }

    /// Moves every reference point `lead_m` metres forward along the route (backward when
    /// negative), clamped to the route's ends; non-finite leads are ignored.
    pub fn with_lead_m(mut self, lead_m: f64) -> Self {
        if lead_m.is_finite() {
            self.lead_m = lead_m;
        }
        self
    }

    /// The route point at arc length `s` (clamped to the route).
    fn point_at_arc(&self, s: f64) -> Point {
        let total = self.arc_m.last().copied().unwrap_or(0.0);
        let s = s.clamp(0.0, total);
        // First waypoint at or beyond s; short walk from the current index in practice.
        let k = self.arc_m.partition_point(|a| *a < s);
        match (k.checked_sub(1), self.waypoints.get(k)) {
            (Some(j), Some(b)) => {
                let a = self.waypoints[j];
                let len = self.arc_m[k] - self.arc_m[j];
                let t = if len > 0.0 {
                    (s - self.arc_m[j]) / len
                } else {
                    1.0
                };
                Point::new(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y))
            }
            (None, Some(b)) => *b,
            _ => self.waypoints.last().copied().unwrap_or_default(),
        }
    }

    /// The reference point of waypoint `k` (moved by the lead).
    fn reference(&self, k: usize) -> Option<Point> {
        let p = *self.waypoints.get(k)?;
        if self.lead_m == 0.0 {
            Some(p)
        } else {
            Some(self.point_at_arc(self.arc_m[k] + self.lead_m))
        }
    }

    /// Advances past every point within `tolerance_xy` of `robot` and returns the robot's
    /// error (3.14) to the current point, or `None` once the last point has been reached
    /// (the thesis then sends the errors to zero).
    pub fn update(&mut self, robot: &Pose) -> Option<RobotError> {
        while let Some(target) = self.reference(self.index) {
            if robot.point().distance(target) < self.tolerances.xy_m {
                self.index += 1;
                self.theta_ref = None;
            } else {
                break;
            }
        }
        let target = self.reference(self.index)?;
        let held = self
            .theta_ref
            .filter(|t| t.is_finite())
            .unwrap_or(robot.theta);
        let theta = bearing_or_hold(robot, target, held, self.tolerances.theta_m);
        self.theta_ref = Some(theta);
        Some(robot_frame_error(
            robot,
            &Pose::new(target.x, target.y, theta),
        ))
    }

    /// The point currently regulated to (moved by the lead), `None` when finished.
    pub fn current(&self) -> Option<Point> {
        self.reference(self.index)
    }

    /// Index of the current point (equals [`Self::len`] when finished).
    pub fn index(&self) -> usize {
        self.index
    }

    /// Number of points on the route.
    pub fn len(&self) -> usize {
        self.waypoints.len()
    }

    /// Always false: a sequencer has at least one point.
    pub fn is_empty(&self) -> bool {
        self.waypoints.is_empty()
    }

    /// Whether the last point has been reached.
    pub fn is_finished(&self) -> bool {
        self.index >= self.waypoints.len()
    }

    /// The route's points.
    pub fn waypoints(&self) -> &[Point] {
        &self.waypoints
    }

    /// The tolerances in use.
    pub fn tolerances(&self) -> Tolerances {
        self.tolerances
    }

    /// Drives the same route the other way (return trip): reverses the points and restarts.
    pub fn reverse(&mut self) {
        self.waypoints.reverse();
        let total = self.arc_m.last().copied().unwrap_or(0.0);
        self.arc_m.reverse();
        for a in &mut self.arc_m {
            *a = total - *a;
        }
        self.restart();
    }

    /// Restarts at the first point.
    pub fn restart(&mut self) {
        self.index = 0;
        self.theta_ref = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::regulation::{Gains, regulate};

    #[test]
    fn points_are_reached_in_order_and_the_route_finishes() {
        let route = vec![
            Point::new(1.0, 0.0),
            Point::new(1.0, 1.0),
            Point::new(2.0, 1.0),
        ];
        let mut seq = Sequencer::new(route, Tolerances::default()).unwrap();
        let gains = Gains::new(1.0, 0.001, 5.0).unwrap();
        let mut pose = Pose::new(0.0, 0.0, 0.0);
        let mut order = vec![];
        let dt = 0.01;
        for _ in 0..5_000 {
            let Some(e) = seq.update(&pose) else { break };
            if order.last() != Some(&seq.index()) {
                order.push(seq.index());
            }
            let u = regulate(&e, &gains);
            pose = Pose::new(
                pose.x + u.v * pose.theta.cos() * dt,
                pose.y + u.v * pose.theta.sin() * dt,
                pose.theta + u.omega * dt,
            );
        }
        assert!(seq.is_finished(), "stopped at point {}", seq.index());
        assert_eq!(order, vec![0, 1, 2]);
        assert!(pose.point().distance(Point::new(2.0, 1.0)) < 0.1);
    }

    #[test]
    fn invalid_routes_are_rejected() {
        assert_eq!(
            Sequencer::new(vec![], Tolerances::default()).unwrap_err(),
            SequencerError::EmptyRoute
        );
        assert!(matches!(
            Sequencer::new(vec![Point::new(f64::NAN, 0.0)], Tolerances::default()),
            Err(SequencerError::NonFiniteWaypoint { index: 0 })
        ));
        let bad = Tolerances {
            xy_m: -0.1,
            theta_m: 0.1,
        };
        assert!(Sequencer::new(vec![Point::new(0.0, 0.0)], bad).is_err());
    }

    #[test]
    fn a_lead_moves_the_reference_forward_along_the_route() {
        let route = vec![
            Point::new(0.0, 0.0),
            Point::new(1.0, 0.0),
            Point::new(1.0, 1.0),
        ];
        let seq = Sequencer::new(route, Tolerances::default()).unwrap();
        let ahead = seq.clone().with_lead_m(0.25);
        assert_eq!(ahead.current(), Some(Point::new(0.25, 0.0)));
        let mut far = seq.with_lead_m(1.5);
        let p = far.current().unwrap();
        assert!(
            (p.x - 1.0).abs() < 1e-12 && (p.y - 0.5).abs() < 1e-12,
            "{p:?}"
        );
        // Clamped at the goal: the last reference is the goal itself.
        far.update(&Pose::new(1.0, 0.5, 0.0));
        far.update(&Pose::new(1.0, 1.0, 0.0));
        assert!(far.is_finished());
    }

    #[test]
    fn reverse_restarts_from_the_other_end() {
        let mut seq = Sequencer::new(
            vec![Point::new(0.0, 0.0), Point::new(1.0, 0.0)],
            Tolerances::default(),
        )
        .unwrap();
        assert!(seq.update(&Pose::new(0.0, 0.0, 0.0)).is_some());
        assert_eq!(seq.index(), 1);
        seq.reverse();
        assert_eq!(seq.current(), Some(Point::new(1.0, 0.0)));
        assert_eq!(seq.index(), 0);
    }
}
