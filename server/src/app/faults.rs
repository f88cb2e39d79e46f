//! Fault injection into the embedded simulated warehouse (`POST /api/v1/sim/faults`): the
//! request checked against its bounds, then applied to the camera faults, a serial link or
//! the simulated world.

use crate::sim::faults::{FaultError, FaultInjector, PoseNoise};
use crate::vision::PixelRect;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::{Duration, Instant};
use utoipa::ToSchema;

/// Longest timed fault, seconds.
pub const MAX_FAULT_DURATION_S: f64 = 600.0;
/// Largest pose noise standard deviation, metres.
pub const MAX_NOISE_SIGMA_M: f64 = 0.5;
/// Largest pose noise standard deviation of the heading, radians.
pub const MAX_NOISE_SIGMA_RAD: f64 = 1.0;
/// Largest push along each axis, metres.
pub const MAX_PUSH_M: f64 = 1.0;

/// A fault to inject, tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultRequest {
    /// Hide a robot's marker from the camera for `duration_s` seconds.
    HideMarker {
        /// Robot id.
        robot_id: u32,
        /// Seconds, (0, 600].
        #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
        duration_s: f64,
    },
    /// Black out a rectangle of the camera image for `duration_s` seconds.
    Occlude {
        /// Left column, pixels.
        #[schema(minimum = -8192, maximum = 8192)]
        x: i32,
        /// Top row, pixels.
        #[schema(minimum = -8192, maximum = 8192)]
        y: i32,
        /// Width, pixels (> 0).
        #[schema(minimum = 1, maximum = 8192)]
        width: i32,
        /// Height, pixels (> 0).
        #[schema(minimum = 1, maximum = 8192)]
        height: i32,
        /// Seconds, (0, 600].
        #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
        duration_s: f64,
    },
    /// Freeze the camera (the same old image, every pose ages) for `duration_s` seconds.
    FreezeCamera {
        /// Seconds, (0, 600].
        #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
        duration_s: f64,
    },
    /// Cut a robot's serial link (the port vanishes); restored after `duration_s` if given.
    CutLink {
        /// Robot id.
        robot_id: u32,
        /// Seconds until the port returns by itself, (0, 600]; absent = until `restore_link`.
        #[serde(default)]
        #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
        duration_s: Option<f64>,
    },
    /// Restore a cut serial link (the port returns).
    RestoreLink {
        /// Robot id.
        robot_id: u32,
    },
    /// Gaussian noise on a robot's marker pose as the camera sees it, for `duration_s`.
    PoseNoise {
        /// Robot id.
        robot_id: u32,
        /// Standard deviation of x and y, metres, [0, 0.5].
        #[schema(minimum = 0.0, maximum = 0.5)]
        sigma_m: f64,
        /// Standard deviation of the heading, radians, [0, 1]; default 0.
        #[serde(default)]
        #[schema(minimum = 0.0, maximum = 1.0)]
        sigma_rad: f64,
        /// Seconds, (0, 600].
        #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
        duration_s: f64,
    },
    /// Push a robot by `(dx, dy)` metres in the simulated world (|dx|, |dy| ≤ 1).
    Push {
        /// Robot id.
        robot_id: u32,
        /// Shift along x, metres.
        #[schema(minimum = -1.0, maximum = 1.0)]
        dx: f64,
        /// Shift along y, metres.
        #[schema(minimum = -1.0, maximum = 1.0)]
        dy: f64,
    },
    /// End every camera fault now (links stay as they are).
    Clear,
}

/// The answer to an injected fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FaultAck {
    /// The fault kind applied, e.g. `hide_marker`.
    pub kind: String,
    /// The robot concerned, if any.
    pub robot_id: Option<u32>,
    /// Seconds until the fault ends by itself, if timed.
    pub duration_s: Option<f64>,
}

