//! Generated warehouse layouts (no hand-typed large maps).
//!
//! A warehouse is a rectangle of shelf blocks (each `block_width` × `block_height` cells,
//! blocked) separated by `aisle`-wide free aisles, surrounded by free margins:
//!
//! ```text
//! width  = 2·margin_x + block_columns·block_width  + (block_columns − 1)·aisle
//! height = 2·margin_y + block_rows·block_height    + (block_rows − 1)·aisle
//! ```
//!
//! [`WarehouseLayout::BENCHMARK`] is the 161 × 63 benchmark warehouse: 10 block columns ×
//! 20 block rows of 10 × 2 shelves, 1-cell aisles, side margins 26 and top/bottom margins 2
//! (2·26 + 10·10 + 9 = 161, 2·2 + 20·2 + 19 = 63).

use crate::map::grid::{Cell, Grid, GridError};
use serde::{Deserialize, Serialize};

/// Parameters of a generated warehouse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WarehouseLayout {
    /// Shelf blocks per row of blocks (across the map).
    pub block_columns: u32,
    /// Rows of shelf blocks (down the map).
    pub block_rows: u32,
    /// Width of one shelf block, cells.
    pub block_width: u32,
    /// Height of one shelf block, cells.
    pub block_height: u32,
    /// Width of the aisles between blocks, cells.
    pub aisle: u32,
    /// Free margin left and right of the blocks, cells.
    pub margin_x: u32,
    /// Free margin above and below the blocks, cells.
    pub margin_y: u32,
}

impl WarehouseLayout {
    /// The 161 × 63 benchmark warehouse (10 × 20 blocks of 10 × 2, margins 26 / 2).
    pub const BENCHMARK: WarehouseLayout = WarehouseLayout {
        block_columns: 10,
        block_rows: 20,
        block_width: 10,
        block_height: 2,
        aisle: 1,
        margin_x: 26,
        margin_y: 2,
    };

    /// A small 36 × 13 warehouse (3 × 4 blocks of 10 × 2, margins 2 / 1) for quick demos.
    pub const SMALL: WarehouseLayout = WarehouseLayout {
        block_columns: 3,
        block_rows: 4,
        block_width: 10,
        block_height: 2,
        aisle: 1,
        margin_x: 2,
        margin_y: 1,
    };

    fn extent(blocks: u32, size: u32, aisle: u32, margin: u32) -> Option<u32> {
        let inner = blocks
            .checked_mul(size)?
            .checked_add(blocks.saturating_sub(1).checked_mul(aisle)?)?;
        margin.checked_mul(2)?.checked_add(inner)
    }

    /// Map width in cells, `None` on overflow.
    pub fn width(&self) -> Option<u32> {
        Self::extent(
            self.block_columns,
            self.block_width,
            self.aisle,
            self.margin_x,
        )
    }

    /// Map height in cells, `None` on overflow.
    pub fn height(&self) -> Option<u32> {
        Self::extent(
            self.block_rows,
            self.block_height,
            self.aisle,
            self.margin_y,
        )
    }
}

impl Default for WarehouseLayout {
    fn default() -> Self {
        Self::BENCHMARK
    }
}

/// Generates a warehouse grid called `name`. Two stations are placed in the middle of the
/// side margins when they exist: `inbound` (left edge) and `outbound` (right edge); margins
/// two or more cells wide get parking stations (`park-N`) along their outer lane.
pub fn warehouse(name: impl Into<String>, layout: &WarehouseLayout) -> Result<Grid, GridError> {
    let (Some(width), Some(height)) = (layout.width(), layout.height()) else {
        return Err(GridError::InvalidSize {
            width: u32::MAX,
            height: u32::MAX,
        });
    };
    let mut grid = Grid::new(name, width, height)?;
    let step_x = layout.block_width + layout.aisle;
    let step_y = layout.block_height + layout.aisle;
    for by in 0..layout.block_rows {
        for bx in 0..layout.block_columns {
            let x0 = layout.margin_x + bx * step_x;
            let y0 = layout.margin_y + by * step_y;
            for y in y0..y0 + layout.block_height {
                for x in x0..x0 + layout.block_width {
                    grid.set_blocked(Cell::new(x, y), true)?;
                }
            }
        }
    }
    if layout.margin_x > 0 {
        grid.set_station("inbound", Cell::new(0, height / 2))?;
        grid.set_station("outbound", Cell::new(width - 1, height / 2))?;
    }
    // Parking: the outer lane of each side margin at least two cells wide, beside the shelf
    // rows (not on a cross aisle), so the inner lane stays free to pass.
    if layout.margin_x >= 2 {
        let shelf_rows: Vec<u32> = (0..layout.block_rows)
            .flat_map(|by| {
                let y0 = layout.margin_y + by * step_y;
                y0..y0 + layout.block_height
            })
            .collect();
        let mut n = 0;
        for x in [0, width - 1] {
            for &y in &shelf_rows {
                n += 1;
                let name = format!("park-{n}");
                grid.set_station(name.clone(), Cell::new(x, y))?;
                grid.set_station_kind(&name, crate::map::StationKind::Parking);
            }
        }
    }
    Ok(grid)
}

