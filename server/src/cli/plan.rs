//! `convoy plan`: plan one route on a map, or every query of a MovingAI `.scen` file.
//!
//! Exit codes: 0 planned; 1 no path (single query); 2 bad input (unreadable or malformed
//! map or scenario, start/goal outside the map or blocked, bad option), with one line on
//! stderr.

use anyhow::{Context, bail};
use convoy::map::{self, Cell, Grid, movingai};
use convoy::plan::Path;
use convoy::plan::{
    Connectivity, DEFAULT_TRIM_M, Heuristic, PlanOptions, Planner, Reservations, waypoints_m,
};
use convoy::pose::Point;
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `convoy plan`.
#[derive(clap::Args)]
pub struct Args {
    /// MovingAI `.map` file (its `NAME.toml` metadata sidecar is read when present).
    #[arg(long, value_name = "FILE")]
    map: PathBuf,
    /// Start: a cell as `column,row` (row 0 at the top) or a station name of the map's
    /// sidecar.
    #[arg(long, value_name = "C,R|STATION")]
    from: Option<String>,
    /// Goal: a cell as `column,row` or a station name.
    #[arg(long, value_name = "C,R|STATION")]
    to: Option<String>,
    /// Plan every query of this MovingAI `.scen` file instead (one JSON line per query).
    #[arg(long, value_name = "FILE")]
    scen: Option<PathBuf>,
    /// Neighbourhood: 4 (the thesis's grid) or 8 (diagonals cost √2, no corner cutting).
    #[arg(long, value_name = "4|8", default_value = "4")]
    connectivity: String,
    /// Heuristic (default: manhattan for 4, octile for 8).
    #[arg(long, value_name = "manhattan|euclidean|octile")]
    heuristic: Option<String>,
    /// Corner-trimming distance `des` in metres (Algorithm 3).
    #[arg(long, value_name = "METRES", default_value_t = DEFAULT_TRIM_M)]
    trim: f64,
    /// Print the single route as one JSON object.
    #[arg(long)]
    json: bool,
    /// With `--scen`: plan the queries in file order as reserved routes (Algorithm 2).
    #[arg(long)]
    reserve: bool,
}

/// The `--json` document of a single query (`cost` null and no cells when there is no path).
#[derive(Serialize)]
struct RouteDoc<'a> {
    map: &'a str,
    from: Cell,
    to: Cell,
    connectivity: Connectivity,
    heuristic: Heuristic,
    trim_m: f64,
    cost: Option<f64>,
    cells: &'a [Cell],
    waypoints: &'a [Point],
}

/// One `--scen` output line.
#[derive(Serialize)]
struct QueryLine {
    index: usize,
    cost: Option<f64>,
    cells: usize,
}

/// The `--scen` summary line.
#[derive(Serialize)]
struct SummaryLine {
    summary: bool,
    queries: usize,
    no_path: usize,
    total_cost: f64,
    median_us: f64,
}

/// Parses `column,row`, or looks a station name up on `grid` (the same places a task's
/// `from`/`to` accept).
fn parse_place(grid: &Grid, what: &str, text: &str) -> anyhow::Result<Cell> {
    if let Some((c, r)) = text.split_once(',') {
        let parsed = c.trim().parse().ok().zip(r.trim().parse().ok());
        return parsed.map(|(c, r)| Cell::new(c, r)).with_context(|| {
            format!("--{what} `{text}` is not `column,row` (two non-negative integers)")
        });
    }
    if let Some(cell) = grid.station(text) {
        return Ok(cell);
    }
    let known: Vec<&str> = grid.stations().keys().map(String::as_str).collect();
    if known.is_empty() {
        bail!("--{what} `{text}` is not `column,row`, and this map has no stations");
    }
    bail!(
        "--{what} `{text}` is neither `column,row` nor a station of this map ({})",
        known.join(", ")
    )
}

fn options(args: &Args) -> anyhow::Result<PlanOptions> {
    let connectivity: Connectivity = args.connectivity.parse()?;
    let mut opts = PlanOptions::for_connectivity(connectivity);
    if let Some(h) = &args.heuristic {
        opts.heuristic = h.parse::<Heuristic>()?;
    }
    opts.validate()?;
    Ok(opts)
}

/// Runs `convoy plan`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let opts = options(&args)?;
    if !(args.trim.is_finite() && args.trim >= 0.0) {
        bail!(
            "--trim {} must be a non-negative number of metres",
            args.trim
        );
    }
    let grid = map::load(&args.map)?;
    match (&args.scen, &args.from, &args.to) {
        (Some(scen), None, None) => run_scen(&grid, scen, &opts, args.reserve),
        (Some(_), _, _) => bail!("--scen plans a whole file: do not combine it with --from/--to"),
        (None, Some(from), Some(to)) => {
            if args.reserve {
                bail!("--reserve only applies to --scen");
            }
            let from = parse_place(&grid, "from", from)?;
            let to = parse_place(&grid, "to", to)?;
            run_single(&grid, from, to, &opts, args.trim, args.json)
        }
        (None, _, _) => bail!("give --from and --to (C,R or a station name), or --scen FILE"),
    }
}

