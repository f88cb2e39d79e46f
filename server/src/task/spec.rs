//! What a client asks for: a delivery from one place to another by a formation, and its
//! validation against the map in use and the fleet.

use crate::map::{Cell, Grid};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use utoipa::ToSchema;

/// Spacing between consecutive robots along the route when a task gives none, in metres.
/// The thesis's formations kept markers 25 cm apart (§4.3, offsets Δ = ±25 cm).
pub const DEFAULT_OFFSET_M: f64 = 0.25;

/// Smallest accepted spacing between consecutive robots, in metres. Below this the robots'
/// bodies (≈ 12 cm across on the thesis robots) nearly touch; Robotarium refuses robots closer
/// than 0.135 m, so 0.15 m leaves a margin for tracking error.
pub const MIN_OFFSET_M: f64 = 0.15;

/// Largest accepted spacing between consecutive robots, in metres: beyond about six grid cells
/// (6 × 0.353 m) a follower no longer shares the leader's stretch of route and the coupling of
/// (4.4) loses its meaning.
pub const MAX_OFFSET_M: f64 = 2.0;

/// A place on the map: a cell `[column, row]` or the name of a station of the map in use.
///
/// JSON: `[12, 3]` or `"dock-a"`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(
    untagged,
    expecting = "must be a cell [column, row] of two non-negative integers, or a station name"
)]
pub enum Place {
    /// A cell given as `[column, row]` (MovingAI order: row 0 at the top).
    Cell([u32; 2]),
    /// A station name from the map's metadata sidecar.
    Station(String),
}

impl Place {
    /// Resolves the place to a cell of `grid`: the station must exist, and the cell must lie
    /// inside the map and be free.
    pub fn resolve(&self, grid: &Grid) -> Result<Cell, TaskError> {
        let cell = match self {
            Place::Cell([x, y]) => Cell::new(*x, *y),
            Place::Station(name) => {
                grid.station(name)
                    .ok_or_else(|| TaskError::UnknownStation {
                        name: name.clone(),
                        known: grid
                            .stations()
                            .keys()
                            .cloned()
                            .collect::<Vec<_>>()
                            .join(", "),
                    })?
            }
        };
        if !grid.contains(cell) {
            return Err(TaskError::CellOutside {
                cell: [cell.x, cell.y],
                width: grid.width(),
                height: grid.height(),
            });
        }
        if grid.is_blocked(cell) {
            return Err(TaskError::CellBlocked {
                cell: [cell.x, cell.y],
            });
        }
        Ok(cell)
    }
}

/// Which robots do the task: named robots, or a number of free robots the server chooses
/// (the free robots nearest the pickup, see [`crate::task::select_nearest`]).
///
/// JSON: `[1, 2]` (ids) or `2` (count).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(
    untagged,
    expecting = "must be a number of robots (1 or more) or a list of robot ids"
)]
pub enum RobotChoice {
    /// These robots (order not significant: the server orders them along the route).
    Ids(Vec<u32>),
    /// This many free robots, chosen by the server.
    Count(usize),
}

/// How the formation's robots are linked (the thesis's CU and CB, §4.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Topology {
    /// Each follower listens to the robot ahead of it (CU: 1→2→3).
    #[default]
    Unidirectional,
    /// Neighbours listen to each other (CB: 1↔2↔3).
    Bidirectional,
}

/// A delivery task as submitted (`POST /api/v1/tasks`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Pickup place: the formation first drives here from where its leader stands.
    pub from: Place,
    /// Drop-off place.
    pub to: Place,
    /// The robots that form the formation.
    pub robots: RobotChoice,
    /// Link topology of the formation (default unidirectional).
    #[serde(default)]
    pub topology: Topology,
    /// Spacing between consecutive robots along the route, metres (default 0.25; the
    /// magnitude of the thesis's Δ_x offsets of (4.4)).
    #[serde(default = "default_offset_m")]
    pub offset_m: f64,
    /// Drive back to the pickup along the same reserved route after the drop-off.
    #[serde(default)]
    pub return_trip: bool,
    /// Larger starts first among queued tasks (default 0); ties go by submission order.
    #[serde(default)]
    pub priority: i32,
}

