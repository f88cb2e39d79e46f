//! Issue 6 end to end: tasks over HTTP (queue, return trip, cancel, bad input), run
//! recordings (CSV, PNG plots) and crash-safe persistence (the real `convoy serve` binary
//! killed with SIGKILL mid-task and restarted on the same database). Real HTTP, real SQLite,
//! the embedded simulated warehouse (environment 1, four robots in column 0).
//!
//! Servers are heavy (simulated camera + detector): the tests take [`SERIAL`] so only one
//! runs at a time.

mod tasks {
    pub mod crash;
    pub mod flow;
    pub mod helpers;
    pub mod input;
    pub mod listing;
    pub mod readme;
    pub mod restart;
    pub mod status;
}
