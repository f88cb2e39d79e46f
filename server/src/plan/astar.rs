//! A* on occupancy grids (thesis §2.8, Algorithm 1): `f(n) = g(n) + h(n)`.
//!
//! 4-connected moves cost 1 (the thesis's model); 8-connected moves add diagonals of cost
//! √2 that may not cut corners (both orthogonal neighbours must be free). Heuristics:
//! Manhattan `|dx| + |dy|`, Euclidean `√(dx² + dy²)` and octile
//! `max − min + √2·min`; all are admissible and consistent on 4-connected grids, Euclidean
//! and octile on 8-connected grids (Manhattan overestimates there and is refused with
//! [`PlanError::InadmissibleHeuristic`]). The search stops when the goal is taken from the
//! open list, so every returned path is optimal.
//!
//! Speed: per-cell state lives in flat arrays indexed by the row-major cell index and is
//! reused across queries; a generation stamp marks which entries belong to the current
//! query, so nothing is cleared between queries. The open list is a binary heap ordered by
//! `f`, ties broken towards larger `g` (deeper nodes), which on grids with many equal-cost
//! paths expands far fewer nodes.

use crate::map::{Cell, Grid};
use crate::plan::cellset::CellSet;
use serde::{Deserialize, Serialize};
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::f64::consts::SQRT_2;
use std::fmt;
use std::str::FromStr;

/// Which neighbours a cell has. Serde and [`FromStr`]: `"4"` / `"8"` (also `"four"` /
/// `"eight"` when parsing).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Connectivity {
    /// Up, down, left, right; each move costs 1 (the thesis's grid).
    #[default]
    #[serde(rename = "4", alias = "four")]
    Four,
    /// Also the four diagonals, cost √2, without cutting corners.
    #[serde(rename = "8", alias = "eight")]
    Eight,
}

impl Connectivity {
    /// `"4"` or `"8"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Connectivity::Four => "4",
            Connectivity::Eight => "8",
        }
    }
}

impl fmt::Display for Connectivity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A planner option string that names no known value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} `{value}` (expected {expected})")]
pub struct ParseOptionError {
    /// Which option.
    pub what: &'static str,
    /// The text given.
    pub value: String,
    /// The accepted values.
    pub expected: &'static str,
}

impl FromStr for Connectivity {
    type Err = ParseOptionError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "4" | "four" => Ok(Connectivity::Four),
            "8" | "eight" => Ok(Connectivity::Eight),
            _ => Err(ParseOptionError {
                what: "connectivity",
                value: s.to_string(),
                expected: "4 or 8",
            }),
        }
    }
}

/// The A* heuristic `h(n)` (thesis §2.8). Serde and [`FromStr`]: lower-case names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Heuristic {
    /// `|dx| + |dy|` (4-connected only).
    #[default]
    Manhattan,
    /// `√(dx² + dy²)`.
    Euclidean,
    /// `max(dx, dy) − min(dx, dy) + √2·min(dx, dy)`: exact on an open 8-connected grid.
    Octile,
}

impl Heuristic {
    /// The lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Heuristic::Manhattan => "manhattan",
            Heuristic::Euclidean => "euclidean",
            Heuristic::Octile => "octile",
        }
    }

    /// The estimate for absolute offsets `dx`, `dy` (cells) to the goal.
    #[inline]
    pub fn estimate(self, dx: f64, dy: f64) -> f64 {
        match self {
            Heuristic::Manhattan => dx + dy,
            Heuristic::Euclidean => (dx * dx + dy * dy).sqrt(),
            Heuristic::Octile => {
                let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
                (hi - lo) + lo * SQRT_2
            }
        }
    }
}

impl fmt::Display for Heuristic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Heuristic {
    type Err = ParseOptionError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "manhattan" => Ok(Heuristic::Manhattan),
            "euclidean" => Ok(Heuristic::Euclidean),
            "octile" => Ok(Heuristic::Octile),
            _ => Err(ParseOptionError {
                what: "heuristic",
                value: s.to_string(),
                expected: "manhattan, euclidean or octile",
            }),
        }
    }
}

