//! The formation life cycle: states, the events that move a formation between them, and the
//! one function that says which moves are legal (as [`crate::task::TaskState::next`] does for
//! tasks).
//!
//! ```text
//!            start              complete
//!  created ────────► running ────────────► completed
//!     │               │  ▲
//!     │   pause, hold │  │ resume
//!     │               ▼  │
//!     │              paused
//!     └── abort from created, running or paused ──► aborted
//! ```
//!
//! `pause`, `resume`, `start` and `abort` are an operator's commands ([`FormationAction`]);
//! `hold` (the e-stop, the collision guard, a member lost) and `complete` (the leader reached
//! the last route point) are the fleet's own. Pure: no I/O.

use serde::{Deserialize, Serialize};
use std::fmt;
use utoipa::ToSchema;

/// Life cycle of a formation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum FormationState {
    /// Created, members reserved, not moving yet.
    Created,
    /// Driving its route.
    Running,
    /// Stopped by an operator, the e-stop, the collision guard or a lost member; resumable.
    Paused,
    /// The leader reached the last route point.
    Completed,
    /// Stopped for good by an operator or a fault.
    Aborted,
}

/// Something that happens to a formation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FormationEvent {
    /// An operator starts it (created → running).
    Start,
    /// An operator pauses it (running → paused).
    Pause,
    /// The fleet stops it by itself: the e-stop, the collision guard, or a member unseen or
    /// offline with `control.resume_when_seen = false` (running → paused).
    Hold,
    /// An operator resumes it (paused → running).
    Resume,
    /// The leader reached the last route point (running → completed).
    Complete,
    /// An operator (or a task cancel) ends it (created, running or paused → aborted).
    Abort,
}

impl FormationEvent {
    /// The event's name in messages (`"start"`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Start => "start",
            Self::Pause => "pause",
            Self::Hold => "hold",
            Self::Resume => "resume",
            Self::Complete => "complete",
            Self::Abort => "abort",
        }
    }
}

/// An event that is not legal in the formation's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cannot {} a formation that is {}", event.as_str(), from.as_str())]
pub struct TransitionError {
    /// The state the formation was in.
    pub from: FormationState,
    /// The event refused.
    pub event: FormationEvent,
}

impl FormationState {
    /// The state's name as in JSON (`"created"`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Created => "created",
            Self::Running => "running",
            Self::Paused => "paused",
            Self::Completed => "completed",
            Self::Aborted => "aborted",
        }
    }

    /// Whether the formation has ended (completed or aborted): no event moves it again.
    pub fn is_terminal(self) -> bool {
        matches!(self, Self::Completed | Self::Aborted)
    }

    /// The state `event` leads to from `self`, or [`TransitionError`] when the move is not
    /// legal (see the module diagram).
    pub fn next(self, event: FormationEvent) -> Result<FormationState, TransitionError> {
        use FormationEvent as E;
        use FormationState::*;
        let to = match (self, event) {
            (Created, E::Start) => Some(Running),
            (Running, E::Pause | E::Hold) => Some(Paused),
            (Paused, E::Resume) => Some(Running),
            (Running, E::Complete) => Some(Completed),
            (Created | Running | Paused, E::Abort) => Some(Aborted),
            _ => None,
        };
        to.ok_or(TransitionError { from: self, event })
    }
}

impl fmt::Display for FormationState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An operator's command on one formation (`POST /formations/{id}/start`, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FormationAction {
    /// `created` → `running`.
    Start,
    /// `running` → `paused`.
    Pause,
    /// `paused` → `running`.
    Resume,
    /// `created`, `running` or `paused` → `aborted`.
    Abort,
}

impl FormationAction {
    /// The life-cycle event the command is.
    pub fn event(self) -> FormationEvent {
        match self {
            Self::Start => FormationEvent::Start,
            Self::Pause => FormationEvent::Pause,
            Self::Resume => FormationEvent::Resume,
            Self::Abort => FormationEvent::Abort,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STATES: [FormationState; 5] = [
        FormationState::Created,
        FormationState::Running,
        FormationState::Paused,
        FormationState::Completed,
        FormationState::Aborted,
    ];
    const EVENTS: [FormationEvent; 6] = [
        FormationEvent::Start,
        FormationEvent::Pause,
        FormationEvent::Hold,
        FormationEvent::Resume,
        FormationEvent::Complete,
        FormationEvent::Abort,
    ];

    #[test]
    fn the_legal_moves_are_exactly_those_of_the_diagram() {
        use FormationEvent as E;
        use FormationState::*;
        let legal = [
            (Created, E::Start, Running),
            (Running, E::Pause, Paused),
            (Running, E::Hold, Paused),
            (Paused, E::Resume, Running),
            (Running, E::Complete, Completed),
            (Created, E::Abort, Aborted),
            (Running, E::Abort, Aborted),
            (Paused, E::Abort, Aborted),
        ];
        for from in STATES {
            for event in EVENTS {
                let expected = legal
                    .iter()
                    .find(|(f, e, _)| *f == from && *e == event)
                    .map(|(_, _, to)| *to);
                assert_eq!(from.next(event).ok(), expected, "{from} on {event:?}");
            }
        }
    }

    #[test]
    fn ended_formations_take_no_event_and_the_refusal_names_both() {
        for from in STATES.into_iter().filter(|s| s.is_terminal()) {
            for event in EVENTS {
                assert!(from.next(event).is_err());
            }
        }
        let e = FormationState::Completed
            .next(FormationEvent::Resume)
            .unwrap_err();
        assert_eq!(e.to_string(), "cannot resume a formation that is completed");
    }

    #[test]
    fn every_operator_command_is_the_event_of_its_name() {
        for (action, name) in [
            (FormationAction::Start, "start"),
            (FormationAction::Pause, "pause"),
            (FormationAction::Resume, "resume"),
            (FormationAction::Abort, "abort"),
        ] {
            assert_eq!(action.event().as_str(), name);
        }
    }
}
