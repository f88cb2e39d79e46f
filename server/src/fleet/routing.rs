//! Route planning for the fleet: A* over the map with every reserved route's cells as
//! obstacles (thesis Algorithm 2), then corner trimming to metric waypoints (Algorithm 3).

use crate::fleet::error::FleetError;
use crate::fleet::model::{ConnectivityParam, HeuristicParam};
use crate::map::{Cell, Grid};
use crate::plan::{self, CellSet, Connectivity, Heuristic, PlanError, PlanOptions, Planner};
use crate::pose::Point;

/// A planned route before it is stored.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedRoute {
    /// Cells from start to goal.
    pub cells: Vec<Cell>,
    /// Path cost.
    pub cost: f64,
    /// Corner-trimmed waypoints, metres.
    pub waypoints: Vec<Point>,
}

/// Plans from `start` to `goal` avoiding the map's obstacles and the cells of `reserved`
/// routes. Errors: cells outside the map or blocked (422 `invalid_cell`), cells already
/// reserved (409 `cell_reserved`), no path (422 `no_path`), an inadmissible heuristic.
pub fn plan_route(
    grid: &Grid,
    reserved: &[Vec<Cell>],
    start: Cell,
    goal: Cell,
    connectivity: ConnectivityParam,
    heuristic: Option<HeuristicParam>,
) -> Result<PlannedRoute, FleetError> {
    let connectivity = match connectivity {
        ConnectivityParam::Four => Connectivity::Four,
        ConnectivityParam::Eight => Connectivity::Eight,
    };
    let mut opts = PlanOptions::for_connectivity(connectivity);
    if let Some(h) = heuristic {
        opts.heuristic = match h {
            HeuristicParam::Manhattan => Heuristic::Manhattan,
            HeuristicParam::Euclidean => Heuristic::Euclidean,
            HeuristicParam::Octile => Heuristic::Octile,
        };
    }
    let mut blocked = CellSet::for_grid(grid);
    for cells in reserved {
        for c in cells {
            blocked.insert(*c);
        }
    }
    for (what, cell) in [("start", start), ("goal", goal)] {
        if grid.contains(cell) && blocked.contains(cell) {
            return Err(FleetError::conflict(
                "cell_reserved",
                format!(
                    "{what} cell [{}, {}] is reserved by another route",
                    cell.x, cell.y
                ),
            ));
        }
    }
    let path = Planner::new()
        .find(grid, start, goal, &opts, Some(&blocked))
        .map_err(|e| match e {
            PlanError::InadmissibleHeuristic { .. } => {
                FleetError::invalid("invalid_heuristic", e.to_string())
            }
            other => FleetError::invalid("invalid_cell", other.to_string()),
        })?
        .ok_or(FleetError::NoPath {
            start: [start.x, start.y],
            goal: [goal.x, goal.y],
        })?;
    let waypoints = plan::waypoints_m(grid, &path.cells, plan::DEFAULT_TRIM_M);
    Ok(PlannedRoute {
        cells: path.cells,
        cost: path.cost,
        waypoints,
    })
}
