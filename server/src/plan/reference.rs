//! Test-only reference searches (BFS for 4-connected, Dijkstra for 8-connected) and random
//! grid generators for the property tests.

use crate::map::{Cell, Grid};
use crate::plan::astar::Connectivity;
use crate::plan::cellset::CellSet;
use proptest::prelude::*;
use std::collections::{BinaryHeap, VecDeque};

/// Whether `c` can be entered: inside, free, not in `extra`.
fn open(grid: &Grid, extra: Option<&CellSet>, x: i64, y: i64) -> bool {
    if x < 0 || y < 0 {
        return false;
    }
    let c = Cell::new(x as u32, y as u32);
    grid.is_free(c) && !extra.is_some_and(|e| e.contains(c))
}

/// The optimal cost from `start` to `goal` by plain BFS (4) or Dijkstra (8, √2 diagonals,
/// no corner cutting), or `None` when unreachable.
pub fn reference_cost(
    grid: &Grid,
    extra: Option<&CellSet>,
    start: Cell,
    goal: Cell,
    connectivity: Connectivity,
) -> Option<f64> {
    if !open(grid, extra, start.x as i64, start.y as i64)
        || !open(grid, extra, goal.x as i64, goal.y as i64)
    {
        return None;
    }
    match connectivity {
        Connectivity::Four => {
            let mut dist = vec![u32::MAX; grid.len()];
            let mut queue = VecDeque::new();
            dist[grid.index(start)] = 0;
            queue.push_back(start);
            while let Some(c) = queue.pop_front() {
                let d = dist[grid.index(c)];
                if c == goal {
                    return Some(d as f64);
                }
                for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                    let (x, y) = (c.x as i64 + dx, c.y as i64 + dy);
                    if open(grid, extra, x, y) {
                        let n = Cell::new(x as u32, y as u32);
                        let i = grid.index(n);
                        if dist[i] == u32::MAX {
                            dist[i] = d + 1;
                            queue.push_back(n);
                        }
                    }
                }
            }
            None
        }
        Connectivity::Eight => {
            // Costs as (straight, diagonal) move counts compared by value.
            #[derive(PartialEq)]
            struct E(f64, Cell);
            impl Eq for E {}
            impl PartialOrd for E {
                fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
                    Some(self.cmp(o))
                }
            }
            impl Ord for E {
                fn cmp(&self, o: &Self) -> std::cmp::Ordering {
                    o.0.total_cmp(&self.0)
                }
            }
            let mut dist = vec![f64::INFINITY; grid.len()];
            let mut heap = BinaryHeap::new();
            dist[grid.index(start)] = 0.0;
            heap.push(E(0.0, start));
            while let Some(E(d, c)) = heap.pop() {
                if d > dist[grid.index(c)] {
                    continue;
                }
                if c == goal {
                    return Some(d);
                }
                for dx in -1i64..=1 {
                    for dy in -1i64..=1 {
                        if dx == 0 && dy == 0 {
                            continue;
                        }
                        let (x, y) = (c.x as i64 + dx, c.y as i64 + dy);
                        if !open(grid, extra, x, y) {
                            continue;
                        }
                        let diagonal = dx != 0 && dy != 0;
                        if diagonal
                            && !(open(grid, extra, c.x as i64 + dx, c.y as i64)
                                && open(grid, extra, c.x as i64, c.y as i64 + dy))
                        {
                            continue;
                        }
                        let n = Cell::new(x as u32, y as u32);
                        let nd = d + if diagonal {
                            std::f64::consts::SQRT_2
                        } else {
                            1.0
                        };
                        let i = grid.index(n);
                        if nd < dist[i] {
                            dist[i] = nd;
                            heap.push(E(nd, n));
                        }
                    }
                }
            }
            None
        }
    }
}

/// A random grid up to `max` × `max` with obstacle density up to 45 %.
pub fn arb_grid(max: u32) -> impl Strategy<Value = Grid> {
    (1..=max, 1..=max).prop_flat_map(|(w, h)| {
        (
            Just((w, h)),
            0.0f64..0.45,
            proptest::collection::vec(0.0f64..1.0, (w * h) as usize),
        )
            .prop_map(|((w, h), density, draws)| {
                let mut g = Grid::new("random", w, h).expect("positive size");
                for (i, d) in draws.iter().enumerate() {
                    if *d < density {
                        let c = g.cell_of_index(i);
                        g.set_blocked(c, true).expect("inside");
                    }
                }
                g
            })
    })
}

/// The free cell nearest (in index order, wrapping) to the `pick`-th fraction of the grid.
pub fn free_cell(grid: &Grid, pick: f64) -> Option<Cell> {
    let n = grid.len();
    let first = ((pick * n as f64) as usize).min(n - 1);
    (0..n)
        .map(|k| (first + k) % n)
        .map(|i| grid.cell_of_index(i))
        .find(|&c| grid.is_free(c))
}

/// Checks that `cells` is a valid move sequence on `grid` (free cells, unit or
/// non-corner-cutting diagonal steps).
pub fn assert_valid_path(grid: &Grid, extra: Option<&CellSet>, cells: &[Cell], conn: Connectivity) {
    for &c in cells {
        assert!(
            open(grid, extra, c.x as i64, c.y as i64),
            "path enters {c:?}"
        );
    }
    for w in cells.windows(2) {
        let dx = w[1].x as i64 - w[0].x as i64;
        let dy = w[1].y as i64 - w[0].y as i64;
        assert!(
            dx.abs() <= 1 && dy.abs() <= 1 && (dx, dy) != (0, 0),
            "bad step {w:?}"
        );
        if dx != 0 && dy != 0 {
            assert_eq!(conn, Connectivity::Eight, "diagonal on a 4-connected grid");
            assert!(open(grid, extra, w[0].x as i64 + dx, w[0].y as i64));
            assert!(open(grid, extra, w[0].x as i64, w[0].y as i64 + dy));
        }
    }
}
