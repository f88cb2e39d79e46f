//! The warehouse grid: cells free or blocked, cell size, world origin and named stations.
//!
//! Cells are addressed as MovingAI does: `x` = column, `y` = row, origin at the top-left
//! cell. The world frame (see [`crate::pose`]) has its origin at the map's lower-left corner
//! (plus [`Grid::origin_m`]) with `y` up, so row 0 is the top (largest `y`) of the map.
//! All cell ↔ metre conversions live here.

use crate::pose::Point;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The thesis's grid node side, in metres (§4.2: 35.3 cm).
pub const DEFAULT_CELL_SIZE_M: f64 = 0.353;

/// A grid cell: `x` = column, `y` = row (row 0 at the top of the map).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Column, 0 at the left.
    pub x: u32,
    /// Row, 0 at the top.
    pub y: u32,
}

impl Cell {
    /// The cell at column `x`, row `y`.
    pub const fn new(x: u32, y: u32) -> Self {
        Self { x, y }
    }
}

/// Errors building or addressing a grid.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GridError {
    /// Width or height is zero or the cell count does not fit in memory.
    #[error("grid size {width}x{height} is invalid (both must be at least 1)")]
    InvalidSize {
        /// Requested width in cells.
        width: u32,
        /// Requested height in cells.
        height: u32,
    },
    /// The cell size is not a positive finite number of metres.
    #[error("cell size {0} m is invalid (must be a positive finite number)")]
    InvalidCellSize(f64),
    /// A cell lies outside the grid.
    #[error("cell ({x}, {y}) is outside the {width}x{height} map")]
    OutOfBounds {
        /// Column asked for.
        x: i64,
        /// Row asked for.
        y: i64,
        /// Map width.
        width: u32,
        /// Map height.
        height: u32,
    },
}

/// A rectangular occupancy grid with its metric placement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    name: String,
    width: u32,
    height: u32,
    /// Row-major, `blocked[y * width + x]`.
    blocked: Vec<bool>,
    cell_size_m: f64,
    origin_m: Point,
    stations: BTreeMap<String, Cell>,
    /// Kinds of the stations that have one (absent = [`StationKind::Other`]).
    #[serde(default)]
    station_kinds: BTreeMap<String, StationKind>,
}

/// What a station is for; the sidecar's `kind` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StationKind {
    /// Where idle robots wait, off the corridors.
    Parking,
    /// Where loads are picked up.
    Pickup,
    /// Where loads are dropped off.
    Dropoff,
    /// Anything else (the default).
    #[default]
    Other,
}

impl Grid {
    /// An all-free grid of `width` × `height` cells with the default cell size and origin.
    pub fn new(name: impl Into<String>, width: u32, height: u32) -> Result<Self, GridError> {
        if width == 0 || height == 0 || (width as u64) * (height as u64) > (1u64 << 32) {
            return Err(GridError::InvalidSize { width, height });
        }
        Ok(Self {
            name: name.into(),
            width,
            height,
            blocked: vec![false; width as usize * height as usize],
            cell_size_m: DEFAULT_CELL_SIZE_M,
            origin_m: Point::default(),
            stations: BTreeMap::new(),
            station_kinds: BTreeMap::new(),
        })
    }

    /// The map's name (the MovingAI `type` line or the file stem).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Renames the map.
    pub fn set_name(&mut self, name: impl Into<String>) {
        self.name = name.into();
    }

    /// Width in cells (columns).
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in cells (rows).
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Side of one cell, in metres.
    pub fn cell_size_m(&self) -> f64 {
        self.cell_size_m
    }

    /// Sets the side of one cell, in metres.
    pub fn set_cell_size_m(&mut self, size: f64) -> Result<(), GridError> {
        if !(size.is_finite() && size > 0.0) {
            return Err(GridError::InvalidCellSize(size));
        }
        self.cell_size_m = size;
        Ok(())
    }

    /// World position of the map's lower-left corner, in metres.
    pub fn origin_m(&self) -> Point {
        self.origin_m
    }

    /// Sets the world position of the map's lower-left corner.
    pub fn set_origin_m(&mut self, origin: Point) {
        self.origin_m = origin;
    }

    /// Named stations (pickup / drop-off cells).
    pub fn stations(&self) -> &BTreeMap<String, Cell> {
        &self.stations
    }

    /// Adds or replaces a named station.
    pub fn set_station(&mut self, name: impl Into<String>, cell: Cell) -> Result<(), GridError> {
        self.check(cell)?;
        self.stations.insert(name.into(), cell);
        Ok(())
    }

    /// The cell of a named station.
    pub fn station(&self, name: &str) -> Option<Cell> {
        self.stations.get(name).copied()
    }

    /// Sets the kind of an existing station (unknown names are ignored).
    pub fn set_station_kind(&mut self, name: &str, kind: StationKind) {
        if self.stations.contains_key(name) {
            if kind == StationKind::Other {
                self.station_kinds.remove(name);
            } else {
                self.station_kinds.insert(name.to_string(), kind);
            }
        }
    }

    /// The kind of a named station ([`StationKind::Other`] when it has none or is unknown).
    pub fn station_kind(&self, name: &str) -> StationKind {
        self.station_kinds.get(name).copied().unwrap_or_default()
    }

