//! Safety parameters, their defaults (all tied to the robot diameter `D`) and validation.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The guard's trip distance as a multiple of the robot diameter ("below 1.25·D").
pub const GUARD_FACTOR: f64 = 1.25;

/// Default robot diameter `D` in metres.
pub const DEFAULT_ROBOT_DIAMETER_M: f64 = 0.15;

/// How the barrier's admissible rate of decrease scales with the barrier value `h`:
/// the constraint is `ḣ ≥ −γ·α(max(h, 0))`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BarrierRate {
    /// `α(h) = h`: pairs may approach the safety set exponentially (time constant `1/γ`);
    /// `γ` in 1/s.
    #[default]
    Linear,
    /// `α(h) = h³` (the Robotarium's choice): weak near the boundary, inactive far away;
    /// `γ` in 1/(s·m⁴).
    Cubic,
}

impl BarrierRate {
    /// `α(h)`, sign-preserving, so a violated pair (`h < 0`) is pushed apart.
    pub fn alpha(self, h: f64) -> f64 {
        match self {
            BarrierRate::Linear => h,
            BarrierRate::Cubic => h * h * h,
        }
    }
}

/// Parameters of the collision guard and the safety filter.
///
/// Use [`SafetyConfig::for_diameter`] to get every distance scaled from `D`; `Default` is
/// `for_diameter(0.15)`. Deserialising (e.g. a `[safety]` TOML table) does the same: fields
/// left out take their defaults scaled from the given (or default) diameter, and unknown
/// fields are rejected. Call [`SafetyConfig::validate`] (or [`SafetyFilter::new`]) after.
///
/// [`SafetyFilter::new`]: super::SafetyFilter::new
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "PartialSafetyConfig")]
pub struct SafetyConfig {
    /// Robot diameter `D` in metres; the guard trips below `1.25·D`. Default 0.15 m.
    pub robot_diameter_m: f64,
    /// Safety distance `D_s` in metres kept by the filter between both the projected points
    /// and the robot centres. Must be at least the guard distance `1.25·D`.
    /// Default `1.4·D` (0.21 m): above the guard with a 22.5 mm margin. With `1.3·D` the
    /// 7.5 mm margin was less than pose noise plus a tick's travel, and pairs the filter held
    /// at `D_s` tripped the guard (in `convoy soak`, a third of the failed tasks). Formations
    /// spaced closer than `D_s` (the thesis's 0.20 m of experiments 2 and 4) are held at it.
    pub safety_distance_m: f64,
    /// Projection distance `l` in metres of the near-identity diffeomorphism (the point
    /// `l` ahead of the robot whose velocity is treated as a single integrator).
    /// Default `0.2·D` (0.03 m). Smaller `l` steers harder (`ω = lateral / l`).
    pub projection_distance_m: f64,
    /// Only pairs whose centres are closer than this make constraints, in metres.
    /// Must exceed `D_s + 2·l`. Default `4·D` (0.6 m): at that range a linear barrier with
    /// the default `γ` admits closing speeds above 1.3 m/s, so no constraint is lost.
    pub sensing_radius_m: f64,
    /// Barrier gain `γ` (units per [`BarrierRate`]). Default 5 (1/s, linear): a pair at the
    /// safety distance plus 5 cm may close at ≈ 0.25 m/s.
    pub gamma: f64,
    /// Shape `α` of the admissible decrease `ḣ ≥ −γ·α(max(h, 0))`. Default linear.
    pub barrier_rate: BarrierRate,
    /// Work budget of the QP solver per tick, in full sweeps over all nearby pairs (sweeps
    /// over the active pairs alone count pro rata). Bounds the filter's worst-case time: a
    /// jam that does not converge within it returns the best iterate, flagged unconverged.
    /// Default 50.
    pub max_sweeps: usize,
    /// Convergence tolerance of the QP solver: the largest change a constraint may still make
    /// to a point velocity in a full sweep, in m/s. Default 1e-5 (0.01 mm/s).
    pub tolerance: f64,
}

impl SafetyConfig {
    /// Every distance scaled from the robot diameter `d` (metres); the other fields take
    /// their documented defaults. Not validated: call [`SafetyConfig::validate`].
    pub fn for_diameter(d: f64) -> Self {
        Self {
            robot_diameter_m: d,
            safety_distance_m: 1.4 * d,
            projection_distance_m: 0.2 * d,
            sensing_radius_m: 4.0 * d,
            gamma: 5.0,
            barrier_rate: BarrierRate::Linear,
            max_sweeps: 50,
            tolerance: 1e-5,
        }
    }

    /// The guard's trip distance `1.25·D`, in metres.
    pub fn guard_distance_m(&self) -> f64 {
        GUARD_FACTOR * self.robot_diameter_m
    }

