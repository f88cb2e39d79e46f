//! Grid-bucketed neighbour search: every pair of points closer than a radius.
//!
//! Points are bucketed into square cells of side `radius` (sorted by cell, O(n log n));
//! each cell is compared with itself and four of its eight neighbours (the other four see it
//! from their side), so each candidate pair is examined exactly once. The cost is
//! O(n log n + candidate pairs) instead of the O(n²) all-pairs scan.

use crate::pose::Point;

/// Two points (by index into the input slice, `i < j`) closer than the search radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourPair {
    /// Index of the first point.
    pub i: usize,
    /// Index of the second point, `j > i`.
    pub j: usize,
    /// Euclidean distance between them, in metres.
    pub distance_m: f64,
}

/// Every pair of `points` at distance strictly below `radius`, sorted by `(i, j)`.
///
/// Points that are not finite, and a radius that is not finite and positive, yield no
/// pairs (callers validate poses first; this function never panics).
pub fn pairs_within(points: &[Point], radius: f64) -> Vec<NeighbourPair> {
    let mut pairs = Vec::new();
    if !(radius.is_finite() && radius > 0.0) {
        return pairs;
    }
    // (cell x, cell y, index), sorted so that each cell is one contiguous run.
    let mut cells: Vec<(i64, i64, usize)> = points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.x.is_finite() && p.y.is_finite())
        .map(|(k, p)| {
            (
                (p.x / radius).floor() as i64,
                (p.y / radius).floor() as i64,
                k,
            )
        })
        .collect();
    cells.sort_unstable();
    // Runs of equal cells: (cell x, cell y, start, end) into `cells`, in cell order.
    let mut runs: Vec<(i64, i64, usize, usize)> = Vec::new();
    for (k, &(cx, cy, _)) in cells.iter().enumerate() {
        match runs.last_mut() {
            Some(run) if (run.0, run.1) == (cx, cy) => run.3 = k + 1,
            _ => runs.push((cx, cy, k, k + 1)),
        }
    }

    let cross =
        |pairs: &mut Vec<NeighbourPair>, own: &[(i64, i64, usize)], other: &[(i64, i64, usize)]| {
            for &(_, _, a) in own {
                for &(_, _, b) in other {
                    push_if_near(pairs, points, radius, a, b);
                }
            }
        };

    // Each cell meets itself, the cell above it, and the three cells of the next column;
    // the other four neighbours meet it from their side. Cells (cx+1, cy−1..=cy+1) are
    // contiguous in cell order and their start only moves forward, so one cursor serves.
    let mut cursor = 0;
    for (r, &(cx, cy, start, end)) in runs.iter().enumerate() {
        let own = &cells[start..end];
        for (n, &(_, _, a)) in own.iter().enumerate() {
            for &(_, _, b) in &own[n + 1..] {
                push_if_near(&mut pairs, points, radius, a, b);
            }
        }
        if let (Some(up), Some(&(ux, uy, us, ue))) = (cy.checked_add(1), runs.get(r + 1))
            && (ux, uy) == (cx, up)
        {
            cross(&mut pairs, own, &cells[us..ue]);
        }
        let Some(nx) = cx.checked_add(1) else {
            continue;
        };
        let (low, high) = ((nx, cy.saturating_sub(1)), (nx, cy.saturating_add(1)));
        while cursor < runs.len() && (runs[cursor].0, runs[cursor].1) < low {
            cursor += 1;
        }
        let mut q = cursor;
        while q < runs.len() && (runs[q].0, runs[q].1) <= high {
            cross(&mut pairs, own, &cells[runs[q].2..runs[q].3]);
            q += 1;
        }
    }
    pairs.sort_unstable_by_key(|p| (p.i, p.j));
    pairs
}

/// Records points `a` and `b` (indices) as a pair if closer than `radius`.
fn push_if_near(pairs: &mut Vec<NeighbourPair>, points: &[Point], radius: f64, a: usize, b: usize) {
    let (dx, dy) = (points[a].x - points[b].x, points[a].y - points[b].y);
    let d2 = dx * dx + dy * dy;
    let d = d2.sqrt();
    if d < radius {
        pairs.push(NeighbourPair {
            i: a.min(b),
            j: a.max(b),
            distance_m: d,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute_force(points: &[Point], radius: f64) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for i in 0..points.len() {
            for j in i + 1..points.len() {
                if points[i].distance(points[j]) < radius {
                    out.push((i, j));
                }
            }
        }
        out
    }

    #[test]
    fn grid_search_matches_brute_force_on_random_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for &radius in &[0.05, 0.19, 0.6, 3.0] {
            let points: Vec<Point> = (0..400)
                .map(|_| Point::new(rng.random_range(-3.0..5.0), rng.random_range(-2.0..4.0)))
                .collect();
            let got: Vec<(usize, usize)> = pairs_within(&points, radius)
                .iter()
                .map(|p| (p.i, p.j))
                .collect();
            assert_eq!(got, brute_force(&points, radius), "radius {radius}");
        }
    }

    #[test]
    fn distance_is_reported_and_boundary_is_excluded() {
        let points = [
            Point::new(0.0, 0.0),
            Point::new(0.3, 0.4),
            Point::new(1.0, 0.0),
        ];
        let pairs = pairs_within(&points, 0.5 + 1e-12);
        assert_eq!(pairs.len(), 1);
        assert_eq!((pairs[0].i, pairs[0].j), (0, 1));
        assert!((pairs[0].distance_m - 0.5).abs() < 1e-12);
        assert!(pairs_within(&points, 0.5 - 1e-12).is_empty());
    }

    #[test]
    fn bad_radius_and_non_finite_points_give_no_pairs_and_no_panic() {
        let points = [
            Point::new(0.0, 0.0),
            Point::new(0.0, 0.0),
            Point::new(f64::NAN, 0.0),
            Point::new(f64::MAX, f64::MIN),
            Point::new(f64::MAX, f64::MIN),
        ];
        assert!(pairs_within(&points, 0.0).is_empty());
        assert!(pairs_within(&points, f64::NAN).is_empty());
        let pairs = pairs_within(&points, 1.0);
        let got: Vec<(usize, usize)> = pairs.iter().map(|p| (p.i, p.j)).collect();
        assert_eq!(got, vec![(0, 1), (3, 4)]);
    }
}
