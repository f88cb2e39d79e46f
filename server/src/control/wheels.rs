//! Wheel mapping (3.7)–(3.10) and wheel-speed saturation.
//!
//! `v = R (ω_r + ω_l) / 2`, `ω = R (ω_r − ω_l) / L` (3.7)/(3.8); inverted,
//! `ω_r = (2v + ωL) / 2R`, `ω_l = (2v − ωL) / 2R` (3.9)/(3.10). Each wheel is limited to
//! `[−a, a]` (thesis: a = 6 rad/s). Two saturations: the thesis's per-wheel [`Saturation::Clamp`]
//! (which changes the arc's curvature `ω / v` when one wheel saturates) and
//! [`Saturation::Scale`] (both wheels divided by one factor, so the robot drives the same arc,
//! only slower), the default.

use crate::control::regulation::Velocity;
use serde::{Deserialize, Serialize};

/// How wheel speeds beyond the limit are brought back into `[−a, a]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Saturation {
    /// Clamp each wheel independently (the thesis's saturation function).
    Clamp,
    /// Scale both wheels by the same factor so the larger one equals `a`: keeps `ω / v`.
    #[default]
    Scale,
}

/// Left and right wheel angular speeds, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WheelSpeeds {
    /// Left wheel `ω_l`, rad/s.
    pub left: f64,
    /// Right wheel `ω_r`, rad/s.
    pub right: f64,
}

/// One robot's drive geometry and limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WheelParams {
    /// Wheel radius `R`, metres.
    pub radius_m: f64,
    /// Distance between the wheel centres `L`, metres.
    pub track_m: f64,
    /// Wheel speed limit `a`, rad/s.
    pub max_wheel_rad_s: f64,
    /// How commands beyond the limit are saturated.
    pub saturation: Saturation,
}

impl Default for WheelParams {
    /// R = 3.5 cm, L = 12 cm (the thesis does not state them; chosen to fit its 15 cm robots),
    /// a = 6 rad/s (thesis), curvature-preserving saturation.
    fn default() -> Self {
        Self {
            radius_m: 0.035,
            track_m: 0.12,
            max_wheel_rad_s: 6.0,
            saturation: Saturation::Scale,
        }
    }
}

/// Invalid wheel parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("wheel parameter {name} = {value} is invalid (must be positive and finite)")]
pub struct WheelError {
    /// Which parameter (`radius_m`, `track_m`, `max_wheel_rad_s`).
    pub name: &'static str,
    /// The rejected value.
    pub value: f64,
}

impl WheelParams {
    /// `Ok(())` when `R`, `L` and `a` are positive and finite.
    pub fn validate(&self) -> Result<(), WheelError> {
        for (name, value) in [
            ("radius_m", self.radius_m),
            ("track_m", self.track_m),
            ("max_wheel_rad_s", self.max_wheel_rad_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(WheelError { name, value });
            }
        }
        Ok(())
    }

    /// Unsaturated wheel speeds for a velocity command, (3.9)/(3.10).
    pub fn wheels_from_unicycle(&self, cmd: Velocity) -> WheelSpeeds {
        let half_turn = cmd.omega * self.track_m / 2.0;
        WheelSpeeds {
            left: (cmd.v - half_turn) / self.radius_m,
            right: (cmd.v + half_turn) / self.radius_m,
        }
    }

    /// Wheel speeds for a command, saturated to `[−a, a]` by this robot's rule; the flag is
    /// true when saturation changed them. Non-finite commands give zero speeds (and `true`).
    pub fn saturated_wheels(&self, cmd: Velocity) -> (WheelSpeeds, bool) {
        let raw = self.wheels_from_unicycle(cmd);
        if !(raw.left.is_finite() && raw.right.is_finite()) {
            return (WheelSpeeds::default(), true);
        }
        let a = self.max_wheel_rad_s;
        let peak = raw.left.abs().max(raw.right.abs());
        if peak <= a {
            return (raw, false);
        }
        let out = match self.saturation {
            Saturation::Clamp => WheelSpeeds {
                left: raw.left.clamp(-a, a),
                right: raw.right.clamp(-a, a),
            },
            Saturation::Scale => {
                let k = a / peak;
                WheelSpeeds {
                    left: raw.left * k,
                    right: raw.right * k,
                }
            }
        };
        (out, true)
    }

    /// Forward speed limit `R a`, m/s.
    pub fn max_speed_m_s(&self) -> f64 {
        self.radius_m * self.max_wheel_rad_s
    }
}

/// The unicycle velocity produced by wheel speeds, (3.7)/(3.8).
pub fn unicycle_from_wheels(params: &WheelParams, wheels: WheelSpeeds) -> Velocity {
    Velocity {
        v: params.radius_m * (wheels.right + wheels.left) / 2.0,
        omega: params.radius_m * (wheels.right - wheels.left) / params.track_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mapping_round_trips() {
        let p = WheelParams::default();
        let cmd = Velocity { v: 0.1, omega: 0.7 };
        let (w, sat) = p.saturated_wheels(cmd);
        assert!(!sat);
        let back = unicycle_from_wheels(&p, w);
        assert!((back.v - cmd.v).abs() < 1e-12 && (back.omega - cmd.omega).abs() < 1e-12);
    }

    #[test]
    fn clamp_bends_the_arc_and_scaling_keeps_it() {
        // 0.4 m/s with a gentle turn: both wheels exceed 6 rad/s (R = 3.5 cm).
        let cmd = Velocity { v: 0.4, omega: 1.0 };
        let curvature = cmd.omega / cmd.v;
        let scale = WheelParams::default();
        let clamp = WheelParams {
            saturation: Saturation::Clamp,
            ..scale
        };
        let (ws, s1) = scale.saturated_wheels(cmd);
        let (wc, s2) = clamp.saturated_wheels(cmd);
        assert!(s1 && s2);
        for w in [ws, wc] {
            assert!(w.left.abs() <= 6.0 + 1e-12 && w.right.abs() <= 6.0 + 1e-12);
        }
        let vs = unicycle_from_wheels(&scale, ws);
        let vc = unicycle_from_wheels(&clamp, wc);
        assert!(
            (vs.omega / vs.v - curvature).abs() < 1e-9,
            "scaling keeps the arc"
        );
        // Both wheels clamp to 6: the robot drives straight, the turn is lost.
        assert!(
            (vc.omega / vc.v - curvature).abs() > 0.5 * curvature,
            "clamp bends it: {}",
            vc.omega / vc.v
        );
    }

    #[test]
    fn invalid_parameters_and_commands() {
        let bad = WheelParams {
            radius_m: 0.0,
            ..WheelParams::default()
        };
        assert_eq!(bad.validate().unwrap_err().name, "radius_m");
        let (w, sat) = WheelParams::default().saturated_wheels(Velocity {
            v: f64::NAN,
            omega: 0.0,
        });
        assert!(sat && w == WheelSpeeds::default());
    }
}
