//! The capture task: a dedicated OS thread (OpenCV types are `Send`, not `Sync`) that pulls
//! frames from a [`FrameSource`], tracks the markers and publishes the latest pose set on a
//! `tokio::sync::watch` channel (works with or without a runtime; slow readers skip frames).

use super::VisionError;
use super::aruco::{self, Frame};
use super::marker::RobotObservation;
use super::overlay::{self, OverlayScene};
use super::source::FrameSource;
use super::tracker::Tracker;
use crate::map::Grid;
use crate::pose::Point;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// The robots seen in one frame. Robots not seen in this frame are absent from `robots`.
#[derive(Debug, Clone)]
pub struct PoseFrame {
    /// Frame number from the start of capture (0 = no frame yet).
    pub seq: u64,
    /// When the source captured the frame.
    pub captured_at: Instant,
    /// When the capture thread published these poses (`published_at − captured_at` is the
    /// frame's capture → poses-published latency).
    pub published_at: Instant,
    /// Time spent detecting, milliseconds.
    pub detect_ms: f64,
    /// Whether this frame was searched in full (not only in tracking windows).
    pub full_search: bool,
    /// Robots seen in this frame, by robot id.
    pub robots: Vec<RobotObservation>,
    /// Robot id → `captured_at` of the last frame it was seen in (for pose ages).
    pub last_seen: BTreeMap<u32, Instant>,
}

impl PoseFrame {
    /// The empty frame published before the first capture.
    pub fn empty() -> Self {
        let now = Instant::now();
        Self {
            seq: 0,
            captured_at: now,
            published_at: now,
            detect_ms: 0.0,
            full_search: false,
            robots: Vec::new(),
            last_seen: BTreeMap::new(),
        }
    }

    /// The observation of a robot in this frame, if seen.
    pub fn robot(&self, robot_id: u32) -> Option<&RobotObservation> {
        self.robots.iter().find(|r| r.robot_id == robot_id)
    }

    /// A robot's pose age at `now`: `now −` the capture time of the last frame it was seen
    /// in; `None` if never seen.
    pub fn pose_age(&self, robot_id: u32, now: Instant) -> Option<Duration> {
        self.last_seen
            .get(&robot_id)
            .map(|t| now.saturating_duration_since(*t))
    }
}

/// The capture thread's state.
#[derive(Debug, Clone, PartialEq)]
pub enum CaptureStatus {
    /// Capturing.
    Running,
    /// The source ended (video file) or [`CaptureHandle::stop`] was called.
    Stopped,
    /// The source or the detector failed; capture stopped.
    Failed(String),
}

/// Frames whose detect time [`DetectTimes`] keeps (the newest; 1000 = 33 s at 30 fps).
pub const DETECT_WINDOW: usize = 1000;

/// The capture thread's per-frame detect times (tracker time per frame, milliseconds)
/// over the newest [`DETECT_WINDOW`] frames; cloned handles share one window.
#[derive(Debug, Clone, Default)]
pub struct DetectTimes {
    window: Arc<Mutex<VecDeque<f64>>>,
}

/// Median, 99th percentile (nearest rank) and maximum detect time of the window.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DetectSummary {
    /// Frames in the window.
    pub frames: usize,
    /// Median detect time, milliseconds (`None` before the first frame).
    pub p50_ms: Option<f64>,
    /// 99th percentile, milliseconds.
    pub p99_ms: Option<f64>,
    /// Maximum, milliseconds.
    pub max_ms: Option<f64>,
}

impl DetectTimes {
    fn lock(&self) -> std::sync::MutexGuard<'_, VecDeque<f64>> {
        self.window.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Adds one frame's detect time, dropping the oldest beyond the window.
    pub fn push(&self, detect_ms: f64) {
        let mut w = self.lock();
        if w.len() >= DETECT_WINDOW {
            w.pop_front();
        }
        w.push_back(detect_ms);
    }

    /// The window's quantiles.
    pub fn summary(&self) -> DetectSummary {
        let values: Vec<f64> = self.lock().iter().copied().collect();
        let q = |q: f64| crate::stats::quantile(values.iter().copied(), q);
        DetectSummary {
            frames: values.len(),
            p50_ms: q(0.5),
            p99_ms: q(0.99),
            max_ms: values.iter().copied().reduce(f64::max),
        }
    }
}

