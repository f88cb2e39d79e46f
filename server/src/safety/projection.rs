//! The near-identity diffeomorphism between a unicycle and a single integrator.
//!
//! The point `p = (x, y) + l·(cos θ, sin θ)` a projection distance `l` ahead of a unicycle
//! moves as
//!
//! `ṗ = [cos θ  −l sin θ; sin θ  l cos θ] · (v, ω)`,
//!
//! a rotation times `diag(1, l)`, invertible for `l > 0`:
//! `v = cos θ ṗ_x + sin θ ṗ_y`, `ω = (−sin θ ṗ_x + cos θ ṗ_y) / l`.
//! Any velocity of `p` is therefore achievable, which is what lets barrier constraints for
//! single integrators be imposed on unicycles.

use crate::pose::{Point, Pose};

/// The projected point `l` ahead of `pose` along its heading.
pub fn projected_point(pose: &Pose, l: f64) -> Point {
    Point::new(pose.x + l * pose.theta.cos(), pose.y + l * pose.theta.sin())
}

/// Velocity `ṗ` (m/s, world frame) of the projected point for the unicycle command
/// `(v, ω)` at heading `theta`, projection distance `l`.
pub fn point_velocity_from_unicycle(theta: f64, l: f64, v: f64, omega: f64) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [v * c - l * omega * s, v * s + l * omega * c]
}

/// The unicycle command `(v, ω)` that moves the projected point at `velocity` (inverse of
/// [`point_velocity_from_unicycle`]); `l` must be positive.
pub fn unicycle_from_point_velocity(theta: f64, l: f64, velocity: [f64; 2]) -> (f64, f64) {
    let (s, c) = theta.sin_cos();
    let v = c * velocity[0] + s * velocity[1];
    let omega = (-s * velocity[0] + c * velocity[1]) / l;
    (v, omega)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_recovers_the_command() {
        for k in 0..16 {
            let theta = -3.0 + 0.4 * k as f64;
            let (v, omega) = (0.2 - 0.03 * k as f64, -1.0 + 0.15 * k as f64);
            let p = point_velocity_from_unicycle(theta, 0.03, v, omega);
            let (v2, omega2) = unicycle_from_point_velocity(theta, 0.03, p);
            assert!((v - v2).abs() < 1e-12 && (omega - omega2).abs() < 1e-10);
        }
    }

    #[test]
    fn point_velocity_matches_finite_difference_of_projected_point() {
        let (l, v, omega, dt) = (0.03, 0.2, 0.8, 1e-6);
        let pose = Pose::new(1.0, 2.0, 0.7);
        let next = Pose::new(
            pose.x + v * pose.theta.cos() * dt,
            pose.y + v * pose.theta.sin() * dt,
            pose.theta + omega * dt,
        );
        let (a, b) = (projected_point(&pose, l), projected_point(&next, l));
        let fd = [(b.x - a.x) / dt, (b.y - a.y) / dt];
        let p = point_velocity_from_unicycle(pose.theta, l, v, omega);
        assert!((fd[0] - p[0]).abs() < 1e-5 && (fd[1] - p[1]).abs() < 1e-5);
    }
}
