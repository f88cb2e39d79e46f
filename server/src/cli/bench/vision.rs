//! The vision benchmark behind `convoy bench vision` (and included by `benches/vision.rs`):
//! four robots driving through the simulated camera's 1280×720 view
//! ([`convoy::sim::camera::moving_robot_poses`]); every frame is detected once in
//! full with OpenCV's default parameters (the reference) and once by the [`Tracker`]
//! (search windows, tuned parameters), and the tracker's poses are checked against truth.

use convoy::pose::wrap_angle;
use convoy::sim::camera::render_moving_frames;
use convoy::stats::quantile;
use convoy::vision::{
    CameraModel, DetectorTuning, MarkerAssignment, MarkerDetector, Tracker, TrackerConfig,
    VisionError,
};
use serde::Serialize;
use std::time::Instant;

/// The numbers `convoy bench vision --json` prints (field order is the output order).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct VisionBenchReport {
    /// Frame size, e.g. `"1280x720"`.
    pub frame: String,
    /// Robots in every frame.
    pub robots: usize,
    /// Median full-frame `detect_markers` time with OpenCV's default parameters, ms.
    pub full_frame_ms_median: f64,
    /// Median tracker time per frame (search windows), ms.
    pub tracked_ms_median: f64,
    /// 99th percentile of the tracker time per frame, ms (not in the JSON).
    #[serde(skip)]
    pub tracked_ms_p99: f64,
    /// Median tracker time per frame with a fifth configured robot out of view, so that the
    /// re-acquire sweep runs on every frame, ms (not in the JSON).
    #[serde(skip)]
    pub tracked_one_absent_ms_median: f64,
    /// 99th percentile of the same, ms (not in the JSON).
    #[serde(skip)]
    pub tracked_one_absent_ms_p99: f64,
    /// Median full-frame time with the tracker's tuned parameters, ms (not in the JSON).
    #[serde(skip)]
    pub full_frame_tuned_ms_median: f64,
    /// Mean tracker time per frame, ms (includes the first frame's full search; not in the
    /// JSON).
    #[serde(skip)]
    pub tracked_ms_mean: f64,
    /// Fraction of frames searched in full by the tracker (not in the JSON).
    #[serde(skip)]
    pub full_search_fraction: f64,
    /// Worst tracked position error over all robots and frames, metres.
    pub position_error_m_max: f64,
    /// Worst tracked heading error, degrees.
    pub heading_error_deg_max: f64,
}

/// The median (nearest rank, [`quantile`]); NaN for no samples.
fn median(v: &[f64]) -> f64 {
    quantile(v.iter().copied(), 0.5).unwrap_or(f64::NAN)
}

/// The nearest-rank 99th percentile (NaN when empty).
fn p99(v: &[f64]) -> f64 {
    quantile(v.iter().copied(), 0.99).unwrap_or(f64::NAN)
}

/// Runs the benchmark over `frames` rendered frames (rendering is not timed). A robot the
/// tracker misses counts as an error of infinity (the report then shows it).
pub fn run_vision_bench(frames: usize) -> Result<VisionBenchReport, VisionError> {
    let model = CameraModel::default();
    let rendered = render_moving_frames(frames.max(1), model)?;
    let mut reference = MarkerDetector::new(Default::default(), DetectorTuning::OpenCvDefaults)?;
    let mut tuned = MarkerDetector::new(Default::default(), DetectorTuning::Tracking)?;
    let mut tracker = Tracker::new(TrackerConfig::default(), model)?;
    let mut absent_config = TrackerConfig::default();
    absent_config.markers.push(MarkerAssignment {
        marker_id: 4,
        robot_id: 5,
    });
    let mut absent_tracker = Tracker::new(absent_config, model)?;
    let mut absent_ms = Vec::with_capacity(rendered.len());
    let mut tuned_ms = Vec::with_capacity(rendered.len());
    let mut full_ms = Vec::with_capacity(rendered.len());
    let mut tracked_ms = Vec::with_capacity(rendered.len());
    let (mut pos_max, mut heading_max) = (0.0f64, 0.0f64);
    let mut full_searches = 0usize;
    for (frame, truth) in &rendered {
        let t0 = Instant::now();
        let found = reference.detect(frame, None)?;
        full_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(found);
        let t2 = Instant::now();
        std::hint::black_box(tuned.detect(frame, None)?);
        tuned_ms.push(t2.elapsed().as_secs_f64() * 1e3);
        let t1 = Instant::now();
        let seen = tracker.process(frame)?;
        tracked_ms.push(t1.elapsed().as_secs_f64() * 1e3);
        full_searches += usize::from(seen.full_search);
        let t3 = Instant::now();
        std::hint::black_box(absent_tracker.process(frame)?);
        absent_ms.push(t3.elapsed().as_secs_f64() * 1e3);
        for (marker_id, pose) in truth {
            match seen.robots.iter().find(|r| r.marker_id == *marker_id) {
                Some(r) => {
                    pos_max = pos_max.max(r.pose.point().distance(pose.point()));
                    heading_max =
                        heading_max.max(wrap_angle(r.pose.theta - pose.theta).abs().to_degrees());
                }
                None => {
                    pos_max = f64::INFINITY;
                    heading_max = f64::INFINITY;
                }
            }
        }
    }
    let (w, h) = rendered
        .first()
        .map_or((0, 0), |(f, _)| (f.width(), f.height()));
    Ok(VisionBenchReport {
        frame: format!("{w}x{h}"),
        robots: 4,
        full_frame_ms_median: median(&full_ms),
        full_frame_tuned_ms_median: median(&tuned_ms),
        tracked_ms_p99: p99(&tracked_ms),
        tracked_one_absent_ms_median: median(&absent_ms),
        tracked_one_absent_ms_p99: p99(&absent_ms),
        tracked_ms_mean: tracked_ms.iter().sum::<f64>() / tracked_ms.len().max(1) as f64,
        full_search_fraction: full_searches as f64 / rendered.len() as f64,
        tracked_ms_median: median(&tracked_ms),
        position_error_m_max: pos_max,
        heading_error_deg_max: heading_max,
    })
}