/// Options of the capture thread.
#[derive(Debug, Clone)]
pub struct CaptureOptions {
    /// Publish a JPEG of the frame with detected markers drawn every this many frames
    /// (0 = never).
    pub jpeg_every: u32,
    /// JPEG quality, 1–100.
    pub jpeg_quality: u8,
    /// Map drawn under the markers in the JPEG (grid and blocked cells), kept current by the
    /// fleet (each JPEG draws the latest), if any.
    pub grid: Option<watch::Receiver<Grid>>,
    /// Route points (metres) drawn in the JPEG, kept current by the fleet, if any.
    pub routes: Option<watch::Receiver<Vec<Vec<Point>>>>,
    /// Encode JPEGs only while this count (the dashboard's camera viewers) is above zero;
    /// `None` encodes regardless. Keeps the encoder off the cores when nobody watches.
    pub jpeg_demand: Option<Arc<AtomicUsize>>,
    /// Run the capture thread at this `SCHED_FIFO` priority ([`crate::realtime`]) when the
    /// OS allows; `None` = normal priority. Whether it was granted is
    /// [`CaptureHandle::realtime`].
    pub realtime_priority: Option<i32>,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        Self {
            jpeg_every: 0,
            jpeg_quality: 75,
            grid: None,
            routes: None,
            jpeg_demand: None,
            realtime_priority: None,
        }
    }
}

