//! A task as the server keeps it: the spec plus state, progress, assigned robots and routes,
//! timestamps and the reasons it waits or failed.

use super::progress::Progress;
use super::spec::TaskSpec;
use super::state::{PauseCause, TaskEvent, TaskState, TransitionError};
use serde::{Deserialize, Serialize};
use std::fmt;
use utoipa::ToSchema;

/// A task's id: assigned by the store at submission, increasing in submission order.
pub type TaskId = u64;

/// When things happened to a task, in milliseconds since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct TaskTimes {
    /// Accepted.
    pub submitted_ms: u64,
    /// Last change of any kind.
    pub updated_ms: u64,
    /// First entered `running`.
    pub started_ms: Option<u64>,
    /// Entered a terminal state.
    pub finished_ms: Option<u64>,
}

/// A task and everything the API reports about it (`GET /api/v1/tasks/{id}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Task {
    /// The id.
    pub id: TaskId,
    /// What was asked.
    pub spec: TaskSpec,
    /// Life-cycle state.
    pub state: TaskState,
    /// Phase and route points reached.
    pub progress: Progress,
    /// Assigned robots, leader first (empty until planned).
    pub robots: Vec<u32>,
    /// Reserved routes of the task, in phase order (empty until planned).
    pub route_ids: Vec<u64>,
    /// Timestamps.
    pub times: TaskTimes,
    /// Why it failed (state `failed`).
    pub failure: Option<String>,
    /// Why it is paused (state `paused`).
    pub pause_cause: Option<PauseCause>,
    /// Why it waits (state `queued`), from the last queue pass.
    pub wait_reason: Option<WaitReason>,
    /// The client's `Idempotency-Key` of the request that submitted it, if it sent one: a
    /// retried request with the same key gets this task back instead of a second one.
    pub idempotency_key: Option<String>,
}

impl Task {
    /// A newly accepted task: queued, no progress, submitted at `at_ms`.
    pub fn new(id: TaskId, spec: TaskSpec, at_ms: u64) -> Self {
        let progress = Progress::new(spec.return_trip);
        Self {
            id,
            spec,
            state: TaskState::Queued,
            progress,
            robots: Vec::new(),
            route_ids: Vec::new(),
            times: TaskTimes {
                submitted_ms: at_ms,
                updated_ms: at_ms,
                started_ms: None,
                finished_ms: None,
            },
            failure: None,
            pause_cause: None,
            wait_reason: None,
            idempotency_key: None,
        }
    }

    /// Applies `event` at `at_ms` if it is legal in the current state (see
    /// [`TaskState::next`]), updating timestamps, pause cause and failure reason; on an
    /// illegal event the task is left unchanged.
    pub fn apply(&mut self, event: &TaskEvent, at_ms: u64) -> Result<TaskState, TransitionError> {
        let next = self.state.next(event)?;
        self.state = next;
        self.times.updated_ms = at_ms;
        match event {
            TaskEvent::Plan => self.wait_reason = None,
            TaskEvent::Start => {
                self.times.started_ms.get_or_insert(at_ms);
            }
            TaskEvent::Pause { cause } => self.pause_cause = Some(*cause),
            TaskEvent::Fail { reason } => self.failure = Some(reason.clone()),
            TaskEvent::Block { reason } => {
                self.wait_reason = Some(crate::task::WaitReason::Blocked {
                    reason: reason.clone(),
                });
            }
            TaskEvent::Wait | TaskEvent::Resume | TaskEvent::Complete | TaskEvent::Cancel => {}
        }
        if next != TaskState::Paused {
            self.pause_cause = None;
        }
        if next.is_terminal() {
            self.times.finished_ms = Some(at_ms);
            self.wait_reason = None;
        }
        Ok(next)
    }
}

/// Why a queued task does not start yet. Shown to clients (`Display` gives the sentence).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum WaitReason {
    /// Named robots are in other formations.
    RobotsBusy {
        /// The busy robots.
        robots: Vec<u32>,
    },
    /// Named robots are offline or unknown to the fleet.
    RobotsOffline {
        /// The offline robots.
        robots: Vec<u32>,
    },
    /// Named robots are free but held for a task ahead in the queue.
    RobotsHeld {
        /// The held robots.
        robots: Vec<u32>,
        /// The task holding them.
        task: TaskId,
    },
    /// Fewer free robots than the count asks for.
    NotEnoughFreeRobots {
        /// Robots asked for.
        needed: usize,
        /// Free robots not held for tasks ahead.
        free: usize,
    },
    /// Enough robots are free, but no set of them can do the task with the other robots
    /// where they stand: a robot stands boxed in between them, or the others have no room
    /// off their way ([`crate::task::clearance::way_clearable`]).
    NoClearWay {
        /// Robots asked for.
        needed: usize,
    },
    /// The pickup or drop-off lies in a reserved route.
    CellsReserved {
        /// The route reserving them.
        route: u64,
        /// The task's cells in that route, `[column, row]`.
        cells: Vec<[u32; 2]>,
    },
    /// The pickup or drop-off is also that of a task starting in the same pass.
    CellsClaimed {
        /// The starting task.
        task: TaskId,
        /// The shared cells, `[column, row]`.
        cells: Vec<[u32; 2]>,
    },
    /// The pickup or drop-off is also that of a task ahead in the queue, which waits: the
    /// cell is kept for it (first come, first served).
    CellsHeld {
        /// The task ahead.
        task: TaskId,
        /// The shared cells, `[column, row]`.
        cells: Vec<[u32; 2]>,
    },
    /// The task could only reach its stops through the way a started task has still to
    /// drive, in a corridor where robots cannot pass ([`crate::task::ways`]).
    WayCrossed {
        /// The started task.
        task: TaskId,
    },
    /// Planning found no route that avoids the reserved cells (set by the runtime).
    NoFreeRoute,
    /// Robots or reservations hold the task: a started one makes no progress (state
    /// `blocked`), a queued one waits while robots in its way move aside.
    Blocked {
        /// The cause in the operator's words (`robot 1 at (0,3) stands on the route`).
        reason: String,
    },
}

