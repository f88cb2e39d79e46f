//! Telemetry and event messages: what the control loop publishes and the WebSocket sends.
//!
//! These types are the single source of the WebSocket message schemas
//! (`api-spec/asyncapi.yaml` is generated from their `ToSchema` derivations).

pub use crate::fleet::lifecycle::FormationState;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A planar pose in the world frame (metres, radians), as sent to clients.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
pub struct PoseView {
    /// Metres along the world x axis.
    pub x: f64,
    /// Metres along the world y axis.
    pub y: f64,
    /// Heading, radians in (-π, π], counter-clockwise from +x.
    pub theta: f64,
}

impl From<crate::pose::Pose> for PoseView {
    fn from(p: crate::pose::Pose) -> Self {
        Self {
            x: p.x,
            y: p.y,
            theta: p.theta,
        }
    }
}

/// The robot-frame tracking errors of the thesis (3.14): `e_x`, `e_y`, `e_θ`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
pub struct ErrorView {
    /// Longitudinal error e_x, metres.
    pub x: f64,
    /// Lateral error e_y, metres.
    pub y: f64,
    /// Heading error e_θ, radians.
    pub theta: f64,
}

/// Left and right wheel speeds, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
pub struct WheelsView {
    /// Left wheel ω_l, rad/s.
    pub left: f64,
    /// Right wheel ω_r, rad/s.
    pub right: f64,
}

/// State of a robot's serial link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LinkStateView {
    /// The port is open and commands are being written.
    Online,
    /// The port is absent or failed; the link task retries.
    Offline,
}

/// What a robot is doing, or what keeps it from doing it: one status per robot. When several
/// hold, the first in this order wins (see [`crate::fleet::status`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RobotStatus {
    /// The emergency stop is engaged: every robot is held at zero wheel speed.
    Estopped,
    /// It has no serial port (`[[robots]]` without `serial`): the camera tracks it, the
    /// fleet never drives it.
    Observed,
    /// Its serial link is not online: commands do not reach it.
    Offline,
    /// Its pose is older than the pose limit (`control.pose_timeout_ms`), or the camera has
    /// never seen it: it is held at zero wheel speed.
    Lost,
    /// Its formation or task makes no progress (the progress watchdog fired, the task is
    /// blocked, or another member is lost or offline).
    Blocked,
    /// The task runner is moving it out of a task's way.
    Yielding,
    /// The task runner is driving it to a parking station.
    Parking,
    /// In a running formation.
    Driving,
    /// Held by a task, or in a formation that is not running (created or paused).
    Assigned,
    /// In no task and no formation.
    Idle,
}

impl RobotStatus {
    /// The status's name as in JSON (`"idle"`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Estopped => "estopped",
            Self::Observed => "observed",
            Self::Offline => "offline",
            Self::Lost => "lost",
            Self::Blocked => "blocked",
            Self::Yielding => "yielding",
            Self::Parking => "parking",
            Self::Driving => "driving",
            Self::Assigned => "assigned",
            Self::Idle => "idle",
        }
    }

    /// Whether the status needs a person: e-stopped, offline, lost or blocked.
    pub fn needs_operator(self) -> bool {
        matches!(
            self,
            Self::Estopped | Self::Offline | Self::Lost | Self::Blocked
        )
    }
}

/// One robot in a telemetry frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotTelemetry {
    /// Robot id.
    pub id: u32,
    /// ArUco marker id.
    pub marker_id: u32,
    /// Serial link state.
    pub link: LinkStateView,
    /// Last observed pose, if the robot was ever seen.
    pub pose: Option<PoseView>,
    /// Age of that pose when this frame was made, milliseconds.
    pub pose_age_ms: Option<f64>,
    /// Commanded linear speed v, m/s (after saturation).
    pub v: f64,
    /// Commanded angular speed ω, rad/s (after saturation).
    pub omega: f64,
    /// Tracking errors (3.14) of the robot's controller.
    pub error: ErrorView,
    /// Commanded wheel speeds, rad/s.
    pub wheels: WheelsView,
    /// Whether a wheel speed was clamped to the saturation limit this tick.
    pub saturated: bool,
    /// The formation the robot belongs to, if any.
    pub formation_id: Option<u64>,
    /// What the robot is doing, or what keeps it from doing it.
    pub status: RobotStatus,
    /// Why it has that status, in the operator's words ("pose 5.0 s old", "link offline",
    /// "moving out of the way of task 7"); absent for `idle`.
    pub status_reason: Option<String>,
}