    /// Checks every parameter; the first bad one is reported.
    pub fn validate(&self) -> Result<(), SafetyError> {
        positive("robot_diameter_m", self.robot_diameter_m)?;
        positive("safety_distance_m", self.safety_distance_m)?;
        positive("projection_distance_m", self.projection_distance_m)?;
        positive("sensing_radius_m", self.sensing_radius_m)?;
        positive("gamma", self.gamma)?;
        positive("tolerance", self.tolerance)?;
        if self.max_sweeps == 0 {
            return Err(SafetyError::InvalidParameter {
                name: "max_sweeps",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        let guard = self.guard_distance_m();
        if self.safety_distance_m < guard {
            return Err(SafetyError::SafetyDistanceBelowGuard {
                safety_distance_m: self.safety_distance_m,
                guard_distance_m: guard,
            });
        }
        let needed = self.safety_distance_m + 2.0 * self.projection_distance_m;
        if self.sensing_radius_m <= needed {
            return Err(SafetyError::SensingRadiusTooSmall {
                sensing_radius_m: self.sensing_radius_m,
                needed_m: needed,
            });
        }
        Ok(())
    }
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self::for_diameter(DEFAULT_ROBOT_DIAMETER_M)
    }
}

/// [`SafetyConfig`] as written in a config file: every field optional.
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct PartialSafetyConfig {
    robot_diameter_m: Option<f64>,
    safety_distance_m: Option<f64>,
    projection_distance_m: Option<f64>,
    sensing_radius_m: Option<f64>,
    gamma: Option<f64>,
    barrier_rate: Option<BarrierRate>,
    max_sweeps: Option<usize>,
    tolerance: Option<f64>,
}

impl From<PartialSafetyConfig> for SafetyConfig {
    fn from(p: PartialSafetyConfig) -> Self {
        let d = SafetyConfig::for_diameter(p.robot_diameter_m.unwrap_or(DEFAULT_ROBOT_DIAMETER_M));
        SafetyConfig {
            robot_diameter_m: d.robot_diameter_m,
            safety_distance_m: p.safety_distance_m.unwrap_or(d.safety_distance_m),
            projection_distance_m: p.projection_distance_m.unwrap_or(d.projection_distance_m),
            sensing_radius_m: p.sensing_radius_m.unwrap_or(d.sensing_radius_m),
            gamma: p.gamma.unwrap_or(d.gamma),
            barrier_rate: p.barrier_rate.unwrap_or(d.barrier_rate),
            max_sweeps: p.max_sweeps.unwrap_or(d.max_sweeps),
            tolerance: p.tolerance.unwrap_or(d.tolerance),
        }
    }
}

fn positive(name: &'static str, value: f64) -> Result<(), SafetyError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SafetyError::InvalidParameter {
            name,
            value,
            reason: "must be finite and positive",
        })
    }
}

/// Errors of the safety layer: bad parameters or malformed per-tick input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SafetyError {
    /// A parameter is out of its range.
    #[error("safety parameter {name} = {value}: {reason}")]
    InvalidParameter {
        /// Field name in [`SafetyConfig`].
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
    /// The filter's safety distance would let pairs reach the guard distance.
    #[error(
        "safety distance {safety_distance_m} m is below the guard distance {guard_distance_m} m (1.25·D)"
    )]
    SafetyDistanceBelowGuard {
        /// Configured `D_s`.
        safety_distance_m: f64,
        /// `1.25·D`.
        guard_distance_m: f64,
    },
    /// The sensing radius would miss pairs whose projected points are within `D_s`.
    #[error("sensing radius {sensing_radius_m} m must exceed D_s + 2·l = {needed_m} m")]
    SensingRadiusTooSmall {
        /// Configured sensing radius.
        sensing_radius_m: f64,
        /// `D_s + 2·l`.
        needed_m: f64,
    },
    /// A pose has a NaN or infinite component.
    #[error("robot {robot}: pose is not finite")]
    NonFinitePose {
        /// Robot id.
        robot: u32,
    },
    /// A commanded velocity has a NaN or infinite component.
    #[error("robot {robot}: commanded velocity is not finite")]
    NonFiniteCommand {
        /// Robot id.
        robot: u32,
    },
    /// Poses and commands are not one per robot.
    #[error("{poses} poses but {commands} commands")]
    LengthMismatch {
        /// Number of poses given.
        poses: usize,
        /// Number of commands given.
        commands: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_scale_with_the_diameter() {
        let c = SafetyConfig::default();
        assert_eq!(c.robot_diameter_m, 0.15);
        assert!((c.guard_distance_m() - 0.1875).abs() < 1e-15);
        assert!((c.safety_distance_m - 0.21).abs() < 1e-15);
        assert!((c.projection_distance_m - 0.03).abs() < 1e-15);
        assert!((c.sensing_radius_m - 0.6).abs() < 1e-15);
        assert!(c.validate().is_ok());
    }

    #[test]
    fn toml_fills_missing_fields_from_the_given_diameter() {
        let c: SafetyConfig = toml::from_str("robot_diameter_m = 0.2\ngamma = 3.0").unwrap();
        assert_eq!(c.gamma, 3.0);
        assert!((c.safety_distance_m - 0.28).abs() < 1e-12);
        assert!((c.projection_distance_m - 0.04).abs() < 1e-12);
        assert!(c.validate().is_ok());
        let empty: SafetyConfig = toml::from_str("").unwrap();
        assert_eq!(empty, SafetyConfig::default());
        let cubic: SafetyConfig = toml::from_str("barrier_rate = \"cubic\"").unwrap();
        assert_eq!(cubic.barrier_rate, BarrierRate::Cubic);
        assert!(toml::from_str::<SafetyConfig>("safety_distanse_m = 0.3").is_err());
        // A round trip through TOML keeps every field.
        let text = toml::to_string(&c).unwrap();
        assert_eq!(toml::from_str::<SafetyConfig>(&text).unwrap(), c);
    }
}