fn default_offset_m() -> f64 {
    DEFAULT_OFFSET_M
}

/// A [`TaskSpec`] checked against a map and a fleet: places resolved to free cells, robots
/// known and distinct, the offset in range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResolvedSpec {
    /// Pickup cell.
    pub from: Cell,
    /// Drop-off cell.
    pub to: Cell,
    /// The robots (ids all known and distinct) or a count (1 ..= fleet size).
    pub robots: RobotChoice,
    /// Link topology.
    pub topology: Topology,
    /// Spacing between consecutive robots along the route, metres.
    pub offset_m: f64,
    /// Whether the formation returns to the pickup after the drop-off.
    pub return_trip: bool,
    /// Queue priority (larger first).
    pub priority: i32,
}

impl ResolvedSpec {
    /// Refuses a task that leaves more of the `fleet` robots outside it than the cells off its
    /// unavoidable way can hold ([`TaskError::NoRoomAside`]). A necessary condition only: a
    /// task that passes can still wait for robots to move.
    pub fn check_room(&self, grid: &Grid, fleet: usize) -> Result<(), TaskError> {
        let aside = fleet.saturating_sub(self.robot_count());
        let room = super::clearance::room_aside(grid, self.from, self.to);
        if aside <= room.aside {
            return Ok(());
        }
        Err(TaskError::NoRoomAside {
            from: [self.from.x, self.from.y],
            to: [self.to.x, self.to.y],
            unavoidable: room.unavoidable,
            room: room.aside,
            aside,
            needed: fleet - room.aside,
        })
    }

    /// Number of robots the task needs.
    pub fn robot_count(&self) -> usize {
        match &self.robots {
            RobotChoice::Ids(ids) => ids.len(),
            RobotChoice::Count(n) => *n,
        }
    }
}

impl TaskSpec {
    /// Checks the spec against the map in use and the robots the fleet knows, resolving the
    /// places to cells. Every failure is a [`TaskError`] naming what is wrong.
    pub fn validate(&self, grid: &Grid, fleet: &BTreeSet<u32>) -> Result<ResolvedSpec, TaskError> {
        if !(self.offset_m.is_finite() && (MIN_OFFSET_M..=MAX_OFFSET_M).contains(&self.offset_m)) {
            return Err(TaskError::OffsetOutOfRange {
                offset_m: self.offset_m,
            });
        }
        let from = self.from.resolve(grid)?;
        let to = self.to.resolve(grid)?;
        if from == to {
            return Err(TaskError::SamePlace {
                cell: [from.x, from.y],
            });
        }
        if crate::plan::steps_between(grid, from, to).is_none() {
            return Err(TaskError::Unroutable {
                from: [from.x, from.y],
                to: [to.x, to.y],
            });
        }
        match &self.robots {
            RobotChoice::Ids(ids) => {
                if ids.is_empty() {
                    return Err(TaskError::NoRobots);
                }
                let mut seen = BTreeSet::new();
                for &id in ids {
                    if !seen.insert(id) {
                        return Err(TaskError::DuplicateRobot { id });
                    }
                    if !fleet.contains(&id) {
                        return Err(TaskError::UnknownRobot { id });
                    }
                }
            }
            RobotChoice::Count(n) => {
                if *n == 0 {
                    return Err(TaskError::NoRobots);
                }
                if *n > fleet.len() {
                    return Err(TaskError::CountTooLarge {
                        count: *n,
                        fleet: fleet.len(),
                    });
                }
            }
        }
        Ok(ResolvedSpec {
            from,
            to,
            robots: self.robots.clone(),
            topology: self.topology,
            offset_m: self.offset_m,
            return_trip: self.return_trip,
            priority: self.priority,
        })
    }
}