/// How to search. Default: 4-connected with the Manhattan heuristic (the thesis's set-up).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct PlanOptions {
    /// Neighbourhood.
    pub connectivity: Connectivity,
    /// Heuristic.
    pub heuristic: Heuristic,
}

impl PlanOptions {
    /// Options with the given neighbourhood and heuristic.
    pub const fn new(connectivity: Connectivity, heuristic: Heuristic) -> Self {
        Self {
            connectivity,
            heuristic,
        }
    }

    /// The natural heuristic for a neighbourhood: Manhattan for 4, octile for 8.
    pub const fn for_connectivity(connectivity: Connectivity) -> Self {
        let heuristic = match connectivity {
            Connectivity::Four => Heuristic::Manhattan,
            Connectivity::Eight => Heuristic::Octile,
        };
        Self::new(connectivity, heuristic)
    }

    /// Refuses combinations whose heuristic overestimates (Manhattan on 8-connected grids).
    pub fn validate(&self) -> Result<(), PlanError> {
        if self.connectivity == Connectivity::Eight && self.heuristic == Heuristic::Manhattan {
            return Err(PlanError::InadmissibleHeuristic {
                heuristic: self.heuristic,
                connectivity: self.connectivity,
            });
        }
        Ok(())
    }
}

/// A planned path: the cells from start to goal inclusive and its cost (moves of 1 and √2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// Cells from start to goal, each a neighbour of the previous one.
    pub cells: Vec<Cell>,
    /// Sum of the move costs: straight moves 1, diagonal moves √2.
    pub cost: f64,
}

impl Path {
    /// The cost of a cell sequence: `straight + √2 · diagonal` moves.
    pub fn cost_of(cells: &[Cell]) -> f64 {
        let diagonal = cells
            .windows(2)
            .filter(|w| w[0].x != w[1].x && w[0].y != w[1].y)
            .count();
        let moves = cells.len().saturating_sub(1);
        (moves - diagonal) as f64 + diagonal as f64 * SQRT_2
    }
}

/// Why a query cannot be planned at all. "No path" is not an error: it is `Ok(None)`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The start cell lies outside the map.
    #[error("start cell ({}, {}) is outside the {width}x{height} map", .cell.x, .cell.y)]
    StartOutside {
        /// The start asked for.
        cell: Cell,
        /// Map width.
        width: u32,
        /// Map height.
        height: u32,
    },
    /// The goal cell lies outside the map.
    #[error("goal cell ({}, {}) is outside the {width}x{height} map", .cell.x, .cell.y)]
    GoalOutside {
        /// The goal asked for.
        cell: Cell,
        /// Map width.
        width: u32,
        /// Map height.
        height: u32,
    },
    /// The start cell is an obstacle.
    #[error("start cell ({}, {}) is blocked", .0.x, .0.y)]
    StartBlocked(Cell),
    /// The goal cell is an obstacle.
    #[error("goal cell ({}, {}) is blocked", .0.x, .0.y)]
    GoalBlocked(Cell),
    /// The heuristic overestimates on this neighbourhood, so A* would not be optimal.
    #[error(
        "the {heuristic} heuristic overestimates on {connectivity}-connected grids (use octile or euclidean)"
    )]
    InadmissibleHeuristic {
        /// The heuristic asked for.
        heuristic: Heuristic,
        /// The neighbourhood asked for.
        connectivity: Connectivity,
    },
    /// A cell set or reservation table was sized for another map.
    #[error("cell set for a {set_width}x{set_height} map used with a {width}x{height} map")]
    SizeMismatch {
        /// The set's width.
        set_width: u32,
        /// The set's height.
        set_height: u32,
        /// The map's width.
        width: u32,
        /// The map's height.
        height: u32,
    },
}

