//! The task life cycle: states, the events that move a task between them, and the one function
//! that says which moves are legal.
//!
//! ```text
//!            plan            start
//!  queued ────────► planning ──────► running ──complete──► completed
//!    ▲  ◄───wait────┘ ▲ ▲ ▲  ◄─plan──┘ │ │ ▲   (plan: a leg ended, plan the next one)
//!    │                │ │ │     block  │ │ │
//!    │                │ │ └─plan── blocked ◄┘ │ resume
//!    │                │ │   ▲───block─┘     pause
//!    │                │ └──plan─── paused ◄──┘
//!  cancel from any non-terminal state ──► aborted;  fail from any non-terminal state ──► failed
//! ```
//!
//! `blocked` is a task that makes no progress (the progress watchdog fired, or its next leg
//! has no route yet): it keeps its robots while the runner recovers (replans, moves robots
//! out of the way), and fails with the reason after the recovery limit.

use serde::{Deserialize, Serialize};
use std::fmt;
use utoipa::ToSchema;

/// Where a task is in its life cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TaskState {
    /// Accepted, waiting for robots or cells (the reason is on the task).
    Queued,
    /// Robots chosen; routes being planned and reserved.
    Planning,
    /// The formation is driving.
    Running,
    /// Stopped, resumable (by an operator, an e-stop, or a server restart).
    Paused,
    /// No progress; the runner is recovering (the reason is on the task).
    Blocked,
    /// Every phase done; the reservation released.
    Completed,
    /// Stopped for good by a fault (the reason is on the task).
    Failed,
    /// Cancelled by a client.
    Aborted,
}

impl TaskState {
    /// Every state, in life-cycle order.
    pub const ALL: [TaskState; 8] = [
        TaskState::Queued,
        TaskState::Planning,
        TaskState::Running,
        TaskState::Paused,
        TaskState::Blocked,
        TaskState::Completed,
        TaskState::Failed,
        TaskState::Aborted,
    ];

    /// Whether the task has ended (completed, failed or aborted): no event moves it again.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            TaskState::Completed | TaskState::Failed | TaskState::Aborted
        )
    }

    /// The state's name as in JSON and in the database (`"queued"`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            TaskState::Queued => "queued",
            TaskState::Planning => "planning",
            TaskState::Running => "running",
            TaskState::Paused => "paused",
            TaskState::Blocked => "blocked",
            TaskState::Completed => "completed",
            TaskState::Failed => "failed",
            TaskState::Aborted => "aborted",
        }
    }

    /// The state named `name` (the inverse of [`TaskState::as_str`]).
    pub fn from_name(name: &str) -> Option<TaskState> {
        TaskState::ALL.into_iter().find(|s| s.as_str() == name)
    }

    /// The state `event` leads to from `self`, or [`TransitionError`] when the move is not
    /// legal (see the module diagram).
    pub fn next(self, event: &TaskEvent) -> Result<TaskState, TransitionError> {
        use TaskState::*;
        let to = match (self, event) {
            (Queued | Paused | Running | Blocked, TaskEvent::Plan) => Some(Planning),
            (Planning, TaskEvent::Wait) => Some(Queued),
            (Planning, TaskEvent::Start) => Some(Running),
            (Running | Planning, TaskEvent::Block { .. }) => Some(Blocked),
            (Running | Blocked, TaskEvent::Pause { .. }) => Some(Paused),
            (Paused | Blocked, TaskEvent::Resume) => Some(Running),
            (Running, TaskEvent::Complete) => Some(Completed),
            (s, TaskEvent::Fail { .. }) if !s.is_terminal() => Some(Failed),
            (s, TaskEvent::Cancel) if !s.is_terminal() => Some(Aborted),
            _ => None,
        };
        to.ok_or(TransitionError {
            from: self,
            event: event.name(),
        })
    }
}

impl fmt::Display for TaskState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Why a running task was paused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PauseCause {
    /// A client asked (`POST /tasks/{id}/pause`).
    Operator,
    /// An emergency stop.
    Estop,
    /// The server restarted while the task ran; robots may have moved (see
    /// [`crate::store::Store::recover`]).
    Restart,
    /// A member was lost: unseen by the camera or with its link offline
    /// (`control.resume_when_seen = false`); resume once it is back.
    MemberLost,
}

impl PauseCause {
    /// Why the task is paused, in words ("paused by the e-stop").
    pub fn describe(self) -> &'static str {
        match self {
            Self::Operator => "paused by an operator",
            Self::Estop => "paused by the e-stop",
            Self::Restart => "paused by a server restart (robots may have moved)",
            Self::MemberLost => "paused by a lost robot (unseen by the camera or offline)",
        }
    }
}

