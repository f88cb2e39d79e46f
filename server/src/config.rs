//! Server configuration (TOML) and its defaults: the embedded simulated warehouse.
//!
//! `Config::default()` is the complete simulated warehouse `convoy serve` starts with no
//! config file: environment 1 of the thesis, four robots on pseudo-terminals, the simulated
//! camera at 30 fps with the thesis's C920 model, a 50 Hz control loop and 10 Hz telemetry.
//! A TOML file overrides any part; missing keys keep these defaults.

use crate::link::protocol::LinkKey;
use crate::pose::Pose;
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Errors loading or checking a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {error}")]
    Read {
        /// The file asked for.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The file is not valid TOML for this schema.
    #[error("invalid config file {path}: {message}")]
    Parse {
        /// The file asked for.
        path: PathBuf,
        /// What the TOML parser said (line, column, key).
        message: String,
    },
    /// The values parse but make no sense together.
    #[error("invalid configuration: {0}")]
    Invalid(String),
}

/// The whole server configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Address the HTTP server binds (default `127.0.0.1:8080`).
    pub bind: SocketAddr,
    /// Where camera frames come from and the camera's model.
    pub camera: CameraConfig,
    /// The warehouse map file (MovingAI `.map`); `None` = the embedded environment 1.
    pub map: Option<PathBuf>,
    /// Directory of shipped maps listed by `GET /api/v1/maps`.
    pub maps_dir: PathBuf,
    /// The robots of the fleet.
    pub robots: Vec<RobotConfig>,
    /// The control loop.
    pub control: ControlConfig,
    /// The task runner: what idle robots do, how long a blocked task may recover.
    pub tasks: TasksConfig,
    /// WebSocket telemetry.
    pub telemetry: TelemetryConfig,
    /// Access control: bearer token, read protection, CORS allow-list.
    pub auth: AuthConfig,
    /// Connection, timeout and size limits of the HTTP server.
    pub limits: LimitsConfig,
    /// Collision guard and safety filter; distances default from the diameter.
    pub safety: crate::safety::SafetyConfig,
    /// Directory of the built dashboard (`web/dist`), served at `/` when it exists.
    pub web_dir: PathBuf,
    /// Maximum accepted request body, in bytes.
    pub body_limit_bytes: usize,
    /// The SQLite database (`convoy serve` defaults to `./data/convoy.db`); `None` = a fresh
    /// temporary database removed at shutdown (in-process tests).
    pub db: Option<PathBuf>,
}

/// Where frames come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CameraSource {
    /// The simulated camera renders frames of the simulated world (the embedded warehouse:
    /// the simulator also provides the robots on pseudo-terminals).
    Simulated,
    /// A V4L2 device, e.g. `/dev/video0` or its index.
    Device {
        /// Device path or index.
        device: String,
    },
    /// A recorded video file, played at its frame rate.
    File {
        /// Path of the video.
        path: PathBuf,
    },
}

/// The camera: source, frame rate and pinhole model of the thesis (4.18).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Frame source.
    pub source: CameraSource,
    /// Frames per second asked of the camera (simulated: rendered).
    pub fps: f64,
    /// Image width in pixels.
    pub width_px: u32,
    /// Image height in pixels.
    pub height_px: u32,
    /// Focal length along x, pixels (thesis: 915).
    pub fx_px: f64,
    /// Focal length along y, pixels (thesis: 930).
    pub fy_px: f64,
    /// Camera height above the floor, metres (thesis: 3 m).
    pub height_m: f64,
    /// Height of the markers above the floor, metres (thesis: 12.8 cm), so
    /// `d = height_m - marker_height_m` in (4.18).
    pub marker_height_m: f64,
    /// Side of the printed markers, metres.
    pub marker_side_m: f64,
    /// ArUco dictionary (OpenCV predefined name), e.g. `DICT_4X4_50`.
    pub dictionary: crate::vision::Dictionary,
    /// Lens distortion of the camera (camera matrix and `k1 k2 p1 p2 k3`, as
    /// `convoy camera calibrate` prints it), removed from every pixel before the floor
    /// model; `None` = an ideal lens.
    pub distortion: Option<crate::vision::LensDistortion>,
    /// Floor homography, `image_from_floor` row-major (floor metres → undistorted pixels,
    /// as `convoy camera calibrate --reference` prints it); replaces the pinhole scaling
    /// (4.18) of `fx_px`, `fy_px` and the heights. `None` = the pinhole scaling.
    pub image_from_floor: Option<crate::vision::camera_model::Matrix3>,
    /// Encode an overlay JPEG for the dashboard's camera view every this many frames
    /// (0 = never; default 2, i.e. 15 fps at 30 fps). The capture thread publishes a
    /// frame's poses before it encodes the JPEG, so the control loop never waits for it.
    pub jpeg_every: u32,
}

