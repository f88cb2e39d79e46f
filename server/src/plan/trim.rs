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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::astar::{Connectivity, PlanOptions, astar};
    use crate::plan::reference::{arb_grid, free_cell};
    use proptest::prelude::*;

    fn close(a: &[Point], b: &[Point]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(p, q)| p.distance(*q) < 1e-12)
    }

    #[test]
    fn a_corner_becomes_two_points_straight_points_stay() {
        let p = |x, y| Point::new(x, y);
        let l = [p(0.0, 0.0), p(1.0, 0.0), p(2.0, 0.0), p(2.0, 1.0)];
        let t = trim_corners(&l, 0.25);
        assert!(close(
            &t,
            &[
                p(0.0, 0.0),
                p(1.0, 0.0),
                p(1.75, 0.0),
                p(2.0, 0.25),
                p(2.0, 1.0)
            ]
        ));
        // `des` is clamped to half of the shorter adjacent segment.
        let t = trim_corners(&l, 5.0);
        assert!(close(
            &t,
            &[
                p(0.0, 0.0),
                p(1.0, 0.0),
                p(1.5, 0.0),
                p(2.0, 0.5),
                p(2.0, 1.0)
            ]
        ));
        // No trimming for des = 0, NaN, and short inputs; repeated points dropped.
        assert!(close(&trim_corners(&l, 0.0), &l));
        assert!(close(&trim_corners(&l, f64::NAN), &l));
        assert!(close(
            &trim_corners(&[p(0.0, 0.0), p(0.0, 0.0), p(1.0, 1.0)], 0.3),
            &[p(0.0, 0.0), p(1.0, 1.0)]
        ));
        assert!(trim_corners(&[], 0.3).is_empty());
    }

    #[test]
    fn a_staircase_becomes_a_diagonal() {
        let p = |x, y| Point::new(x, y);
        let stairs = [p(0.0, 0.0), p(1.0, 0.0), p(1.0, 1.0), p(2.0, 1.0)];
        let t = trim_corners(&stairs, 0.5);
        assert!(close(
            &t,
            &[
                p(0.0, 0.0),
                p(0.5, 0.0),
                p(1.0, 0.5),
                p(1.5, 1.0),
                p(2.0, 1.0)
            ]
        ));
    }

    #[test]
    fn waypoints_of_the_worked_example_are_in_metres() {
        let g = crate::map::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../maps/thesis-5x5.map"
        ))
        .unwrap();
        let p = astar(
            &g,
            Cell::new(0, 0),
            Cell::new(4, 4),
            &PlanOptions::default(),
        )
        .unwrap()
        .unwrap();
        let w = waypoints_m(&g, &p.cells, 0.1);
        assert_eq!(w.first(), Some(&g.cell_center_m(Cell::new(0, 0))));
        assert_eq!(w.last(), Some(&g.cell_center_m(Cell::new(4, 4))));
        // The 9-cell route has corners, each replaced by two points, so it gains points.
        assert!(w.len() > p.cells.len());
        assert!((w[0].x - 0.1765).abs() < 1e-9 && (w[0].y - 4.5 * 0.353).abs() < 1e-9);
    }

    /// Turning angle at every interior point, radians.
    fn turns(w: &[Point]) -> Vec<f64> {
        w.windows(3)
            .map(|t| {
                let (a, b) = (
                    (t[1].x - t[0].x, t[1].y - t[0].y),
                    (t[2].x - t[1].x, t[2].y - t[1].y),
                );
                let cos = (a.0 * b.0 + a.1 * b.1) / (a.0.hypot(a.1) * b.0.hypot(b.1));
                cos.clamp(-1.0, 1.0).acos()
            })
            .collect()
    }

    proptest! {
        /// Trimmed routes have no 90° corner (every turn is at most 45°), and every
        /// waypoint and every point along the trimmed polyline lies in a free cell.
        #[test]
        fn trimmed_waypoints_have_no_right_angle_and_stay_free(
            grid in arb_grid(20),
            ps in 0.0f64..1.0,
            pg in 0.0f64..1.0,
            des_cells in 0.01f64..1.5,
            eight in any::<bool>(),
        ) {
            let (Some(s), Some(t)) = (free_cell(&grid, ps), free_cell(&grid, pg)) else {
                return Ok(());
            };
            let conn = if eight { Connectivity::Eight } else { Connectivity::Four };
            let Some(path) = astar(&grid, s, t, &PlanOptions::for_connectivity(conn)).unwrap() else {
                return Ok(());
            };
            let w = waypoints_m(&grid, &path.cells, des_cells * grid.cell_size_m());
            prop_assert_eq!(w.first(), Some(&grid.cell_center_m(s)));
            prop_assert_eq!(w.last(), Some(&grid.cell_center_m(t)));
            for a in turns(&w) {
                prop_assert!(a <= std::f64::consts::FRAC_PI_4 + 1e-6, "turn of {} deg", a.to_degrees());
            }
            for seg in w.windows(2) {
                for k in 0..=8 {
                    let f = k as f64 / 8.0;
                    let q = Point::new(seg[0].x + f * (seg[1].x - seg[0].x), seg[0].y + f * (seg[1].y - seg[0].y));
                    let cell = grid.cell_at_m(q);
                    prop_assert!(cell.is_some_and(|c| grid.is_free(c)), "{q:?} in {cell:?}");
                }
            }
        }
    }
}