/// Integer cost of a straight move in the scaled searches (2³²).
const STRAIGHT: u64 = 1 << 32;
/// Integer cost of a diagonal move: ⌈√2 · 2³²⌉. Rounding up keeps the Euclidean heuristic
/// admissible; the error (< 2⁻³² per move) cannot reorder two different real costs
/// `a + b√2` unless a path has tens of thousands of diagonal moves.
const DIAGONAL: u64 = 6_074_001_000;

/// A heuristic in integer cost units for absolute offsets in cells.
trait Estimate {
    fn estimate(&self, dx: u64, dy: u64) -> u64;
}

/// Manhattan in scaled units.
struct ScaledManhattan;
impl Estimate for ScaledManhattan {
    #[inline(always)]
    fn estimate(&self, dx: u64, dy: u64) -> u64 {
        (dx + dy) * STRAIGHT
    }
}

/// Octile in scaled units: exact on an open 8-connected grid.
struct ScaledOctile;
impl Estimate for ScaledOctile {
    #[inline(always)]
    fn estimate(&self, dx: u64, dy: u64) -> u64 {
        let (lo, hi) = if dx < dy { (dx, dy) } else { (dy, dx) };
        (hi - lo) * STRAIGHT + lo * DIAGONAL
    }
}

/// Euclidean in scaled units, rounded down (and one unit less, against float rounding),
/// which keeps it admissible and consistent.
struct ScaledEuclidean;
impl Estimate for ScaledEuclidean {
    #[inline(always)]
    fn estimate(&self, dx: u64, dy: u64) -> u64 {
        let e = ((dx * dx + dy * dy) as f64).sqrt() * STRAIGHT as f64;
        (e as u64).saturating_sub(1)
    }
}

/// An open-list entry; the heap's maximum is the smallest `f`, then the largest `g`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Open {
    f: u64,
    g: u64,
    node: u32,
}

impl Ord for Open {
    #[inline]
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.cmp(&self.f).then_with(|| self.g.cmp(&other.g))
    }
}

impl PartialOrd for Open {
    #[inline]
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// A reusable A* search: keeps its per-cell buffers between queries (any map size).
///
/// Costs are exact integers inside the search: unit moves for 4-connected Manhattan
/// (searched with a bucket queue, one LIFO bucket per `f` value, which prefers the most
/// recently reached — deepest — node among equal `f`), `2³²`-scaled moves otherwise
/// (binary heap, ties towards larger `g`). Exact integer ties are what make the
/// larger-`g` tie-break effective; the reported [`Path::cost`] is computed from the moves.
#[derive(Debug, Clone, Default)]
pub struct Planner {
    g: Vec<u64>,
    parent: Vec<u32>,
    stamp: Vec<u32>,
    generation: u32,
    heap: BinaryHeap<Open>,
    buckets: Vec<Vec<u32>>,
    expanded: usize,
}

impl Planner {
    /// A planner with empty buffers (they grow on the first query).
    pub fn new() -> Self {
        Self::default()
    }

    /// Nodes expanded by the last query.
    pub fn last_expanded(&self) -> usize {
        self.expanded
    }

