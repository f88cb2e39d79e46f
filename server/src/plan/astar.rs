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

/// An open-list entry; the heap's maximum is the smallest `f`, then the largest `g`.
#[derive(Debug, Clone, Copy)]
struct Open {
    f: f64,
    g: f64,
    node: u32,
}

impl Ord for Open {
    #[inline]
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| self.g.total_cmp(&other.g))
    }
}

impl PartialOrd for Open {
    #[inline]
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl PartialEq for Open {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Open {}

/// A reusable A* search: keeps its per-cell buffers between queries (any map size).
#[derive(Debug, Clone, Default)]
pub struct Planner {
    g: Vec<f64>,
    parent: Vec<u32>,
    stamp: Vec<u32>,
    generation: u32,
    open: BinaryHeap<Open>,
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
        let (gx, gy) = (goal.x as f64, goal.y as f64);
        let h = opts.heuristic;
        let blocked = grid.blocked_cells();
        let s = grid.index(start);
        let t = grid.index(goal);
        let found = match (opts.connectivity, blocked_extra) {
            (Connectivity::Four, None) => self.search::<false>(
                width,
                height,
                s,
                t,
                |i| !blocked[i],
                |x, y| h.estimate((x as f64 - gx).abs(), (y as f64 - gy).abs()),
            ),
            (Connectivity::Four, Some(e)) => self.search::<false>(
                width,
                height,
                s,
                t,
                |i| !blocked[i] && !e.contains_index(i),
                |x, y| h.estimate((x as f64 - gx).abs(), (y as f64 - gy).abs()),
            ),
            (Connectivity::Eight, None) => self.search::<true>(
                width,
                height,
                s,
                t,
                |i| !blocked[i],
                |x, y| h.estimate((x as f64 - gx).abs(), (y as f64 - gy).abs()),
            ),
            (Connectivity::Eight, Some(e)) => self.search::<true>(
                width,
                height,
                s,
                t,
                |i| !blocked[i] && !e.contains_index(i),
                |x, y| h.estimate((x as f64 - gx).abs(), (y as f64 - gy).abs()),
            ),
        };
        if !found {
            return Ok(None);
        }
        let mut cells = Vec::new();
        let mut at = t;
        // A parent chain is at most one entry per cell long; the bound guards the loop.
        for _ in 0..grid.len() {
            cells.push(grid.cell_of_index(at));
            if at == s {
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
            self.g = vec![0.0; n];
            self.parent = vec![0; n];
            self.generation = 0;
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.fill(0);
            self.generation = 1;
        }
    }

    /// The search proper; returns whether the goal was reached. `free(i)` says whether the
    /// cell with index `i` may be entered, `heur(x, y)` estimates the cost from (x, y).
    #[inline(always)]
    fn search<const EIGHT: bool>(
        &mut self,
        width: u32,
        height: u32,
        start: usize,
        goal: usize,
        free: impl Fn(usize) -> bool,
        heur: impl Fn(u32, u32) -> f64,
    ) -> bool {
        let generation = self.generation;
        let w = width as usize;
        let Planner {
            g: gs,
            parent,
            stamp,
            open,
            expanded,
            ..
        } = self;
        open.clear();
        stamp[start] = generation;
        gs[start] = 0.0;
        parent[start] = start as u32;
        open.push(Open {
            f: heur((start % w) as u32, (start / w) as u32),
            g: 0.0,
            node: start as u32,
        });
        macro_rules! relax {
            ($from:expr, $ng:expr, $i:expr, $x:expr, $y:expr) => {{
                let (i, ng) = ($i, $ng);
                if stamp[i] != generation || ng < gs[i] {
                    stamp[i] = generation;
                    gs[i] = ng;
                    parent[i] = $from;
                    open.push(Open {
                        f: ng + heur($x, $y),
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
            if n == goal {
                return true;
            }
            *expanded += 1;
            let x = node % width;
            let y = node / width;
            let east = x + 1 < width && free(n + 1);
            let west = x > 0 && free(n - 1);
            let south = y + 1 < height && free(n + w);
            let north = y > 0 && free(n - w);
            let ng = g + 1.0;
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
                let nd = g + SQRT_2;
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