/// The generated maps shipped in `maps/`: file stem and grid.
pub fn shipped_warehouses() -> Result<Vec<Grid>, GridError> {
    [WarehouseLayout::BENCHMARK, WarehouseLayout::SMALL]
        .iter()
        .map(|l| {
            let name = format!(
                "warehouse-{}x{}",
                l.width().unwrap_or(0),
                l.height().unwrap_or(0)
            );
            warehouse(name, l)
        })
        .collect()
}

/// `count` random (start, goal) pairs of distinct free cells, reproducible from `seed`
/// (ChaCha8). Empty when the grid has fewer than two free cells.
pub fn random_free_pairs(grid: &Grid, count: usize, seed: u64) -> Vec<(Cell, Cell)> {
    use rand::{Rng, SeedableRng};
    let free: Vec<Cell> = (0..grid.len())
        .map(|i| grid.cell_of_index(i))
        .filter(|&c| grid.is_free(c))
        .collect();
    if free.len() < 2 {
        return Vec::new();
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(count);
    while out.len() < count {
        let a = free[rng.random_range(0..free.len())];
        let b = free[rng.random_range(0..free.len())];
        if a != b {
            out.push((a, b));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::movingai::write_map;
    use crate::map::sidecar::{MapMetadata, load, sidecar_path};
    use std::path::PathBuf;

    #[test]
    fn benchmark_layout_is_161_by_63() {
        let g = warehouse("w", &WarehouseLayout::BENCHMARK).unwrap();
        assert_eq!((g.width(), g.height()), (161, 63));
        assert_eq!(g.blocked_count(), 10 * 20 * 10 * 2);
        // Margins are open, aisles between blocks are free, shelves are blocked.
        assert!((0..63).all(|y| (0..26).all(|x| g.is_free(Cell::new(x, y)))));
        assert!((0..161).all(|x| g.is_free(Cell::new(x, 0)) && g.is_free(Cell::new(x, 62))));
        assert!(g.is_blocked(Cell::new(26, 2)) && g.is_blocked(Cell::new(35, 3)));
        assert!(g.is_free(Cell::new(36, 2)) && g.is_free(Cell::new(26, 4)));
        assert!(g.is_blocked(Cell::new(37, 2)) && g.is_blocked(Cell::new(134, 60)));
        assert!(g.is_free(Cell::new(135, 60)));
    }

    #[test]
    fn random_pairs_are_free_distinct_and_reproducible() {
        let g = warehouse("w", &WarehouseLayout::BENCHMARK).unwrap();
        let a = random_free_pairs(&g, 50, 7);
        assert_eq!(a.len(), 50);
        assert!(
            a.iter()
                .all(|&(s, t)| s != t && g.is_free(s) && g.is_free(t))
        );
        assert_eq!(a, random_free_pairs(&g, 50, 7));
        assert_ne!(a, random_free_pairs(&g, 50, 8));
        assert!(random_free_pairs(&Grid::new("one", 1, 1).unwrap(), 3, 1).is_empty());
    }

    #[test]
    fn small_layout_size() {
        let g = warehouse("s", &WarehouseLayout::SMALL).unwrap();
        assert_eq!((g.width(), g.height()), (36, 13));
        assert_eq!(g.station("outbound"), Some(Cell::new(35, 6)));
    }

    #[test]
    fn overflowing_layout_is_an_error() {
        let l = WarehouseLayout {
            block_columns: u32::MAX,
            ..WarehouseLayout::BENCHMARK
        };
        assert!(warehouse("x", &l).is_err());
    }

    /// The committed `maps/warehouse-*.map` files equal the generator's output. Run with
    /// `CONVOY_REGENERATE_MAPS=1` to rewrite them.
    #[test]
    fn committed_warehouse_files_match_generator() {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../maps");
        for g in shipped_warehouses().unwrap() {
            let path = dir.join(format!("{}.map", g.name()));
            if std::env::var_os("CONVOY_REGENERATE_MAPS").is_some() {
                crate::map::save(&g, &path).unwrap();
            }
            let text = std::fs::read_to_string(&path).unwrap();
            assert_eq!(
                text,
                write_map(&g),
                "{} differs from the generator",
                path.display()
            );
            let meta = std::fs::read_to_string(sidecar_path(&path)).unwrap();
            assert_eq!(MapMetadata::from_toml(&meta).unwrap(), MapMetadata::of(&g));
            assert_eq!(load(&path).unwrap(), g);
        }
    }
}
