//! Errors of fleet commands (typed; the API maps each kind to an HTTP status).

/// Why a fleet command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FleetError {
    /// The robot, route or formation does not exist.
    #[error("{what} {id} not found")]
    NotFound {
        /// `robot`, `route` or `formation`.
        what: &'static str,
        /// The id asked for.
        id: String,
    },
    /// The command conflicts with the current state (route in use, robot busy, formation
    /// not in a state that allows it, map in use, e-stop engaged).
    #[error("{message}")]
    Conflict {
        /// Machine-readable code, e.g. `route_in_use`.
        code: &'static str,
        /// What conflicts, for people.
        message: String,
    },
    /// A* found no path between the cells (given obstacles and reserved routes).
    #[error("no path from {start:?} to {goal:?} avoiding obstacles and reserved routes")]
    NoPath {
        /// Start cell `[column, row]`.
        start: [u32; 2],
        /// Goal cell `[column, row]`.
        goal: [u32; 2],
    },
    /// A route exists on the map, but robots outside the formation stand on it (409
    /// `robot_in_the_way`); `path` is that route, ignoring the robots.
    #[error("{message}")]
    RobotsInTheWay {
        /// The robots in the way and the cell each stands on, `[column, row]`.
        robots: Vec<(u32, [u32; 2])>,
        /// The route's cells if the robots were not there.
        path: Vec<[u32; 2]>,
        /// The sentence for clients.
        message: String,
    },
    /// The request is well-formed JSON but its values are unusable.
    #[error("{message}")]
    Invalid {
        /// Machine-readable code, e.g. `cell_blocked`.
        code: &'static str,
        /// What is wrong, for people.
        message: String,
    },
}

impl FleetError {
    /// The machine-readable error code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::NotFound { .. } => "not_found",
            Self::Conflict { code, .. } | Self::Invalid { code, .. } => code,
            Self::NoPath { .. } => "no_path",
            Self::RobotsInTheWay { .. } => "robot_in_the_way",
        }
    }

    /// A conflict with the given code.
    pub fn conflict(code: &'static str, message: impl Into<String>) -> Self {
        Self::Conflict {
            code,
            message: message.into(),
        }
    }

    /// An invalid-value error with the given code.
    pub fn invalid(code: &'static str, message: impl Into<String>) -> Self {
        Self::Invalid {
            code,
            message: message.into(),
        }
    }

    /// A not-found error.
    pub fn not_found(what: &'static str, id: impl ToString) -> Self {
        Self::NotFound {
            what,
            id: id.to_string(),
        }
    }
}
