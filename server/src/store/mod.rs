//! SQLite persistence with versioned migrations.
//!
//! One file (default [`DEFAULT_PATH`], `./data/convoy.db`) in WAL mode holds what the server
//! must not lose: the map in use, routes and their reservations, formations, tasks, run
//! summaries, run recordings (CSV chunks) and a bounded log of fleet events. The schema
//! evolves by the numbered steps in [`MIGRATIONS`], tracked by `PRAGMA user_version`.
//! Opening refuses, without writing, a file that is not SQLite, is corrupt, belongs to
//! another application or comes from a newer
//! Convoy. The fleet runtime commits every accepted command here *before* acknowledging it,
//! and calls [`Store::recover`] at start-up.

mod db;
mod error;
mod records;
mod schema;

pub use db::{DEFAULT_PATH, Durability, Store, StoreOptions, Writer};
pub use error::StoreError;
pub use records::{
    EventQuery, EventRecord, FORMATION_PAUSED, FORMATION_RUNNING, FormationRecord, MapRecord,
    Recovered, RouteRecord, RunRecord,
};
pub use schema::{APPLICATION_ID, MIGRATIONS, Migration, latest_version, migrate_to};

/// Milliseconds since the Unix epoch now (0 if the clock is before 1970): the timestamps the
/// store and [`crate::task::Task`] keep.
pub fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

#[cfg(test)]
mod tests;
