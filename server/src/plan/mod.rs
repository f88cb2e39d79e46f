//! Route planning: A* on 4- and 8-connected grids, reserved multi-route planning
//! (Algorithm 2) and corner trimming (Algorithm 3).
//!
//! Pure: no I/O, no async. The search keeps flat per-cell buffers that are reused across
//! queries ([`Planner`]); [`astar`] is the one-shot convenience.

pub mod astar;
pub mod cellset;
pub mod flood;
pub mod reservations;
pub mod trim;

pub use astar::{Connectivity, Heuristic, Path, PlanError, PlanOptions, Planner, astar};
pub use cellset::CellSet;
pub use flood::{distances_to, nearest_where, steps_between};
pub use reservations::{Direction, Reservations, ReservedRoute, Route, RouteId};
pub use trim::{DEFAULT_TRIM_M, trim_corners, waypoints_m};

#[cfg(test)]
mod reference;
