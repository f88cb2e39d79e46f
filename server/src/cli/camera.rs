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
use std::path::PathBuf;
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
    /// Record a video (MJPG .avi) of four simulated robots driving loops, for replay.
    Record(RecordArgs),
    /// Track the markers of a video file (or camera) and print one JSON line per frame.
    Track(TrackArgs),
}

#[derive(clap::Args)]
struct RecordArgs {
    /// Output video file (.avi).
    #[arg(long)]
    out: PathBuf,
    /// Number of frames (30 fps).
    #[arg(long, default_value_t = 90)]
    frames: usize,
}

#[derive(clap::Args)]
struct TrackArgs {
    /// Video file to replay.
    #[arg(long, conflicts_with = "device")]
    video: Option<PathBuf>,
    /// V4L2 camera index (/dev/videoN), opened at 1280×720.
    #[arg(long)]
    device: Option<u32>,
    /// Stop after this many frames.
    #[arg(long)]
    frames: Option<usize>,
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
        CameraCommand::Record(a) => record(a),
        CameraCommand::Track(a) => track(a),
    }
}

fn snapshot(args: SnapshotArgs) -> anyhow::Result<ExitCode> {
    let grid = convoy::map::load(&args.map)?;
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
    if seen.robots.len() < robots.len() {
        let (w, h) = grid.size_m();
        println!(
            "  note: robots outside the camera's view are not seen (map {w:.2} m x {h:.2} m; \
             the default camera sees about 4.02 m x 2.22 m from the origin)"
        );
    }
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

fn record(args: RecordArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.frames > 0, "--frames must be at least 1");
    let frames = convoy::sim::camera::render_moving_frames(args.frames, CameraModel::default())?;
    let mut writer = aruco::VideoWriter::create(&args.out, 1280, 720, 30.0)?;
    for (frame, _) in &frames {
        writer.write(frame)?;
    }
    println!(
        "wrote {} ({} frames, 1280x720, 30 fps)",
        args.out.display(),
        frames.len()
    );
    Ok(ExitCode::SUCCESS)
}

fn track(args: TrackArgs) -> anyhow::Result<ExitCode> {
    use convoy::vision::FrameSource;
    let mut source: Box<dyn FrameSource> = match (&args.video, args.device) {
        (Some(path), _) => Box::new(convoy::vision::VideoFileSource::open(path, false)?),
        (None, Some(index)) => {
            Box::new(convoy::vision::CameraSource::open(index, 1280, 720, 30.0)?)
        }
        (None, None) => bail!("give --video FILE or --device N"),
    };
    let mut tracker = Tracker::new(TrackerConfig::default(), CameraModel::default())?;
    let mut seq = 0usize;
    while let Some(captured) = source.next_frame()? {
        if args.frames.is_some_and(|n| seq >= n) {
            break;
        }
        let started = std::time::Instant::now();
        let seen = tracker.process(&captured.frame)?;
        let robots: Vec<serde_json::Value> = seen
            .robots
            .iter()
            .map(|r| {
                serde_json::json!({
                    "robot_id": r.robot_id,
                    "marker_id": r.marker_id,
                    "x": r.pose.x,
                    "y": r.pose.y,
                    "theta": r.pose.theta,
                })
            })
            .collect();
        let line = serde_json::json!({
            "seq": seq,
            "detect_ms": started.elapsed().as_secs_f64() * 1e3,
            "full_search": seen.full_search,
            "robots": robots,
        });
        println!("{line}");
        seq += 1;
    }
    Ok(ExitCode::SUCCESS)
}