impl CameraConfig {
    /// The camera model: the floor homography when `image_from_floor` is given, else the
    /// thesis's pinhole scaling (4.18) with `d = height_m − marker_height_m` and the world
    /// origin at the image's lower-left corner; then the lens distortion, if any. Refuses
    /// non-finite or non-positive focal lengths, non-finite coefficients and a singular
    /// homography.
    pub fn model(&self) -> Result<crate::vision::CameraModel, ConfigError> {
        use crate::vision::{CameraModel, FloorHomography, PinholeScaling};
        let invalid = |m: String| ConfigError::Invalid(format!("camera: {m}"));
        if let Some(d) = &self.distortion {
            let values = [d.f_x, d.f_y, d.c_x, d.c_y, d.k1, d.k2, d.p1, d.p2, d.k3];
            if !values.iter().all(|v| v.is_finite()) || d.f_x <= 0.0 || d.f_y <= 0.0 {
                return Err(invalid(format!(
                    "distortion needs finite values and positive f_x, f_y: {d:?}"
                )));
            }
        }
        let model = match &self.image_from_floor {
            Some(m) => {
                if !m.iter().flatten().all(|v| v.is_finite()) {
                    return Err(invalid("image_from_floor has a non-finite entry".into()));
                }
                let h = FloorHomography::from_image_from_floor(*m)
                    .map_err(|e| invalid(format!("image_from_floor: {e}")))?;
                CameraModel::homography(h)
            }
            None => {
                let scaling = PinholeScaling {
                    distance_cm: (self.height_m - self.marker_height_m) * 100.0,
                    f_x: self.fx_px,
                    f_y: self.fy_px,
                    co_x: 0.0,
                    co_y: self.height_px as f64,
                };
                scaling.validate().map_err(|e| invalid(e.to_string()))?;
                CameraModel::pinhole(scaling)
            }
        };
        Ok(model.with_distortion(self.distortion))
    }
}

/// One robot of the fleet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Fleet-wide robot id used by the API (the thesis numbers its robots 1–4).
    pub id: u32,
    /// Id of the ArUco marker on top of the robot.
    pub marker_id: u32,
    /// Serial port path; `None` with the simulated camera = a pseudo-terminal created by the
    /// embedded simulator; `None` with a real camera = a robot that is only observed (its
    /// marker is tracked and shown, it is never driven: without a link it is reported
    /// offline, see [`Config::is_observed_only`]).
    pub serial: Option<PathBuf>,
    /// Serial baud rate.
    pub baud: u32,
    /// The robot's link key, 32 hex digits (128 bits); the same as `LINK_KEY` in its
    /// firmware's `robot_config.h`. With a key every frame on the link is authenticated
    /// (`api-spec/serial-protocol.md`, version 2) and frames without it never move the robot.
    #[serde(with = "link_key_hex")]
    pub key: Option<LinkKey>,
    /// Wheel radius R, metres (thesis wheel map, §5).
    pub wheel_radius_m: f64,
    /// Distance between wheel centres L, metres.
    pub wheel_base_m: f64,
    /// Wheel speed saturation a, rad/s (thesis: 6 rad/s).
    pub max_wheel_speed_rad_s: f64,
    /// Start pose in the simulated world (ignored on hardware).
    pub sim_start: Pose,
}

