//! Whether the robots standing on a task's way can get off it (pure).
//!
//! A task's robots drive their shortest ways to the pickup, then the pickup's to the drop-off.
//! Every other robot standing on those cells must leave them first, and it cannot drive
//! through the task's own robots: in a one-cell corridor the robots keep their order along it,
//! and no robot ever passes one parked at the corridor's dead end. The test
//! here asks, for each region the task's robots cut the free cells into, whether the cells of
//! that region off the way can hold every robot standing in it. It is necessary on a corridor
//! (a path of cells) and permissive wherever the map has loops, where regions are large.
//!
//! The same count, made before any robot moves, refuses a task at submission: the cells every
//! route between its pickup and drop-off crosses leave too few cells for the robots outside
//! the task to wait on ([`room_aside`]).

use crate::map::{Cell, Grid};
use crate::plan::flood::neighbours;
use std::collections::{BTreeSet, VecDeque};

/// One shortest way from `from` to the target of `flood` (its [`crate::plan::distances_to`]),
/// both ends included: each step goes to a neighbour one step nearer (first in neighbour
/// order). `None` when `from` cannot reach it.
pub fn shortest_way(grid: &Grid, flood: &[Option<u32>], from: Cell) -> Option<Vec<Cell>> {
    let mut at = from;
    let mut d = flood.get(grid.index(at)).copied().flatten()?;
    let mut way = vec![at];
    while d > 0 {
        at = neighbours(grid, at)
            .find(|n| flood.get(grid.index(*n)).copied().flatten() == Some(d - 1))?;
        d -= 1;
        way.push(at);
    }
    Some(way)
}

/// Whether every robot of `others` standing on `way` can leave it: in each region of the free
/// cells without the `members`' cells that holds such a robot, the cells off `way` are at
/// least as many as the robots of `others` in that region (those already off the way keep
/// their cells).
pub fn way_clearable(grid: &Grid, way: &BTreeSet<Cell>, members: &[Cell], others: &[Cell]) -> bool {
    let walls: BTreeSet<Cell> = members.iter().copied().collect();
    let mut region = vec![usize::MAX; grid.len()];
    let mut next = 0;
    for &start in others
        .iter()
        .filter(|c| way.contains(c) && !walls.contains(c))
    {
        if region[grid.index(start)] != usize::MAX {
            continue;
        }
        let id = next;
        next += 1;
        let (mut room, mut queue) = (0usize, VecDeque::from([start]));
        region[grid.index(start)] = id;
        while let Some(c) = queue.pop_front() {
            if !way.contains(&c) {
                room += 1;
            }
            for n in neighbours(grid, c) {
                let slot = &mut region[grid.index(n)];
                if *slot == usize::MAX && !walls.contains(&n) {
                    *slot = id;
                    queue.push_back(n);
                }
            }
        }
        let standing = others
            .iter()
            .filter(|c| region[grid.index(**c)] == id)
            .count();
        if standing > room {
            return false;
        }
    }
    true
}

/// The cells every path from `from` to `to` crosses (both ends included), in path order:
/// the cells of one shortest way whose removal cuts `from` off `to`. Empty when no path
/// exists. On a one-cell corridor that is every cell between them; where aisles form loops,
/// only the ends and the bottlenecks.
pub fn unavoidable_cells(grid: &Grid, from: Cell, to: Cell) -> Vec<Cell> {
    let Some(way) = shortest_way(grid, &crate::plan::distances_to(grid, to), from) else {
        return Vec::new();
    };
    way.iter()
        .copied()
        .filter(|&c| {
            c == from
                || c == to
                || crate::plan::flood::nearest_where(grid, from, |n| n != c, |n| n == to).is_none()
        })
        .collect()
}

/// The room a formation driving from `from` to `to` leaves the other robots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Room {
    /// The cells every path between them crosses ([`unavoidable_cells`]).
    pub unavoidable: usize,
    /// The free cells a robot can wait on meanwhile: those connected to `from`, less the
    /// unavoidable ones. Each robot outside the task needs one of them (the runner never
    /// parks two robots on one cell), so a task leaving more robots outside than this can
    /// never run, wherever the robots stand.
    pub aside: usize,
}

