//! Errors of the store. Every refusal at open leaves the file exactly as it was.

use crate::task::TransitionError;
use std::path::PathBuf;

/// What can go wrong opening or using the database.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database's directory could not be created.
    #[error("cannot create the database directory {path}: {source}")]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not an SQLite database at all (wrong header, e.g. a text file).
    #[error(
        "{path} is not an SQLite database ({detail}); it was left untouched — \
         move it aside or pass another --db"
    )]
    NotADatabase {
        /// The file.
        path: PathBuf,
        /// SQLite's message.
        detail: String,
    },
    /// The file is an SQLite database whose pages are damaged.
    #[error(
        "database {path} is corrupt ({detail}); it was left untouched — restore a backup \
         or move it aside"
    )]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What the integrity check or SQLite reported.
        detail: String,
    },
    /// The file is an SQLite database of some other application.
    #[error("{path} is an SQLite database but not a Convoy one ({detail}); it was left untouched")]
    Foreign {
        /// The file.
        path: PathBuf,
        /// What gave it away.
        detail: String,
    },
    /// The database was written by a newer Convoy (schema version above this build's).
    #[error(
        "database {path} has schema version {found}, newer than the {supported} this Convoy \
         supports; it was left untouched — upgrade Convoy or pass another --db"
    )]
    FutureSchema {
        /// The file.
        path: PathBuf,
        /// Its `user_version`.
        found: u32,
        /// The latest version this build knows.
        supported: u32,
    },
    /// Another process (another Convoy server) has the database open.
    #[error("database {path} is in use by another process (another Convoy server?)")]
    InUse {
        /// The file.
        path: PathBuf,
    },
    /// A migration step failed (rolled back: the database keeps the previous version).
    #[error("schema migration to version {version} ({description}) failed: {source}")]
    Migration {
        /// The step's version.
        version: u32,
        /// The step's description.
        description: &'static str,
        /// SQLite's error.
        source: rusqlite::Error,
    },
    /// An SQLite error while reading or writing.
    #[error("database error: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// A stored JSON column did not decode, or a value did not encode.
    #[error("{what}: {source}")]
    Json {
        /// Which column of which entity.
        what: String,
        /// The serde error.
        source: serde_json::Error,
    },
    /// A stored value is outside what this build understands (e.g. an unknown task state).
    #[error("{what}: {detail}")]
    Decode {
        /// Which column of which entity.
        what: String,
        /// What is wrong.
        detail: String,
    },
    /// An id or timestamp does not fit SQLite's signed 64-bit integers.
    #[error("{what} {value} is too large to store")]
    OutOfRange {
        /// Which value.
        what: &'static str,
        /// The value.
        value: u64,
    },
    /// No such entity.
    #[error("no {entity} with id {id}")]
    NotFound {
        /// The entity kind (`"task"`, `"run"`, …).
        entity: &'static str,
        /// The id asked for.
        id: u64,
    },
    /// Writes are switched off ([`crate::store::Store::set_refuse_writes`], tests only):
    /// nothing was written.
    #[error("the database refused the write (writes are switched off)")]
    Refused,
    /// The task event is not legal in the task's state (nothing was written).
    #[error(transparent)]
    Transition(#[from] TransitionError),
}
