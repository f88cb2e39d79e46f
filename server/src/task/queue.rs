//! The queue policy: which queued tasks may start now, and why the others wait.
//!
//! One pass ([`plan_starts`]) looks at the queued tasks in priority order (larger first), then
//! submission order (smaller id first), against a snapshot of the fleet ([`FleetView`]):
//!
//! 1. The task's pickup and drop-off cells must not lie in a reserved route, nor be the
//!    pickup/drop-off of a task started earlier in the same pass.
//! 2. Named robots must all be online, free, and not held by a task ahead; a count needs that
//!    many free, unheld robots (the nearest to the pickup are chosen).
//! 3. A task that starts claims its robots and cells for the rest of the pass. A task that
//!    waits *holds* the free robots it would use (its named robots, or the nearest free ones
//!    for a count) and its pickup and drop-off cells, so tasks behind it cannot take them and
//!    it is not starved; tasks behind it that need other robots and other cells still start.
//!
//! The starts come back in pass order, which is also the priority order in which the runtime
//! must plan their routes (the thesis's Algorithm 2: earlier routes reserve first).

use super::progress::Phase;
use super::record::{Task, TaskId, WaitReason};
use super::selection::rank_by;
use super::spec::{ResolvedSpec, RobotChoice, TaskError};
use crate::map::{Cell, Grid};
use crate::pose::Point;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// What a robot is doing, as the queue policy sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum RobotStatus {
    /// Online, in no formation, at this position (world frame, metres).
    Free {
        /// Where the robot stands.
        position: Point,
    },
    /// In a formation (of a task, or one created directly over the API).
    Busy {
        /// The task it works for, if any.
        task: Option<TaskId>,
    },
    /// Its link is down or its pose is stale.
    Offline,
}

/// A snapshot of the fleet for one queue pass.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FleetView {
    /// Every robot the fleet knows, by id.
    pub robots: BTreeMap<u32, RobotStatus>,
    /// Cells of every reserved route, by route id.
    pub reserved: BTreeMap<u64, BTreeSet<Cell>>,
    /// The way every started task has still to drive ([`crate::task::ways`]), by task.
    #[serde(default)]
    pub ways: BTreeMap<TaskId, BTreeSet<Cell>>,
    /// Where every robot with a pose stands, busy and offline ones too: the robots a count
    /// task's members must not box in ([`Ranking::clearable`]).
    #[serde(default)]
    pub positions: BTreeMap<u32, Point>,
}

/// A queued task as the policy needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct QueueEntry {
    /// The task.
    pub task: TaskId,
    /// Its spec resolved against the map in use.
    pub spec: ResolvedSpec,
}

impl QueueEntry {
    /// The entry for a stored task, its spec resolved against the map in use and the fleet's
    /// robot ids (the map may have changed since the task was accepted).
    pub fn from_task(task: &Task, grid: &Grid, fleet: &BTreeSet<u32>) -> Result<Self, TaskError> {
        Ok(Self {
            task: task.id,
            spec: task.spec.validate(grid, fleet)?,
        })
    }
}

fn pair(c: Cell) -> [u32; 2] {
    [c.x, c.y]
}

/// The outcome of a queue pass for one task.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Start it with these robots (named ones as given; a count's nearest first). Order them
    /// with [`crate::task::order_along_route`] once the route is known.
    Start {
        /// The task.
        task: TaskId,
        /// Its robots.
        robots: Vec<u32>,
    },
    /// It waits.
    Wait {
        /// The task.
        task: TaskId,
        /// Why.
        reason: WaitReason,
    },
}

/// A distance for [`plan_starts`]: Euclidean from the robot to the centre of the task's
/// pickup on `grid`.
pub fn euclidean_on(grid: &Grid) -> impl FnMut(Point, &ResolvedSpec) -> Option<f64> + '_ {
    move |p, spec| Some(p.distance(grid.cell_center_m(spec.from)))
}

/// How a queue pass ranks free robots for a count task: a distance per robot (`None` =
/// it cannot reach the pickup), and whether a set of robots can do the task at all with the
/// other robots standing where they stand. Any `FnMut(Point, &ResolvedSpec) -> Option<f64>`
/// is a ranking by that distance that finds every set able.
pub trait Ranking {
    /// The robot at `robot`'s distance to the task's pickup (smaller is better).
    fn distance(&mut self, robot: Point, spec: &ResolvedSpec) -> Option<f64>;

    /// Whether robots at `members` can do `spec` while robots stand at `others`.
    fn clearable(&mut self, _members: &[Point], _others: &[Point], _spec: &ResolvedSpec) -> bool {
        true
    }

