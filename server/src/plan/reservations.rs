//! Reserved multi-route planning (thesis Algorithm 2).
//!
//! Routes are planned in priority order (call order). Each route is an optimal A* path
//! that treats the map's obstacles *and* every cell reserved by an earlier, still-held
//! route as blocked; its own cells are then reserved. So the first route is optimal and
//! later ones are optimal given the reservations, and no two held routes share a cell.
//! A reserved route belongs to its formation in both directions (delivery and return):
//! [`Route::reversed`] / [`Route::cells_in`] give the return trip without replanning.
//! Releasing a route frees its cells for later requests.

use crate::map::{Cell, Grid};
use crate::plan::astar::{Path, PlanError, PlanOptions, Planner};
use crate::plan::cellset::CellSet;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Identifier of a reserved route (unique within one [`Reservations`] table, never reused).
pub type RouteId = u64;

/// Which way a reserved route is driven.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// From the route's start to its goal (delivery).
    #[default]
    Forward,
    /// From the route's goal back to its start (return).
    Backward,
}

/// A route held in a reservation table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Route {
    /// The route's identifier.
    pub id: RouteId,
    /// Cells from start to goal.
    pub cells: Vec<Cell>,
    /// The path cost (moves of 1 and √2).
    pub cost: f64,
}

/// The name the planning API uses for a route returned by [`Reservations::reserve`].
pub type ReservedRoute = Route;

impl Route {
    /// The same route driven the other way (same id, same cells and cost).
    pub fn reversed(&self) -> Route {
        let mut cells = self.cells.clone();
        cells.reverse();
        Route {
            id: self.id,
            cells,
            cost: self.cost,
        }
    }

    /// The cells in driving order for `direction`.
    pub fn cells_in(&self, direction: Direction) -> Vec<Cell> {
        match direction {
            Direction::Forward => self.cells.clone(),
            Direction::Backward => self.reversed().cells,
        }
    }

    /// First cell (the start when driven forward).
    pub fn start(&self) -> Option<Cell> {
        self.cells.first().copied()
    }

    /// Last cell (the goal when driven forward).
    pub fn goal(&self) -> Option<Cell> {
        self.cells.last().copied()
    }

    /// The route as a plain path.
    pub fn path(&self) -> Path {
        Path {
            cells: self.cells.clone(),
            cost: self.cost,
        }
    }
}

/// The reservation table of one map: which routes hold which cells.
#[derive(Debug, Clone)]
pub struct Reservations {
    reserved: CellSet,
    routes: BTreeMap<RouteId, Route>,
    next_id: RouteId,
    planner: Planner,
}

impl Reservations {
    /// An empty table for `grid`.
    pub fn new(grid: &Grid) -> Self {
        Self {
            reserved: CellSet::for_grid(grid),
            routes: BTreeMap::new(),
            next_id: 1,
            planner: Planner::new(),
        }
    }

    /// Plans and reserves the next route in priority order: an optimal path avoiding
    /// obstacles and all held routes. `Ok(None)` when the reservations (or the map) leave
    /// no path, including when `start` or `goal` is already reserved. Errors as
    /// [`Planner::find`]; a `grid` of another size than the table's is
    /// [`PlanError::SizeMismatch`].
    pub fn reserve(
        &mut self,
        grid: &Grid,
        start: Cell,
        goal: Cell,
        opts: &PlanOptions,
    ) -> Result<Option<Route>, PlanError> {
        let Some(path) = self
            .planner
            .find(grid, start, goal, opts, Some(&self.reserved))?
        else {
            return Ok(None);
        };
        let id = self.next_id;
        self.next_id += 1;
        for &c in &path.cells {
            self.reserved.insert(c);
        }
        let route = Route {
            id,
            cells: path.cells,
            cost: path.cost,
        };
        self.routes.insert(id, route.clone());
        Ok(Some(route))
    }

    /// Algorithm 2 in one call: reserves a route for each `(start, goal)` in priority order.
    pub fn reserve_all(
        &mut self,
        grid: &Grid,
        requests: &[(Cell, Cell)],
        opts: &PlanOptions,
    ) -> Result<Vec<Option<Route>>, PlanError> {
        requests
            .iter()
            .map(|&(s, g)| self.reserve(grid, s, g, opts))
            .collect()
    }

    /// Releases a route, freeing its cells; returns it, or `None` for an unknown id.
    pub fn release(&mut self, id: RouteId) -> Option<Route> {
        let route = self.routes.remove(&id)?;
        for &c in &route.cells {
            self.reserved.remove(c);
        }
        Some(route)
    }

    /// Whether any held route uses `cell`.
    pub fn is_reserved(&self, cell: Cell) -> bool {
        self.reserved.contains(cell)
    }

    /// The held route using `cell`, if any.
    pub fn owner(&self, cell: Cell) -> Option<RouteId> {
        if !self.is_reserved(cell) {
            return None;
        }
        self.routes
            .values()
            .find(|r| r.cells.contains(&cell))
            .map(|r| r.id)
    }

    /// A held route by id.
    pub fn route(&self, id: RouteId) -> Option<&Route> {
        self.routes.get(&id)
    }

    /// The held routes in id (= priority) order.
    pub fn routes(&self) -> impl Iterator<Item = &Route> {
        self.routes.values()
    }

    /// The reserved cells.
    pub fn reserved_cells(&self) -> &CellSet {
        &self.reserved
    }

