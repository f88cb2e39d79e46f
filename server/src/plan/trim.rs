//! Corner trimming (thesis §3.3, Algorithm 3).
//!
//! A* routes on a 4-connected grid turn by 90°, which a unicycle cannot follow. Every
//! corner point (where the direction of segment `(i−1, i)` differs from `(i, i+1)`) is
//! replaced by two points at distance `d` before and after it along the two segments;
//! points on straight stretches are kept. `d = min(des, ½|segment in|, ½|segment out|)`, so
//! the new points never overshoot a neighbouring point; on cell-centre paths they stay in
//! the corner cell (or on its edge with the neighbouring path cell), so trimmed waypoints
//! stay in free cells. Where two corners are one cell apart the shared point is emitted
//! once, which turns a staircase into a straight diagonal. A 90° corner becomes two 45°
//! turns.

use crate::map::{Cell, Grid};
use crate::pose::Point;

/// The default trimming distance `des` in metres (the thesis leaves it as a tunable
/// constant; 0.1 m is a bit over half of the 0.1765 m half-cell clamp).
pub const DEFAULT_TRIM_M: f64 = 0.1;

/// Points closer than this (metres) are one point.
const SAME_POINT_M: f64 = 1e-9;

/// Trimming distances below this (metres) are treated as no trimming.
const MIN_TRIM_M: f64 = 1e-6;

fn push_distinct(out: &mut Vec<Point>, p: Point) {
    if out.last().is_none_or(|q| q.distance(p) > SAME_POINT_M) {
        out.push(p);
    }
}

/// Algorithm 3: replaces every corner of the polyline `points` by two points at distance
/// `des` (clamped to half of each adjacent segment) before and after it. Repeated points
/// are dropped first. A non-finite or tiny (< 1 µm) `des` trims nothing.
pub fn trim_corners(points: &[Point], des: f64) -> Vec<Point> {
    let mut pts = Vec::with_capacity(points.len());
    for &p in points {
        push_distinct(&mut pts, p);
    }
    if pts.len() < 3 || !(des.is_finite() && des >= MIN_TRIM_M) {
        return pts;
    }
    let mut out = Vec::with_capacity(pts.len() * 2);
    out.push(pts[0]);
    for i in 1..pts.len() - 1 {
        let (a, b, c) = (pts[i - 1], pts[i], pts[i + 1]);
        let (len_in, len_out) = (a.distance(b), b.distance(c));
        let u_in = Point::new((b.x - a.x) / len_in, (b.y - a.y) / len_in);
        let u_out = Point::new((c.x - b.x) / len_out, (c.y - b.y) / len_out);
        let straight = u_in.x * u_out.x + u_in.y * u_out.y > 1.0 - 1e-12;
        if straight {
            push_distinct(&mut out, b);
        } else {
            let d = des.min(len_in / 2.0).min(len_out / 2.0);
            push_distinct(&mut out, Point::new(b.x - d * u_in.x, b.y - d * u_in.y));
            push_distinct(&mut out, Point::new(b.x + d * u_out.x, b.y + d * u_out.y));
        }
    }
    push_distinct(&mut out, pts[pts.len() - 1]);
    out
}

/// The route's waypoints in metres: cell centres ([`Grid::cell_center_m`]) trimmed with
/// [`trim_corners`].
pub fn waypoints_m(grid: &Grid, cells: &[Cell], des: f64) -> Vec<Point> {
    let centres: Vec<Point> = cells.iter().map(|&c| grid.cell_center_m(c)).collect();
    trim_corners(&centres, des)
}
