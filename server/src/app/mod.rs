//! The application service: the one place that sequences the API's state changes.
//!
//! Every command that changes the fleet goes through [`FleetService`] in three steps:
//! **decide** on the fleet's current state (validate, plan, build — nothing changes),
//! **commit** the outcome to the store, and only then **apply** it to memory. A commit the
//! store refuses therefore leaves memory as it was, and memory and database agree, also
//! across a restart. Commands are taken one at a time (a command gate), so two concurrent
//! requests cannot interleave their steps. When applying fails after the commit — the task
//! runner or the control tick changed the fleet in between — the commit is undone and the
//! command is refused.
//!
//! The e-stop is the exception: it acts on memory first and never waits for the gate or the
//! store, because stopping the robots must not depend on the database. The formations it
//! paused are stored right after (a running formation is restored paused after a restart
//! anyway).
//!
//! Beside it: [`recover`] rebuilds the fleet from the store after a restart, and
//! [`RunArchive`] reads recorded runs (summaries, CSV, plots on each run's own map),
//! [`EventLog`] keeps the fleet's events in the store and reads them back, and [`faults`]
//! checks and applies fault injections into the simulated warehouse.

mod events;
pub mod faults;
mod recorder;
mod recovery;
mod runs;
mod service;

pub use events::{
    DEFAULT_EVENT_LIMIT, EVENT_KINDS, EVENT_LOG_ROWS, EventLog, EventQueryError, LoggedEvent,
    MAX_EVENT_LIMIT,
};
pub use recovery::{RecoveryReport, recover};
pub use runs::{RunArchive, RunQueryError};
pub use service::{EstopStatus, FleetService, ResumeAll, ServiceError};
