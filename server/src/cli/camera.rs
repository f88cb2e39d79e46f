//! `convoy camera`: camera tools.
//!
//! `convoy camera snapshot --map FILE --out frame.png` renders a simulated 1280×720 frame of
//! robots on the map, detects them, and draws the thesis's overlay (Fig. 4.6): grid, blocked
//! cells, route points, detected markers with their axes.
//!
//! `convoy camera calibrate --images DIR --squares-x 7 --squares-y 5 --square-mm 40
//! --marker-mm 30` fits the intrinsics to views of a ChArUco board (`cli/calibrate.rs`).
//!
//! `convoy camera track --image FILE|DIR | --video FILE | --device N [--config FILE |
//! --dictionary D --ids 1-4]` prints one JSON line per frame: each marker's id, corners in
//! pixels, floor pose and the detect time.

use anyhow::{Context, bail};
use convoy::map::{Cell, Grid};
use convoy::pose::{Point, Pose};
use convoy::sim::camera::{SimCamera, SimCameraConfig, StaticTruth};
use convoy::vision::overlay::{self, OverlayScene};
use convoy::vision::{CameraModel, MarkerAssignment, TrackResult, Tracker, TrackerConfig, aruco};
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
    /// Fit the camera's intrinsics and lens distortion to images or a video of a ChArUco
    /// board and print the `[camera]` config section (with `--reference`: the floor
    /// homography and each reference marker's residual).
    Calibrate(crate::cli::calibrate::CalibrateArgs),
    /// Write a ChArUco board image to print for `camera calibrate`.
    Board(crate::cli::calibrate::BoardArgs),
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
    #[arg(long, conflicts_with_all = ["device", "image"])]
    video: Option<PathBuf>,
    /// V4L2 camera index (/dev/videoN), opened at 1280×720.
    #[arg(long, conflicts_with = "image")]
    device: Option<u32>,
    /// A still image, or a folder of them (.png, .jpg, .jpeg, .bmp, .tif, .tiff; in name
    /// order); each is searched whole, independently of the others.
    #[arg(long)]
    image: Option<PathBuf>,
    /// Server config whose camera model, dictionary and robots' markers to use.
    #[arg(long, conflicts_with_all = ["dictionary", "ids"])]
    config: Option<PathBuf>,
    /// ArUco dictionary by OpenCV name (default DICT_4X4_50).
    #[arg(long)]
    dictionary: Option<String>,
    /// Marker ids to report (robot id = marker id), e.g. `0-3` or `1,5,9` (default 0-3).
    #[arg(long)]
    ids: Option<String>,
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
        CameraCommand::Calibrate(a) => crate::cli::calibrate::run(a),
        CameraCommand::Board(a) => crate::cli::calibrate::board(a),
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

/// The tracker `convoy camera track` uses: from `--config`, or `--dictionary`/`--ids` with
/// the default camera model.
fn track_tracker(args: &TrackArgs) -> anyhow::Result<Tracker> {
    if let Some(path) = &args.config {
        let config = convoy::config::Config::load(path)
            .with_context(|| format!("reading {}", path.display()))?;
        return Ok(convoy::server::tracker(&config)?);
    }
    let mut config = TrackerConfig::default();
    if let Some(name) = &args.dictionary {
        config.dictionary = convoy::vision::sheet::dictionary_from_name(name)
            .with_context(|| format!("--dictionary: unknown {name:?}"))?;
    }
    if let Some(ids) = &args.ids {
        config.markers = crate::cli::markers::parse_ids(ids)?
            .into_iter()
            .map(|id| MarkerAssignment {
                marker_id: id,
                robot_id: id,
            })
            .collect();
    }
    if let Some(bad) = config
        .markers
        .iter()
        .find(|m| m.marker_id >= config.dictionary.len())
    {
        bail!(
            "--ids: marker {} is not in {} (0..{})",
            bad.marker_id,
            convoy::vision::sheet::dictionary_name(config.dictionary),
            config.dictionary.len()
        );
    }
    Ok(Tracker::new(config, CameraModel::default())?)
}

/// The still images of `path`: the file itself, or a folder's images in name order.
pub fn still_images(path: &std::path::Path) -> anyhow::Result<Vec<PathBuf>> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut images: Vec<PathBuf> = std::fs::read_dir(path)
        .with_context(|| format!("reading {}", path.display()))?
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                ["png", "jpg", "jpeg", "bmp", "tif", "tiff"]
                    .contains(&e.to_ascii_lowercase().as_str())
            })
        })
        .collect();
    images.sort();
    if images.is_empty() {
        bail!("no images in {}", path.display());
    }
    Ok(images)
}

/// One JSON line per frame: each marker's id, corners in pixels, floor pose, detect time.
fn track_line(seq: usize, source: Option<&str>, seen: &TrackResult, detect_ms: f64) -> String {
    let markers: Vec<serde_json::Value> = seen
        .robots
        .iter()
        .map(|r| {
            serde_json::json!({
                "robot_id": r.robot_id,
                "marker_id": r.marker_id,
                "corners_px": r.corners_px,
                "x": r.pose.x,
                "y": r.pose.y,
                "theta": r.pose.theta,
            })
        })
        .collect();
    let mut line = serde_json::json!({
        "seq": seq,
        "detect_ms": detect_ms,
        "full_search": seen.full_search,
        "robots": markers,
    });
    if let Some(source) = source {
        line["source"] = serde_json::Value::from(source);
    }
    line.to_string()
}

fn track(args: TrackArgs) -> anyhow::Result<ExitCode> {
    use convoy::vision::FrameSource;
    if let Some(path) = &args.image {
        for (seq, image) in still_images(path)?.iter().enumerate() {
            if args.frames.is_some_and(|n| seq >= n) {
                break;
            }
            let bytes =
                std::fs::read(image).with_context(|| format!("reading {}", image.display()))?;
            let frame = aruco::Frame::decode_gray(&bytes)
                .with_context(|| format!("decoding {}", image.display()))?;
            // Stills are unrelated: a fresh tracker searches each one whole.
            let mut tracker = track_tracker(&args)?;
            let started = std::time::Instant::now();
            let seen = tracker.process(&frame)?;
            let detect_ms = started.elapsed().as_secs_f64() * 1e3;
            let source = image.display().to_string();
            println!("{}", track_line(seq, Some(&source), &seen, detect_ms));
        }
        return Ok(ExitCode::SUCCESS);
    }
    let mut source: Box<dyn FrameSource> = match (&args.video, args.device) {
        (Some(path), _) => Box::new(convoy::vision::VideoFileSource::open(path, false)?),
        (None, Some(index)) => {
            Box::new(convoy::vision::CameraSource::open(index, 1280, 720, 30.0)?)
        }
        (None, None) => bail!("give --video FILE, --device N or --image FILE|DIR"),
    };
    let mut tracker = track_tracker(&args)?;
    let mut seq = 0usize;
    while let Some(captured) = source.next_frame()? {
        if args.frames.is_some_and(|n| seq >= n) {
            break;
        }
        let started = std::time::Instant::now();
        let seen = tracker.process(&captured.frame)?;
        let detect_ms = started.elapsed().as_secs_f64() * 1e3;
        println!("{}", track_line(seq, None, &seen, detect_ms));
        seq += 1;
    }
    Ok(ExitCode::SUCCESS)
}