/// The [`Room`] a formation driving from `from` to `to` leaves the other robots.
pub fn room_aside(grid: &Grid, from: Cell, to: Cell) -> Room {
    let reachable = crate::plan::distances_to(grid, from)
        .iter()
        .filter(|d| d.is_some())
        .count();
    let unavoidable = unavoidable_cells(grid, from, to).len();
    Room {
        unavoidable,
        aside: reachable.saturating_sub(unavoidable),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::distances_to;

    /// A one-cell corridor of 10 cells, x = 0 … 9 (row 0 free, row 1 blocked).
    fn corridor() -> Grid {
        let mut g = Grid::new("line", 10, 2).unwrap();
        for x in 0..10 {
            g.set_blocked(Cell::new(x, 1), true).unwrap();
        }
        g
    }

    fn cells(xs: &[u32]) -> Vec<Cell> {
        xs.iter().map(|&x| Cell::new(x, 0)).collect()
    }

    fn way(g: &Grid, member: u32, pickup: u32, dropoff: u32) -> BTreeSet<Cell> {
        let to_pickup = shortest_way(
            g,
            &distances_to(g, Cell::new(pickup, 0)),
            Cell::new(member, 0),
        );
        let to_dropoff = shortest_way(
            g,
            &distances_to(g, Cell::new(dropoff, 0)),
            Cell::new(pickup, 0),
        );
        to_pickup.into_iter().chain(to_dropoff).flatten().collect()
    }

    #[test]
    fn the_shortest_way_runs_cell_by_cell_and_none_when_unreachable() {
        let g = corridor();
        let flood = distances_to(&g, Cell::new(2, 0));
        assert_eq!(
            shortest_way(&g, &flood, Cell::new(5, 0)),
            Some(cells(&[5, 4, 3, 2]))
        );
        assert_eq!(shortest_way(&g, &flood, Cell::new(2, 0)), Some(cells(&[2])));
        assert_eq!(shortest_way(&g, &flood, Cell::new(5, 1)), None, "a wall");
    }

    #[test]
    fn on_a_corridor_only_the_robot_nearest_the_far_end_can_drive_to_it() {
        // Robots at 3, 5, 7 and 9; a task from 1 to 9 (the dead end).
        let g = corridor();
        let standing = [3, 5, 7, 9];
        let clear = |member: u32| {
            let others: Vec<Cell> = cells(&standing)
                .into_iter()
                .filter(|c| c.x != member)
                .collect();
            way_clearable(&g, &way(&g, member, 1, 9), &cells(&[member]), &others)
        };
        // The robot at 3 (nearest the pickup) would need 5, 7 and 9 beyond 9: no room.
        assert!(!clear(3));
        assert!(!clear(5));
        assert!(!clear(7));
        // Nor the robot at 9: only cell 0 is off the way, for three robots.
        assert!(!clear(9), "three robots, one cell off the way");
        // With the pickup at 4 instead, cells 0-3 are off the way: room for all three, so
        // the robot at 9 can do it (and only it).
        let others = cells(&[3, 5, 7]);
        assert!(way_clearable(&g, &way(&g, 9, 4, 9), &cells(&[9]), &others));
    }

    #[test]
    fn on_a_corridor_every_cell_between_is_unavoidable_around_a_loop_only_the_ends() {
        let g = corridor();
        assert_eq!(
            unavoidable_cells(&g, Cell::new(2, 0), Cell::new(7, 0)),
            cells(&[2, 3, 4, 5, 6, 7])
        );
        // Cells 0, 1, 8 and 9 are off the way: room for four robots.
        assert_eq!(room_aside(&g, Cell::new(2, 0), Cell::new(7, 0)).aside, 4);
        assert_eq!(room_aside(&g, Cell::new(0, 0), Cell::new(9, 0)).aside, 0);
        // An open 4x3 room: any cell can be gone round, only the two ends are unavoidable.
        let open = Grid::new("room", 4, 3).unwrap();
        assert_eq!(
            unavoidable_cells(&open, Cell::new(0, 1), Cell::new(3, 1)),
            vec![Cell::new(0, 1), Cell::new(3, 1)]
        );
        assert_eq!(
            room_aside(&open, Cell::new(0, 1), Cell::new(3, 1)).aside,
            10
        );
        // A bottleneck: two 2x2 rooms (columns 0-1 and 3-4) joined by the cell (2, 0). The
        // rooms' cells next to it are unavoidable too; the others can be gone round.
        let mut neck = Grid::new("neck", 5, 2).unwrap();
        neck.set_blocked(Cell::new(2, 1), true).unwrap();
        let through = [(0, 1), (1, 0), (2, 0), (3, 0), (4, 1)].map(|(x, y)| Cell::new(x, y));
        assert_eq!(
            unavoidable_cells(&neck, Cell::new(0, 1), Cell::new(4, 1)),
            through.to_vec()
        );
        assert_eq!(room_aside(&neck, Cell::new(0, 1), Cell::new(4, 1)).aside, 4);
        let mut walled = corridor();
        walled.set_blocked(Cell::new(5, 0), true).unwrap();
        assert!(unavoidable_cells(&walled, Cell::new(2, 0), Cell::new(7, 0)).is_empty());
    }

    #[test]
    fn robots_already_off_the_way_take_room_and_loops_leave_room() {
        let g = corridor();
        // Member at 9, task 2 -> 9: cells 0, 1 are off the way; robots at 0 and 5.
        let w = way(&g, 9, 2, 9);
        assert!(way_clearable(&g, &w, &cells(&[9]), &cells(&[0, 5])));
        // A third robot at 1 leaves no room for the one at 5.
        assert!(!way_clearable(&g, &w, &cells(&[9]), &cells(&[0, 1, 5])));
        // An open 4x3 room: a robot on the way always finds room.
        let open = Grid::new("room", 4, 3).unwrap();
        let flood = distances_to(&open, Cell::new(3, 0));
        let w: BTreeSet<Cell> = shortest_way(&open, &flood, Cell::new(0, 0))
            .unwrap()
            .into_iter()
            .collect();
        assert!(way_clearable(
            &open,
            &w,
            &[Cell::new(0, 0)],
            &[Cell::new(2, 0)]
        ));
    }
}