    /// Plans an optimal path from `start` to `goal`, treating the cells of `blocked_extra`
    /// (e.g. reservations) as obstacles too. `Ok(None)` when no path exists — also when
    /// `start` or `goal` is in `blocked_extra`. Errors: start/goal outside the map or
    /// blocked by the map, an inadmissible heuristic, a cell set of another size.
    pub fn find(
        &mut self,
        grid: &Grid,
        start: Cell,
        goal: Cell,
        opts: &PlanOptions,
        blocked_extra: Option<&CellSet>,
    ) -> Result<Option<Path>, PlanError> {
        opts.validate()?;
        let (width, height) = (grid.width(), grid.height());
        if !grid.contains(start) {
            return Err(PlanError::StartOutside {
                cell: start,
                width,
                height,
            });
        }
        if !grid.contains(goal) {
            return Err(PlanError::GoalOutside {
                cell: goal,
                width,
                height,
            });
        }
        if grid.is_blocked(start) {
            return Err(PlanError::StartBlocked(start));
        }
        if grid.is_blocked(goal) {
            return Err(PlanError::GoalBlocked(goal));
        }
        if let Some(extra) = blocked_extra {
            if !extra.fits(grid) {
                return Err(PlanError::SizeMismatch {
                    set_width: extra.width(),
                    set_height: extra.height(),
                    width,
                    height,
                });
            }
            if extra.contains(start) || extra.contains(goal) {
                return Ok(None);
            }
        }
        self.expanded = 0;
        if start == goal {
            return Ok(Some(Path {
                cells: vec![start],
                cost: 0.0,
            }));
        }
        self.begin(grid.len());
        let blocked = grid.blocked_cells();
        let q = Query {
            width,
            height,
            start: grid.index(start),
            goal: grid.index(goal),
        };
        use Connectivity::{Eight, Four};
        use Heuristic::{Euclidean, Manhattan, Octile};
        let found = match blocked_extra {
            None => {
                let free = |i: usize| !blocked[i];
                match (opts.connectivity, opts.heuristic) {
                    (Four, Manhattan) => self.search_buckets(&q, free),
                    (Four, Euclidean) => self.search_heap::<false>(&q, free, ScaledEuclidean),
                    (Four, Octile) => self.search_heap::<false>(&q, free, ScaledOctile),
                    (Eight, Euclidean) => self.search_heap::<true>(&q, free, ScaledEuclidean),
                    (Eight, Octile) => self.search_heap::<true>(&q, free, ScaledOctile),
                    (Eight, Manhattan) => self.search_heap::<true>(&q, free, ScaledManhattan),
                }
            }
            Some(e) => {
                let free = |i: usize| !blocked[i] && !e.contains_index(i);
                match (opts.connectivity, opts.heuristic) {
                    (Four, Manhattan) => self.search_buckets(&q, free),
                    (Four, Euclidean) => self.search_heap::<false>(&q, free, ScaledEuclidean),
                    (Four, Octile) => self.search_heap::<false>(&q, free, ScaledOctile),
                    (Eight, Euclidean) => self.search_heap::<true>(&q, free, ScaledEuclidean),
                    (Eight, Octile) => self.search_heap::<true>(&q, free, ScaledOctile),
                    (Eight, Manhattan) => self.search_heap::<true>(&q, free, ScaledManhattan),
                }
            }
        };
        if !found {
            return Ok(None);
        }
        let mut cells = Vec::new();
        let mut at = q.goal;
        // A parent chain is at most one entry per cell long; the bound guards the loop.
        for _ in 0..grid.len() {
            cells.push(grid.cell_of_index(at));
            if at == q.start {
                break;
            }
            at = self.parent[at] as usize;
        }
        cells.reverse();
        let cost = Path::cost_of(&cells);
        Ok(Some(Path { cells, cost }))
    }

    /// Sizes the buffers for `n` cells and starts a new generation.
    fn begin(&mut self, n: usize) {
        if self.stamp.len() != n {
            self.stamp = vec![0; n];
            self.g = vec![0; n];
            self.parent = vec![0; n];
            self.generation = 0;
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.fill(0);
            self.generation = 1;
        }
    }

