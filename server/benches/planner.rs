//! Planner benchmark: Convoy's A* against the `pathfinding` crate's `astar` on the 161×63
//! benchmark warehouse, 4-connected, Manhattan heuristic, on the same 200 random free-cell
//! queries (seed 2026). Every query's cost is asserted identical before timing. Criterion
//! times the whole batch for each planner; afterwards the bench measures the median time
//! per query for both (each query timed as the median of 31 runs) and prints the ratio.
//!
//! `cargo bench -p convoy --bench planner`

use convoy::map::generate::{WarehouseLayout, random_free_pairs, warehouse};
use convoy::map::{Cell, Grid};
use convoy::plan::{Connectivity, PlanOptions, Planner};
use criterion::{Criterion, Throughput};
use std::hint::black_box;
use std::time::Instant;

const QUERIES: usize = 200;
const SEED: u64 = 2026;

/// The 4-neighbours of `c` that are free, with move cost 1 (no allocation).
fn successors(grid: &Grid, c: &Cell) -> impl Iterator<Item = (Cell, u32)> + use<> {
    let (x, y) = (c.x as i64, c.y as i64);
    let n = [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)].map(|(nx, ny)| {
        if nx < 0 || ny < 0 {
            return None;
        }
        let n = Cell::new(nx as u32, ny as u32);
        grid.is_free(n).then_some((n, 1u32))
    });
    n.into_iter().flatten()
}

fn pathfinding_cost(grid: &Grid, s: Cell, t: Cell) -> Option<u32> {
    pathfinding::prelude::astar(
        &s,
        |c| successors(grid, c),
        |c| c.x.abs_diff(t.x) + c.y.abs_diff(t.y),
        |c| *c == t,
    )
    .map(|(_, cost)| cost)
}

fn convoy_cost(
    planner: &mut Planner,
    grid: &Grid,
    s: Cell,
    t: Cell,
    o: &PlanOptions,
) -> Option<f64> {
    planner
        .find(grid, s, t, o, None)
        .expect("benchmark queries are valid")
        .map(|p| p.cost)
}

fn median(v: Vec<f64>) -> f64 {
    convoy::stats::quantile(v, 0.5).unwrap_or(f64::NAN)
}

/// Median over queries of (median over `runs` of the time of one query), microseconds.
fn per_query_median_us(
    queries: &[(Cell, Cell)],
    runs: usize,
    mut f: impl FnMut(Cell, Cell),
) -> f64 {
    let per_query = queries
        .iter()
        .map(|&(s, t)| {
            let times = (0..runs)
                .map(|_| {
                    let t0 = Instant::now();
                    f(s, t);
                    t0.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            median(times)
        })
        .collect();
    median(per_query)
}

fn main() {
    let grid = warehouse("warehouse-161x63", &WarehouseLayout::BENCHMARK).expect("layout");
    let queries = random_free_pairs(&grid, QUERIES, SEED);
    let o4 = PlanOptions::for_connectivity(Connectivity::Four);
    let o8 = PlanOptions::for_connectivity(Connectivity::Eight);
    let mut planner = Planner::new();

    let mut total = 0u64;
    let (mut expanded4, mut expanded8) = (0, 0);
    for (i, &(s, t)) in queries.iter().enumerate() {
        convoy_cost(&mut planner, &grid, s, t, &o8);
        expanded8 += planner.last_expanded();
        let ours = convoy_cost(&mut planner, &grid, s, t, &o4);
        expanded4 += planner.last_expanded();
        let theirs = pathfinding_cost(&grid, s, t);
        assert_eq!(
            ours,
            theirs.map(f64::from),
            "query {i} {s:?} -> {t:?}: costs differ"
        );
        total += theirs.unwrap_or(0) as u64;
    }
    println!("{QUERIES} queries, identical costs on every query (total cost {total})");
    println!(
        "mean nodes expanded per query: convoy 4-connected {:.1}, 8-connected octile {:.1}",
        expanded4 as f64 / QUERIES as f64,
        expanded8 as f64 / QUERIES as f64
    );

    let mut c = Criterion::default().without_plots().configure_from_args();
    {
        let mut group = c.benchmark_group("warehouse-161x63/200-queries");
        group.throughput(Throughput::Elements(QUERIES as u64));
        group.bench_function("convoy-4-manhattan", |b| {
            b.iter(|| {
                for &(s, t) in &queries {
                    black_box(convoy_cost(&mut planner, &grid, s, t, &o4));
                }
            })
        });
        group.bench_function("pathfinding-4-manhattan", |b| {
            b.iter(|| {
                for &(s, t) in &queries {
                    black_box(pathfinding_cost(&grid, s, t));
                }
            })
        });
        group.bench_function("convoy-8-octile", |b| {
            b.iter(|| {
                for &(s, t) in &queries {
                    black_box(convoy_cost(&mut planner, &grid, s, t, &o8));
                }
            })
        });
        group.finish();
    }
    c.final_summary();

    let runs = 31;
    let ours = per_query_median_us(&queries, runs, |s, t| {
        black_box(convoy_cost(&mut planner, &grid, s, t, &o4));
    });
    let theirs = per_query_median_us(&queries, runs, |s, t| {
        black_box(pathfinding_cost(&grid, s, t));
    });
    println!(
        "median per query (4-connected, Manhattan): convoy {ours:.2} us, pathfinding {theirs:.2} us, ratio {:.2}x",
        theirs / ours
    );
}