/// Progress of a formation in a telemetry frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FormationProgress {
    /// Formation id.
    pub id: u64,
    /// Life-cycle state.
    pub state: FormationState,
    /// Index of the route point the leader is regulating to.
    pub waypoint_index: usize,
    /// Number of route points.
    pub waypoint_count: usize,
    /// Fraction of route points reached, 0..1.
    pub progress: f64,
    /// Seconds spent running so far.
    pub elapsed_s: f64,
}

/// The periodic telemetry message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TelemetryFrame {
    /// Control tick that produced the frame.
    pub tick: u64,
    /// Seconds since the server started.
    pub t_s: f64,
    /// Whether the emergency stop is engaged.
    pub estop: bool,
    /// Every robot of the fleet.
    pub robots: Vec<RobotTelemetry>,
    /// Every formation not yet removed.
    pub formations: Vec<FormationProgress>,
}

/// What happened, in a discrete event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EventKind {
    /// A formation started driving.
    Started {
        /// Formation id.
        formation_id: u64,
    },
    /// A formation was paused.
    Paused {
        /// Formation id.
        formation_id: u64,
    },
    /// A paused formation resumed.
    Resumed {
        /// Formation id.
        formation_id: u64,
    },
    /// The leader reached a route point.
    WaypointReached {
        /// Formation id.
        formation_id: u64,
        /// Index of the point reached.
        index: usize,
        /// Number of route points.
        count: usize,
    },
    /// The formation reached the end of its route.
    Completed {
        /// Formation id.
        formation_id: u64,
        /// Seconds from start to completion (pauses included).
        duration_s: f64,
    },
    /// A formation was aborted.
    Aborted {
        /// Formation id.
        formation_id: u64,
        /// Why.
        reason: String,
    },
    /// Something went wrong with a robot or a formation.
    Fault {
        /// Machine-readable code.
        code: FaultCode,
        /// Human-readable explanation.
        message: String,
        /// The robot concerned, if any.
        robot_id: Option<u32>,
        /// The formation concerned, if any.
        formation_id: Option<u64>,
    },
    /// A fault condition ended (pose fresh again, link back online).
    Recovered {
        /// Machine-readable code of the fault that ended.
        code: FaultCode,
        /// The robot concerned.
        robot_id: u32,
    },
    /// A task changed state (queued, planning, running, paused, completed, failed, aborted).
    TaskChanged {
        /// Task id.
        task_id: u64,
        /// Its new state.
        state: crate::task::TaskState,
        /// Why (wait, pause or failure reason), when there is one.
        message: Option<String>,
    },
    /// The emergency stop was engaged: every robot commanded to zero.
    EstopEngaged,
    /// The emergency stop was cleared.
    EstopCleared,
}

/// What kind of fault a [`EventKind::Fault`] reports (and a [`EventKind::Recovered`] ends).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum FaultCode {
    /// The camera has not seen a robot for longer than the pose limit: its wheels are stopped.
    PoseStale,
    /// A robot's serial link went offline.
    LinkOffline,
    /// Two robots came closer than the collision guard's distance (1.25·D): each that drives
    /// closer is stopped (and its formation paused); one driving away may go on.
    CollisionGuard,
    /// A formation gained no ground for the progress watchdog's limit.
    FormationBlocked,
}

impl FaultCode {
    /// The code's name as in JSON (`"pose_stale"`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::PoseStale => "pose_stale",
            Self::LinkOffline => "link_offline",
            Self::CollisionGuard => "collision_guard",
            Self::FormationBlocked => "formation_blocked",
        }
    }
}

impl std::fmt::Display for FaultCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A discrete event with its order number and time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Event {
    /// Event sequence number, increasing from 1.
    pub seq: u64,
    /// Seconds since the server started.
    pub t_s: f64,
    /// What happened.
    pub event: EventKind,
}