    /// A* with a binary heap and scaled integer costs; returns whether the goal was
    /// reached. `free(i)` says whether the cell with index `i` may be entered.
    #[inline(always)]
    fn search_heap<const EIGHT: bool>(
        &mut self,
        q: &Query,
        free: impl Fn(usize) -> bool,
        heur: impl Estimate,
    ) -> bool {
        let generation = self.generation;
        let (width, height, w) = (q.width, q.height, q.width as usize);
        let (gx, gy) = ((q.goal % w) as u64, (q.goal / w) as u64);
        let h = |x: u32, y: u32| heur.estimate((x as u64).abs_diff(gx), (y as u64).abs_diff(gy));
        let Planner {
            g: gs,
            parent,
            stamp,
            heap: open,
            expanded,
            ..
        } = self;
        open.clear();
        stamp[q.start] = generation;
        gs[q.start] = 0;
        parent[q.start] = q.start as u32;
        open.push(Open {
            f: h((q.start % w) as u32, (q.start / w) as u32),
            g: 0,
            node: q.start as u32,
        });
        macro_rules! relax {
            ($from:expr, $ng:expr, $i:expr, $x:expr, $y:expr) => {{
                let (i, ng) = ($i, $ng);
                if stamp[i] != generation || ng < gs[i] {
                    stamp[i] = generation;
                    gs[i] = ng;
                    parent[i] = $from;
                    open.push(Open {
                        f: ng + h($x, $y),
                        g: ng,
                        node: i as u32,
                    });
                }
            }};
        }
        while let Some(Open { g, node, .. }) = open.pop() {
            let n = node as usize;
            if g > gs[n] {
                continue;
            }
            if n == q.goal {
                return true;
            }
            *expanded += 1;
            let x = node % width;
            let y = node / width;
            let east = x + 1 < width && free(n + 1);
            let west = x > 0 && free(n - 1);
            let south = y + 1 < height && free(n + w);
            let north = y > 0 && free(n - w);
            let ng = g + STRAIGHT;
            if east {
                relax!(node, ng, n + 1, x + 1, y);
            }
            if west {
                relax!(node, ng, n - 1, x - 1, y);
            }
            if south {
                relax!(node, ng, n + w, x, y + 1);
            }
            if north {
                relax!(node, ng, n - w, x, y - 1);
            }
            if EIGHT {
                let nd = g + DIAGONAL;
                if south && east && free(n + w + 1) {
                    relax!(node, nd, n + w + 1, x + 1, y + 1);
                }
                if south && west && free(n + w - 1) {
                    relax!(node, nd, n + w - 1, x - 1, y + 1);
                }
                if north && east && free(n - w + 1) {
                    relax!(node, nd, n - w + 1, x + 1, y - 1);
                }
                if north && west && free(n - w - 1) {
                    relax!(node, nd, n - w - 1, x - 1, y - 1);
                }
            }
        }
        false
    }

    /// A* for 4-connected unit moves with the Manhattan heuristic, using a bucket queue:
    /// bucket `k` holds the nodes with `f = h(start) + k`, each bucket a LIFO stack. The
    /// heuristic is consistent, so the smallest non-empty bucket never moves backwards.
    fn search_buckets(&mut self, q: &Query, free: impl Fn(usize) -> bool) -> bool {
        let generation = self.generation;
        let (width, height, w) = (q.width, q.height, q.width as usize);
        let (gx, gy) = (q.goal % w, q.goal / w);
        let h = |x: u32, y: u32| (x as usize).abs_diff(gx) + (y as usize).abs_diff(gy);
        let Planner {
            g: gs,
            parent,
            stamp,
            buckets,
            expanded,
            ..
        } = self;
        let f0 = h((q.start % w) as u32, (q.start / w) as u32);
        stamp[q.start] = generation;
        gs[q.start] = 0;
        parent[q.start] = q.start as u32;
        if buckets.is_empty() {
            buckets.push(Vec::new());
        }
        buckets[0].push(q.start as u32);
        let mut top = 0usize; // highest bucket that may hold entries
        let mut cur = 0usize;
        let mut found = false;
        macro_rules! relax {
            ($from:expr, $ng:expr, $i:expr, $x:expr, $y:expr) => {{
                let (i, ng) = ($i, $ng);
                if stamp[i] != generation || ng < gs[i] {
                    stamp[i] = generation;
                    gs[i] = ng;
                    parent[i] = $from;
                    let k = ng as usize + h($x, $y) - f0;
                    if k >= buckets.len() {
                        buckets.resize_with(k + 1, Vec::new);
                    }
                    buckets[k].push(i as u32);
                    top = top.max(k);
                }
            }};
        }
        'search: while cur <= top {
            while let Some(node) = buckets[cur].pop() {
                let n = node as usize;
                let x = node % width;
                let y = node / width;
                let g = gs[n];
                if g as usize + h(x, y) != f0 + cur {
                    continue; // stale: the node was reached more cheaply since
                }
                if n == q.goal {
                    found = true;
                    break 'search;
                }
                *expanded += 1;
                let ng = g + 1;
                if x + 1 < width && free(n + 1) {
                    relax!(node, ng, n + 1, x + 1, y);
                }
                if x > 0 && free(n - 1) {
                    relax!(node, ng, n - 1, x - 1, y);
                }
                if y + 1 < height && free(n + w) {
                    relax!(node, ng, n + w, x, y + 1);
                }
                if y > 0 && free(n - w) {
                    relax!(node, ng, n - w, x, y - 1);
                }
            }
            cur += 1;
        }
        for b in buckets.iter_mut().take(top + 1).skip(cur.min(top + 1)) {
            b.clear();
        }
        found
    }
}

