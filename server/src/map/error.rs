//! Errors reading and writing map files (`.map`, `.scen`, metadata sidecars).

use crate::map::grid::GridError;
use std::path::PathBuf;

/// An error loading, parsing or saving a map, scenario or metadata file.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The text is malformed at a 1-based line and column.
    #[error("line {line}, column {column}: {message}")]
    Syntax {
        /// 1-based line number.
        line: usize,
        /// 1-based column (character) number.
        column: usize,
        /// What is wrong there.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        error: std::io::Error,
    },
    /// A file's content is invalid; `error` says where inside it.
    #[error("{}: {error}", path.display())]
    InFile {
        /// The file.
        path: PathBuf,
        /// The error inside the file.
        error: Box<MapError>,
    },
    /// The metadata sidecar is malformed or inconsistent with the map.
    #[error("metadata: {0}")]
    Metadata(String),
    /// The grid could not be built (size, cell size or station outside the map).
    #[error(transparent)]
    Grid(#[from] GridError),
}

impl MapError {
    /// A syntax error at a 1-based `line` and `column`.
    pub fn syntax(line: usize, column: usize, message: impl Into<String>) -> Self {
        MapError::Syntax {
            line,
            column,
            message: message.into(),
        }
    }

    /// Attaches the file this error was found in.
    pub fn in_file(self, path: impl Into<PathBuf>) -> Self {
        MapError::InFile {
            path: path.into(),
            error: Box::new(self),
        }
    }
}
