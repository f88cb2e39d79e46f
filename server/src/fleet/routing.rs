//! Route planning for the fleet: A* over the map with every reserved route's cells as
//! obstacles (thesis Algorithm 2), then corner trimming to metric waypoints (Algorithm 3).

use crate::fleet::error::FleetError;
use crate::fleet::model::{ConnectivityParam, HeuristicParam, Place};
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
/// routes. Errors: cells outside the map or blocked (422 `cell_outside_map`, `cell_blocked`,
/// as for a task's places), cells already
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
            // The same codes as a task's places (`task::TaskError`): one code per cause.
            PlanError::StartOutside { .. } | PlanError::GoalOutside { .. } => {
                FleetError::invalid("cell_outside_map", e.to_string())
            }
            PlanError::StartBlocked(_) | PlanError::GoalBlocked(_) => {
                FleetError::invalid("cell_blocked", e.to_string())
            }
            // The reservations were built for a map that has since been replaced.
            PlanError::SizeMismatch { .. } => FleetError::conflict("map_changed", e.to_string()),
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

/// The cell a route request's `start` or `goal` names. A station is looked up on `grid`
/// (422 `unknown_station` listing the map's stations, as for a task); a cell is checked
/// later by the planner.
pub fn place_cell(grid: &Grid, place: &Place) -> Result<Cell, FleetError> {
    match place {
        Place::Cell([x, y]) => Ok(Cell::new(*x, *y)),
        Place::Station(_) => place
            .resolve(grid)
            .map_err(|e| FleetError::invalid(e.code(), e.to_string())),
    }
}

/// A robot standing on the map, as an obstacle to other formations' routes.
#[derive(Debug, Clone, PartialEq)]
pub struct StandingRobot {
    /// Robot id.
    pub id: u32,
    /// The cell its centre is in.
    pub cell: Cell,
    /// Every cell its body (a disc) overlaps.
    pub covers: Vec<Cell>,
}

/// The free cells a disc of `radius` metres centred at `p` overlaps.
pub fn cells_covered(grid: &Grid, p: Point, radius: f64) -> Vec<Cell> {
    let s = grid.cell_size_m();
    let o = grid.origin_m();
    let mut out = Vec::new();
    let lo = |v: f64, o: f64| ((v - radius - o) / s).floor().max(0.0) as u32;
    let hi = |v: f64, o: f64| ((v + radius - o) / s).floor().max(0.0) as u32;
    for gx in lo(p.x, o.x)..=hi(p.x, o.x) {
        for gy in lo(p.y, o.y)..=hi(p.y, o.y) {
            let centre = Point::new(
                o.x + (f64::from(gx) + 0.5) * s,
                o.y + (f64::from(gy) + 0.5) * s,
            );
            let Some(cell) = grid.cell_at_m(centre) else {
                continue;
            };
            let (x0, y0) = (o.x + f64::from(gx) * s, o.y + f64::from(gy) * s);
            let dx = (x0 - p.x).max(0.0).max(p.x - (x0 + s));
            let dy = (y0 - p.y).max(0.0).max(p.y - (y0 + s));
            if dx * dx + dy * dy < radius * radius && grid.is_free(cell) && !out.contains(&cell) {
                out.push(cell);
            }
        }
    }
    out
}

