//! Assembly: a formation's members gather near the pickup, one at a time, before they drive
//! as a formation (the "every task ends" issue, item 2: "where the robots are not lined up
//! along the route, plan an assembly leg first").
//!
//! A formation's followers track the one ahead along its trail; they have no route of their
//! own. Members that stand far apart (count tasks take the nearest *free* robots, which can be
//! anywhere) cannot follow a trail through walls, and the safety stage holds them. So when the
//! members do not stand in a chain ([`is_assembled`]), each drives alone first: the member
//! nearest the pickup to the reachable cell nearest the pickup, then each next member to the
//! reachable cell nearest the one before it ([`gather_target`]).
//!
//! Pure: grid floods only.

use crate::map::{Cell, Grid};
use crate::plan::flood::neighbours;
use crate::plan::{distances_to, steps_between};
use std::collections::{BTreeSet, VecDeque};

/// Members stand in a chain when each is at most this many grid steps from the one ahead.
pub const CHAIN_STEPS: u32 = 2;

/// Whether `cells` (members in formation order, leader first) stand in a chain: each within
/// [`CHAIN_STEPS`] steps of the one ahead, over the map's free cells.
pub fn is_assembled(grid: &Grid, cells: &[Cell]) -> bool {
    cells
        .windows(2)
        .all(|pair| steps_between(grid, pair[1], pair[0]).is_some_and(|d| d <= CHAIN_STEPS))
}

/// Where a member standing at `from` should gather: of the cells it can reach through free
/// cells not in `obstacles` (`from` itself included), the one with the fewest steps to
/// `towards` on the bare map; ties go to the cell nearer `from`. `None` when `from` is off
/// the free cells or nothing reachable leads to `towards`.
pub fn gather_target(
    grid: &Grid,
    from: Cell,
    towards: Cell,
    obstacles: &BTreeSet<Cell>,
) -> Option<Cell> {
    if !grid.is_free(from) {
        return None;
    }
    let to_target = distances_to(grid, towards);
    let steps_to = |c: Cell| to_target.get(grid.index(c)).copied().flatten();
    let mut seen = vec![false; grid.len()];
    seen[grid.index(from)] = true;
    let mut queue = VecDeque::from([(from, 0u32)]);
    let mut best: Option<(u32, u32, Cell)> = None;
    while let Some((c, d)) = queue.pop_front() {
        if let Some(s) = steps_to(c)
            && best.is_none_or(|(bs, bd, _)| (s, d) < (bs, bd))
        {
            best = Some((s, d, c));
        }
        for n in neighbours(grid, c) {
            let i = grid.index(n);
            if !seen[i] && !obstacles.contains(&n) {
                seen[i] = true;
                queue.push_back((n, d + 1));
            }
        }
    }
    best.map(|(_, _, c)| c)
}

/// The cells on a shortest way from `a` to `b` over the map's free cells (both included),
/// or none when they are more than `max_steps` apart (or not connected): the stretch of
/// corridor between two members of a formation that stands.
pub fn cells_between(grid: &Grid, a: Cell, b: Cell, max_steps: u32) -> Vec<Cell> {
    let to_a = distances_to(grid, a);
    let steps = |c: Cell| to_a.get(grid.index(c)).copied().flatten();
    match steps(b) {
        Some(d) if d <= max_steps => {}
        _ => return Vec::new(),
    }
    let mut way = vec![b];
    let mut here = b;
    while let Some(d) = steps(here).filter(|d| *d > 0) {
        let Some(next) = neighbours(grid, here).find(|n| steps(*n) == Some(d - 1)) else {
            break;
        };
        way.push(next);
        here = next;
    }
    way
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::movingai::parse_map;

    fn aisles() -> Grid {
        // Two corridors joined at both ends.
        parse_map(
            "type octile\nheight 3\nwidth 8\nmap\n........\n.@@@@@@.\n........\n",
            "aisles",
        )
        .expect("map")
    }

    #[test]
    fn members_in_a_chain_are_assembled_and_scattered_ones_are_not() {
        let g = aisles();
        let chain = [Cell::new(3, 0), Cell::new(2, 0), Cell::new(0, 0)];
        assert!(is_assembled(&g, &chain));
        let scattered = [Cell::new(3, 0), Cell::new(3, 2)];
        assert!(
            !is_assembled(&g, &scattered),
            "7 steps apart round the block"
        );
        assert!(is_assembled(&g, &[Cell::new(5, 2)]), "one robot");
    }

    #[test]
    fn the_cells_between_two_members_follow_the_corridor() {
        let g = aisles();
        let way = cells_between(&g, Cell::new(2, 0), Cell::new(0, 1), 4);
        assert_eq!(
            way,
            vec![
                Cell::new(0, 1),
                Cell::new(0, 0),
                Cell::new(1, 0),
                Cell::new(2, 0)
            ]
        );
        assert!(
            cells_between(&g, Cell::new(3, 0), Cell::new(3, 2), 4).is_empty(),
            "too far"
        );
    }

    #[test]
    fn a_member_gathers_at_the_reachable_cell_nearest_the_target() {
        let g = aisles();
        let none = BTreeSet::new();
        assert_eq!(
            gather_target(&g, Cell::new(6, 2), Cell::new(3, 0), &none),
            Some(Cell::new(3, 0))
        );
        // The one ahead stands on (3,0): the nearest cell beside it, on this member's side.
        let ahead: BTreeSet<Cell> = [Cell::new(3, 0)].into();
        assert_eq!(
            gather_target(&g, Cell::new(6, 2), Cell::new(3, 0), &ahead),
            Some(Cell::new(4, 0))
        );
        // Walled in at (0,0) by a robot on (0,1) and one on (1,0): it stays.
        let walled: BTreeSet<Cell> = [Cell::new(0, 1), Cell::new(1, 0)].into();
        assert_eq!(
            gather_target(&g, Cell::new(0, 0), Cell::new(7, 2), &walled),
            Some(Cell::new(0, 0))
        );
        assert_eq!(
            gather_target(&g, Cell::new(1, 1), Cell::new(0, 0), &none),
            None
        );
    }
}
