//! A task's way, and whether two tasks' ways cross where neither can go round.
//!
//! A started task's *way* is the cells its formation will still drive over: from where its
//! leader stands through the stops of its remaining phases (pickup, drop-off, the return),
//! along shortest paths on the bare map, with the cells its members stand on. Reserved routes
//! keep two formations apart one leg at a time; they do not see the legs a task has still to
//! drive. In a corridor (environment 1 is one line of 24 cells) a task whose next leg runs
//! into a started task's later legs deadlocks with it: the robots cannot pass each other. So a
//! queued task waits while it could only reach its stops through a started task's way, and
//! starts when a detour exists or that task has ended. Pure: no I/O.

use super::progress::Phase;
use super::spec::ResolvedSpec;
use crate::map::{Cell, Grid};
use crate::plan::flood::{distances_to, nearest_where};
use std::collections::BTreeSet;

/// The stops of `phases` of the task `spec`, in driving order.
pub fn stops(spec: &ResolvedSpec, phases: &[Phase]) -> Vec<Cell> {
    phases
        .iter()
        .map(|p| match p {
            Phase::ToPickup | Phase::Return => spec.from,
            Phase::ToDropoff => spec.to,
        })
        .collect()
}

/// The cells of the shortest ways on the bare map from `start` through `stops` in turn, with
/// `start` and `standing` (where the members stand). A stop no path reaches adds no cells.
pub fn way_cells(grid: &Grid, start: Cell, stops: &[Cell], standing: &[Cell]) -> BTreeSet<Cell> {
    let mut cells: BTreeSet<Cell> = standing.iter().copied().collect();
    cells.insert(start);
    let mut at = start;
    for &stop in stops {
        let flood = distances_to(grid, stop);
        if let Some(way) = super::clearance::shortest_way(grid, &flood, at) {
            cells.extend(way);
            at = stop;
        }
    }
    cells
}

/// Where a formation whose members stand on `standing` starts towards `target`: the member
/// nearest it along the map (steps over free cells); `None` without members.
pub fn nearest_to(grid: &Grid, standing: &[Cell], target: Cell) -> Option<Cell> {
    let flood = distances_to(grid, target);
    standing.iter().copied().min_by_key(|c| {
        flood
            .get(grid.index(*c))
            .copied()
            .flatten()
            .unwrap_or(u32::MAX)
    })
}

/// Whether a formation starting at `start` can only reach `stops` in turn by driving through
/// `other` (a started task's way): some leg has no path when `other`'s cells are walls. Its own
/// start and stops never count as walls (a stop inside `other` is the queue's business: the
/// cell is reserved or held).
pub fn must_cross(grid: &Grid, start: Cell, stops: &[Cell], other: &BTreeSet<Cell>) -> bool {
    let own: BTreeSet<Cell> = stops.iter().copied().chain([start]).collect();
    let passable = |c: Cell| !other.contains(&c) || own.contains(&c);
    let mut at = start;
    for &stop in stops {
        if at != stop && nearest_where(grid, at, passable, |c| c == stop).is_none() {
            return true;
        }
        at = stop;
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::movingai::parse_map;
    use crate::task::{RobotChoice, Topology};

    fn env1() -> Grid {
        parse_map(
            "type octile\nheight 6\nwidth 11\nmap\n\
             .@.....@@@@\n\
             .@.@@@.@@@@\n\
             .@.@@@.@@@@\n\
             .@.@@@.....\n\
             ...@@@@@@@.\n\
             @@@@@@@@@@.\n",
            "env1",
        )
        .expect("map")
    }

    fn open() -> Grid {
        Grid::new("open", 8, 5).unwrap()
    }

    fn spec(from: Cell, to: Cell, return_trip: bool) -> ResolvedSpec {
        ResolvedSpec {
            from,
            to,
            robots: RobotChoice::Count(1),
            topology: Topology::Unidirectional,
            offset_m: 0.25,
            return_trip,
            priority: 0,
        }
    }

    #[test]
    fn the_stops_follow_the_remaining_phases() {
        let s = spec(Cell::new(0, 2), Cell::new(10, 5), true);
        assert_eq!(
            stops(&s, &[Phase::ToPickup, Phase::ToDropoff, Phase::Return]),
            [Cell::new(0, 2), Cell::new(10, 5), Cell::new(0, 2)]
        );
        assert_eq!(stops(&s, &[Phase::Return]), [Cell::new(0, 2)]);
    }

    #[test]
    fn a_way_in_a_corridor_is_the_cells_between_its_stops() {
        let g = env1();
        // From the top of column 0 down to (0,4), along row 4 and up column 2 to (2,1).
        let way = way_cells(&g, Cell::new(0, 1), &[Cell::new(2, 1)], &[Cell::new(0, 0)]);
        let expected: BTreeSet<Cell> = [(0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 4), (2, 4)]
            .into_iter()
            .chain([(2, 3), (2, 2), (2, 1)])
            .map(|(x, y)| Cell::new(x, y))
            .collect();
        assert_eq!(way, expected);
    }

    #[test]
    fn in_a_corridor_a_later_task_must_cross_a_started_way_on_open_floor_it_goes_round() {
        let g = env1();
        // A started task drives from (6,1) to the goal end (10,5).
        let started = way_cells(&g, Cell::new(6, 1), &[Cell::new(10, 5)], &[]);
        // A task from the start (0,2) to (8,3) can only get there through it.
        assert!(must_cross(
            &g,
            Cell::new(0, 2),
            &[Cell::new(8, 3)],
            &started
        ));
        // One that stays left of it does not.
        assert!(!must_cross(
            &g,
            Cell::new(0, 2),
            &[Cell::new(4, 0)],
            &started
        ));
        // A stop inside the other way is not a crossing by itself (the queue holds such cells).
        assert!(!must_cross(
            &g,
            Cell::new(6, 0),
            &[Cell::new(6, 1)],
            &started
        ));

        // On open floor a way across part of it is gone round.
        let g = open();
        let started = way_cells(&g, Cell::new(0, 2), &[Cell::new(4, 2)], &[]);
        assert!(!must_cross(
            &g,
            Cell::new(2, 0),
            &[Cell::new(2, 4)],
            &started
        ));
        // A way right across it splits it.
        let across = way_cells(&g, Cell::new(0, 2), &[Cell::new(7, 2)], &[]);
        assert!(must_cross(&g, Cell::new(2, 0), &[Cell::new(2, 4)], &across));
    }
}