/// The cell indices and map size of one query.
struct Query {
    width: u32,
    height: u32,
    start: usize,
    goal: usize,
}

/// One-shot A*: an optimal path from `start` to `goal`, `Ok(None)` when there is none.
/// Use a [`Planner`] to reuse buffers across many queries.
pub fn astar(
    grid: &Grid,
    start: Cell,
    goal: Cell,
    opts: &PlanOptions,
) -> Result<Option<Path>, PlanError> {
    Planner::new().find(grid, start, goal, opts, None)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::reference::{arb_grid, assert_valid_path, free_cell, reference_cost};
    use proptest::prelude::*;

    fn thesis_map() -> Grid {
        crate::map::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../maps/thesis-5x5.map"
        ))
        .unwrap()
    }

    /// Letters A..Y row by row, as in the thesis's Fig. 2.3.
    fn letters(cells: &[Cell]) -> String {
        cells
            .iter()
            .map(|c| (b'A' + (c.y * 5 + c.x) as u8) as char)
            .collect()
    }

    #[test]
    fn worked_example_cost_8_one_of_the_two_shortest() {
        let g = thesis_map();
        let (a, y) = (g.station("A").unwrap(), g.station("Y").unwrap());
        for h in [
            Heuristic::Manhattan,
            Heuristic::Euclidean,
            Heuristic::Octile,
        ] {
            let opts = PlanOptions::new(Connectivity::Four, h);
            let p = astar(&g, a, y, &opts).unwrap().unwrap();
            assert_eq!(p.cost, 8.0);
            let route = letters(&p.cells);
            assert!(route == "AFGHINOTY" || route == "AFGHMNOTY", "{h}: {route}");
        }
    }

    #[test]
    fn bad_queries_are_typed_errors() {
        let g = thesis_map();
        let o = PlanOptions::default();
        let a = Cell::new(0, 0);
        assert_eq!(
            astar(&g, Cell::new(5, 0), a, &o),
            Err(PlanError::StartOutside {
                cell: Cell::new(5, 0),
                width: 5,
                height: 5
            })
        );
        assert!(matches!(
            astar(&g, a, Cell::new(0, 9), &o),
            Err(PlanError::GoalOutside { .. })
        ));
        assert_eq!(
            astar(&g, Cell::new(1, 0), a, &o),
            Err(PlanError::StartBlocked(Cell::new(1, 0)))
        );
        assert_eq!(
            astar(&g, a, Cell::new(2, 0), &o),
            Err(PlanError::GoalBlocked(Cell::new(2, 0)))
        );
        let bad = PlanOptions::new(Connectivity::Eight, Heuristic::Manhattan);
        assert!(matches!(
            astar(&g, a, a, &bad),
            Err(PlanError::InadmissibleHeuristic { .. })
        ));
        let msg = astar(&g, Cell::new(1, 0), a, &o).unwrap_err().to_string();
        assert_eq!(msg, "start cell (1, 0) is blocked");
    }

    #[test]
    fn no_path_is_none_and_start_equals_goal_is_zero() {
        let g = thesis_map();
        let o = PlanOptions::default();
        // Blocking F walls A in: A's other neighbour B is an obstacle.
        let mut walled = g.clone();
        walled.set_blocked(Cell::new(0, 1), true).unwrap();
        assert_eq!(
            astar(&walled, Cell::new(0, 0), Cell::new(4, 4), &o),
            Ok(None)
        );
        let p = astar(&g, Cell::new(3, 1), Cell::new(3, 1), &o)
            .unwrap()
            .unwrap();
        assert_eq!((p.cells, p.cost), (vec![Cell::new(3, 1)], 0.0));
    }

    #[test]
    fn eight_connected_takes_diagonals_but_never_cuts_corners() {
        let open = Grid::new("o", 3, 3).unwrap();
        let o8 = PlanOptions::for_connectivity(Connectivity::Eight);
        let p = astar(&open, Cell::new(0, 0), Cell::new(2, 2), &o8)
            .unwrap()
            .unwrap();
        assert_eq!(p.cells.len(), 3);
        assert!((p.cost - 2.0 * SQRT_2).abs() < 1e-12);
        let mut corner = Grid::new("c", 2, 2).unwrap();
        corner.set_blocked(Cell::new(1, 0), true).unwrap();
        let p = astar(&corner, Cell::new(0, 0), Cell::new(1, 1), &o8)
            .unwrap()
            .unwrap();
        assert_eq!(
            p.cells,
            vec![Cell::new(0, 0), Cell::new(0, 1), Cell::new(1, 1)]
        );
        assert_eq!(p.cost, 2.0);
    }

    #[test]
    fn extra_blocked_cells_are_avoided() {
        let g = thesis_map();
        let o = PlanOptions::default();
        let mut extra = CellSet::for_grid(&g);
        extra.insert(Cell::new(3, 1)); // I: forces the way through M.
        let mut planner = Planner::new();
        let p = planner
            .find(&g, Cell::new(0, 0), Cell::new(4, 4), &o, Some(&extra))
            .unwrap()
            .unwrap();
        assert_eq!(letters(&p.cells), "AFGHMNOTY");
        extra.insert(Cell::new(2, 2));
        assert_eq!(
            planner.find(&g, Cell::new(0, 0), Cell::new(4, 4), &o, Some(&extra)),
            Ok(None)
        );
        extra.insert(Cell::new(0, 0));
        assert_eq!(
            planner.find(&g, Cell::new(0, 0), Cell::new(3, 0), &o, Some(&extra)),
            Ok(None)
        );
        let other = CellSet::with_size(4, 4);
        assert!(matches!(
            planner.find(&g, Cell::new(0, 0), Cell::new(3, 0), &o, Some(&other)),
            Err(PlanError::SizeMismatch { .. })
        ));
    }

    #[test]
    fn options_parse_and_serialise() {
        assert_eq!("8".parse::<Connectivity>(), Ok(Connectivity::Eight));
        assert_eq!("four".parse::<Connectivity>(), Ok(Connectivity::Four));
        assert!("6".parse::<Connectivity>().is_err());
        assert_eq!("Octile".parse::<Heuristic>(), Ok(Heuristic::Octile));
        assert!("chebyshev".parse::<Heuristic>().is_err());
        let o = PlanOptions::new(Connectivity::Eight, Heuristic::Euclidean);
        let json = serde_json::to_string(&o).unwrap();
        assert_eq!(json, r#"{"connectivity":"8","heuristic":"euclidean"}"#);
        assert_eq!(serde_json::from_str::<PlanOptions>(&json).unwrap(), o);
        let alias: PlanOptions = serde_json::from_str(r#"{"connectivity":"eight"}"#).unwrap();
        assert_eq!(alias.connectivity, Connectivity::Eight);
        assert_eq!(alias.heuristic, Heuristic::Manhattan);
    }

    /// `maps/warehouse-161x63.scen` holds the benchmark's 200 queries (seed 2026) with
    /// their 4-connected optimal costs. `CONVOY_REGENERATE_MAPS=1` rewrites it.
    #[test]
    fn committed_benchmark_scenario_matches_generator() {
        use crate::map::generate::{WarehouseLayout, random_free_pairs, warehouse};
        use crate::map::movingai::{ScenarioQuery, parse_scen, write_scen};
        let g = warehouse("warehouse-161x63", &WarehouseLayout::BENCHMARK).unwrap();
        let mut planner = Planner::new();
        let queries: Vec<ScenarioQuery> = random_free_pairs(&g, 200, 2026)
            .into_iter()
            .enumerate()
            .map(|(i, (s, t))| {
                let p = planner
                    .find(&g, s, t, &PlanOptions::default(), None)
                    .unwrap();
                ScenarioQuery {
                    bucket: (i / 10) as u32,
                    map: "warehouse-161x63.map".into(),
                    map_width: g.width(),
                    map_height: g.height(),
                    start: s,
                    goal: t,
                    optimal_length: p.map_or(0.0, |p| p.cost),
                    line: i + 2,
                }
            })
            .collect();
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../maps/warehouse-161x63.scen");
        if std::env::var_os("CONVOY_REGENERATE_MAPS").is_some() {
            std::fs::write(path, write_scen(&queries)).unwrap();
        }
        let text = std::fs::read_to_string(path).unwrap();
        assert_eq!(text, write_scen(&queries));
        assert_eq!(parse_scen(&text).unwrap(), queries);
    }

    fn all_options() -> Vec<PlanOptions> {
        vec![
            PlanOptions::new(Connectivity::Four, Heuristic::Manhattan),
            PlanOptions::new(Connectivity::Four, Heuristic::Euclidean),
            PlanOptions::new(Connectivity::Four, Heuristic::Octile),
            PlanOptions::new(Connectivity::Eight, Heuristic::Octile),
            PlanOptions::new(Connectivity::Eight, Heuristic::Euclidean),
        ]
    }

    proptest! {
        /// A* cost equals BFS (4-connected) / Dijkstra (8-connected) on random grids, the
        /// path is a valid move sequence whose cost is the reported one, and one reused
        /// planner gives the same answers as fresh ones.
        #[test]
        fn astar_matches_reference(
            grid in arb_grid(24),
            queries in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0), 1..6),
        ) {
            let mut planner = Planner::new();
            for (ps, pg) in queries {
                let (Some(s), Some(t)) = (free_cell(&grid, ps), free_cell(&grid, pg)) else {
                    continue;
                };
                for o in all_options() {
                    let want = reference_cost(&grid, None, s, t, o.connectivity);
                    let got = planner.find(&grid, s, t, &o, None).unwrap();
                    match (want, &got) {
                        (None, None) => {}
                        (Some(w), Some(p)) => {
                            prop_assert!((p.cost - w).abs() < 1e-9, "{o:?}: {} vs {w}", p.cost);
                            prop_assert_eq!(p.cells.first(), Some(&s));
                            prop_assert_eq!(p.cells.last(), Some(&t));
                            assert_valid_path(&grid, None, &p.cells, o.connectivity);
                            prop_assert!((Path::cost_of(&p.cells) - p.cost).abs() < 1e-12);
                        }
                        _ => prop_assert!(false, "{o:?}: reference {want:?}, astar {got:?}"),
                    }
                    prop_assert_eq!(astar(&grid, s, t, &o).unwrap(), got);
                }
            }
        }
    }
}