    /// Number of held routes.
    pub fn len(&self) -> usize {
        self.routes.len()
    }

    /// Whether no route is held.
    pub fn is_empty(&self) -> bool {
        self.routes.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::astar::Connectivity;
    use crate::plan::reference::{arb_grid, assert_valid_path, free_cell, reference_cost};
    use proptest::prelude::*;

    #[test]
    fn second_route_avoids_the_first_and_release_frees_it() {
        // Two parallel corridors (rows 0 and 2) joined at both ends by column 0 and 4.
        let mut g = Grid::new("loop", 5, 3).unwrap();
        for x in 1..4 {
            g.set_blocked(Cell::new(x, 1), true).unwrap();
        }
        let o = PlanOptions::default();
        let mut r = Reservations::new(&g);
        let first = r
            .reserve(&g, Cell::new(1, 0), Cell::new(3, 0), &o)
            .unwrap()
            .unwrap();
        assert_eq!(first.cost, 2.0);
        assert!(r.is_reserved(Cell::new(2, 0)));
        assert_eq!(r.owner(Cell::new(2, 0)), Some(first.id));
        // Crossing the reserved row is impossible; the lower corridor is free.
        let second = r
            .reserve(&g, Cell::new(1, 2), Cell::new(3, 2), &o)
            .unwrap()
            .unwrap();
        assert_ne!(second.id, first.id);
        assert!(second.cells.iter().all(|c| !first.cells.contains(c)));
        // A start on a reserved cell gets no route.
        assert_eq!(
            r.reserve(&g, Cell::new(2, 0), Cell::new(0, 0), &o),
            Ok(None)
        );
        // From the left end to the right end both corridors are held: no route.
        assert_eq!(
            r.reserve(&g, Cell::new(0, 1), Cell::new(4, 1), &o),
            Ok(None)
        );
        assert_eq!(r.release(first.id), Some(first.clone()));
        assert!(!r.is_reserved(Cell::new(2, 0)));
        assert_eq!(r.release(first.id), None);
        let third = r
            .reserve(&g, Cell::new(0, 1), Cell::new(4, 1), &o)
            .unwrap()
            .unwrap();
        assert_eq!(third.cost, 6.0);
        assert_eq!(r.len(), 2);
    }

    #[test]
    fn a_route_is_driven_both_ways() {
        let g = Grid::new("o", 4, 1).unwrap();
        let mut r = Reservations::new(&g);
        let route = r
            .reserve(
                &g,
                Cell::new(0, 0),
                Cell::new(3, 0),
                &PlanOptions::default(),
            )
            .unwrap()
            .unwrap();
        let back = route.reversed();
        assert_eq!(back.start(), Some(Cell::new(3, 0)));
        assert_eq!(back.goal(), Some(Cell::new(0, 0)));
        assert_eq!((back.id, back.cost), (route.id, route.cost));
        assert_eq!(route.cells_in(Direction::Backward), back.cells);
        assert_eq!(route.cells_in(Direction::Forward), route.cells);
        assert_eq!(back.reversed(), route);
    }

    #[test]
    fn grid_of_another_size_is_an_error() {
        let g = Grid::new("a", 4, 4).unwrap();
        let other = Grid::new("b", 5, 4).unwrap();
        let mut r = Reservations::new(&g);
        assert!(matches!(
            r.reserve(
                &other,
                Cell::new(0, 0),
                Cell::new(1, 0),
                &PlanOptions::default()
            ),
            Err(PlanError::SizeMismatch { .. })
        ));
    }

    proptest! {
        /// Routes reserved in priority order never share a cell, each is optimal given the
        /// earlier reservations, and releasing routes frees exactly their cells.
        #[test]
        fn reserved_routes_never_share_a_cell(
            grid in arb_grid(20),
            requests in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0), 1..8),
            eight in any::<bool>(),
        ) {
            let conn = if eight { Connectivity::Eight } else { Connectivity::Four };
            let o = PlanOptions::for_connectivity(conn);
            let mut r = Reservations::new(&grid);
            let mut held: Vec<Route> = Vec::new();
            for (ps, pg) in requests {
                let (Some(s), Some(t)) = (free_cell(&grid, ps), free_cell(&grid, pg)) else {
                    continue;
                };
                let before = r.reserved_cells().clone();
                let want = reference_cost(&grid, Some(&before), s, t, conn);
                match r.reserve(&grid, s, t, &o).unwrap() {
                    Some(route) => {
                        let w = want.expect("reference finds a route too");
                        prop_assert!((route.cost - w).abs() < 1e-9);
                        assert_valid_path(&grid, Some(&before), &route.cells, conn);
                        held.push(route);
                    }
                    None => prop_assert_eq!(want, None),
                }
            }
            for (i, a) in held.iter().enumerate() {
                for b in &held[i + 1..] {
                    prop_assert!(a.cells.iter().all(|c| !b.cells.contains(c)));
                }
            }
            let total: usize = held.iter().map(|h| h.cells.len()).sum();
            prop_assert_eq!(r.reserved_cells().len(), total);
            for h in held.iter().step_by(2) {
                prop_assert!(r.release(h.id).is_some());
                prop_assert!(h.cells.iter().all(|&c| !r.is_reserved(c)));
            }
            for h in held.iter().skip(1).step_by(2) {
                prop_assert!(h.cells.iter().all(|&c| r.owner(c) == Some(h.id)));
            }
        }
    }
}