fn run_single(
    grid: &Grid,
    from: Cell,
    to: Cell,
    opts: &PlanOptions,
    trim: f64,
    as_json: bool,
) -> anyhow::Result<ExitCode> {
    let path = Planner::new().find(grid, from, to, opts, None)?;
    let mut out = std::io::stdout().lock();
    let doc = |path: Option<&Path>, waypoints: &'_ [Point]| -> anyhow::Result<String> {
        Ok(serde_json::to_string(&RouteDoc {
            map: grid.name(),
            from,
            to,
            connectivity: opts.connectivity,
            heuristic: opts.heuristic,
            trim_m: trim,
            cost: path.map(|p| p.cost),
            cells: path.map_or(&[], |p| &p.cells),
            waypoints,
        })?)
    };
    let Some(path) = path else {
        if as_json {
            writeln!(out, "{}", doc(None, &[])?)?;
        }
        eprintln!(
            "convoy: no path from ({}, {}) to ({}, {}) on {}",
            from.x,
            from.y,
            to.x,
            to.y,
            grid.name()
        );
        return Ok(ExitCode::from(1));
    };
    let waypoints = waypoints_m(grid, &path.cells, trim);
    if as_json {
        writeln!(out, "{}", doc(Some(&path), &waypoints)?)?;
        return Ok(ExitCode::SUCCESS);
    }
    writeln!(
        out,
        "route on {} from ({}, {}) to ({}, {}), {}-connected, {} heuristic",
        grid.name(),
        from.x,
        from.y,
        to.x,
        to.y,
        opts.connectivity,
        opts.heuristic
    )?;
    writeln!(out, "cost: {}", path.cost)?;
    let cells: Vec<String> = path
        .cells
        .iter()
        .map(|c| format!("({},{})", c.x, c.y))
        .collect();
    writeln!(out, "cells ({}): {}", cells.len(), cells.join(" "))?;
    let points: Vec<String> = waypoints
        .iter()
        .map(|p| format!("({:.3},{:.3})", p.x, p.y))
        .collect();
    writeln!(
        out,
        "waypoints ({}, metres, trim {} m): {}",
        points.len(),
        trim,
        points.join(" ")
    )?;
    Ok(ExitCode::SUCCESS)
}

fn run_scen(
    grid: &Grid,
    scen: &PathBuf,
    opts: &PlanOptions,
    reserve: bool,
) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(scen).with_context(|| format!("{}", scen.display()))?;
    let queries = movingai::parse_scen(&text).map_err(|e| e.in_file(scen))?;
    for q in &queries {
        if (q.map_width, q.map_height) != (grid.width(), grid.height()) {
            bail!(
                "{}: line {}: query is for a {}x{} map, {} is {}x{}",
                scen.display(),
                q.line,
                q.map_width,
                q.map_height,
                grid.name(),
                grid.width(),
                grid.height()
            );
        }
    }
    let mut planner = Planner::new();
    let mut reservations = Reservations::new(grid);
    let mut times_us = Vec::with_capacity(queries.len());
    let (mut no_path, mut total_cost) = (0usize, 0.0f64);
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for (index, q) in queries.iter().enumerate() {
        let t0 = Instant::now();
        let result = if reserve {
            reservations
                .reserve(grid, q.start, q.goal, opts)
                .map(|r| r.map(|r| (r.cost, r.cells.len())))
        } else {
            planner
                .find(grid, q.start, q.goal, opts, None)
                .map(|p| p.map(|p| (p.cost, p.cells.len())))
        };
        times_us.push(t0.elapsed().as_secs_f64() * 1e6);
        let result = result.with_context(|| format!("{}: line {}", scen.display(), q.line))?;
        let (cost, cells) = match result {
            Some((cost, cells)) => (Some(cost), cells),
            None => (None, 0),
        };
        total_cost += cost.unwrap_or(0.0);
        no_path += cost.is_none() as usize;
        let line = QueryLine { index, cost, cells };
        writeln!(out, "{}", serde_json::to_string(&line)?)?;
    }
    times_us.sort_by(f64::total_cmp);
    let median_us = match times_us.len() {
        0 => 0.0,
        n if n % 2 == 1 => times_us[n / 2],
        n => (times_us[n / 2 - 1] + times_us[n / 2]) / 2.0,
    };
    let summary = SummaryLine {
        summary: true,
        queries: queries.len(),
        no_path,
        total_cost,
        median_us: (median_us * 1000.0).round() / 1000.0,
    };
    writeln!(out, "{}", serde_json::to_string(&summary)?)?;
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}