    /// The free cell a robot at `p` stands in: the cell containing `p` when it is free, else
    /// the free cell around it whose centre is nearest `p` (a robot whose centre strayed over
    /// a wall still belongs to the corridor beside it); `None` off the map or walled in.
    pub fn free_cell_near_m(&self, p: Point) -> Option<Cell> {
        let c = self.cell_at_m(p)?;
        if self.is_free(c) {
            return Some(c);
        }
        let (x, y) = (i64::from(c.x), i64::from(c.y));
        (-1..=1i64)
            .flat_map(|dx| (-1..=1i64).map(move |dy| (x + dx, y + dy)))
            .filter_map(|(nx, ny)| {
                Some(Cell::new(u32::try_from(nx).ok()?, u32::try_from(ny).ok()?))
            })
            .filter(|n| self.is_free(*n))
            .min_by(|a, b| {
                let da = self.cell_center_m(*a).distance(p);
                let db = self.cell_center_m(*b).distance(p);
                da.total_cmp(&db)
            })
    }

    /// The cells of the parking stations that are free, in name order.
    pub fn parking_cells(&self) -> Vec<Cell> {
        self.stations
            .iter()
            .filter(|(name, cell)| {
                self.station_kind(name) == StationKind::Parking && self.is_free(**cell)
            })
            .map(|(_, cell)| *cell)
            .collect()
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.blocked.len()
    }

    /// Always false: a grid has at least one cell.
    pub fn is_empty(&self) -> bool {
        self.blocked.is_empty()
    }

    /// Whether `cell` lies inside the map.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.x < self.width && cell.y < self.height
    }

    /// `Ok(())` when `cell` lies inside the map, else [`GridError::OutOfBounds`].
    pub fn check(&self, cell: Cell) -> Result<(), GridError> {
        if self.contains(cell) {
            Ok(())
        } else {
            Err(GridError::OutOfBounds {
                x: cell.x as i64,
                y: cell.y as i64,
                width: self.width,
                height: self.height,
            })
        }
    }

    /// Row-major index of a cell inside the map.
    pub fn index(&self, cell: Cell) -> usize {
        cell.y as usize * self.width as usize + cell.x as usize
    }

    /// The cell at a row-major index.
    pub fn cell_of_index(&self, index: usize) -> Cell {
        Cell::new(
            (index % self.width as usize) as u32,
            (index / self.width as usize) as u32,
        )
    }

    /// Whether `cell` is blocked; cells outside the map count as blocked.
    pub fn is_blocked(&self, cell: Cell) -> bool {
        !self.contains(cell) || self.blocked[self.index(cell)]
    }

    /// Whether `cell` is inside the map and free.
    pub fn is_free(&self, cell: Cell) -> bool {
        !self.is_blocked(cell)
    }

    /// Marks a cell blocked or free.
    pub fn set_blocked(&mut self, cell: Cell, blocked: bool) -> Result<(), GridError> {
        self.check(cell)?;
        let i = self.index(cell);
        self.blocked[i] = blocked;
        Ok(())
    }

    /// The row-major occupancy, `true` = blocked.
    pub fn blocked_cells(&self) -> &[bool] {
        &self.blocked
    }

    /// Number of blocked cells.
    pub fn blocked_count(&self) -> usize {
        self.blocked.iter().filter(|b| **b).count()
    }

    /// World position of a cell's centre, in metres.
    pub fn cell_center_m(&self, cell: Cell) -> Point {
        let s = self.cell_size_m;
        Point::new(
            self.origin_m.x + (cell.x as f64 + 0.5) * s,
            self.origin_m.y + (self.height as f64 - cell.y as f64 - 0.5) * s,
        )
    }

    /// The cell containing a world point, or `None` outside the map.
    pub fn cell_at_m(&self, p: Point) -> Option<Cell> {
        let s = self.cell_size_m;
        let cx = ((p.x - self.origin_m.x) / s).floor();
        let ry = self.height as f64 - ((p.y - self.origin_m.y) / s).floor() - 1.0;
        if !(cx.is_finite() && ry.is_finite()) || cx < 0.0 || ry < 0.0 {
            return None;
        }
        let cell = Cell::new(cx as u32, ry as u32);
        self.contains(cell).then_some(cell)
    }

    /// Width and height of the map in metres.
    pub fn size_m(&self) -> (f64, f64) {
        (
            self.width as f64 * self.cell_size_m,
            self.height as f64 * self.cell_size_m,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_centres_round_trip() {
        let mut g = Grid::new("t", 7, 4).unwrap();
        g.set_origin_m(Point::new(1.0, -2.0));
        for y in 0..4 {
            for x in 0..7 {
                let c = Cell::new(x, y);
                assert_eq!(g.cell_at_m(g.cell_center_m(c)), Some(c));
            }
        }
        // Row 0 is the top of the map: largest y.
        assert!(g.cell_center_m(Cell::new(0, 0)).y > g.cell_center_m(Cell::new(0, 3)).y);
        assert_eq!(g.cell_at_m(Point::new(0.9, 0.0)), None);
    }

    #[test]
    fn bad_sizes_are_errors() {
        assert!(Grid::new("t", 0, 3).is_err());
        let mut g = Grid::new("t", 2, 2).unwrap();
        assert!(g.set_cell_size_m(0.0).is_err());
        assert!(g.set_blocked(Cell::new(2, 0), true).is_err());
    }
}