/// Something that happens to a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case", tag = "event")]
pub enum TaskEvent {
    /// Robots are free: choose them and plan (queued → planning; paused → planning to replan
    /// from where the robots now stand).
    Plan,
    /// Planning found the robots or cells taken after all (planning → queued).
    Wait,
    /// Routes reserved and formation built (planning → running).
    Start,
    /// No progress: keep the robots and recover (running or planning → blocked).
    Block {
        /// What holds the task, in the operator's words.
        reason: String,
    },
    /// Stop driving, keep everything (running → paused).
    Pause {
        /// Who or what paused it.
        cause: PauseCause,
    },
    /// Drive on (paused → running).
    Resume,
    /// The last phase ended (running → completed).
    Complete,
    /// A fault ended the task (any non-terminal → failed).
    Fail {
        /// Human-readable reason, shown on the task.
        reason: String,
    },
    /// A client cancelled the task (any non-terminal → aborted).
    Cancel,
}

impl TaskEvent {
    /// The event's name (`"plan"`, `"pause"`, …), for error messages.
    pub fn name(&self) -> &'static str {
        match self {
            TaskEvent::Plan => "plan",
            TaskEvent::Wait => "wait",
            TaskEvent::Start => "start",
            TaskEvent::Block { .. } => "block",
            TaskEvent::Pause { .. } => "pause",
            TaskEvent::Resume => "resume",
            TaskEvent::Complete => "complete",
            TaskEvent::Fail { .. } => "fail",
            TaskEvent::Cancel => "cancel",
        }
    }
}

/// An event that is not legal in the task's current state (e.g. `resume` on a queued task).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("cannot {event} a task that is {from}")]
pub struct TransitionError {
    /// The state the task was in.
    pub from: TaskState,
    /// The refused event's name.
    pub event: &'static str,
}

#[cfg(test)]
mod tests {
    use super::*;
    use TaskState::*;

    fn events() -> Vec<TaskEvent> {
        vec![
            TaskEvent::Plan,
            TaskEvent::Wait,
            TaskEvent::Start,
            TaskEvent::Block { reason: "x".into() },
            TaskEvent::Pause {
                cause: PauseCause::Operator,
            },
            TaskEvent::Resume,
            TaskEvent::Complete,
            TaskEvent::Fail { reason: "x".into() },
            TaskEvent::Cancel,
        ]
    }

    #[test]
    fn legal_transitions_are_exactly_the_documented_ones() {
        let legal: &[(TaskState, &str, TaskState)] = &[
            (Queued, "plan", Planning),
            (Paused, "plan", Planning),
            (Running, "plan", Planning),
            (Blocked, "plan", Planning),
            (Planning, "wait", Queued),
            (Planning, "start", Running),
            (Running, "block", Blocked),
            (Planning, "block", Blocked),
            (Running, "pause", Paused),
            (Blocked, "pause", Paused),
            (Paused, "resume", Running),
            (Blocked, "resume", Running),
            (Running, "complete", Completed),
        ];
        for from in TaskState::ALL {
            for e in events() {
                let got = from.next(&e);
                let want = legal
                    .iter()
                    .find(|(f, n, _)| *f == from && *n == e.name())
                    .map(|(_, _, to)| *to)
                    .or(match e {
                        TaskEvent::Fail { .. } if !from.is_terminal() => Some(Failed),
                        TaskEvent::Cancel if !from.is_terminal() => Some(Aborted),
                        _ => None,
                    });
                match want {
                    Some(to) => assert_eq!(got, Ok(to), "{from} --{}-->", e.name()),
                    None => assert_eq!(
                        got,
                        Err(TransitionError {
                            from,
                            event: e.name()
                        }),
                        "{from} --{}--> should be refused",
                        e.name()
                    ),
                }
            }
        }
    }

    #[test]
    fn terminal_states_accept_nothing() {
        for s in [Completed, Failed, Aborted] {
            assert!(s.is_terminal());
            for e in events() {
                assert!(s.next(&e).is_err());
            }
        }
        let err = Completed.next(&TaskEvent::Cancel).unwrap_err();
        assert_eq!(err.to_string(), "cannot cancel a task that is completed");
    }

    #[test]
    fn names_round_trip_and_match_serde() {
        for s in TaskState::ALL {
            assert_eq!(TaskState::from_name(s.as_str()), Some(s));
            assert_eq!(
                serde_json::to_string(&s).unwrap(),
                format!("\"{}\"", s.as_str())
            );
        }
        assert_eq!(TaskState::from_name("sleeping"), None);
        let e: TaskEvent = serde_json::from_str(r#"{"event":"pause","cause":"restart"}"#).unwrap();
        assert_eq!(
            e,
            TaskEvent::Pause {
                cause: PauseCause::Restart
            }
        );
    }
}