/// Why a task spec is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// The place names a station the map in use does not have.
    #[error("unknown station {name:?}: the map's stations are {known}")]
    UnknownStation {
        /// The name given.
        name: String,
        /// The map's station names, comma-separated.
        known: String,
    },
    /// The cell lies outside the map.
    #[error("cell {cell:?} is outside the {width}x{height} map")]
    CellOutside {
        /// The cell given, `[column, row]`.
        cell: [u32; 2],
        /// Map width in cells.
        width: u32,
        /// Map height in cells.
        height: u32,
    },
    /// The cell is an obstacle.
    #[error("cell {cell:?} is blocked")]
    CellBlocked {
        /// The cell given, `[column, row]`.
        cell: [u32; 2],
    },
    /// Pickup and drop-off are the same cell.
    #[error("pickup and drop-off are the same cell {cell:?}")]
    SamePlace {
        /// The shared cell.
        cell: [u32; 2],
    },
    /// No path on the map joins the pickup and the drop-off.
    #[error("unroutable: no path on the map from {from:?} to {to:?}")]
    Unroutable {
        /// Pickup cell.
        from: [u32; 2],
        /// Drop-off cell.
        to: [u32; 2],
    },
    /// No robots: an empty id list or a count of zero.
    #[error("a task needs at least one robot")]
    NoRobots,
    /// A robot id appears twice.
    #[error("robot {id} is listed twice")]
    DuplicateRobot {
        /// The repeated id.
        id: u32,
    },
    /// A robot id the fleet does not have.
    #[error("unknown robot {id}")]
    UnknownRobot {
        /// The id given.
        id: u32,
    },
    /// A robot the fleet only observes (no serial port): it cannot be driven.
    #[error(
        "robot {id} is only observed (its [[robots]] entry has no serial port): a task cannot drive it"
    )]
    ObservedRobot {
        /// The id given.
        id: u32,
    },
    /// More robots asked for than the fleet can drive.
    #[error("count {count} exceeds the fleet's {fleet} robots that can be driven")]
    CountTooLarge {
        /// The count given.
        count: usize,
        /// Robots in the fleet.
        fleet: usize,
    },
    /// Every route from the pickup to the drop-off crosses so many cells that the robots
    /// outside the task have too few free cells left to wait on
    /// ([`crate::task::clearance::room_aside`]): the task could never run.
    #[error(
        "no room to stand aside: every route from {from:?} to {to:?} crosses the same {unavoidable} cells, \
         which leaves {room} free cells for the {aside} robots outside the task; ask for at least {needed} robots"
    )]
    NoRoomAside {
        /// Pickup cell.
        from: [u32; 2],
        /// Drop-off cell.
        to: [u32; 2],
        /// Cells every route between them crosses.
        unavoidable: usize,
        /// Free cells off those.
        room: usize,
        /// Robots outside the task.
        aside: usize,
        /// The fewest robots the task must take for the others to fit.
        needed: usize,
    },
    /// The offset is not a finite number in the accepted range.
    #[error("offset_m {offset_m} is out of range (must be {MIN_OFFSET_M} to {MAX_OFFSET_M} m)")]
    OffsetOutOfRange {
        /// The offset given.
        offset_m: f64,
    },
}

impl TaskError {
    /// A stable machine-readable code for API error bodies (`{"error": code, ...}`).
    pub fn code(&self) -> &'static str {
        match self {
            TaskError::UnknownStation { .. } => "unknown_station",
            TaskError::CellOutside { .. } => "cell_outside_map",
            TaskError::CellBlocked { .. } => "cell_blocked",
            TaskError::SamePlace { .. } => "same_place",
            TaskError::Unroutable { .. } => "unroutable",
            TaskError::NoRobots => "no_robots",
            TaskError::DuplicateRobot { .. } => "duplicate_robot",
            TaskError::UnknownRobot { .. } => "unknown_robot",
            TaskError::ObservedRobot { .. } => "robot_observed_only",
            TaskError::CountTooLarge { .. } => "count_too_large",
            TaskError::OffsetOutOfRange { .. } => "offset_out_of_range",
            TaskError::NoRoomAside { .. } => "no_room_aside",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        let mut g = Grid::new("t", 6, 4).unwrap();
        g.set_blocked(Cell::new(2, 2), true).unwrap();
        g.set_station("dock-a", Cell::new(0, 0)).unwrap();
        g.set_station("dock-b", Cell::new(5, 3)).unwrap();
        g
    }

    fn fleet() -> BTreeSet<u32> {
        [1, 2, 3, 4].into_iter().collect()
    }

