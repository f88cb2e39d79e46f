//! The simulated camera: renders grayscale ArUco frames of the floor from the true poses.
//!
//! Each marker (robot markers at their true poses, reference markers at their fixed poses)
//! is rendered once as an image with a one-cell white quiet zone and warped into the frame
//! through the *true* camera model (`image_from_floor` of its four corners → perspective
//! warp). Markers partly or wholly outside the frame are cut off; optional occluders,
//! Gaussian blur and noise follow. The camera is a [`FrameSource`] pacing itself at its
//! configured rate, so the server reads it exactly as it would a USB camera.

use crate::pose::Pose;
use crate::vision::aruco::{self, Frame};
use crate::vision::marker::{DEFAULT_MARKER_SIDE_M, Dictionary, PixelRect, floor_corners};
use crate::vision::{CameraModel, CapturedFrame, FrameSource, ReferenceMarker, VisionError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Where the simulated camera gets the true marker poses from (the simulated world).
pub trait TruthSource: Send + Sync {
    /// Every robot marker's id and true pose (marker centre, marker x axis = heading).
    fn marker_poses(&self) -> Vec<(u32, Pose)>;
}

/// A fixed set of poses (tests, snapshots).
#[derive(Debug, Clone, Default)]
pub struct StaticTruth(pub Vec<(u32, Pose)>);

impl TruthSource for StaticTruth {
    fn marker_poses(&self) -> Vec<(u32, Pose)> {
        self.0.clone()
    }
}

/// Largest pixels per marker cell of the cached marker images (before warping).
const MAX_MARKER_CELL_PX: u32 = 32;
/// White quiet zone around each marker, in cells.
const QUIET_CELLS: u32 = 1;

/// Simulated camera settings.
#[derive(Debug, Clone)]
pub struct SimCameraConfig {
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// Frames per second when paced.
    pub fps: f64,
    /// Sleep to keep `fps` (false: render as fast as asked, for tests and benches).
    pub paced: bool,
    /// The true camera model used to render (the tracker may use a fitted one).
    pub model: CameraModel,
    /// Dictionary of all markers.
    pub dictionary: Dictionary,
    /// Side of the robots' markers, metres.
    pub marker_side_m: f64,
    /// Reference markers drawn at fixed floor poses.
    pub references: Vec<ReferenceMarker>,
    /// Gray level of the floor.
    pub floor_gray: u8,
    /// Standard deviation of additive Gaussian noise, gray levels (0 = none).
    pub noise_sigma: f64,
    /// Gaussian blur, pixels (0 = none).
    pub blur_sigma: f64,
    /// Occluding rectangles (pixels), drawn black over the markers.
    pub occlusions: Vec<PixelRect>,
    /// Seed of the noise generator.
    pub seed: u64,
}

impl Default for SimCameraConfig {
    fn default() -> Self {
        Self {
            width: 1280,
            height: 720,
            fps: 30.0,
            paced: true,
            model: CameraModel::default(),
            dictionary: Dictionary::default(),
            marker_side_m: DEFAULT_MARKER_SIDE_M,
            references: Vec::new(),
            floor_gray: 150,
            noise_sigma: 0.0,
            blur_sigma: 0.0,
            occlusions: Vec::new(),
            seed: 1,
        }
    }
}

/// The simulated camera.
pub struct SimCamera {
    config: SimCameraConfig,
    truth: Arc<dyn TruthSource>,
    /// Rendered marker images by (id, pixels per cell).
    markers: BTreeMap<(u32, u32), Frame>,
    rng: ChaCha8Rng,
    next_due: Option<Instant>,
}

impl SimCamera {
    /// A camera over `truth` with `config`.
    pub fn new(config: SimCameraConfig, truth: Arc<dyn TruthSource>) -> Result<Self, VisionError> {
        if config.width == 0 || config.height == 0 || config.width > 8192 || config.height > 8192 {
            return Err(VisionError::InvalidConfig(format!(
                "simulated frame size {}x{}",
                config.width, config.height
            )));
        }
        if !(config.fps.is_finite() && config.fps > 0.0 && config.fps <= 1000.0) {
            return Err(VisionError::InvalidConfig(format!("fps {}", config.fps)));
        }
        if !(config.marker_side_m.is_finite() && config.marker_side_m > 0.0) {
            return Err(VisionError::InvalidConfig(format!(
                "marker side {} m",
                config.marker_side_m
            )));
        }
        if !(config.noise_sigma >= 0.0 && config.blur_sigma >= 0.0) {
            return Err(VisionError::InvalidConfig(
                "noise and blur must be >= 0".into(),
            ));
        }
        let rng = ChaCha8Rng::seed_from_u64(config.seed);
        Ok(Self {
            config,
            truth,
            markers: BTreeMap::new(),
            rng,
            next_due: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &SimCameraConfig {
        &self.config
    }

    /// Renders a frame of the given robot marker poses (plus the reference markers).
    pub fn render(&mut self, robot_markers: &[(u32, Pose)]) -> Result<Frame, VisionError> {
        let c = &self.config;
        let mut frame = Frame::filled(c.width, c.height, c.floor_gray)?;
        let bits = c.dictionary.bits() as f64;
        let padded = (bits + 2.0 + 2.0 * QUIET_CELLS as f64) / (bits + 2.0);
        let references: Vec<(u32, Pose, f64)> = c
            .references
            .iter()
            .map(|r| (r.marker_id, r.pose, r.side_m))
            .collect();
        let robots = robot_markers
            .iter()
            .map(|(id, p)| (*id, *p, c.marker_side_m));
        let all: Vec<(u32, Pose, f64)> = references.into_iter().chain(robots).collect();
        for (id, pose, side) in all {
            // Render the marker near its on-screen size so the warp barely resamples.
            let cell_px =
                c.model
                    .pixels_per_metre_at(pose.point())
                    .map_or(MAX_MARKER_CELL_PX, |ppm| {
                        (ppm * side / (bits + 2.0))
                            .round()
                            .clamp(1.0, MAX_MARKER_CELL_PX as f64) as u32
                    });
            let key = (id, cell_px);
            let img =
                match self.markers.entry(key) {
                    std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
                    std::collections::btree_map::Entry::Vacant(e) => e.insert(
                        aruco::render_marker(c.dictionary, id, cell_px, QUIET_CELLS)?,
                    ),
                };
            let floor = floor_corners(&pose, side * padded);
            let mut quad = [crate::pose::Point::default(); 4];
            let mut visible = true;
            for (q, f) in quad.iter_mut().zip(floor) {
                match c.model.image_from_floor(f) {
                    Some(px) => *q = px,
                    None => visible = false,
                }
            }
            if visible {
                aruco::warp_into(&mut frame, img, &quad)?;
            }
        }
        for r in &c.occlusions {
            frame.fill_rect(*r, 0)?;
        }
        if c.blur_sigma > 0.0 {
            frame.blur(c.blur_sigma)?;
        }
        if c.noise_sigma > 0.0 {
            let normal = Normal::new(0.0, c.noise_sigma)
                .map_err(|e| VisionError::InvalidConfig(format!("noise: {e}")))?;
            let rng = &mut self.rng;
            frame.add_noise(|| normal.sample(rng))?;
        }
        Ok(frame)
    }

    /// Renders the current true poses.
    pub fn render_truth(&mut self) -> Result<Frame, VisionError> {
        let poses = self.truth.marker_poses();
        self.render(&poses)
    }
}

impl FrameSource for SimCamera {
    fn next_frame(&mut self) -> Result<Option<CapturedFrame>, VisionError> {
        if self.config.paced {
            let period = Duration::from_secs_f64(1.0 / self.config.fps);
            let now = Instant::now();
            match self.next_due {
                Some(due) if due > now => std::thread::sleep(due - now),
                _ => {}
            }
            let base = self.next_due.map_or(now, |d| d.max(now - period));
            self.next_due = Some(base + period);
        }
        let captured_at = Instant::now();
        let frame = self.render_truth()?;
        Ok(Some(CapturedFrame { frame, captured_at }))
    }

    fn name(&self) -> String {
        format!(
            "simulated {}x{} @ {} fps",
            self.config.width, self.config.height, self.config.fps
        )
    }
}

/// A rendered frame and the true `(marker id, pose)` of every robot in it.
pub type RenderedFrame = (Frame, Vec<(u32, Pose)>);

/// The true marker poses of robot `i` (of 4) at frame `k` of a fixed scene: each drives its
/// own loop (ellipse) through the default camera's field of view at ≈ 0.3 m/s, turning as it
/// goes, at 30 fps. The scene of `convoy bench vision`, `convoy camera record` and the
/// tracker tests.
pub fn moving_robot_poses(k: usize) -> Vec<(u32, Pose)> {
    let t = k as f64 / 30.0;
    (0..4u32)
        .map(|i| {
            let fi = i as f64;
            let (cx, cy) = (0.8 + 0.8 * fi, 0.6 + 0.35 * (fi % 2.0) + 0.2);
            let (rx, ry) = (0.3, 0.35);
            let w = 0.3 / 0.33 * if i % 2 == 0 { 1.0 } else { -1.0 };
            let phase = w * t + fi;
            let x = cx + rx * phase.cos();
            let y = cy + ry * phase.sin();
            // Heading along the velocity of the ellipse.
            let theta = (w * ry * phase.cos()).atan2(-w * rx * phase.sin());
            (i, Pose::new(x, y, theta))
        })
        .collect()
}

/// Pre-renders `frames` frames of [`moving_robot_poses`] through `model` (noise σ = 2,
/// blur σ = 0.5 px, as a real camera), with their true poses.
pub fn render_moving_frames(
    frames: usize,
    model: CameraModel,
) -> Result<Vec<RenderedFrame>, VisionError> {
    let config = SimCameraConfig {
        paced: false,
        model,
        noise_sigma: 2.0,
        blur_sigma: 0.5,
        ..SimCameraConfig::default()
    };
    let mut camera = SimCamera::new(config, Arc::new(StaticTruth::default()))?;
    (0..frames)
        .map(|k| {
            let truth = moving_robot_poses(k);
            Ok((camera.render(&truth)?, truth))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::{Point, wrap_angle};
    use crate::vision::{
        FloorHomography, LensDistortion, PinholeScaling, Tracker, TrackerConfig, calibrate,
    };
    use rand::Rng;

    fn unpaced(model: CameraModel) -> SimCameraConfig {
        SimCameraConfig {
            paced: false,
            model,
            ..SimCameraConfig::default()
        }
    }

    /// A 60 px black square over the marker of a robot at `pose`.
    fn cover(model: &CameraModel, pose: Pose) -> PixelRect {
        let px = model.image_from_floor(pose.point()).unwrap();
        PixelRect {
            x: px.x as i32 - 30,
            y: px.y as i32 - 30,
            width: 60,
            height: 60,
        }
    }

    fn camera(config: SimCameraConfig) -> SimCamera {
        SimCamera::new(config, Arc::new(StaticTruth::default())).unwrap()
    }

    /// Four poses inside `area` (x0, y0, x1, y1 metres), at least 0.2 m apart.
    fn random_poses(rng: &mut ChaCha8Rng, area: (f64, f64, f64, f64)) -> Vec<(u32, Pose)> {
        let mut out: Vec<(u32, Pose)> = Vec::new();
        while out.len() < 4 {
            let p = Pose::new(
                rng.random_range(area.0..area.2),
                rng.random_range(area.1..area.3),
                rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            );
            if out.iter().all(|(_, q)| q.point().distance(p.point()) > 0.2) {
                out.push((out.len() as u32, p));
            }
        }
        out
    }

    /// Renders random frames, tracks them, and returns the worst (position m, heading deg).
    fn closed_loop(
        cam: &mut SimCamera,
        tracker: &mut Tracker,
        area: (f64, f64, f64, f64),
        frames: usize,
    ) -> (f64, f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mut worst_pos, mut worst_heading) = (0.0f64, 0.0f64);
        for _ in 0..frames {
            let truth = random_poses(&mut rng, area);
            let frame = cam.render(&truth).unwrap();
            tracker.reset();
            let seen = tracker.process(&frame).unwrap();
            assert_eq!(
                seen.robots.len(),
                4,
                "all four markers must be found: {truth:?}"
            );
            for obs in &seen.robots {
                let (_, t) = truth.iter().find(|(id, _)| *id == obs.marker_id).unwrap();
                worst_pos = worst_pos.max(obs.pose.point().distance(t.point()));
                worst_heading =
                    worst_heading.max(wrap_angle(obs.pose.theta - t.theta).abs().to_degrees());
            }
        }
        eprintln!("closed loop: worst position {worst_pos:.5} m, heading {worst_heading:.3} deg");
        (worst_pos, worst_heading)
    }

    #[test]
    fn pinhole_closed_loop_is_within_1cm_and_2deg() {
        let model = CameraModel::default();
        let mut cam = camera(unpaced(model));
        let mut tracker = Tracker::new(TrackerConfig::default(), model).unwrap();
        let (pos, heading) = closed_loop(&mut cam, &mut tracker, (0.1, 0.1, 3.9, 2.1), 40);
        assert!(pos <= 0.01, "position error {pos} m");
        assert!(heading <= 2.0, "heading error {heading} deg");
    }

    fn tilted_homography() -> FloorHomography {
        // A camera slightly off-vertical: perspective foreshortening along y.
        FloorHomography::from_image_from_floor([
            [300.0, 12.0, 40.0],
            [6.0, -290.0, 690.0],
            [0.004, 0.03, 1.0],
        ])
        .unwrap()
    }

    fn corner_references() -> Vec<ReferenceMarker> {
        [
            (40, 0.15, 0.15),
            (41, 3.2, 0.15),
            (42, 3.2, 1.95),
            (43, 0.15, 1.95),
        ]
        .iter()
        .map(|&(id, x, y)| ReferenceMarker {
            marker_id: id,
            pose: Pose::new(x, y, 0.0),
            side_m: 0.1,
        })
        .collect()
    }

    #[test]
    fn homography_closed_loop_is_within_1cm_and_2deg() {
        let truth_model = CameraModel::homography(tilted_homography());
        let mut config = unpaced(truth_model);
        config.references = corner_references();
        let mut cam = camera(config);
        let calibration_frame = cam.render(&[]).unwrap();
        let fitted = calibrate(
            &calibration_frame,
            Dictionary::default(),
            &corner_references(),
            None,
        )
        .unwrap();
        let mut tracker = Tracker::new(TrackerConfig::default(), fitted).unwrap();
        let (pos, heading) = closed_loop(&mut cam, &mut tracker, (0.4, 0.4, 2.9, 1.7), 40);
        assert!(pos <= 0.01, "position error {pos} m");
        assert!(heading <= 2.0, "heading error {heading} deg");
    }

    #[test]
    fn distorted_pinhole_closed_loop_is_within_1cm_and_2deg() {
        let distortion = LensDistortion {
            f_x: 915.0,
            f_y: 930.0,
            c_x: 640.0,
            c_y: 360.0,
            k1: 0.08,
            k2: -0.05,
            p1: 0.0005,
            p2: -0.0005,
            k3: 0.0,
        };
        let model =
            CameraModel::pinhole(PinholeScaling::default()).with_distortion(Some(distortion));
        let mut cam = camera(unpaced(model));
        let mut tracker = Tracker::new(TrackerConfig::default(), model).unwrap();
        let (pos, heading) = closed_loop(&mut cam, &mut tracker, (0.2, 0.2, 3.8, 2.0), 30);
        assert!(pos <= 0.01, "position error {pos} m");
        assert!(heading <= 2.0, "heading error {heading} deg");
    }

    #[test]
    fn noisy_blurred_frames_still_track() {
        let model = CameraModel::default();
        let mut config = unpaced(model);
        config.noise_sigma = 4.0;
        config.blur_sigma = 0.7;
        let mut cam = camera(config);
        let mut tracker = Tracker::new(TrackerConfig::default(), model).unwrap();
        let (pos, heading) = closed_loop(&mut cam, &mut tracker, (0.1, 0.1, 3.9, 2.1), 20);
        assert!(pos <= 0.01, "position error {pos} m");
        assert!(heading <= 2.0, "heading error {heading} deg");
    }

    #[test]
    fn occluded_or_out_of_view_marker_is_not_seen() {
        let model = CameraModel::default();
        let mut config = unpaced(model);
        let mut tracker = Tracker::new(TrackerConfig::default(), model).unwrap();
        let mut poses = vec![
            (0, Pose::new(1.0, 1.0, 0.3)),
            (1, Pose::new(2.0, 1.0, -1.0)),
            (2, Pose::new(3.0, 1.5, 2.0)),
        ];
        let mut cam = camera(config.clone());
        // Track for a few frames (windows engaged after the first, full-frame, search).
        for k in 0..5 {
            poses[0].1.x += 0.01 * k as f64;
            let seen = tracker.process(&cam.render(&poses).unwrap()).unwrap();
            assert_eq!(seen.robots.len(), 3);
        }
        // Occlude robot marker 1 (robot id 2) completely.
        config.occlusions = vec![cover(&model, poses[1].1)];
        let mut occluded_cam = camera(config.clone());
        let seen = tracker
            .process(&occluded_cam.render(&poses).unwrap())
            .unwrap();
        assert!(
            seen.robots.iter().all(|r| r.marker_id != 1),
            "occluded marker reported"
        );
        assert_eq!(seen.robots.len(), 2);
        assert!(
            !seen.full_search && seen.swept_tiles == TrackerConfig::default().sweep_tiles_per_frame,
            "a loss sweeps at the re-acquire rate, not the full frame: {seen:?}"
        );
        // Move marker 2 out of view, half out of view, and outside the frame entirely.
        poses[2].1 = Pose::new(4.2, 1.5, 0.0);
        let seen = tracker.process(&cam.render(&poses).unwrap()).unwrap();
        assert!(seen.robots.iter().all(|r| r.marker_id != 2));
        poses[2].1 = Pose::new(4.0175, 1.5, 0.0); // centre on the right image edge
        let seen = tracker.process(&cam.render(&poses).unwrap()).unwrap();
        assert!(
            seen.robots.iter().all(|r| r.marker_id != 2),
            "half-visible marker reported"
        );
        // Back in view: seen again at the right place within one re-acquire sweep of the
        // frame (28 tiles, 4 per frame).
        poses[2].1 = Pose::new(3.5, 1.5, 0.5);
        let frame = cam.render(&poses).unwrap();
        let back = (0..7)
            .find_map(|_| {
                let seen = tracker.process(&frame).unwrap();
                seen.robots.iter().find(|r| r.marker_id == 2).copied()
            })
            .expect("seen again");
        assert!(back.pose.point().distance(Point::new(3.5, 1.5)) < 0.01);
    }

    #[test]
    fn tracked_markers_cost_no_full_frame_or_sweep_search() {
        let model = CameraModel::default();
        let mut cam = camera(unpaced(model));
        let mut tracker = Tracker::new(TrackerConfig::default(), model).unwrap();
        for k in 0..60 {
            let truth = moving_robot_poses(k);
            let seen = tracker.process(&cam.render(&truth).unwrap()).unwrap();
            assert_eq!(seen.robots.len(), 4, "frame {k}");
            // Only the very first frame (nothing tracked yet) is searched in full.
            assert_eq!(seen.full_search, k == 0, "frame {k}");
            assert_eq!(seen.swept_tiles, 0, "frame {k}: nothing to re-acquire");
        }
    }

    #[test]
    fn briefly_hidden_marker_is_seen_on_the_frame_it_reappears() {
        let model = CameraModel::default();
        let mut config = unpaced(model);
        let mut tracker = Tracker::new(TrackerConfig::default(), model).unwrap();
        let poses = vec![
            (0, Pose::new(1.0, 1.0, 0.3)),
            (1, Pose::new(2.0, 1.0, -1.0)),
            (2, Pose::new(3.0, 1.5, 2.0)),
            (3, Pose::new(0.6, 1.8, 1.0)),
        ];
        let mut cam = camera(config.clone());
        for _ in 0..3 {
            assert_eq!(
                tracker
                    .process(&cam.render(&poses).unwrap())
                    .unwrap()
                    .robots
                    .len(),
                4
            );
        }
        // A hand over marker 1 for 10 frames (1/3 s): not seen, its track coasts.
        config.occlusions = vec![cover(&model, poses[1].1)];
        let mut hidden = camera(config);
        for _ in 0..10 {
            let seen = tracker.process(&hidden.render(&poses).unwrap()).unwrap();
            assert!(seen.robots.iter().all(|r| r.marker_id != 1));
            assert_eq!(seen.robots.len(), 3);
        }
        // Back, 3 cm from where it was hidden: found at once in the coasting window, which
        // the sweep alone (4 of 28 tiles a frame) could not promise.
        let mut moved = poses.clone();
        moved[1].1.x += 0.03;
        let seen = tracker.process(&cam.render(&moved).unwrap()).unwrap();
        let back = seen
            .robots
            .iter()
            .find(|r| r.marker_id == 1)
            .expect("seen on the first frame back");
        assert!(back.pose.point().distance(moved[1].1.point()) < 0.01);
    }

    #[test]
    fn sweep_finds_a_marker_that_appears_anywhere_within_one_pass() {
        let model = CameraModel::default();
        let mut cam = camera(unpaced(model));
        let mut tracker = Tracker::new(TrackerConfig::default(), model).unwrap();
        let mut poses = vec![
            (0, Pose::new(1.0, 1.0, 0.3)),
            (1, Pose::new(2.0, 1.0, -1.0)),
        ];
        // Two of four configured markers in view: every frame sweeps 4 tiles, none in full.
        for k in 0..10 {
            let seen = tracker.process(&cam.render(&poses).unwrap()).unwrap();
            assert_eq!(seen.robots.len(), 2);
            assert_eq!(seen.full_search, k == 0);
            if k > 0 {
                assert_eq!(seen.swept_tiles, 4);
            }
        }
        // Marker 3 appears in the far corner, nowhere near a track: found within one pass of
        // the 28 tiles (7 frames), then tracked in its own window.
        poses.push((3, Pose::new(3.8, 2.0, 0.0)));
        let frame = cam.render(&poses).unwrap();
        let found = (1..=7).any(|_| {
            let seen = tracker.process(&frame).unwrap();
            assert!(!seen.full_search);
            seen.robots.iter().any(|r| r.marker_id == 3)
        });
        assert!(found, "not found within 7 frames");
        let seen = tracker.process(&frame).unwrap();
        assert_eq!(seen.robots.len(), 3);
    }

    #[test]
    fn reference_marker_not_in_view_is_a_typed_error() {
        let mut config = unpaced(CameraModel::default());
        config.references = corner_references();
        let mut cam = camera(config);
        let frame = cam.render(&[]).unwrap();
        let mut refs = corner_references();
        refs.push(ReferenceMarker {
            marker_id: 44,
            pose: Pose::new(9.0, 9.0, 0.0),
            side_m: 0.1,
        });
        assert_eq!(
            calibrate(&frame, Dictionary::default(), &refs, None),
            Err(VisionError::ReferenceMarkerNotSeen(44))
        );
    }

    #[test]
    fn bad_config_is_rejected() {
        let c = SimCameraConfig {
            fps: 0.0,
            ..SimCameraConfig::default()
        };
        assert!(matches!(
            SimCamera::new(c, Arc::new(StaticTruth::default())),
            Err(VisionError::InvalidConfig(_))
        ));
    }

    #[test]
    fn moving_robots_stay_in_view_and_apart() {
        for k in 0..600 {
            let poses = moving_robot_poses(k);
            for (i, (_, p)) in poses.iter().enumerate() {
                assert!(p.x > 0.1 && p.x < 3.9 && p.y > 0.1 && p.y < 2.1, "{p:?}");
                for (_, q) in &poses[i + 1..] {
                    assert!(p.point().distance(q.point()) > 0.15, "{p:?} {q:?}");
                }
            }
        }
    }
}