fn list<T: fmt::Display>(items: &[T]) -> String {
    items
        .iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn cells(cells: &[[u32; 2]]) -> String {
    list(
        &cells
            .iter()
            .map(|c| format!("[{}, {}]", c[0], c[1]))
            .collect::<Vec<_>>(),
    )
}

fn robots_word(n: usize) -> &'static str {
    if n == 1 { "robot" } else { "robots" }
}

impl fmt::Display for WaitReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WaitReason::RobotsBusy { robots } => {
                write!(f, "{} {} busy", robots_word(robots.len()), list(robots))
            }
            WaitReason::RobotsOffline { robots } => {
                write!(f, "{} {} offline", robots_word(robots.len()), list(robots))
            }
            WaitReason::RobotsHeld { robots, task } => write!(
                f,
                "{} {} held for task {task}, queued ahead",
                robots_word(robots.len()),
                list(robots)
            ),
            WaitReason::NotEnoughFreeRobots { needed, free } => write!(
                f,
                "needs {needed} free {}, {free} free",
                robots_word(*needed)
            ),
            WaitReason::NoClearWay { needed } => write!(
                f,
                "no {needed} free {} whose way the other robots can leave",
                robots_word(*needed)
            ),
            WaitReason::CellsReserved { route, cells: c } => {
                write!(f, "cells {} reserved by route {route}", cells(c))
            }
            WaitReason::CellsClaimed { task, cells: c } => {
                write!(f, "cells {} used by task {task}, starting now", cells(c))
            }
            WaitReason::CellsHeld { task, cells: c } => {
                write!(f, "cells {} held for task {task}, queued ahead", cells(c))
            }
            WaitReason::WayCrossed { task } => write!(
                f,
                "its way runs through the way task {task} has still to drive, with no way round"
            ),
            WaitReason::NoFreeRoute => f.write_str("no route avoids the reserved cells"),
            WaitReason::Blocked { reason } => f.write_str(reason),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{Place, RobotChoice, Topology};

    fn spec() -> TaskSpec {
        TaskSpec {
            from: Place::Cell([0, 0]),
            to: Place::Cell([3, 0]),
            robots: RobotChoice::Count(2),
            topology: Topology::Bidirectional,
            offset_m: 0.25,
            return_trip: true,
            priority: 1,
        }
    }

    #[test]
    fn life_cycle_sets_timestamps_and_reasons() {
        let mut t = Task::new(7, spec(), 1000);
        assert_eq!(t.state, TaskState::Queued);
        assert_eq!(t.progress.phases().len(), 3);
        t.apply(&TaskEvent::Plan, 1100).unwrap();
        t.apply(&TaskEvent::Start, 1200).unwrap();
        assert_eq!(t.times.started_ms, Some(1200));
        t.apply(
            &TaskEvent::Pause {
                cause: PauseCause::Estop,
            },
            1300,
        )
        .unwrap();
        assert_eq!(t.pause_cause, Some(PauseCause::Estop));
        t.apply(&TaskEvent::Resume, 1400).unwrap();
        assert_eq!(t.pause_cause, None);
        assert_eq!(t.times.started_ms, Some(1200), "first start is kept");
        t.apply(
            &TaskEvent::Fail {
                reason: "robot 2 offline".into(),
            },
            1500,
        )
        .unwrap();
        assert_eq!(t.state, TaskState::Failed);
        assert_eq!(t.failure.as_deref(), Some("robot 2 offline"));
        assert_eq!(t.times.finished_ms, Some(1500));
        assert_eq!(t.times.updated_ms, 1500);
    }

    #[test]
    fn illegal_event_leaves_the_task_unchanged() {
        let mut t = Task::new(1, spec(), 5);
        let before = t.clone();
        let err = t.apply(&TaskEvent::Resume, 9).unwrap_err();
        assert_eq!(err.from, TaskState::Queued);
        assert_eq!(t, before);
    }
}