    /// The cells robots at `members` would drive over doing `spec`
    /// ([`crate::task::ways::way_cells`]); none where the ranking does not read the map.
    fn way(&mut self, _members: &[Point], _spec: &ResolvedSpec) -> BTreeSet<Cell> {
        BTreeSet::new()
    }

    /// The first of the started tasks' `ways` that robots at `members` could only get
    /// through to do `spec` ([`crate::task::ways::must_cross`]).
    fn crossed(
        &mut self,
        _members: &[Point],
        _spec: &ResolvedSpec,
        _ways: &BTreeMap<TaskId, BTreeSet<Cell>>,
    ) -> Option<TaskId> {
        None
    }
}

impl<F: FnMut(Point, &ResolvedSpec) -> Option<f64>> Ranking for F {
    fn distance(&mut self, robot: Point, spec: &ResolvedSpec) -> Option<f64> {
        self(robot, spec)
    }
}

/// The ranking of the task runner: steps along the map's corridors (see
/// [`corridor_distance_on`]), and sets whose way the standing robots can leave
/// ([`crate::task::clearance::way_clearable`]).
pub struct CorridorRanking<'a> {
    grid: &'a Grid,
    floods: BTreeMap<Cell, Vec<Option<u32>>>,
}

impl CorridorRanking<'_> {
    fn flood(&mut self, target: Cell) -> &[Option<u32>] {
        let grid = self.grid;
        self.floods
            .entry(target)
            .or_insert_with(|| crate::plan::distances_to(grid, target))
    }

    fn steps(&mut self, target: Cell, at: Cell) -> Option<u32> {
        let index = self.grid.index(at);
        self.flood(target).get(index).copied().flatten()
    }
}

impl Ranking for CorridorRanking<'_> {
    fn distance(&mut self, robot: Point, spec: &ResolvedSpec) -> Option<f64> {
        let cell = self.grid.free_cell_near_m(robot)?;
        let to_pickup = self.steps(spec.from, cell)?;
        let to_dropoff = self.steps(spec.to, cell).unwrap_or(u32::MAX / 4);
        let between = self.steps(spec.to, spec.from).unwrap_or(u32::MAX / 4);
        let on_the_way = to_pickup.saturating_add(to_dropoff) == between;
        let off_the_way = if on_the_way { 0.0 } else { 1e6 };
        Some(
            (off_the_way + f64::from(to_pickup) + f64::from(to_dropoff) * 1e-4)
                * self.grid.cell_size_m(),
        )
    }

    fn clearable(&mut self, members: &[Point], others: &[Point], spec: &ResolvedSpec) -> bool {
        let grid = self.grid;
        let at = |p: &Point| grid.free_cell_near_m(*p);
        let members: Vec<Cell> = members.iter().filter_map(at).collect();
        let others: Vec<Cell> = others.iter().filter_map(at).collect();
        let mut way = BTreeSet::new();
        for &m in &members {
            let to_pickup = crate::task::clearance::shortest_way(grid, self.flood(spec.from), m);
            way.extend(to_pickup.into_iter().flatten());
        }
        let to_dropoff = crate::task::clearance::shortest_way(grid, self.flood(spec.to), spec.from);
        way.extend(to_dropoff.into_iter().flatten());
        crate::task::clearance::way_clearable(grid, &way, &members, &others)
    }

    fn way(&mut self, members: &[Point], spec: &ResolvedSpec) -> BTreeSet<Cell> {
        let Some((start, standing)) = self.start_of(members, spec) else {
            return BTreeSet::new();
        };
        crate::task::ways::way_cells(self.grid, start, &all_stops(spec), &standing)
    }

    fn crossed(
        &mut self,
        members: &[Point],
        spec: &ResolvedSpec,
        ways: &BTreeMap<TaskId, BTreeSet<Cell>>,
    ) -> Option<TaskId> {
        let (start, _) = self.start_of(members, spec)?;
        let stops = all_stops(spec);
        ways.iter()
            .find(|(_, way)| crate::task::ways::must_cross(self.grid, start, &stops, way))
            .map(|(task, _)| *task)
    }
}

impl CorridorRanking<'_> {
    /// Where a task's formation starts from (the member nearest the pickup along the
    /// corridors) and the cells its members stand on; `None` without members on the map.
    fn start_of(&mut self, members: &[Point], spec: &ResolvedSpec) -> Option<(Cell, Vec<Cell>)> {
        let standing: Vec<Cell> = members
            .iter()
            .filter_map(|p| self.grid.free_cell_near_m(*p))
            .collect();
        let start = crate::task::ways::nearest_to(self.grid, &standing, spec.from)?;
        Some((start, standing))
    }
}

/// Every stop of a task from its start: pickup, drop-off, and the pickup again on a return.
fn all_stops(spec: &ResolvedSpec) -> Vec<Cell> {
    let mut phases = vec![Phase::ToPickup, Phase::ToDropoff];
    if spec.return_trip {
        phases.push(Phase::Return);
    }
    crate::task::ways::stops(spec, &phases)
}