/// Why a fault was not injected.
#[derive(Debug, thiserror::Error)]
pub enum FaultCommandError {
    /// A parameter is outside its bounds.
    #[error("{0}")]
    Invalid(String),
    /// No simulated robot has this id.
    #[error("unknown robot {0}")]
    UnknownRobot(u32),
    /// The simulator could not apply it.
    #[error(transparent)]
    Sim(#[from] FaultError),
}

fn invalid(message: impl Into<String>) -> FaultCommandError {
    FaultCommandError::Invalid(message.into())
}

fn duration(duration_s: f64) -> Result<Duration, FaultCommandError> {
    if duration_s.is_finite() && duration_s > 0.0 && duration_s <= MAX_FAULT_DURATION_S {
        Ok(Duration::from_secs_f64(duration_s))
    } else {
        Err(invalid(format!(
            "duration_s = {duration_s} must be in (0, {MAX_FAULT_DURATION_S}] seconds"
        )))
    }
}

fn within(name: &str, value: f64, max: f64) -> Result<(), FaultCommandError> {
    if value.is_finite() && value.abs() <= max {
        Ok(())
    } else {
        Err(invalid(format!(
            "{name} = {value} must be finite, |{name}| <= {max}"
        )))
    }
}

fn robot(injector: &FaultInjector, robot_id: u32) -> Result<(), FaultCommandError> {
    if injector.has_robot(robot_id) {
        Ok(())
    } else {
        Err(FaultCommandError::UnknownRobot(robot_id))
    }
}

/// Checks `req` against its bounds and applies it through `injector`; the acknowledgement
/// names what was applied.
pub async fn inject_fault(
    injector: &Arc<FaultInjector>,
    req: FaultRequest,
) -> Result<FaultAck, FaultCommandError> {
    let now = Instant::now();
    let camera = injector.camera();
    let ack = |kind: &str, robot_id: Option<u32>, duration_s: Option<f64>| FaultAck {
        kind: kind.into(),
        robot_id,
        duration_s,
    };
    let out = match req {
        FaultRequest::HideMarker {
            robot_id,
            duration_s,
        } => {
            let d = duration(duration_s)?;
            robot(injector, robot_id)?;
            camera.hide_marker(robot_id, now + d);
            ack("hide_marker", Some(robot_id), Some(duration_s))
        }
        FaultRequest::Occlude {
            x,
            y,
            width,
            height,
            duration_s,
        } => {
            let d = duration(duration_s)?;
            if !(width > 0 && height > 0 && width <= 8192 && height <= 8192) {
                return Err(invalid("width and height must be in 1..=8192 pixels"));
            }
            if !((-8192..=8192).contains(&x) && (-8192..=8192).contains(&y)) {
                return Err(invalid("x and y must be in -8192..=8192 pixels"));
            }
            camera.occlude(
                PixelRect {
                    x,
                    y,
                    width,
                    height,
                },
                now + d,
            );
            ack("occlude", None, Some(duration_s))
        }
        FaultRequest::FreezeCamera { duration_s } => {
            let d = duration(duration_s)?;
            camera.freeze(now + d);
            ack("freeze_camera", None, Some(duration_s))
        }
        FaultRequest::CutLink {
            robot_id,
            duration_s,
        } => {
            let d = duration_s.map(duration).transpose()?;
            robot(injector, robot_id)?;
            injector.cut_link(robot_id, d).await?;
            ack("cut_link", Some(robot_id), duration_s)
        }
        FaultRequest::RestoreLink { robot_id } => {
            robot(injector, robot_id)?;
            injector.restore_link(robot_id).await?;
            ack("restore_link", Some(robot_id), None)
        }
        FaultRequest::PoseNoise {
            robot_id,
            sigma_m,
            sigma_rad,
            duration_s,
        } => {
            let d = duration(duration_s)?;
            if !(sigma_m.is_finite() && (0.0..=MAX_NOISE_SIGMA_M).contains(&sigma_m)) {
                return Err(invalid(format!(
                    "sigma_m = {sigma_m} must be in [0, {MAX_NOISE_SIGMA_M}]"
                )));
            }
            if !(sigma_rad.is_finite() && (0.0..=MAX_NOISE_SIGMA_RAD).contains(&sigma_rad)) {
                return Err(invalid(format!(
                    "sigma_rad = {sigma_rad} must be in [0, {MAX_NOISE_SIGMA_RAD}]"
                )));
            }
            robot(injector, robot_id)?;
            camera.pose_noise(
                robot_id,
                PoseNoise {
                    sigma_m,
                    sigma_rad,
                    until: now + d,
                },
            );
            ack("pose_noise", Some(robot_id), Some(duration_s))
        }
        FaultRequest::Push { robot_id, dx, dy } => {
            within("dx", dx, MAX_PUSH_M)?;
            within("dy", dy, MAX_PUSH_M)?;
            robot(injector, robot_id)?;
            injector.push(robot_id, dx, dy)?;
            ack("push", Some(robot_id), None)
        }
        FaultRequest::Clear => {
            camera.clear();
            ack("clear", None, None)
        }
    };
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_and_bounds_are_checked() {
        assert!(duration(0.5).is_ok());
        assert!(matches!(duration(0.0), Err(FaultCommandError::Invalid(_))));
        assert!(duration(f64::NAN).is_err());
        assert!(duration(601.0).is_err());
        assert!(within("dx", 0.3, MAX_PUSH_M).is_ok());
        assert!(within("dx", f64::INFINITY, MAX_PUSH_M).is_err());
    }
}
