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