/// The ranking for [`plan_starts`] on `grid`: steps along the map's corridors from the
/// robot's cell to the task's pickup (`None` when it cannot get there), ties going to the
/// robot nearer the drop-off. Robots standing on a shortest way from the pickup to the
/// drop-off come first, nearest the pickup first: left out, they would stand in the
/// formation's way (in a corridor, they could not even get out of it). Of the sets of robots
/// nearest first, the first whose way the other standing robots can leave is chosen.
pub fn corridor_distance_on(grid: &Grid) -> CorridorRanking<'_> {
    CorridorRanking {
        grid,
        floods: BTreeMap::new(),
    }
}

/// Candidates beyond the `n` nearest that a count task's choice considers.
const EXTRA_CANDIDATES: usize = 3;

/// The `n` robots of `candidates` a count task takes: of the sets among the `n` +
/// [`EXTRA_CANDIDATES`] nearest, the one of least total distance that `ranking` finds able to
/// do `spec` with every other robot of `standing` where it stands. Fewer than `n` when fewer
/// can reach the pickup; `None` when enough can but no set is able (started anyway, such a
/// set could only block: on a corridor, robots cannot pass each other).
fn choose_robots(
    candidates: &[(u32, Point)],
    standing: &[(u32, Point)],
    n: usize,
    ranking: &mut impl Ranking,
    spec: &ResolvedSpec,
) -> Option<Vec<u32>> {
    let ranked = rank_by(candidates, |_, p| ranking.distance(p, spec));
    if ranked.len() < n || n == 0 {
        return Some(ranked.iter().map(|r| r.1).collect());
    }
    let pool = &ranked[..ranked.len().min(n + EXTRA_CANDIDATES)];
    let mut sets: Vec<(f64, Vec<usize>)> = combinations(pool.len(), n)
        .into_iter()
        .map(|set| (set.iter().map(|&i| pool[i].0).sum(), set))
        .collect();
    sets.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    for (_, set) in sets {
        let ids: Vec<u32> = set.iter().map(|&i| pool[i].1).collect();
        let members: Vec<Point> = set.iter().map(|&i| pool[i].2).collect();
        let others: Vec<Point> = standing
            .iter()
            .filter(|(id, _)| !ids.contains(id))
            .map(|(_, p)| *p)
            .collect();
        if ranking.clearable(&members, &others, spec) {
            return Some(ids);
        }
    }
    None
}

/// Every `k`-element subset of `0..n`, as sorted index lists in lexicographic order.
fn combinations(n: usize, k: usize) -> Vec<Vec<usize>> {
    fn extend(start: usize, n: usize, k: usize, set: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if set.len() == k {
            out.push(set.clone());
            return;
        }
        for i in start..n {
            set.push(i);
            extend(i + 1, n, k, set, out);
            set.pop();
        }
    }
    let mut out = Vec::new();
    extend(0, n, k, &mut Vec::with_capacity(k), &mut out);
    out
}

/// The first task in `owners` that has one of `ends`, with every one of `ends` it has.
fn first_owner(ends: &[Cell], owners: &BTreeMap<Cell, TaskId>) -> Option<(TaskId, Vec<[u32; 2]>)> {
    let hit: Vec<(Cell, TaskId)> = ends
        .iter()
        .filter_map(|c| owners.get(c).map(|t| (*c, *t)))
        .collect();
    let &(_, task) = hit.first()?;
    let cells = hit
        .iter()
        .filter(|(_, o)| *o == task)
        .map(|(c, _)| pair(*c))
        .collect();
    Some((task, cells))
}

