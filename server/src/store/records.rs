//! What the store keeps besides tasks: the map in use, routes with their reservations,
//! formations, runs, and what [`crate::store::Store::recover`] hands back after a restart.
//!
//! Formation definitions and run summaries are owned by the fleet runtime and the recording
//! module; the store keeps them as JSON values so it does not depend on their Rust types.

use crate::map::Cell;
use crate::pose::Point;
use crate::task::{Task, TaskId};
use serde::{Deserialize, Serialize};

/// The map in use: its MovingAI text and its metadata sidecar, as loaded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapRecord {
    /// The map's name.
    pub name: String,
    /// The MovingAI `.map` file's text.
    pub movingai: String,
    /// The metadata sidecar's text (TOML: cell size, origin, stations).
    pub sidecar: String,
    /// When it was put in use, ms since the Unix epoch.
    pub updated_ms: u64,
}

/// A planned route; while `reserved`, its cells are the reservation other routes avoid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RouteRecord {
    /// The planner's route id.
    pub id: u64,
    /// Cells in driving order.
    pub cells: Vec<Cell>,
    /// Trimmed waypoints in metres.
    pub waypoints_m: Vec<Point>,
    /// Path cost (cells, or √2 per diagonal step).
    pub cost: f64,
    /// Whether the route still reserves its cells.
    pub reserved: bool,
    /// The task it was planned for, if any.
    pub task_id: Option<TaskId>,
    /// When it was planned, ms since the Unix epoch.
    pub created_ms: u64,
}

/// The name of the running formation state, as the fleet serialises it. Recovery turns it
/// into [`FORMATION_PAUSED`].
pub const FORMATION_RUNNING: &str = "running";
/// The name of the paused formation state, as the fleet serialises it.
pub const FORMATION_PAUSED: &str = "paused";

/// A formation: its route, its task, its state name and the fleet's definition of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationRecord {
    /// The fleet's formation id.
    pub id: u64,
    /// The route it drives.
    pub route_id: Option<u64>,
    /// The task it serves, if any.
    pub task_id: Option<TaskId>,
    /// The state's name as the fleet serialises it (`"created"`, `"running"`, …).
    pub state: String,
    /// The fleet's definition (members, offsets, gains, topology, direction) as JSON.
    pub spec: serde_json::Value,
    /// Last change, ms since the Unix epoch.
    pub updated_ms: u64,
}

/// A formation run: what the recording module summarised (completion time, RMS errors, min
/// pair distance, faults), as JSON. The signal samples are kept apart as CSV chunks
/// ([`crate::store::Store::append_recording`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The run id.
    pub id: u64,
    /// The formation that drove it.
    pub formation_id: Option<u64>,
    /// The task it served, if any.
    pub task_id: Option<TaskId>,
    /// Start, ms since the Unix epoch.
    pub started_ms: u64,
    /// End (`None` while running or if the server died mid-run).
    pub finished_ms: Option<u64>,
    /// The summary as JSON.
    pub summary: serde_json::Value,
}

/// One entry of the event log: a fleet event as it was sent on the WebSocket, with the
/// columns the log is searched by. The event itself is kept as JSON so the store does not
/// depend on the fleet's event types.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventRecord {
    /// Position in the log, increasing and never reused (also after old entries are
    /// dropped); assigned by [`crate::store::Store::append_events`], ignored there.
    pub id: u64,
    /// When it was logged, ms since the Unix epoch.
    pub at_ms: u64,
    /// The event's sequence number in the server run that emitted it.
    pub seq: u64,
    /// Seconds since that server run started.
    pub t_s: f64,
    /// The event's kind as on the wire (`"fault"`, `"waypoint_reached"`, …).
    pub kind: String,
    /// The task concerned. When appending, `None` is filled in from the stored formation
    /// (or run) of `formation_id`, if that names a task.
    pub task_id: Option<TaskId>,
    /// The formation concerned, if any.
    pub formation_id: Option<u64>,
    /// The robot concerned, if any.
    pub robot_id: Option<u32>,
    /// The event's JSON.
    pub event: serde_json::Value,
}

/// Which entries of the event log to read ([`crate::store::Store::events`]).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct EventQuery {
    /// Only entries after this id (exclusive), oldest first; `None`: the newest entries.
    pub since: Option<u64>,
    /// Only these kinds (empty: every kind).
    pub kinds: Vec<String>,
    /// Only entries concerning this task.
    pub task_id: Option<TaskId>,
    /// At most this many entries.
    pub limit: usize,
}

/// Everything needed to rebuild the runtime after a restart.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// The map in use, if one was stored.
    pub map: Option<MapRecord>,
    /// Every route (reserved or not), by id.
    pub routes: Vec<RouteRecord>,
    /// Every formation, by id; those that were running are now `"paused"`.
    pub formations: Vec<FormationRecord>,
    /// Every task, by id; those that were running are now paused (cause `restart`), those
    /// that were planning are queued again.
    pub tasks: Vec<Task>,
    /// Every run, by id.
    pub runs: Vec<RunRecord>,
    /// Tasks this recovery paused.
    pub paused_tasks: Vec<TaskId>,
    /// Tasks this recovery put back in the queue.
    pub requeued_tasks: Vec<TaskId>,
    /// Formations this recovery paused.
    pub paused_formations: Vec<u64>,
}
