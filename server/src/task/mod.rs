//! Tasks: delivery (and return) jobs for formations, their states and the queue policy.
//!
//! Pure: no tokio, axum or SQLite here. The fleet runtime validates a submitted [`TaskSpec`]
//! against the map and fleet, has the [`crate::store::Store`] assign an id and persist it,
//! runs [`plan_starts`] whenever robots or reservations change, and moves each task through
//! its [`TaskState`]s with [`Task::apply`] (persisted with
//! [`crate::store::Store::update_task`]).

pub mod assembly;
pub mod clearance;
pub mod listing;
mod progress;
mod queue;
mod record;
mod selection;
mod spec;
mod state;
pub mod ways;

pub use progress::{Phase, Progress, ProgressError};
pub use queue::{
    CorridorRanking, Decision, FleetView, QueueEntry, Ranking, RobotStatus, corridor_distance_on,
    euclidean_on, plan_starts,
};
pub use record::{Task, TaskId, TaskTimes, WaitReason};
pub use selection::{arc_position, order_along_route, select_nearest, select_nearest_by};
pub use spec::{
    DEFAULT_OFFSET_M, MAX_OFFSET_M, MIN_OFFSET_M, Place, ResolvedSpec, RobotChoice, TaskError,
    TaskSpec, Topology,
};
pub use state::{PauseCause, TaskEvent, TaskState, TransitionError};