/// One queue pass (see the module doc): a decision for every entry, in pass order.
/// `ranking` chooses free robots for count tasks: [`euclidean_on`] or
/// [`corridor_distance_on`].
pub fn plan_starts(
    entries: &[QueueEntry],
    fleet: &FleetView,
    mut ranking: impl Ranking,
) -> Vec<Decision> {
    // Where the free robots stand (those that would have to leave a task's way).
    let standing: Vec<(u32, Point)> = fleet
        .robots
        .iter()
        .filter_map(|(&id, r)| match r {
            RobotStatus::Free { position } => Some((id, *position)),
            _ => fleet.positions.get(&id).map(|p| (id, *p)),
        })
        .collect();
    let mut order: Vec<&QueueEntry> = entries.iter().collect();
    order.sort_by(|a, b| {
        b.spec
            .priority
            .cmp(&a.spec.priority)
            .then(a.task.cmp(&b.task))
    });
    // Robots taken by starts in this pass, robots held by waiting tasks, and cells of starts.
    let mut claimed: BTreeSet<u32> = BTreeSet::new();
    let mut held: BTreeMap<u32, TaskId> = BTreeMap::new();
    let mut claimed_cells: BTreeMap<Cell, TaskId> = BTreeMap::new();
    // Pickup and drop-off cells of waiting tasks, kept for them against tasks behind.
    let mut held_cells: BTreeMap<Cell, TaskId> = BTreeMap::new();
    let mut decisions = Vec::with_capacity(order.len());
    // The ways of started tasks, and of those that start in this pass.
    let mut ways = fleet.ways.clone();

    for entry in order {
        let task = entry.task;
        let ends: Vec<Cell> = [entry.spec.from, entry.spec.to].into();
        let free_here = |id: u32, claimed: &BTreeSet<u32>| -> Option<Point> {
            match fleet.robots.get(&id) {
                Some(RobotStatus::Free { position }) if !claimed.contains(&id) => Some(*position),
                _ => None,
            }
        };

        // Robots: what this task would use, and why it cannot have them.
        let (wanted, robot_block): (Vec<u32>, Option<WaitReason>) = match &entry.spec.robots {
            RobotChoice::Ids(ids) => {
                let offline: Vec<u32> = ids
                    .iter()
                    .copied()
                    .filter(|id| matches!(fleet.robots.get(id), None | Some(RobotStatus::Offline)))
                    .collect();
                let busy: Vec<u32> = ids
                    .iter()
                    .copied()
                    .filter(|id| {
                        matches!(fleet.robots.get(id), Some(RobotStatus::Busy { .. }))
                            || claimed.contains(id)
                    })
                    .collect();
                let held_by: Vec<(u32, TaskId)> = ids
                    .iter()
                    .filter_map(|id| held.get(id).map(|t| (*id, *t)))
                    .collect();
                let block = if !offline.is_empty() {
                    Some(WaitReason::RobotsOffline { robots: offline })
                } else if !busy.is_empty() {
                    Some(WaitReason::RobotsBusy { robots: busy })
                } else if let Some(&(_, holder)) = held_by.first() {
                    Some(WaitReason::RobotsHeld {
                        robots: held_by
                            .iter()
                            .filter(|(_, t)| *t == holder)
                            .map(|(id, _)| *id)
                            .collect(),
                        task: holder,
                    })
                } else {
                    None
                };
                let wanted = ids
                    .iter()
                    .copied()
                    .filter(|id| free_here(*id, &claimed).is_some() && !held.contains_key(id))
                    .collect();
                (wanted, block)
            }
            RobotChoice::Count(n) => {
                let candidates: Vec<(u32, Point)> = fleet
                    .robots
                    .keys()
                    .filter(|id| !held.contains_key(id))
                    .filter_map(|&id| free_here(id, &claimed).map(|p| (id, p)))
                    .collect();
                match choose_robots(&candidates, &standing, *n, &mut ranking, &entry.spec) {
                    Some(chosen) => {
                        let block =
                            (chosen.len() < *n).then_some(WaitReason::NotEnoughFreeRobots {
                                needed: *n,
                                free: chosen.len(),
                            });
                        (chosen, block)
                    }
                    None => (Vec::new(), Some(WaitReason::NoClearWay { needed: *n })),
                }
            }
        };

        // Cells: reserved routes first, then the ends of tasks started in this pass.
        let reserved_block = fleet.reserved.iter().find_map(|(route, set)| {
            let hit: Vec<Cell> = ends.iter().copied().filter(|c| set.contains(c)).collect();
            (!hit.is_empty()).then_some(WaitReason::CellsReserved {
                route: *route,
                cells: hit.into_iter().map(pair).collect(),
            })
        });
        let claimed_block = || {
            first_owner(&ends, &claimed_cells)
                .map(|(task, cells)| WaitReason::CellsClaimed { task, cells })
        };
        let held_block = || {
            first_owner(&ends, &held_cells)
                .map(|(task, cells)| WaitReason::CellsHeld { task, cells })
        };
        let mut block = reserved_block
            .or_else(claimed_block)
            .or_else(held_block)
            .or(robot_block);
        let members: Vec<Point> = wanted
            .iter()
            .filter_map(|id| free_here(*id, &BTreeSet::new()))
            .collect();
        if block.is_none()
            && let Some(task) = ranking.crossed(&members, &entry.spec, &ways)
        {
            block = Some(WaitReason::WayCrossed { task });
        }

        match block {
            Some(reason) => {
                for id in wanted {
                    held.entry(id).or_insert(task);
                }
                for c in ends {
                    held_cells.entry(c).or_insert(task);
                }
                decisions.push(Decision::Wait { task, reason });
            }
            None => {
                ways.insert(task, ranking.way(&members, &entry.spec));
                claimed.extend(wanted.iter().copied());
                for c in ends {
                    claimed_cells.entry(c).or_insert(task);
                }
                decisions.push(Decision::Start {
                    task,
                    robots: wanted,
                });
            }
        }
    }
    decisions
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::Topology;

    fn grid() -> Grid {
        Grid::new("q", 12, 6).unwrap()
    }

    fn entry(
        task: TaskId,
        priority: i32,
        from: [u32; 2],
        to: [u32; 2],
        robots: RobotChoice,
    ) -> QueueEntry {
        QueueEntry {
            task,
            spec: ResolvedSpec {
                from: Cell::new(from[0], from[1]),
                to: Cell::new(to[0], to[1]),
                robots,
                topology: Topology::Unidirectional,
                offset_m: 0.25,
                return_trip: false,
                priority,
            },
        }
    }

    fn free_at(g: &Grid, c: [u32; 2]) -> RobotStatus {
        RobotStatus::Free {
            position: g.cell_center_m(Cell::new(c[0], c[1])),
        }
    }

    fn fleet(g: &Grid) -> FleetView {
        let mut f = FleetView::default();
        f.robots.insert(1, free_at(g, [0, 0]));
        f.robots.insert(2, free_at(g, [5, 0]));
        f.robots.insert(3, free_at(g, [10, 0]));
        f.robots.insert(4, free_at(g, [11, 5]));
        f
    }

    #[test]
    fn on_a_corridor_a_count_task_takes_the_robot_whose_way_the_others_can_leave() {
        // A one-cell corridor x = 0 … 9; robots at 3, 5, 7 and 9; a task from 4 to the dead
        // end at 9. The robot at 3 or 5 is nearest the pickup, but the robots beyond them
        // could never get off the way (nothing lies beyond 9); the one at 9 can be the
        // task's, the others fitting into cells 0-3.
        let mut g = Grid::new("line", 10, 2).unwrap();
        for x in 0..10 {
            g.set_blocked(Cell::new(x, 1), true).unwrap();
        }
        let mut f = FleetView::default();
        for (id, x) in [(1, 3), (2, 5), (3, 7), (4, 9)] {
            f.robots.insert(id, free_at(&g, [x, 0]));
        }
        let entries = [entry(1, 0, [4, 0], [9, 0], RobotChoice::Count(1))];
        let d = plan_starts(&entries, &f, corridor_distance_on(&g));
        assert_eq!(
            d,
            vec![Decision::Start {
                task: 1,
                robots: vec![4]
            }]
        );
        // By distance alone (no clearance test) it would be the robot at 3 (one cell away,
        // as is the one at 5; ties go to the lower id).
        let d = plan_starts(&entries, &f, euclidean_on(&g));
        assert_eq!(
            d,
            vec![Decision::Start {
                task: 1,
                robots: vec![1]
            }]
        );
    }

    #[test]
    fn on_a_corridor_a_count_task_whose_robots_would_box_another_in_waits() {
        // Corridor x = 0 … 9; free robots at 2 and 6, robot 3 (another task's, standing) at
        // 4 between them. A two-robot task from 3 to 5 could only take 1 and 2, with robot 3
        // boxed in between on its way: no set can do it, and it waits saying so rather than
        // start a formation that could only block.
        let mut g = Grid::new("line", 10, 2).unwrap();
        for x in 0..10 {
            g.set_blocked(Cell::new(x, 1), true).unwrap();
        }
        let mut f = FleetView::default();
        f.robots.insert(1, free_at(&g, [2, 0]));
        f.robots.insert(2, free_at(&g, [6, 0]));
        f.robots.insert(3, RobotStatus::Busy { task: Some(9) });
        f.positions.insert(3, g.cell_center_m(Cell::new(4, 0)));
        let entries = [entry(1, 0, [3, 0], [5, 0], RobotChoice::Count(2))];
        let d = plan_starts(&entries, &f, corridor_distance_on(&g));
        assert_eq!(
            d,
            vec![Decision::Wait {
                task: 1,
                reason: WaitReason::NoClearWay { needed: 2 }
            }]
        );
        assert_eq!(
            WaitReason::NoClearWay { needed: 2 }.to_string(),
            "no 2 free robots whose way the other robots can leave"
        );
        // With robot 3 gone, 1 and 2 start.
        f.positions.clear();
        f.robots.remove(&3);
        let d = plan_starts(&entries, &f, corridor_distance_on(&g));
        assert_eq!(
            d,
            vec![Decision::Start {
                task: 1,
                robots: vec![1, 2]
            }]
        );
    }

    #[test]
    fn in_a_corridor_a_task_waits_for_a_started_task_whose_way_it_would_run_into() {
        // A one-cell corridor x = 0 … 9. Task 7 has started: its robot at 6 drives to 9.
        let mut g = Grid::new("line", 10, 2).unwrap();
        for x in 0..10 {
            g.set_blocked(Cell::new(x, 1), true).unwrap();
        }
        let mut f = FleetView::default();
        f.robots.insert(1, free_at(&g, [1, 0]));
        f.robots.insert(2, RobotStatus::Busy { task: Some(7) });
        let started = crate::task::ways::way_cells(&g, Cell::new(6, 0), &[Cell::new(9, 0)], &[]);
        f.ways.insert(7, started);
        // A task from 2 to 8 could only get there through task 7's way: it waits.
        let entries = [
            entry(1, 0, [2, 0], [8, 0], RobotChoice::Count(1)),
            entry(2, 0, [0, 0], [3, 0], RobotChoice::Count(1)),
        ];
        let d = plan_starts(&entries, &f, corridor_distance_on(&g));
        assert_eq!(
            d[0],
            Decision::Wait {
                task: 1,
                reason: WaitReason::WayCrossed { task: 7 }
            }
        );
        assert_eq!(
            WaitReason::WayCrossed { task: 7 }.to_string(),
            "its way runs through the way task 7 has still to drive, with no way round"
        );
        // Task 2 stays left of it, but task 1 holds the only free robot.
        assert!(matches!(d[1], Decision::Wait { task: 2, .. }));
        // Once task 7 has ended, task 1 starts.
        f.ways.clear();
        let d = plan_starts(&entries[..1], &f, corridor_distance_on(&g));
        assert_eq!(
            d,
            vec![Decision::Start {
                task: 1,
                robots: vec![1]
            }]
        );
        // On open floor the same ways do not hold anyone up.
        let open = grid();
        let mut f = fleet(&open);
        f.ways.insert(
            7,
            crate::task::ways::way_cells(&open, Cell::new(6, 2), &[Cell::new(9, 2)], &[]),
        );
        let d = plan_starts(
            &[entry(1, 0, [2, 2], [11, 2], RobotChoice::Count(1))],
            &f,
            corridor_distance_on(&open),
        );
        assert!(matches!(d[0], Decision::Start { task: 1, .. }), "{d:?}");
    }

    #[test]
    fn priority_then_submission_order_and_nearest_robots() {
        let g = grid();
        let f = fleet(&g);
        let entries = [
            entry(1, 0, [1, 1], [2, 1], RobotChoice::Count(1)),
            entry(2, 5, [10, 1], [10, 3], RobotChoice::Count(2)),
            entry(3, 0, [4, 4], [5, 4], RobotChoice::Count(1)),
        ];
        let d = plan_starts(&entries, &f, euclidean_on(&g));
        assert_eq!(
            d,
            vec![
                // Priority 5 first: robots 3 (at [10,0]) and 4 (at [11,5]) are nearest [10,1].
                Decision::Start {
                    task: 2,
                    robots: vec![3, 4]
                },
                Decision::Start {
                    task: 1,
                    robots: vec![1]
                },
                Decision::Start {
                    task: 3,
                    robots: vec![2]
                },
            ]
        );
    }

    #[test]
    fn busy_offline_and_reserved_give_readable_reasons() {
        let g = grid();
        let mut f = fleet(&g);
        f.robots.insert(2, RobotStatus::Busy { task: Some(9) });
        f.robots.insert(3, RobotStatus::Busy { task: None });
        f.robots.insert(4, RobotStatus::Offline);
        f.reserved
            .insert(4, [Cell::new(7, 2), Cell::new(7, 3)].into());
        let entries = [
            entry(1, 0, [0, 2], [1, 2], RobotChoice::Ids(vec![1, 2, 3])),
            entry(2, 0, [0, 3], [1, 3], RobotChoice::Ids(vec![4])),
            entry(3, 0, [7, 3], [8, 3], RobotChoice::Count(1)),
            entry(4, 0, [0, 4], [1, 4], RobotChoice::Count(2)),
        ];
        let d = plan_starts(&entries, &f, euclidean_on(&g));
        let reasons: Vec<String> = d
            .iter()
            .map(|d| match d {
                Decision::Wait { reason, .. } => reason.to_string(),
                Decision::Start { task, .. } => format!("start {task}"),
            })
            .collect();
        assert_eq!(
            reasons,
            vec![
                "robots 2, 3 busy",
                "robot 4 offline",
                "cells [7, 3] reserved by route 4",
                // Robot 1 is held for task 1 (queued ahead), so none is free for task 4.
                "needs 2 free robots, 0 free",
            ]
        );
    }

    #[test]
    fn a_waiting_task_holds_its_robots_against_tasks_behind_it() {
        let g = grid();
        let mut f = fleet(&g);
        f.robots.insert(2, RobotStatus::Busy { task: Some(9) });
        let entries = [
            // Needs 1 and 2; 2 is busy, so it waits and holds robot 1.
            entry(1, 3, [0, 2], [1, 2], RobotChoice::Ids(vec![1, 2])),
            // Wants robot 1 too: held for task 1.
            entry(2, 0, [0, 3], [1, 3], RobotChoice::Ids(vec![1])),
            // A count of one takes a robot task 1 does not need (4, at [11,5], is nearest [9,4]).
            entry(3, 0, [9, 4], [9, 5], RobotChoice::Count(1)),
        ];
        let d = plan_starts(&entries, &f, euclidean_on(&g));
        assert_eq!(
            d[1],
            Decision::Wait {
                task: 2,
                reason: WaitReason::RobotsHeld {
                    robots: vec![1],
                    task: 1
                }
            }
        );
        assert_eq!(
            d[2],
            Decision::Start {
                task: 3,
                robots: vec![4]
            }
        );
        let held = WaitReason::RobotsHeld {
            robots: vec![1],
            task: 1,
        };
        assert_eq!(held.to_string(), "robot 1 held for task 1, queued ahead");
    }

    #[test]
    fn a_waiting_task_keeps_its_cells_against_tasks_behind_it() {
        let g = grid();
        let mut f = fleet(&g);
        // Task 1's pickup lies in a reserved route: it waits.
        f.reserved
            .insert(7, [Cell::new(3, 3)].into_iter().collect::<BTreeSet<_>>());
        let entries = [
            entry(1, 0, [3, 3], [6, 2], RobotChoice::Count(1)),
            // Its drop-off is task 1's: kept for task 1, although robots are free.
            entry(2, 0, [8, 4], [6, 2], RobotChoice::Count(1)),
            // Other cells: starts.
            entry(3, 0, [9, 4], [9, 5], RobotChoice::Count(1)),
        ];
        let d = plan_starts(&entries, &f, euclidean_on(&g));
        let kept = WaitReason::CellsHeld {
            task: 1,
            cells: vec![[6, 2]],
        };
        assert_eq!(
            d[1],
            Decision::Wait {
                task: 2,
                reason: kept.clone()
            }
        );
        assert!(matches!(d[2], Decision::Start { task: 3, .. }), "{d:?}");
        assert_eq!(
            kept.to_string(),
            "cells [6, 2] held for task 1, queued ahead"
        );
    }

    #[test]
    fn same_pass_starts_do_not_share_robots_or_end_cells() {
        let g = grid();
        let f = fleet(&g);
        let entries = [
            entry(1, 0, [0, 1], [3, 1], RobotChoice::Ids(vec![1])),
            entry(2, 0, [3, 1], [6, 1], RobotChoice::Ids(vec![2])),
            entry(3, 0, [8, 1], [9, 1], RobotChoice::Ids(vec![1])),
            entry(4, 0, [8, 2], [9, 2], RobotChoice::Count(3)),
        ];
        let d = plan_starts(&entries, &f, euclidean_on(&g));
        assert_eq!(
            d[0],
            Decision::Start {
                task: 1,
                robots: vec![1]
            }
        );
        assert_eq!(
            d[1],
            Decision::Wait {
                task: 2,
                reason: WaitReason::CellsClaimed {
                    task: 1,
                    cells: vec![[3, 1]]
                }
            }
        );
        assert_eq!(
            d[2],
            Decision::Wait {
                task: 3,
                reason: WaitReason::RobotsBusy { robots: vec![1] }
            }
        );
        // Robot 2 is held by waiting task 2; robots 3, 4 are free: 2 of 3.
        assert_eq!(
            d[3],
            Decision::Wait {
                task: 4,
                reason: WaitReason::NotEnoughFreeRobots { needed: 3, free: 2 }
            }
        );
    }

    #[test]
    fn a_waiting_count_task_holds_the_nearest_free_robots() {
        let g = grid();
        let mut f = fleet(&g);
        f.robots.insert(4, RobotStatus::Busy { task: Some(9) });
        let entries = [
            // Priority 2 needs 4 robots; 3 are free: it waits and holds 1, 2, 3.
            entry(1, 2, [0, 1], [1, 1], RobotChoice::Count(4)),
            // A single-robot task behind it gets none of them.
            entry(2, 0, [6, 4], [7, 4], RobotChoice::Count(1)),
        ];
        let d = plan_starts(&entries, &f, euclidean_on(&g));
        assert_eq!(
            d,
            vec![
                Decision::Wait {
                    task: 1,
                    reason: WaitReason::NotEnoughFreeRobots { needed: 4, free: 3 }
                },
                Decision::Wait {
                    task: 2,
                    reason: WaitReason::NotEnoughFreeRobots { needed: 1, free: 0 }
                },
            ]
        );
        if let Decision::Wait { reason, .. } = &d[1] {
            assert_eq!(reason.to_string(), "needs 1 free robot, 0 free");
        }
        // When robot 4 comes free, task 1 starts first and task 2 still waits.
        f.robots.insert(4, free_at(&g, [11, 5]));
        let d = plan_starts(&entries, &f, euclidean_on(&g));
        assert!(matches!(&d[0], Decision::Start { task: 1, robots } if robots.len() == 4));
        assert!(matches!(d[1], Decision::Wait { task: 2, .. }));
    }

    #[test]
    fn entries_come_from_stored_tasks() {
        let g = grid();
        let spec: crate::task::TaskSpec =
            serde_json::from_str(r#"{"from": [1, 1], "to": [3, 1], "robots": [2]}"#).unwrap();
        let fleet_ids: BTreeSet<u32> = [1, 2].into();
        let e = QueueEntry::from_task(&Task::new(5, spec.clone(), 0), &g, &fleet_ids).unwrap();
        assert_eq!(
            (e.task, e.spec.from, e.spec.to),
            (5, Cell::new(1, 1), Cell::new(3, 1))
        );
        let small = Grid::new("s", 2, 2).unwrap();
        assert_eq!(
            QueueEntry::from_task(&Task::new(5, spec, 0), &small, &fleet_ids)
                .unwrap_err()
                .code(),
            "cell_outside_map"
        );
    }

    proptest::proptest! {
        #[test]
        fn starts_never_share_robots_and_use_only_free_ones(
            statuses in proptest::collection::vec(0u8..4, 1..8),
            tasks in proptest::collection::vec(
                (-2i32..3, 0u32..12, 0u32..6, 0u32..12, 0u32..6, proptest::bool::ANY, 1usize..4),
                0..10,
            ),
            reserved in proptest::collection::vec((0u32..12, 0u32..6), 0..6),
        ) {
            let g = grid();
            let mut f = FleetView::default();
            for (i, s) in statuses.iter().enumerate() {
                let id = i as u32 + 1;
                let st = match s {
                    0 | 1 => free_at(&g, [(i as u32 * 3) % 12, i as u32 % 6]),
                    2 => RobotStatus::Busy { task: None },
                    _ => RobotStatus::Offline,
                };
                f.robots.insert(id, st);
            }
            f.reserved.insert(77, reserved.iter().map(|&(x, y)| Cell::new(x, y)).collect());
            let entries: Vec<QueueEntry> = tasks
                .iter()
                .enumerate()
                .map(|(i, &(p, fx, fy, tx, ty, by_id, n))| {
                    let robots = if by_id {
                        RobotChoice::Ids((1..=n as u32).collect())
                    } else {
                        RobotChoice::Count(n)
                    };
                    entry(i as u64 + 1, p, [fx, fy], [tx, ty], robots)
                })
                .collect();
            let d = plan_starts(&entries, &f, euclidean_on(&g));
            proptest::prop_assert_eq!(d.len(), entries.len());
            let mut used = BTreeSet::new();
            let mut ends = BTreeSet::new();
            for dec in &d {
                if let Decision::Start { task, robots } = dec {
                    let e = entries.iter().find(|e| e.task == *task).unwrap();
                    proptest::prop_assert_eq!(robots.len(), e.spec.robot_count());
                    for r in robots {
                        proptest::prop_assert!(used.insert(*r), "robot {} twice", r);
                        proptest::prop_assert!(
                            matches!(f.robots.get(r), Some(RobotStatus::Free { .. })),
                            "robot {} not free", r
                        );
                    }
                    for c in [e.spec.from, e.spec.to] {
                        proptest::prop_assert!(!f.reserved[&77].contains(&c));
                        proptest::prop_assert!(ends.insert(c) || e.spec.from == e.spec.to);
                    }
                }
            }
            // Pass order is priority (desc) then id (asc).
            let keys: Vec<(i32, u64)> = d
                .iter()
                .map(|dec| {
                    let t = match dec {
                        Decision::Start { task, .. } | Decision::Wait { task, .. } => *task,
                    };
                    let e = entries.iter().find(|e| e.task == t).unwrap();
                    (-e.spec.priority, t)
                })
                .collect();
            let mut sorted = keys.clone();
            sorted.sort();
            proptest::prop_assert_eq!(keys, sorted);
        }
    }

    #[test]
    fn wait_reasons_serialise_with_a_kind_tag() {
        let r = WaitReason::CellsReserved {
            route: 4,
            cells: vec![[1, 2]],
        };
        let j = serde_json::to_value(&r).unwrap();
        assert_eq!(j["kind"], "cells_reserved");
        assert_eq!(serde_json::from_value::<WaitReason>(j).unwrap(), r);
    }
}