/// Where a robot standing at `me`, too close to another at `other` (closer than `gap_m`),
/// should step to open the gap: the free 4-neighbour of its cell, not in `blocked`, whose
/// centre lies furthest in the direction from `other` to `me` and at least `gap_m` from
/// `other`. `None` when no neighbour is both away and far enough (the other robot should
/// step instead).
pub fn separation_target(
    grid: &Grid,
    me: Point,
    other: Point,
    blocked: &dyn Fn(Cell) -> bool,
    gap_m: f64,
) -> Option<Cell> {
    let here = grid.free_cell_near_m(me)?;
    let (ux, uy) = (me.x - other.x, me.y - other.y);
    let norm = ux.hypot(uy);
    // Centres on top of each other: any direction is away.
    let (ux, uy) = if norm > 1e-9 {
        (ux / norm, uy / norm)
    } else {
        (0.0, 0.0)
    };
    crate::plan::flood::neighbours(grid, here)
        .filter(|&c| !blocked(c))
        .filter_map(|c| {
            let centre = grid.cell_center_m(c);
            let away = (centre.x - me.x) * ux + (centre.y - me.y) * uy;
            let gap = (centre.x - other.x).hypot(centre.y - other.y);
            (away >= 0.0 && gap >= gap_m).then_some((c, away))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(c, _)| c)
}

/// As [`plan_route`], with `robots` as obstacles too (but on `start`, where the formation's
/// leader stands). When only robots are in the way, the error is
/// [`FleetError::RobotsInTheWay`] naming them and carrying the route they block.
pub fn plan_route_around(
    grid: &Grid,
    reserved: &[Vec<Cell>],
    robots: &[StandingRobot],
    start: Cell,
    goal: Cell,
    connectivity: ConnectivityParam,
    heuristic: Option<HeuristicParam>,
) -> Result<PlannedRoute, FleetError> {
    let occupied: Vec<Cell> = robots
        .iter()
        .flat_map(|r| r.covers.iter().copied())
        .filter(|c| *c != start)
        .collect();
    let mut with_robots = reserved.to_vec();
    with_robots.push(occupied);
    let first = plan_route(grid, &with_robots, start, goal, connectivity, heuristic);
    let refused = match first {
        Ok(route) => return Ok(route),
        Err(e @ (FleetError::NoPath { .. } | FleetError::Conflict { .. })) => e,
        Err(e) => return Err(e),
    };
    let Ok(free_path) = plan_route(grid, reserved, start, goal, connectivity, heuristic) else {
        return Err(refused);
    };
    let in_way: Vec<(u32, [u32; 2])> = robots
        .iter()
        .filter(|r| {
            r.covers
                .iter()
                .any(|c| *c != start && free_path.cells.contains(c))
        })
        .map(|r| (r.id, [r.cell.x, r.cell.y]))
        .collect();
    if in_way.is_empty() {
        return Err(refused);
    }
    let names: Vec<String> = in_way
        .iter()
        .map(|(id, [x, y])| format!("robot {id} at ({x},{y})"))
        .collect();
    let verb = if in_way.len() == 1 { "stands" } else { "stand" };
    Err(FleetError::RobotsInTheWay {
        message: format!(
            "{} {verb} on the route from [{}, {}] to [{}, {}]",
            names.join(", "),
            start.x,
            start.y,
            goal.x,
            goal.y
        ),
        robots: in_way,
        path: free_path.cells.iter().map(|c| [c.x, c.y]).collect(),
    })
}

/// The reserved routes in the way from `start` to `goal`: those whose cells the shortest path
/// on the bare map (ignoring every reservation) crosses, by id. Empty when no path exists on
/// the map at all, or when reservations are not what stops it.
pub fn reserved_in_the_way(
    grid: &Grid,
    reserved: &[(u64, Vec<Cell>)],
    start: Cell,
    goal: Cell,
) -> Vec<u64> {
    let Ok(free_path) = plan_route(grid, &[], start, goal, ConnectivityParam::default(), None)
    else {
        return Vec::new();
    };
    reserved
        .iter()
        .filter(|(_, cells)| cells.iter().any(|c| free_path.cells.contains(c)))
        .map(|(id, _)| *id)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env1() -> Grid {
        crate::fleet::maps::embedded_map("env1.map").expect("env1")
    }

    #[test]
    fn a_robot_too_close_steps_to_the_neighbour_away_from_the_other() {
        // A 5x1 corridor of 1 m cells; two robots in cell 2, 0.1 m apart along x.
        let mut g = Grid::new("line", 5, 1).unwrap();
        g.set_cell_size_m(1.0).unwrap();
        let (left, right) = (Point::new(2.45, 0.5), Point::new(2.55, 0.5));
        let free = |_: Cell| false;
        assert_eq!(
            separation_target(&g, right, left, &free, 0.5),
            Some(Cell::new(3, 0))
        );
        assert_eq!(
            separation_target(&g, left, right, &free, 0.5),
            Some(Cell::new(1, 0))
        );
        // Its way out taken: no step (the other robot should move instead).
        let taken = |c: Cell| c == Cell::new(3, 0);
        assert_eq!(separation_target(&g, right, left, &taken, 0.5), None);
        // At the corridor's end there is no neighbour away from the other.
        let (end, near) = (Point::new(4.6, 0.5), Point::new(4.4, 0.5));
        assert_eq!(separation_target(&g, end, near, &free, 0.5), None);
    }

    fn standing(grid: &Grid, id: u32, cell: Cell) -> StandingRobot {
        StandingRobot {
            id,
            cell,
            covers: cells_covered(grid, grid.cell_center_m(cell), 0.095),
        }
    }

    #[test]
    fn the_reserved_routes_in_the_way_are_those_the_free_path_crosses() {
        let g = env1();
        let steps = plan_route(
            &g,
            &[],
            Cell::new(0, 2),
            Cell::new(10, 5),
            Default::default(),
            None,
        )
        .expect("env1 is connected");
        let crossing = steps.cells[steps.cells.len() / 2];
        let reserved = vec![(4, vec![crossing]), (5, vec![Cell::new(0, 0)])];
        let g0 = Cell::new(0, 2);
        let g1 = Cell::new(10, 5);
        assert_eq!(reserved_in_the_way(&g, &reserved, g0, g1), vec![4]);
        assert!(reserved_in_the_way(&g, &[], g0, g1).is_empty());
    }

    #[test]
    fn a_robot_centred_in_a_cell_covers_that_cell_only_and_one_on_a_border_covers_two() {
        let g = env1();
        let c = g.cell_center_m(Cell::new(0, 2));
        assert_eq!(cells_covered(&g, c, 0.095), vec![Cell::new(0, 2)]);
        let border = Point::new(c.x, c.y + g.cell_size_m() / 2.0);
        let mut two = cells_covered(&g, border, 0.095);
        two.sort_by_key(|c| c.y);
        assert_eq!(two, vec![Cell::new(0, 1), Cell::new(0, 2)]);
    }

    #[test]
    fn a_robot_on_the_only_corridor_is_named_and_its_route_returned() {
        let g = env1();
        let robots = [
            standing(&g, 1, Cell::new(0, 3)),
            standing(&g, 4, Cell::new(0, 0)),
        ];
        let err = plan_route_around(
            &g,
            &[],
            &robots,
            Cell::new(0, 2),
            Cell::new(10, 5),
            ConnectivityParam::Four,
            None,
        )
        .expect_err("robot 1 blocks the corridor");
        match err {
            FleetError::RobotsInTheWay {
                robots,
                path,
                message,
            } => {
                assert_eq!(robots, vec![(1, [0, 3])]);
                assert_eq!(path.first(), Some(&[0, 2]));
                assert_eq!(path.last(), Some(&[10, 5]));
                assert_eq!(
                    message,
                    "robot 1 at (0,3) stands on the route from [0, 2] to [10, 5]"
                );
            }
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn the_leader_on_the_start_cell_is_not_an_obstacle() {
        let g = env1();
        let robots = [standing(&g, 2, Cell::new(0, 3))];
        let route = plan_route_around(
            &g,
            &[],
            &robots,
            Cell::new(0, 3),
            Cell::new(10, 5),
            ConnectivityParam::Four,
            None,
        )
        .expect("route from under robot 2");
        assert_eq!(route.cells.first(), Some(&Cell::new(0, 3)));
    }
}
