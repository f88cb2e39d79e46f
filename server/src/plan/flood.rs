//! Breadth-first floods over the grid's free cells (4-connected, unit steps): path distances
//! to a target, and the nearest cell that satisfies a condition. The fleet uses them to order
//! a formation's members along the way to a target and to pick where a robot that stands in
//! another formation's way should go.

use crate::map::{Cell, Grid};
use std::collections::VecDeque;

/// The free 4-neighbours of `c` on `grid`.
pub fn neighbours(grid: &Grid, c: Cell) -> impl Iterator<Item = Cell> + '_ {
    let (x, y) = (i64::from(c.x), i64::from(c.y));
    [(1, 0), (-1, 0), (0, 1), (0, -1)]
        .into_iter()
        .filter_map(move |(dx, dy)| {
            let (nx, ny) = (x + dx, y + dy);
            let cell = Cell::new(u32::try_from(nx).ok()?, u32::try_from(ny).ok()?);
            grid.is_free(cell).then_some(cell)
        })
}

/// Steps from `from` to `to` over free cells (4-connected); `None` when `to` cannot be
/// reached from `from` (or either is blocked).
pub fn steps_between(grid: &Grid, from: Cell, to: Cell) -> Option<u32> {
    distances_to(grid, to)
        .get(grid.index(from))
        .copied()
        .flatten()
}

/// Steps from every free cell to `target` over free cells (4-connected), indexed by
/// [`Grid::index`]; `None` where `target` cannot be reached (or is blocked).
pub fn distances_to(grid: &Grid, target: Cell) -> Vec<Option<u32>> {
    let mut dist = vec![None; grid.len()];
    if grid.is_blocked(target) {
        return dist;
    }
    dist[grid.index(target)] = Some(0);
    let mut queue = VecDeque::from([target]);
    while let Some(c) = queue.pop_front() {
        let d = dist[grid.index(c)].unwrap_or(0);
        for n in neighbours(grid, c) {
            let slot = &mut dist[grid.index(n)];
            if slot.is_none() {
                *slot = Some(d + 1);
                queue.push_back(n);
            }
        }
    }
    dist
}

/// The cell nearest `from` (fewest steps through cells where `passable` holds) for which
/// `acceptable` holds, with its step count; `from` itself counts when acceptable. Ties go to
/// the cell found first (neighbour order +x, −x, +y, −y).
pub fn nearest_where(
    grid: &Grid,
    from: Cell,
    passable: impl Fn(Cell) -> bool,
    acceptable: impl Fn(Cell) -> bool,
) -> Option<(Cell, u32)> {
    if grid.is_blocked(from) {
        return None;
    }
    let mut seen = vec![false; grid.len()];
    seen[grid.index(from)] = true;
    let mut queue = VecDeque::from([(from, 0u32)]);
    while let Some((c, d)) = queue.pop_front() {
        if acceptable(c) {
            return Some((c, d));
        }
        for n in neighbours(grid, c) {
            let i = grid.index(n);
            if !seen[i] && passable(n) {
                seen[i] = true;
                queue.push_back((n, d + 1));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::movingai::parse_map;

    fn corridor() -> Grid {
        // A bent corridor: (0,0)..(3,0), then down column 3.
        parse_map(
            "type octile\nheight 3\nwidth 4\nmap\n....\n@@@.\n@@@.\n",
            "corridor",
        )
        .expect("map")
    }

    #[test]
    fn distances_follow_the_corridor_not_the_straight_line() {
        let g = corridor();
        let d = distances_to(&g, Cell::new(3, 2));
        assert_eq!(d[g.index(Cell::new(3, 2))], Some(0));
        assert_eq!(d[g.index(Cell::new(3, 0))], Some(2));
        assert_eq!(d[g.index(Cell::new(0, 0))], Some(5));
        assert_eq!(d[g.index(Cell::new(0, 1))], None, "blocked cell");
    }

    #[test]
    fn the_nearest_acceptable_cell_is_found_through_passable_cells_only() {
        let g = corridor();
        let found = nearest_where(&g, Cell::new(1, 0), |_| true, |c| c.y == 2);
        assert_eq!(found, Some((Cell::new(3, 2), 4)));
        let walled = nearest_where(&g, Cell::new(1, 0), |c| c != Cell::new(2, 0), |c| c.y == 2);
        assert_eq!(walled, None, "the only way is not passable");
        let here = nearest_where(&g, Cell::new(1, 0), |_| true, |_| true);
        assert_eq!(here, Some((Cell::new(1, 0), 0)));
    }
}