/// The control loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Control rate, Hz (default 50).
    pub rate_hz: f64,
    /// A robot whose pose is older than this gets zero wheel speeds, ms (default 250).
    pub pose_timeout_ms: u64,
    /// A robot commanded to move whose marker has not been seen for this many camera frames
    /// (`camera.fps`) gets zero wheel speeds sooner than `pose_timeout_ms`, and its
    /// formation is held until it is seen again (default 3; 0 = only `pose_timeout_ms`).
    /// Robots standing still keep the longer timeout.
    pub moving_unseen_frames: u32,
    /// A formation with a member unseen or offline is held at zero and resumes by itself
    /// when all are back (default `true`); `false` pauses it for an operator to resume.
    pub resume_when_seen: bool,
    /// A running formation whose members gain no distance along its route for this long is
    /// blocked, seconds (default 10).
    pub stall_timeout_s: f64,
}

/// What a robot does when its task is over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IdlePolicy {
    /// Drive to the nearest free parking station of the map (if it has any), off the
    /// corridors later tasks use.
    #[default]
    Park,
    /// Stay where the task left it.
    Stay,
}

/// The task runner (`[tasks]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TasksConfig {
    /// What robots do when their task is over (default `park`).
    pub idle: IdlePolicy,
    /// A blocked task that has not recovered after this long fails with the reason, seconds
    /// (default 30).
    pub recovery_limit_s: f64,
    /// A task blocked only because other formations that are driving hold the way (their
    /// reserved routes) waits for them as long as they drive, up to this long in all,
    /// seconds (default 300).
    pub traffic_limit_s: f64,
}

impl Default for TasksConfig {
    fn default() -> Self {
        Self {
            idle: IdlePolicy::Park,
            recovery_limit_s: 30.0,
            traffic_limit_s: 300.0,
        }
    }
}

/// WebSocket telemetry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TelemetryConfig {
    /// Telemetry frames per second sent to each client (default 10).
    pub rate_hz: f64,
    /// Most WebSocket clients connected at once; more get 503 (default 256).
    pub max_clients: usize,
    /// Largest WebSocket message or frame accepted from a client, bytes (default 4096).
    pub max_message_bytes: usize,
}

/// Access control. The token can also come from `convoy serve --token` or the
/// `CONVOY_TOKEN` environment variable.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AuthConfig {
    /// Bearer token for mutating endpoints; `None` = open.
    pub token: Option<String>,
    /// Whether reads under `/api` (GETs, the telemetry and camera WebSockets) need the token
    /// too (default `false`: open); the dashboard's files stay open, it signs in. Browsers cannot set headers on a WebSocket, so there the
    /// token may also be given as `?token=…`.
    pub protect_reads: bool,
    /// Origins allowed to call the API from a browser (CORS), e.g.
    /// `["http://localhost:5173"]`; `["*"]` allows any; empty (default) = same origin only.
    pub cors_origins: Vec<String>,
}