/// A running capture thread. Dropping it stops the thread (without waiting).
pub struct CaptureHandle {
    /// The latest pose set.
    pub poses: watch::Receiver<PoseFrame>,
    /// The latest overlay JPEG (if [`CaptureOptions::jpeg_every`] > 0).
    pub jpeg: watch::Receiver<Option<Arc<Vec<u8>>>>,
    /// Running / stopped / failed.
    pub status: watch::Receiver<CaptureStatus>,
    /// Whether the thread runs at the real-time priority it asked for.
    pub realtime: bool,
    /// Per-frame detect times of the newest frames.
    pub detect_times: DetectTimes,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl CaptureHandle {
    /// Asks the thread to stop and waits for it (at most one frame).
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for CaptureHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

/// Starts capturing from `source` on a new thread named `convoy-capture`.
pub fn spawn_capture(
    source: Box<dyn FrameSource>,
    tracker: Tracker,
    options: CaptureOptions,
) -> Result<CaptureHandle, VisionError> {
    let (pose_tx, poses) = watch::channel(PoseFrame::empty());
    let (jpeg_tx, jpeg) = watch::channel(None);
    let (status_tx, status) = watch::channel(CaptureStatus::Running);
    let stop = Arc::new(AtomicBool::new(false));
    let stop_flag = Arc::clone(&stop);
    let priority = options.realtime_priority;
    let detect_times = DetectTimes::default();
    let window = detect_times.clone();
    let (thread, realtime) = crate::realtime::spawn("convoy-capture", priority, move || {
        let outcome = capture_loop(
            source, tracker, options, &stop_flag, &pose_tx, &jpeg_tx, &window,
        );
        let _ = status_tx.send(match outcome {
            Ok(()) => CaptureStatus::Stopped,
            Err(e) => CaptureStatus::Failed(e.to_string()),
        });
    })
    .map_err(|e| VisionError::Thread(e.to_string()))?;
    Ok(CaptureHandle {
        poses,
        jpeg,
        status,
        realtime,
        detect_times,
        stop,
        thread: Some(thread),
    })
}

fn capture_loop(
    mut source: Box<dyn FrameSource>,
    mut tracker: Tracker,
    options: CaptureOptions,
    stop: &AtomicBool,
    pose_tx: &watch::Sender<PoseFrame>,
    jpeg_tx: &watch::Sender<Option<Arc<Vec<u8>>>>,
    detect_times: &DetectTimes,
) -> Result<(), VisionError> {
    let mut seq = 0u64;
    let mut last_seen = BTreeMap::new();
    while !stop.load(Ordering::SeqCst) {
        let Some(captured) = source.next_frame()? else {
            return Ok(());
        };
        let started = Instant::now();
        let result = tracker.process(&captured.frame)?;
        let detect_ms = started.elapsed().as_secs_f64() * 1e3;
        detect_times.push(detect_ms);
        seq += 1;
        for r in &result.robots {
            last_seen.insert(r.robot_id, captured.captured_at);
        }
        // Poses first: the control loop must not wait for the overlay JPEG.
        let jpeg_due = options.jpeg_every > 0
            && seq % options.jpeg_every as u64 == 1 % options.jpeg_every as u64
            && options
                .jpeg_demand
                .as_ref()
                .is_none_or(|viewers| viewers.load(Ordering::Relaxed) > 0);
        let robots = if jpeg_due {
            result.robots.clone()
        } else {
            Vec::new()
        };
        pose_tx.send_replace(PoseFrame {
            seq,
            captured_at: captured.captured_at,
            published_at: Instant::now(),
            detect_ms,
            full_search: result.full_search,
            robots: result.robots,
            last_seen: last_seen.clone(),
        });
        if jpeg_due {
            let bytes = overlay_jpeg(&captured.frame, &tracker, &robots, &options)?;
            jpeg_tx.send_replace(Some(Arc::new(bytes)));
        }
    }
    Ok(())
}

fn overlay_jpeg(
    frame: &Frame,
    tracker: &Tracker,
    robots: &[RobotObservation],
    options: &CaptureOptions,
) -> Result<Vec<u8>, VisionError> {
    // Cloned out of the watch: the fleet may put a new map in use while this frame draws.
    let grid = options.grid.as_ref().map(|g| g.borrow().clone());
    let scene = OverlayScene {
        grid: grid.as_ref(),
        routes: options
            .routes
            .as_ref()
            .map(|r| r.borrow().clone())
            .unwrap_or_default(),
        robots: robots.to_vec(),
        axis_length_m: 0.1,
    };
    let drawn = aruco::draw_overlay(frame, &overlay::shapes(tracker.model(), &scene))?;
    drawn.encode_jpeg(options.jpeg_quality)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use crate::sim::camera::{SimCamera, SimCameraConfig, TruthSource};
    use crate::vision::{CameraModel, TrackerConfig};
    use std::sync::Mutex;

    /// Truth that the test can move while the camera runs.
    struct MovableTruth(Mutex<Vec<(u32, Pose)>>);

    impl TruthSource for MovableTruth {
        fn marker_poses(&self) -> Vec<(u32, Pose)> {
            self.0.lock().map(|v| v.clone()).unwrap_or_default()
        }
    }

    fn wait_for(
        rx: &mut watch::Receiver<PoseFrame>,
        what: impl Fn(&PoseFrame) -> bool,
    ) -> PoseFrame {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let f = rx.borrow_and_update().clone();
            if what(&f) {
                return f;
            }
            assert!(Instant::now() < deadline, "timed out; last frame {f:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn capture_thread_keeps_a_window_of_per_frame_detect_times() {
        let truth = Arc::new(MovableTruth(Mutex::new(vec![
            (0, Pose::new(1.0, 1.0, 0.5)),
            (1, Pose::new(2.5, 1.2, -2.0)),
        ])));
        let config = SimCameraConfig {
            fps: 100.0,
            ..SimCameraConfig::default()
        };
        let model = config.model;
        let camera = SimCamera::new(config, truth).unwrap();
        let tracker = Tracker::new(TrackerConfig::default(), model).unwrap();
        let handle = spawn_capture(Box::new(camera), tracker, CaptureOptions::default()).unwrap();
        let mut poses = handle.poses.clone();
        wait_for(&mut poses, |f| f.seq >= 20);
        let summary = handle.detect_times.summary();
        handle.stop();
        assert!(summary.frames >= 20, "{summary:?}");
        let (p50, p99, max) = (
            summary.p50_ms.unwrap(),
            summary.p99_ms.unwrap(),
            summary.max_ms.unwrap(),
        );
        // A 1280×720 frame with two markers: well above zero, well below a frame period
        // (the first frames search the whole frame, ≈ 1.5 ms on the reference machine).
        assert!(p50 > 0.0 && p50 <= p99 && p99 <= max, "{summary:?}");
        assert!(max < 200.0, "{summary:?}");

        let times = DetectTimes::default();
        assert_eq!(times.summary().p50_ms, None);
        for k in 0..(DETECT_WINDOW + 10) {
            times.push(k as f64);
        }
        let s = times.summary();
        assert_eq!(s.frames, DETECT_WINDOW);
        assert_eq!(s.max_ms, Some((DETECT_WINDOW + 9) as f64));
        assert_eq!(s.p50_ms, Some((DETECT_WINDOW / 2 + 9) as f64));
    }

    #[test]
    fn capture_thread_publishes_paced_poses_and_forgets_vanished_robots() {
        let truth = Arc::new(MovableTruth(Mutex::new(vec![
            (0, Pose::new(1.0, 1.0, 0.5)),
            (1, Pose::new(2.5, 1.2, -2.0)),
        ])));
        let config = SimCameraConfig {
            fps: 50.0,
            ..SimCameraConfig::default()
        };
        let model = config.model;
        let camera = SimCamera::new(config, truth.clone()).unwrap();
        let tracker = Tracker::new(TrackerConfig::default(), model).unwrap();
        let options = CaptureOptions {
            jpeg_every: 2,
            jpeg_quality: 70,
            grid: Some(watch::channel(crate::map::Grid::new("t", 11, 6).unwrap()).1),
            // The overlay reads the latest route points, even after the sender is gone.
            routes: Some(watch::channel(vec![vec![Point::new(0.5, 0.5), Point::new(1.5, 0.5)]]).1),
            jpeg_demand: None,
            realtime_priority: None,
        };
        let started = Instant::now();
        let handle = spawn_capture(Box::new(camera), tracker, options).unwrap();
        let mut poses = handle.poses.clone();
        let f = wait_for(&mut poses, |f| f.seq >= 10);
        // Paced at 50 fps: 10 frames take at least ~180 ms.
        assert!(
            started.elapsed() >= Duration::from_millis(170),
            "{:?}",
            started.elapsed()
        );
        assert_eq!(f.robots.len(), 2);
        let r1 = f.robot(1).unwrap();
        assert!(r1.pose.point().distance(crate::pose::Point::new(1.0, 1.0)) < 0.01);
        assert!(f.pose_age(1, Instant::now()).unwrap() < Duration::from_millis(500));
        assert!(f.detect_ms > 0.0);
        // Published after capture, and after at least the detection time.
        let latency_ms = (f.published_at - f.captured_at).as_secs_f64() * 1e3;
        assert!(
            latency_ms >= f.detect_ms,
            "{latency_ms} ms < detect {} ms",
            f.detect_ms
        );
        // Robot 2's marker vanishes: later frames omit it, its age grows.
        truth.0.lock().unwrap().truncate(1);
        let later = wait_for(&mut poses, |g| g.seq > f.seq + 2 && g.robot(2).is_none());
        assert!(later.robot(1).is_some());
        let vanished_at = later.last_seen[&2];
        assert!(later.captured_at > vanished_at);
        // JPEG of the overlay frame.
        let jpeg = handle.jpeg.borrow().clone().expect("a JPEG was published");
        assert_eq!(&jpeg[..2], &[0xFF, 0xD8]);
        let decoded = crate::vision::Frame::decode_gray(&jpeg).unwrap();
        assert_eq!((decoded.width(), decoded.height()), (1280, 720));
        let status = handle.status.clone();
        handle.stop();
        assert_eq!(*status.borrow(), CaptureStatus::Stopped);
    }

    #[test]
    fn ended_source_stops_capture() {
        struct Empty;
        impl FrameSource for Empty {
            fn next_frame(&mut self) -> Result<Option<super::super::CapturedFrame>, VisionError> {
                Ok(None)
            }
            fn name(&self) -> String {
                "empty".into()
            }
        }
        let tracker = Tracker::new(TrackerConfig::default(), CameraModel::default()).unwrap();
        let handle = spawn_capture(Box::new(Empty), tracker, CaptureOptions::default()).unwrap();
        let mut status = handle.status.clone();
        let deadline = Instant::now() + Duration::from_secs(5);
        while *status.borrow_and_update() == CaptureStatus::Running {
            assert!(Instant::now() < deadline);
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(*status.borrow(), CaptureStatus::Stopped);
        assert_eq!(handle.poses.borrow().seq, 0);
    }
}
