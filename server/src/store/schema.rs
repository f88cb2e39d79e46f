//! The database schema as an ordered list of versioned migrations, applied by
//! `PRAGMA user_version`.
//!
//! Rules: a migration is never edited once released; a change is a new step with the next
//! version. Each step runs in its own `BEGIN IMMEDIATE` transaction together with the
//! `user_version` bump, so a crash mid-migration leaves the previous version intact.

use super::error::StoreError;
use rusqlite::{Connection, TransactionBehavior};

/// One schema step: the SQL that takes a database from `version - 1` to `version`.
#[derive(Debug, Clone, Copy)]
pub struct Migration {
    /// The version after this step (1, 2, …; no gaps).
    pub version: u32,
    /// What the step does.
    pub description: &'static str,
    /// The statements.
    pub sql: &'static str,
}

/// Marks a Convoy database (`PRAGMA application_id`, "CNVY" in ASCII).
pub const APPLICATION_ID: i32 = 0x434E_5659;

/// Every schema step, in order.
pub const MIGRATIONS: &[Migration] = &[
    Migration {
        version: 1,
        description: "map in use, routes and reservations, formations, tasks",
        sql: r#"
CREATE TABLE map_in_use (
    id          INTEGER PRIMARY KEY CHECK (id = 1),
    name        TEXT NOT NULL,
    movingai    TEXT NOT NULL,   -- the .map file's text
    sidecar     TEXT NOT NULL,   -- the metadata sidecar's text (TOML)
    updated_ms  INTEGER NOT NULL
);
CREATE TABLE routes (
    id          INTEGER PRIMARY KEY,
    cells       TEXT NOT NULL,   -- JSON [{"x": column, "y": row}, ...] in driving order
    waypoints_m TEXT NOT NULL,   -- JSON [{"x": m, "y": m}, ...] trimmed waypoints, metres
    cost        REAL NOT NULL,
    reserved    INTEGER NOT NULL CHECK (reserved IN (0, 1)),
    task_id     INTEGER,
    created_ms  INTEGER NOT NULL
);
CREATE TABLE formations (
    id          INTEGER PRIMARY KEY,
    route_id    INTEGER,
    task_id     INTEGER,
    state       TEXT NOT NULL,   -- the fleet's formation state name ("running", ...)
    spec        TEXT NOT NULL,   -- JSON, the fleet's formation definition
    updated_ms  INTEGER NOT NULL
);
CREATE TABLE tasks (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    spec         TEXT NOT NULL,  -- JSON TaskSpec
    state        TEXT NOT NULL,
    progress     TEXT NOT NULL,  -- JSON Progress
    robots       TEXT NOT NULL,  -- JSON [id, ...], leader first
    route_ids    TEXT NOT NULL,  -- JSON [id, ...]
    submitted_ms INTEGER NOT NULL,
    updated_ms   INTEGER NOT NULL,
    started_ms   INTEGER,
    finished_ms  INTEGER,
    failure      TEXT,
    pause_cause  TEXT            -- JSON PauseCause
);
CREATE INDEX tasks_by_state ON tasks (state);
"#,
    },
    Migration {
        version: 2,
        description: "task wait reasons, run summaries and run recordings",
        sql: r#"
ALTER TABLE tasks ADD COLUMN wait_reason TEXT;  -- JSON WaitReason
CREATE TABLE runs (
    id           INTEGER PRIMARY KEY,
    formation_id INTEGER,
    task_id      INTEGER,
    started_ms   INTEGER NOT NULL,
    finished_ms  INTEGER,
    summary      TEXT NOT NULL   -- JSON run summary (completion time, RMS errors, ...)
);
CREATE TABLE run_recordings (
    run_id  INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
    seq     INTEGER NOT NULL,    -- chunk order, 0, 1, ...
    csv     TEXT NOT NULL,       -- CSV rows; chunk 0 starts with the header line
    PRIMARY KEY (run_id, seq)
) WITHOUT ROWID;
"#,
    },
    Migration {
        version: 3,
        description: "the map each run was driven on",
        sql: r#"
CREATE TABLE run_maps (
    run_id      INTEGER PRIMARY KEY REFERENCES runs (id) ON DELETE CASCADE,
    name        TEXT NOT NULL,
    movingai    TEXT NOT NULL,   -- the .map file's text
    sidecar     TEXT NOT NULL,   -- the metadata sidecar's text (TOML)
    updated_ms  INTEGER NOT NULL
);
"#,
    },
    Migration {
        version: 4,
        description: "where the simulated robots stand",
        sql: r#"
CREATE TABLE sim_robot_poses (
    robot_id    INTEGER PRIMARY KEY,
    x_m         REAL NOT NULL,
    y_m         REAL NOT NULL,
    theta_rad   REAL NOT NULL,
    updated_ms  INTEGER NOT NULL
);
"#,
    },
    Migration {
        version: 5,
        description: "the event log",
        sql: r#"
CREATE TABLE events (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,  -- never reused, also after trimming
    at_ms        INTEGER NOT NULL,  -- when it was logged, ms since the Unix epoch
    seq          INTEGER NOT NULL,  -- the emitting server run's event number
    t_s          REAL NOT NULL,     -- seconds since that server run started
    kind         TEXT NOT NULL,     -- the event's wire kind ("fault", "waypoint_reached", ...)
    task_id      INTEGER,
    formation_id INTEGER,
    robot_id     INTEGER,
    body         TEXT NOT NULL      -- JSON, the event as sent on the WebSocket
);
CREATE INDEX events_by_kind ON events (kind, id);
CREATE INDEX events_by_task ON events (task_id, id);
"#,
    },
    Migration {
        version: 6,
        description: "the idempotency key a task was submitted with",
        sql: r#"
ALTER TABLE tasks ADD COLUMN idempotency_key TEXT;  -- the client's Idempotency-Key, if any
CREATE UNIQUE INDEX tasks_by_idempotency_key ON tasks (idempotency_key);
"#,
    },
];

/// The schema version this build reads and writes.
pub fn latest_version() -> u32 {
    MIGRATIONS.last().map_or(0, |m| m.version)
}

/// Reads `PRAGMA user_version`.
pub fn user_version(conn: &Connection) -> rusqlite::Result<u32> {
    conn.pragma_query_value(None, "user_version", |r| r.get::<_, i64>(0))
        .map(|v| u32::try_from(v).unwrap_or(u32::MAX))
}

/// Applies every step after the current version up to `target`, each in its own
/// transaction. Returns the version reached.
pub fn migrate_to(conn: &mut Connection, target: u32) -> Result<u32, StoreError> {
    let start = user_version(conn)?;
    let mut version = start;
    for m in MIGRATIONS
        .iter()
        .filter(|m| m.version > start && m.version <= target)
    {
        let mut step = || -> rusqlite::Result<()> {
            let tx = conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
            tx.execute_batch(m.sql)?;
            tx.pragma_update(None, "application_id", APPLICATION_ID)?;
            tx.pragma_update(None, "user_version", m.version)?;
            tx.commit()
        };
        step().map_err(|source| StoreError::Migration {
            version: m.version,
            description: m.description,
            source,
        })?;
        version = m.version;
    }
    Ok(version)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn versions_are_consecutive_from_one() {
        for (i, m) in MIGRATIONS.iter().enumerate() {
            assert_eq!(m.version as usize, i + 1, "{}", m.description);
        }
        assert_eq!(latest_version(), MIGRATIONS.len() as u32);
    }
}
