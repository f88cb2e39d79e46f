//! `convoy camera`: simulated camera tools.
//!
//! `convoy camera snapshot --map FILE --out frame.png` renders a simulated 1280×720 frame of
//! robots on the map, detects them, and draws the thesis's overlay (Fig. 4.6): grid, blocked
//! cells, route points, detected markers with their axes.

use anyhow::{Context, bail};
use convoy::map::{Cell, Grid};
use convoy::pose::{Point, Pose};
use convoy::sim::camera::{SimCamera, SimCameraConfig, StaticTruth};
use convoy::vision::overlay::{self, OverlayScene};
use convoy::vision::{CameraModel, Tracker, TrackerConfig, aruco};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

/// Arguments of `convoy camera`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: CameraCommand,
}

#[derive(clap::Subcommand)]
enum CameraCommand {
    /// Render a simulated frame with robots and the overlay to an image file.
    Snapshot(SnapshotArgs),
}

#[derive(clap::Args)]
struct SnapshotArgs {
    /// MovingAI .map file drawn as the virtual environment.
    #[arg(long)]
    map: PathBuf,
    /// Output image (.png or .jpg).
    #[arg(long)]
    out: PathBuf,
    /// A robot marker pose `MARKER_ID,X,Y,THETA_DEG` (metres, world frame); repeatable.
    /// Default: four robots on free cells of the map.
    #[arg(long = "robot")]
    robots: Vec<String>,
    /// Route points `X,Y X,Y ...` (metres) drawn as the route overlay.
    #[arg(long)]
    route: Option<String>,
    /// Write the raw camera frame (no overlay) here too.
    #[arg(long)]
    raw: Option<PathBuf>,
}

/// Runs `convoy camera`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.command {
        CameraCommand::Snapshot(a) => snapshot(a),
    }
}

fn snapshot(args: SnapshotArgs) -> anyhow::Result<ExitCode> {
    let grid = load_movingai(&args.map)?;
    let robots = if args.robots.is_empty() {
        default_robots(&grid)
    } else {
        args.robots
            .iter()
            .map(|s| parse_robot(s))
            .collect::<anyhow::Result<Vec<_>>>()?
    };
    let route = match &args.route {
        Some(r) => parse_points(r)?,
        None => Vec::new(),
    };
    let model = CameraModel::default();
    let config = SimCameraConfig {
        paced: false,
        model,
        ..SimCameraConfig::default()
    };
    let mut camera = SimCamera::new(config, Arc::new(StaticTruth(robots.clone())))?;
    let frame = camera.render_truth()?;
    if let Some(raw) = &args.raw {
        frame.write(raw)?;
    }
    let tracker_config = TrackerConfig {
        markers: robots
            .iter()
            .map(|(id, _)| convoy::vision::MarkerAssignment {
                marker_id: *id,
                robot_id: id + 1,
            })
            .collect(),
        ..TrackerConfig::default()
    };
    let mut tracker = Tracker::new(tracker_config, model)?;
    let seen = tracker.process(&frame)?;
    let scene = OverlayScene {
        grid: Some(&grid),
        routes: if route.is_empty() {
            Vec::new()
        } else {
            vec![route]
        },
        robots: seen.robots.clone(),
        axis_length_m: 0.1,
    };
    let drawn = aruco::draw_overlay(&frame, &overlay::shapes(&model, &scene))?;
    drawn.write(&args.out)?;
    println!(
        "wrote {} ({}x{}): {} of {} robots detected",
        args.out.display(),
        drawn.width(),
        drawn.height(),
        seen.robots.len(),
        robots.len()
    );
    for r in &seen.robots {
        println!(
            "  robot {} (marker {}): x {:.3} m, y {:.3} m, theta {:.1} deg",
            r.robot_id,
            r.marker_id,
            r.pose.x,
            r.pose.y,
            r.pose.theta.to_degrees()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Four robots on free cells spread along the map, heading −π/2 as in the thesis's env. 1.
fn default_robots(grid: &Grid) -> Vec<(u32, Pose)> {
    let free: Vec<Cell> = (0..grid.len())
        .map(|i| grid.cell_of_index(i))
        .filter(|c| grid.is_free(*c))
        .collect();
    let n = 4.min(free.len());
    (0..n)
        .map(|k| {
            let cell = free[k * free.len() / n.max(1)];
            let p = grid.cell_center_m(cell);
            (k as u32, Pose::new(p.x, p.y, -std::f64::consts::FRAC_PI_2))
        })
        .collect()
}

fn parse_robot(s: &str) -> anyhow::Result<(u32, Pose)> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [id, x, y, theta] = parts.as_slice() else {
        bail!("--robot {s:?}: expected MARKER_ID,X,Y,THETA_DEG");
    };
    let id: u32 = id
        .parse()
        .with_context(|| format!("--robot {s:?}: marker id"))?;
    let num = |v: &str| -> anyhow::Result<f64> {
        let f: f64 = v.parse().with_context(|| format!("--robot {s:?}: {v:?}"))?;
        anyhow::ensure!(f.is_finite(), "--robot {s:?}: {v:?} is not finite");
        Ok(f)
    };
    Ok((id, Pose::new(num(x)?, num(y)?, num(theta)?.to_radians())))
}

fn parse_points(s: &str) -> anyhow::Result<Vec<Point>> {
    s.split_whitespace()
        .map(|pair| {
            let (x, y) = pair
                .split_once(',')
                .with_context(|| format!("route point {pair:?}: expected X,Y"))?;
            let x: f64 = x.parse().with_context(|| format!("route point {pair:?}"))?;
            let y: f64 = y.parse().with_context(|| format!("route point {pair:?}"))?;
            anyhow::ensure!(
                x.is_finite() && y.is_finite(),
                "route point {pair:?} is not finite"
            );
            Ok(Point::new(x, y))
        })
        .collect()
}

/// Reads a MovingAI `.map` (`type`, `height`, `width`, `map`, then rows; `.`/`G`/`S` free,
/// anything else blocked).
/// (A stand-in until the planner's `convoy::map::load` is merged.)
fn load_movingai(path: &Path) -> anyhow::Result<Grid> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let (mut width, mut height) = (None, None);
    for line in lines.by_ref() {
        let line = line.trim();
        if line == "map" {
            break;
        }
        if let Some(v) = line.strip_prefix("width ") {
            width = Some(v.trim().parse::<u32>().context("width")?);
        } else if let Some(v) = line.strip_prefix("height ") {
            height = Some(v.trim().parse::<u32>().context("height")?);
        }
    }
    let (Some(w), Some(h)) = (width, height) else {
        bail!("{}: missing width/height header", path.display());
    };
    let stem = path
        .file_stem()
        .map_or("map".into(), |s| s.to_string_lossy().into_owned());
    let mut grid = Grid::new(stem, w, h)?;
    let rows: Vec<&str> = lines.filter(|l| !l.trim().is_empty()).collect();
    anyhow::ensure!(
        rows.len() == h as usize,
        "{}: {} rows, header says {h}",
        path.display(),
        rows.len()
    );
    for (y, row) in rows.iter().enumerate() {
        let row = row.trim_end();
        anyhow::ensure!(
            row.chars().count() == w as usize,
            "{}: row {y} is not {w} wide",
            path.display()
        );
        for (x, ch) in row.chars().enumerate() {
            grid.set_blocked(
                Cell::new(x as u32, y as u32),
                !matches!(ch, '.' | 'G' | 'S'),
            )?;
        }
    }
    Ok(grid)
}