/// Connection, timeout and size limits of the HTTP server (`[limits]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimitsConfig {
    /// Most TCP connections open at once (HTTP and WebSocket together); a connection beyond
    /// is closed as soon as it is accepted (default 1024).
    pub max_connections: usize,
    /// Time a client has to send a request's headers, from its first byte (or, on a kept-alive
    /// connection, from the end of the previous response), ms (default 5000).
    pub header_read_timeout_ms: u64,
    /// Longest wait for the next piece of a request body, ms (default 5000); a body that
    /// stalls longer is answered 408 and its connection closed.
    pub body_read_timeout_ms: u64,
    /// Most camera WebSocket clients at once; more get 503 (default 16). Each one costs
    /// a JPEG stream (about 15 frames a second).
    pub max_camera_clients: usize,
    /// Largest map `PUT /api/v1/map` accepts: columns (default 1024).
    pub max_map_width: u32,
    /// Largest map `PUT /api/v1/map` accepts: rows (default 1024).
    pub max_map_height: u32,
    /// Largest map `PUT /api/v1/map` accepts: cells, width × height (default 262144).
    pub max_map_cells: u64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            max_connections: 1024,
            header_read_timeout_ms: 5000,
            body_read_timeout_ms: 5000,
            max_camera_clients: 16,
            max_map_width: 1024,
            max_map_height: 1024,
            max_map_cells: 1 << 18,
        }
    }
}

/// Wheel radius of the thesis-like simulated robots, metres (the thesis does not state it;
/// the same value as `control::wheels::WheelParams::default`).
pub const DEFAULT_WHEEL_RADIUS_M: f64 = 0.035;
/// Wheel base of the thesis-like simulated robots, metres (as `WheelParams::default`).
pub const DEFAULT_WHEEL_BASE_M: f64 = 0.12;
/// Wheel speed saturation of the thesis's robots, rad/s (§5).
pub const DEFAULT_MAX_WHEEL_SPEED_RAD_S: f64 = 6.0;

impl Default for Config {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            camera: CameraConfig::default(),
            map: None,
            maps_dir: PathBuf::from("maps"),
            robots: default_robots(),
            control: ControlConfig::default(),
            tasks: TasksConfig::default(),
            telemetry: TelemetryConfig::default(),
            auth: AuthConfig::default(),
            limits: LimitsConfig::default(),
            safety: crate::safety::SafetyConfig::default(),
            web_dir: PathBuf::from("web/dist"),
            body_limit_bytes: 1 << 20,
            db: None,
        }
    }
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            source: CameraSource::Simulated,
            fps: 30.0,
            width_px: 1280,
            height_px: 720,
            fx_px: 915.0,
            fy_px: 930.0,
            height_m: 3.0,
            marker_height_m: 0.128,
            marker_side_m: crate::vision::DEFAULT_MARKER_SIDE_M,
            dictionary: crate::vision::Dictionary::default(),
            distortion: None,
            image_from_floor: None,
            jpeg_every: 2,
        }
    }
}

/// `Option<LinkKey>` as an optional string of 32 hex digits.
mod link_key_hex {
    use crate::link::protocol::LinkKey;
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the key as hex (the config file's notation).
    pub fn serialize<S: Serializer>(key: &Option<LinkKey>, out: S) -> Result<S::Ok, S::Error> {
        match key {
            Some(key) => out.serialize_some(&key.to_hex()),
            None => out.serialize_none(),
        }
    }

    /// Reads 32 hex digits.
    pub fn deserialize<'de, D: Deserializer<'de>>(input: D) -> Result<Option<LinkKey>, D::Error> {
        Option::<String>::deserialize(input)?
            .map(|hex| hex.parse().map_err(serde::de::Error::custom))
            .transpose()
    }
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            id: 0,
            marker_id: 0,
            serial: None,
            baud: 115_200,
            key: None,
            wheel_radius_m: DEFAULT_WHEEL_RADIUS_M,
            wheel_base_m: DEFAULT_WHEEL_BASE_M,
            max_wheel_speed_rad_s: DEFAULT_MAX_WHEEL_SPEED_RAD_S,
            sim_start: Pose::default(),
        }
    }
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            pose_timeout_ms: 250,
            moving_unseen_frames: 3,
            resume_when_seen: true,
            stall_timeout_s: 10.0,
        }
    }
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            max_clients: 256,
            max_message_bytes: 4096,
        }
    }
}

