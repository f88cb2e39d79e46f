//! The tracking error of a unicycle in its own frame (3.14), with the heading error wrapped
//! to (-π, π] (3.27).

use crate::pose::{Point, Pose, wrap_angle};
use serde::{Deserialize, Serialize};

/// The error of a robot with respect to a reference pose, in the robot's frame (3.14).
///
/// `x` is the thesis's `e_x` (ahead of the robot positive), `y` its `e_y` (to the robot's
/// left positive), `theta` its `e_θ = θ_r − θ` wrapped to (-π, π] (3.27).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RobotError {
    /// Longitudinal error `e_x`, metres.
    pub x: f64,
    /// Lateral error `e_y`, metres.
    pub y: f64,
    /// Heading error `e_θ`, radians in (-π, π].
    pub theta: f64,
}

/// The error (3.14) of `robot` with respect to `reference`:
/// `e_x = cos θ (x_r − x) + sin θ (y_r − y)`, `e_y = −sin θ (x_r − x) + cos θ (y_r − y)`,
/// `e_θ = wrap(θ_r − θ)` (3.27).
pub fn robot_frame_error(robot: &Pose, reference: &Pose) -> RobotError {
    let (x, y) = robot_from_world(robot, reference.point());
    RobotError {
        x,
        y,
        theta: wrap_angle(reference.theta - robot.theta),
    }
}

/// The position of world point `p` in `robot`'s frame (x ahead, y to the left): the
/// position part of (3.14).
pub fn robot_from_world(robot: &Pose, p: Point) -> (f64, f64) {
    let (s, c) = robot.theta.sin_cos();
    let dx = p.x - robot.x;
    let dy = p.y - robot.y;
    (c * dx + s * dy, -s * dx + c * dy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn error_is_expressed_in_the_robot_frame() {
        // Robot facing +y: a point 1 m further along +y is straight ahead.
        let robot = Pose::new(1.0, 1.0, PI / 2.0);
        let e = robot_frame_error(&robot, &Pose::new(1.0, 2.0, PI / 2.0));
        assert!((e.x - 1.0).abs() < 1e-12 && e.y.abs() < 1e-12 && e.theta.abs() < 1e-12);
        // A point at -x of the world is to the robot's left.
        let e = robot_frame_error(&robot, &Pose::new(0.0, 1.0, PI / 2.0));
        assert!(e.x.abs() < 1e-12 && (e.y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn heading_error_is_wrapped() {
        let robot = Pose::new(0.0, 0.0, 3.0);
        let e = robot_frame_error(&robot, &Pose::new(0.0, 0.0, -3.0));
        // -3 - 3 = -6 rad wraps to 2π - 6 ≈ 0.283 rad.
        assert!((e.theta - (2.0 * PI - 6.0)).abs() < 1e-12);
    }
}
