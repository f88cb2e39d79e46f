//! The point-regulation law (3.11)/(3.12): `v = k_x e_x`,
//! `ω = (sin e_θ / e_θ) k_y e_y + k_θ e_θ`.

use crate::control::error::RobotError;
use serde::{Deserialize, Serialize};

/// Regulation gains of one robot (3.11)/(3.12); all must be positive and finite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// `k_x`: linear-velocity gain on `e_x`.
    pub k_x: f64,
    /// `k_y`: angular-velocity gain on `e_y`.
    pub k_y: f64,
    /// `k_θ`: angular-velocity gain on `e_θ`.
    pub k_theta: f64,
}

impl Default for Gains {
    /// The thesis's experiment-1 gains (4.22): `k_x = 1, k_y = 0.0001, k_θ = 1`.
    fn default() -> Self {
        Self {
            k_x: 1.0,
            k_y: 0.0001,
            k_theta: 1.0,
        }
    }
}

/// A gain that is not a positive finite number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("gain {name} = {value} is invalid (gains must be positive and finite)")]
pub struct GainsError {
    /// Which gain (`k_x`, `k_y`, `k_theta`, `c_x`, `c_y`).
    pub name: &'static str,
    /// The rejected value.
    pub value: f64,
}

/// `Ok(())` if `value` is a positive finite gain.
pub(crate) fn check_gain(name: &'static str, value: f64) -> Result<(), GainsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GainsError { name, value })
    }
}

impl Gains {
    /// Gains from `k_x, k_y, k_θ`, rejecting non-positive or non-finite values.
    pub fn new(k_x: f64, k_y: f64, k_theta: f64) -> Result<Self, GainsError> {
        let g = Self { k_x, k_y, k_theta };
        g.validate()?;
        Ok(g)
    }

    /// `Ok(())` when every gain is positive and finite (the thesis requires it, §3.2).
    pub fn validate(&self) -> Result<(), GainsError> {
        check_gain("k_x", self.k_x)?;
        check_gain("k_y", self.k_y)?;
        check_gain("k_theta", self.k_theta)
    }
}

/// A unicycle velocity command: linear `v` (m/s) and angular `ω` (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Velocity {
    /// Linear velocity, m/s (forward positive).
    pub v: f64,
    /// Angular velocity, rad/s (counter-clockwise positive).
    pub omega: f64,
}

/// `sin(e)/e`, continuous at 0 where it equals 1 (the factor of (3.12) and (4.3)).
pub fn sinc(e: f64) -> f64 {
    if e.abs() < 1e-4 {
        // Taylor series: the error is below e^4/120 < 1e-18.
        1.0 - e * e / 6.0
    } else {
        e.sin() / e
    }
}

/// The regulation law (3.11)/(3.12) for one robot and its error.
pub fn regulate(error: &RobotError, gains: &Gains) -> Velocity {
    Velocity {
        v: gains.k_x * error.x,
        omega: sinc(error.theta) * gains.k_y * error.y + gains.k_theta * error.theta,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::error::robot_frame_error;
    use crate::pose::Pose;

    #[test]
    fn sinc_is_continuous_at_zero() {
        assert_eq!(sinc(0.0), 1.0);
        for e in [1e-9, 1e-5, 9.9e-5, 1.01e-4, 1e-3, 0.5] {
            assert!((sinc(e) - e.sin() / e).abs() < 1e-12, "{e}");
            assert_eq!(sinc(e), sinc(-e));
        }
    }

    #[test]
    fn bad_gains_are_rejected() {
        assert!(Gains::new(1.0, 0.5, 0.5).is_ok());
        assert_eq!(Gains::new(0.0, 0.5, 0.5).unwrap_err().name, "k_x");
        assert_eq!(Gains::new(1.0, -1.0, 0.5).unwrap_err().name, "k_y");
        assert_eq!(Gains::new(1.0, 0.5, f64::NAN).unwrap_err().name, "k_theta");
    }

    /// The thesis's point regulation (§3.2): 60 s from (1, 0, 0) to (4, 2) with
    /// θ_r = atan2(2, 3), gains 0.1 / 0.5 / 0.5, Euler dt = 0.1 s: the errors converge.
    #[test]
    fn point_regulation_converges() {
        let gains = Gains::new(0.1, 0.5, 0.5).unwrap();
        let reference = Pose::new(4.0, 2.0, (2.0f64).atan2(3.0));
        let mut pose = Pose::new(1.0, 0.0, 0.0);
        let start = robot_frame_error(&pose, &reference);
        let dt = 0.1;
        for _ in 0..600 {
            let e = robot_frame_error(&pose, &reference);
            let u = regulate(&e, &gains);
            pose = Pose::new(
                pose.x + u.v * pose.theta.cos() * dt,
                pose.y + u.v * pose.theta.sin() * dt,
                pose.theta + u.omega * dt,
            );
        }
        let e = robot_frame_error(&pose, &reference);
        let start_norm = start.x.hypot(start.y);
        assert!(e.x.hypot(e.y) < 0.05 * start_norm, "{e:?} from {start:?}");
        assert!(e.theta.abs() < 0.05, "{e:?}");
    }
}