/// The four simulated robots of the embedded warehouse: markers 1–4, heading −π/2 as in the
/// thesis's environment-1 runs, one per cell down column 0 of environment 1 (its only
/// free column on the left): robot 1 at row 3, the front of the queue facing the corridor,
/// robot 4 at row 0.
fn default_robots() -> Vec<RobotConfig> {
    let cell = crate::map::grid::DEFAULT_CELL_SIZE_M;
    (1..=4u32)
        .map(|i| RobotConfig {
            id: i,
            marker_id: i,
            // Row 4 - i of the 6-row map; row r has its centre at y = (6 - r - 0.5) cells.
            sim_start: Pose::new(
                0.5 * cell,
                (i as f64 + 1.5) * cell,
                -std::f64::consts::FRAC_PI_2,
            ),
            ..RobotConfig::default()
        })
        .collect()
}

impl Config {
    /// Reads a TOML file; keys it leaves out keep the embedded defaults.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        let config = Self::from_toml(&text).map_err(|e| match e {
            ConfigError::Parse { message, .. } => ConfigError::Parse {
                path: path.to_path_buf(),
                message,
            },
            other => other,
        })?;
        Ok(config)
    }

    /// Parses and checks a TOML document.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: PathBuf::new(),
            message: e.to_string(),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// How long a robot commanded to move may go unseen before its wheels are stopped:
    /// `control.moving_unseen_frames` camera frames at `camera.fps`, never longer than
    /// `control.pose_timeout_ms` (which is what 0 frames means).
    pub fn moving_pose_timeout(&self) -> Duration {
        let timeout = Duration::from_millis(self.control.pose_timeout_ms);
        if self.control.moving_unseen_frames == 0 {
            return timeout;
        }
        let frames = f64::from(self.control.moving_unseen_frames) / self.camera.fps;
        Duration::try_from_secs_f64(frames).map_or(timeout, |d| d.min(timeout))
    }

    /// Whether this configuration runs the embedded simulator (simulated camera).
    pub fn is_simulated(&self) -> bool {
        self.camera.source == CameraSource::Simulated
    }

    /// Checks the values: rates positive, robot ids and marker ids unique, physical
    /// constants positive, serial ports given for hardware.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let invalid = |m: String| Err(ConfigError::Invalid(m));
        if !(self.control.rate_hz.is_finite() && self.control.rate_hz > 0.0) {
            return invalid(format!(
                "control.rate_hz = {} must be > 0",
                self.control.rate_hz
            ));
        }
        if !(self.control.stall_timeout_s.is_finite() && self.control.stall_timeout_s > 0.0) {
            return invalid(format!(
                "control.stall_timeout_s = {} must be > 0",
                self.control.stall_timeout_s
            ));
        }
        if !(self.tasks.recovery_limit_s.is_finite() && self.tasks.recovery_limit_s >= 0.0) {
            return invalid(format!(
                "tasks.recovery_limit_s = {} must be >= 0",
                self.tasks.recovery_limit_s
            ));
        }
        if !(self.tasks.traffic_limit_s.is_finite() && self.tasks.traffic_limit_s >= 0.0) {
            return invalid(format!(
                "tasks.traffic_limit_s = {} must be >= 0",
                self.tasks.traffic_limit_s
            ));
        }
        if !(self.telemetry.rate_hz.is_finite() && self.telemetry.rate_hz > 0.0) {
            return invalid(format!(
                "telemetry.rate_hz = {} must be > 0",
                self.telemetry.rate_hz
            ));
        }
        if !(self.camera.fps.is_finite() && self.camera.fps > 0.0) {
            return invalid(format!("camera.fps = {} must be > 0", self.camera.fps));
        }
        if self.camera.height_m <= self.camera.marker_height_m {
            return invalid(format!(
                "camera.height_m = {} must exceed camera.marker_height_m = {}",
                self.camera.height_m, self.camera.marker_height_m
            ));
        }
        self.camera.model()?;
        self.safety
            .validate()
            .map_err(|e| ConfigError::Invalid(format!("safety: {e}")))?;
        if self.telemetry.max_clients == 0 || self.telemetry.max_message_bytes == 0 {
            return invalid("telemetry.max_clients and max_message_bytes must be > 0".into());
        }
        let l = &self.limits;
        if l.max_connections == 0
            || l.header_read_timeout_ms == 0
            || l.body_read_timeout_ms == 0
            || l.max_camera_clients == 0
            || l.max_map_width == 0
            || l.max_map_height == 0
            || l.max_map_cells == 0
        {
            return invalid("every [limits] value must be > 0".into());
        }
        if self
            .auth
            .token
            .as_deref()
            .is_some_and(|t| t.trim().is_empty())
        {
            return invalid("auth.token must not be empty".into());
        }
        if self.robots.is_empty() {
            return invalid("at least one [[robots]] entry is required".into());
        }
        let mut ids = std::collections::BTreeSet::new();
        let mut markers = std::collections::BTreeSet::new();
        for r in &self.robots {
            if !ids.insert(r.id) {
                return invalid(format!("robot id {} appears twice", r.id));
            }
            if !markers.insert(r.marker_id) {
                return invalid(format!("marker id {} appears twice", r.marker_id));
            }
            for (name, value) in [
                ("wheel_radius_m", r.wheel_radius_m),
                ("wheel_base_m", r.wheel_base_m),
                ("max_wheel_speed_rad_s", r.max_wheel_speed_rad_s),
            ] {
                if !(value.is_finite() && value > 0.0) {
                    return invalid(format!("robot {}: {name} = {value} must be > 0", r.id));
                }
            }
        }
        Ok(())
    }

    /// Whether `robot` is only observed: a real camera tracks it, but it has no serial port,
    /// so nothing ever drives it.
    pub fn is_observed_only(&self, robot: &RobotConfig) -> bool {
        !self.is_simulated() && robot.serial.is_none()
    }

    /// The control period, seconds.
    pub fn control_period_s(&self) -> f64 {
        1.0 / self.control.rate_hz
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_embedded_simulated_warehouse() {
        let c = Config::default();
        c.validate().unwrap();
        assert!(c.is_simulated());
        assert_eq!(c.robots.len(), 4);
        assert_eq!(c.control.rate_hz, 50.0);
        assert_eq!(c.telemetry.rate_hz, 10.0);
        assert_eq!(c.bind.to_string(), "127.0.0.1:8080");
    }

    #[test]
    fn empty_toml_gives_defaults() {
        assert_eq!(Config::from_toml("").unwrap(), Config::default());
    }

    #[test]
    fn lab_example_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/lab-c920.toml");
        let c = Config::load(&path).unwrap();
        assert!(!c.is_simulated());
        assert_eq!(c.robots.len(), 4);
        assert_eq!((c.camera.width_px, c.camera.height_px), (1280, 720));
        assert!(c.robots.iter().all(|r| r.serial.is_some()));
    }

    #[test]
    fn robot_keys_are_32_hex_digits_and_round_trip() {
        let hex = "000102030405060708090a0b0c0d0e0f";
        let c = Config::from_toml(&format!(
            "[[robots]]\nid = 1\nmarker_id = 1\nkey = \"{hex}\""
        ))
        .unwrap();
        assert_eq!(c.robots[0].key, Some(hex.parse().unwrap()));
        assert_eq!(Config::from_toml(&toml::to_string(&c).unwrap()).unwrap(), c);
        assert_eq!(Config::default().robots[0].key, None);
        let e = Config::from_toml("[[robots]]\nid = 1\nmarker_id = 1\nkey = \"0001\"").unwrap_err();
        assert!(e.to_string().contains("32 hexadecimal digits"), "{e}");
    }

    #[test]
    fn bad_values_are_clear_errors() {
        let e = Config::from_toml("[control]\nrate_hz = 0").unwrap_err();
        assert!(e.to_string().contains("control.rate_hz"), "{e}");
        let e = Config::from_toml("bogus = 1").unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
        let e = Config::from_toml(
            "[[robots]]\nid = 1\nmarker_id = 1\n[[robots]]\nid = 1\nmarker_id = 2",
        )
        .unwrap_err();
        assert!(e.to_string().contains("appears twice"), "{e}");
        let e = Config::from_toml("[tasks]\ntraffic_limit_s = -1").unwrap_err();
        assert!(e.to_string().contains("tasks.traffic_limit_s"), "{e}");
        let c = Config::from_toml("[tasks]\ntraffic_limit_s = 120").unwrap();
        assert_eq!(c.tasks.traffic_limit_s, 120.0);
        assert_eq!(Config::default().tasks.traffic_limit_s, 300.0);
    }

    #[test]
    fn a_moving_robot_may_go_unseen_for_three_frames_capped_by_the_pose_timeout() {
        let ms = |c: &Config| c.moving_pose_timeout().as_secs_f64() * 1000.0;
        assert!(
            (ms(&Config::default()) - 100.0).abs() < 1e-6,
            "3 frames at 30 fps"
        );
        let slow = Config::from_toml("[camera]\nfps = 5").unwrap();
        assert_eq!(
            ms(&slow),
            250.0,
            "3 frames at 5 fps exceed the pose timeout"
        );
        let off = Config::from_toml("[control]\nmoving_unseen_frames = 0").unwrap();
        assert_eq!(ms(&off), 250.0);
    }

    #[test]
    fn robots_without_a_serial_port_are_observed_only_on_hardware() {
        let c = Config::from_toml(
            "[camera.source]\nkind = \"device\"\ndevice = \"/dev/video0\"\n\
             [[robots]]\nid = 1\nmarker_id = 1\nserial = \"/dev/rfcomm0\"\n\
             [[robots]]\nid = 2\nmarker_id = 2",
        )
        .unwrap();
        assert!(!c.is_observed_only(&c.robots[0]));
        assert!(c.is_observed_only(&c.robots[1]));
        // In the simulated warehouse every robot gets a simulated port.
        let sim = Config::default();
        assert!(sim.robots.iter().all(|r| !sim.is_observed_only(r)));
    }

    #[test]
    fn camera_distortion_and_floor_homography_build_the_model() {
        let c = Config::from_toml(
            "[camera]\nfx_px = 1000.0\nfy_px = 1000.0\n\
             image_from_floor = [[300.0, 0.0, 40.0], [0.0, -300.0, 700.0], [0.0, 0.0, 1.0]]\n\
             [camera.distortion]\nf_x = 1000.0\nf_y = 1000.0\nc_x = 640.0\nc_y = 360.0\n\
             k1 = -0.1\nk2 = 0.01\np1 = 0.0\np2 = 0.0\nk3 = 0.0\n",
        )
        .unwrap();
        let model = c.camera.model().unwrap();
        assert!(model.distortion.is_some());
        let floor = crate::pose::Point::new(1.0, 1.0);
        let pixel = model.image_from_floor(floor).unwrap();
        let back = model.floor_from_image(pixel).unwrap();
        assert!((back.x - 1.0).abs() < 1e-6 && (back.y - 1.0).abs() < 1e-6);
        assert!(matches!(
            model.floor,
            crate::vision::camera_model::FloorModel::Homography(_)
        ));
        for bad in [
            "[camera.distortion]\nf_x = 0.0\nf_y = 1000.0\nc_x = 640.0\nc_y = 360.0\n\
             k1 = 0.0\nk2 = 0.0\np1 = 0.0\np2 = 0.0\n",
            "[camera]\nimage_from_floor = [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]\n",
            "[camera]\nfx_px = -3.0\n",
        ] {
            let err = Config::from_toml(bad).unwrap_err();
            assert!(err.to_string().contains("camera"), "{bad}: {err}");
        }
    }
}
