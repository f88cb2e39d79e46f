//! The static obstacles of the safety filter: the map's blocked cells and its edge, as the
//! points of them nearest each robot.
//!
//! Every cell outside the map counts as blocked, so the map's edge is a wall like any other.
//! For a robot centre `c` and each wall square within reach, the filter gets the square's
//! point `o` nearest `c` and imposes `g = ‖c − o‖² − r_w² ≥ 0` with
//! `ġ ≥ −γ α(max(g, 0))` ([`super::filter`]), `r_w` the robot's radius plus
//! [`WALL_MARGIN_M`]: a robot may drive along a wall and turn in place beside it, but its
//! centre never closes on a wall nearer than its own radius. The same is imposed on the
//! projected point `p = c + l·u` with radius `r_w + l`, which the filter can meet by
//! steering: a robot that cuts a corner turns along the wall instead of stopping at it.

use crate::map::{Cell, Grid};
use crate::pose::Point;

/// Clearance kept between a robot's body and a wall, metres.
pub const WALL_MARGIN_M: f64 = 0.01;

/// The walls of one map, ready for nearest-point queries.
#[derive(Debug, Clone, PartialEq)]
pub struct Walls {
    grid: Option<Grid>,
}

impl Walls {
    /// No walls at all (open floor).
    pub fn none() -> Self {
        Self { grid: None }
    }

    /// The blocked cells and the edge of `grid`.
    pub fn of(grid: &Grid) -> Self {
        Self {
            grid: Some(grid.clone()),
        }
    }

    /// Whether there are walls to keep away from.
    pub fn is_empty(&self) -> bool {
        self.grid.is_none()
    }

    /// For each wall square (a blocked cell or a cell outside the map) nearer `c` than
    /// `reach` metres, the square's point nearest `c`.
    pub fn nearest_points(&self, c: Point, reach: f64) -> Vec<Point> {
        let Some(grid) = &self.grid else {
            return Vec::new();
        };
        let s = grid.cell_size_m();
        let o = grid.origin_m();
        let (w, h) = (i64::from(grid.width()), i64::from(grid.height()));
        let col = |x: f64| ((x - o.x) / s).floor() as i64;
        // Rows count from the top: world y grows upwards from the map's lower-left corner.
        let row = |y: f64| h - 1 - ((y - o.y) / s).floor() as i64;
        let mut out = Vec::new();
        for gx in col(c.x - reach)..=col(c.x + reach) {
            for gy in row(c.y + reach)..=row(c.y - reach) {
                let inside = (0..w).contains(&gx) && (0..h).contains(&gy);
                if inside && grid.is_free(Cell::new(gx as u32, gy as u32)) {
                    continue;
                }
                let x0 = o.x + gx as f64 * s;
                let y0 = o.y + (h - 1 - gy) as f64 * s;
                let q = Point::new(c.x.clamp(x0, x0 + s), c.y.clamp(y0, y0 + s));
                if q.distance(c) < reach {
                    out.push(q);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env1() -> Grid {
        crate::fleet::maps::embedded_map("env1.map").expect("env1")
    }

    #[test]
    fn a_robot_in_a_corridor_sees_both_side_walls_and_none_beyond_reach() {
        let g = env1();
        // (0,2): column 0 is free down to row 4; column 1 is blocked at rows 0-3; the map's
        // left edge is at x = 0.
        let c = g.cell_center_m(Cell::new(0, 2));
        let pts = Walls::of(&g).nearest_points(c, 0.2);
        let s = g.cell_size_m();
        assert!(
            pts.iter()
                .any(|p| (p.x - 0.0).abs() < 1e-9 && (p.y - c.y).abs() < 1e-9),
            "left edge: {pts:?}"
        );
        assert!(
            pts.iter()
                .any(|p| (p.x - s).abs() < 1e-9 && (p.y - c.y).abs() < 1e-9),
            "column 1: {pts:?}"
        );
        assert!(pts.iter().all(|p| p.distance(c) < 0.2));
        assert!(
            Walls::of(&g).nearest_points(c, 0.1).is_empty(),
            "walls are 0.18 m away"
        );
        assert!(Walls::none().nearest_points(c, 10.0).is_empty());
    }

    #[test]
    fn the_top_edge_of_the_map_is_a_wall() {
        let g = env1();
        let (_, height) = g.size_m();
        let c = Point::new(g.cell_center_m(Cell::new(4, 0)).x, height - 0.05);
        let pts = Walls::of(&g).nearest_points(c, 0.1);
        assert!(pts.iter().any(|p| (p.y - height).abs() < 1e-9), "{pts:?}");
    }
}