    fn spec(json: &str) -> TaskSpec {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn json_forms_parse_with_defaults() {
        let s = spec(r#"{"from": "dock-a", "to": [4, 1], "robots": 2}"#);
        assert_eq!(s.from, Place::Station("dock-a".into()));
        assert_eq!(s.to, Place::Cell([4, 1]));
        assert_eq!(s.robots, RobotChoice::Count(2));
        assert_eq!(s.topology, Topology::Unidirectional);
        assert_eq!(s.offset_m, DEFAULT_OFFSET_M);
        assert!(!s.return_trip);
        assert_eq!(s.priority, 0);
        let s = spec(
            r#"{"from": [0,0], "to": "dock-b", "robots": [3, 1], "topology": "bidirectional",
                "offset_m": 0.2, "return_trip": true, "priority": 5}"#,
        );
        assert_eq!(s.robots, RobotChoice::Ids(vec![3, 1]));
        assert_eq!(s.topology, Topology::Bidirectional);
        assert!(s.return_trip);
        let back: TaskSpec = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn unknown_fields_are_refused() {
        let r: Result<TaskSpec, _> =
            serde_json::from_str(r#"{"from": [0,0], "to": [1,0], "robots": 1, "offest_m": 1}"#);
        assert!(r.unwrap_err().to_string().contains("offest_m"));
    }

    #[test]
    fn valid_spec_resolves_stations_to_cells() {
        let r = spec(r#"{"from": "dock-a", "to": "dock-b", "robots": [2, 4]}"#)
            .validate(&grid(), &fleet())
            .unwrap();
        assert_eq!(r.from, Cell::new(0, 0));
        assert_eq!(r.to, Cell::new(5, 3));
        assert_eq!(r.robot_count(), 2);
    }

    #[test]
    fn each_bad_input_gets_its_error() {
        let g = grid();
        let f = fleet();
        let check = |json: &str, want: TaskError| {
            assert_eq!(spec(json).validate(&g, &f), Err(want), "{json}");
        };
        check(
            r#"{"from": "nowhere", "to": [1,0], "robots": 1}"#,
            TaskError::UnknownStation {
                name: "nowhere".into(),
                known: "dock-a, dock-b".into(),
            },
        );
        check(
            r#"{"from": [6,0], "to": [1,0], "robots": 1}"#,
            TaskError::CellOutside {
                cell: [6, 0],
                width: 6,
                height: 4,
            },
        );
        check(
            r#"{"from": [0,0], "to": [2,2], "robots": 1}"#,
            TaskError::CellBlocked { cell: [2, 2] },
        );
        check(
            r#"{"from": "dock-a", "to": [0,0], "robots": 1}"#,
            TaskError::SamePlace { cell: [0, 0] },
        );
        check(
            r#"{"from": [0,0], "to": [1,0], "robots": 0}"#,
            TaskError::NoRobots,
        );
        check(
            r#"{"from": [0,0], "to": [1,0], "robots": []}"#,
            TaskError::NoRobots,
        );
        check(
            r#"{"from": [0,0], "to": [1,0], "robots": 5}"#,
            TaskError::CountTooLarge { count: 5, fleet: 4 },
        );
        check(
            r#"{"from": [0,0], "to": [1,0], "robots": [1, 3, 1]}"#,
            TaskError::DuplicateRobot { id: 1 },
        );
        check(
            r#"{"from": [0,0], "to": [1,0], "robots": [1, 9]}"#,
            TaskError::UnknownRobot { id: 9 },
        );
        check(
            r#"{"from": [0,0], "to": [1,0], "robots": 1, "offset_m": 0.05}"#,
            TaskError::OffsetOutOfRange { offset_m: 0.05 },
        );
        check(
            r#"{"from": [0,0], "to": [1,0], "robots": 1, "offset_m": 2.5}"#,
            TaskError::OffsetOutOfRange { offset_m: 2.5 },
        );
    }

    #[test]
    fn non_finite_offset_is_refused() {
        let mut s = spec(r#"{"from": [0,0], "to": [1,0], "robots": 1}"#);
        s.offset_m = f64::NAN;
        let err = s.validate(&grid(), &fleet()).unwrap_err();
        assert_eq!(err.code(), "offset_out_of_range");
        assert!(err.to_string().contains("0.15 to 2 m"), "{err}");
    }
}
