//! Fault injection for the embedded simulated warehouse: the fault state the
//! simulator applies, and the wrappers that apply it where a real fault would act.
//!
//! * camera faults act on what the camera sees: [`FaultyTruth`] hides a robot's marker or
//!   jitters its rendered pose (pose noise); [`FaultyCamera`] blacks out image rectangles
//!   (occlusion) and freezes the camera (it keeps delivering its last image, with that
//!   image's capture time, so every pose ages);
//! * link faults act on the simulated robot's pseudo-terminal (the port vanishes, returns);
//! * a push moves a robot in the simulated world (as a person bumping it would).
//!
//! Everything downstream (detector, tracker, serial links, control loop) is the real code.
//! Timed faults expire by themselves; [`CameraFaults::clear`] ends them all at once.

use crate::pose::Pose;
use crate::sim::camera::TruthSource;
use crate::sim::warehouse::Warehouse;
use crate::sim::world::WorldError;
use crate::vision::{CapturedFrame, FrameSource, PixelRect, VisionError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Errors injecting a fault.
#[derive(Debug, thiserror::Error)]
pub enum FaultError {
    /// No simulated robot has this id.
    #[error("no simulated robot {0}")]
    UnknownRobot(u32),
    /// The simulated world refused the push.
    #[error("push: {0}")]
    World(#[from] WorldError),
    /// The simulated robot could not cut or restore its port.
    #[error("link: {0}")]
    Link(#[from] crate::sim::robot::SimRobotError),
}

/// Pose noise on one robot's rendered marker: Gaussian, standard deviations in metres and
/// radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseNoise {
    /// Standard deviation of x and y, metres.
    pub sigma_m: f64,
    /// Standard deviation of the heading, radians.
    pub sigma_rad: f64,
    /// When the noise stops.
    pub until: Instant,
}

#[derive(Debug, Default)]
struct CameraFaultState {
    /// Robot id → hidden until.
    hidden: BTreeMap<u32, Instant>,
    /// Black rectangles and when each ends.
    occlusions: Vec<(PixelRect, Instant)>,
    /// Frozen until.
    frozen_until: Option<Instant>,
    /// Robot id → noise.
    noise: BTreeMap<u32, PoseNoise>,
}

impl CameraFaultState {
    /// What the camera sees of robot `robot_id`'s marker at `pose`: nothing while it is
    /// hidden, a jittered pose under noise, else the pose itself.
    fn seen(&self, robot_id: u32, pose: Pose, rng: &mut ChaCha8Rng) -> Option<Pose> {
        if self.hidden.contains_key(&robot_id) {
            return None;
        }
        match self.noise.get(&robot_id) {
            Some(noise) => Some(jitter(pose, noise, rng)),
            None => Some(pose),
        }
    }

    fn expire(&mut self, now: Instant) {
        self.hidden.retain(|_, until| *until > now);
        self.occlusions.retain(|(_, until)| *until > now);
        if self.frozen_until.is_some_and(|t| t <= now) {
            self.frozen_until = None;
        }
        self.noise.retain(|_, n| n.until > now);
    }
}

/// The camera faults in force, shared by the injector and the camera wrappers.
#[derive(Debug, Default)]
pub struct CameraFaults {
    state: Mutex<CameraFaultState>,
}

impl CameraFaults {
    fn lock(&self) -> MutexGuard<'_, CameraFaultState> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Hides a robot's marker from the camera until `until`.
    pub fn hide_marker(&self, robot_id: u32, until: Instant) {
        self.lock().hidden.insert(robot_id, until);
    }

    /// Blacks out `rect` (image pixels) until `until`.
    pub fn occlude(&self, rect: PixelRect, until: Instant) {
        self.lock().occlusions.push((rect, until));
    }

    /// Freezes the camera until `until`.
    pub fn freeze(&self, until: Instant) {
        self.lock().frozen_until = Some(until);
    }

    /// Adds Gaussian noise to a robot's rendered marker pose.
    pub fn pose_noise(&self, robot_id: u32, noise: PoseNoise) {
        self.lock().noise.insert(robot_id, noise);
    }

    /// Ends every camera fault now.
    pub fn clear(&self) {
        *self.lock() = CameraFaultState::default();
    }

    /// Whether robot `robot_id`'s marker is hidden at `now`.
    pub fn is_hidden(&self, robot_id: u32, now: Instant) -> bool {
        self.lock().hidden.get(&robot_id).is_some_and(|t| *t > now)
    }

    /// Whether the camera is frozen at `now`.
    pub fn is_frozen(&self, now: Instant) -> bool {
        self.lock().frozen_until.is_some_and(|t| t > now)
    }

    /// The robots the camera sees at `now` (robot id, pose): hidden robots left out, noisy
    /// ones jittered with `rng`. Faults that ended by `now` are dropped first, so the caller's
    /// clock decides (the system clock in the server, the simulated one in a lockstep soak).
    pub fn seen_poses(
        &self,
        now: Instant,
        poses: Vec<(u32, Pose)>,
        rng: &mut ChaCha8Rng,
    ) -> Vec<(u32, Pose)> {
        let mut state = self.lock();
        state.expire(now);
        poses
            .into_iter()
            .filter_map(|(robot, pose)| state.seen(robot, pose, rng).map(|p| (robot, p)))
            .collect()
    }
}

/// The simulated camera's truth with camera faults applied: hidden markers are left out and
/// noisy ones jittered. Wraps the warehouse's [`TruthSource`].
pub struct FaultyTruth {
    inner: Arc<dyn TruthSource>,
    faults: Arc<CameraFaults>,
    /// Marker id → robot id.
    robots: BTreeMap<u32, u32>,
    rng: Mutex<ChaCha8Rng>,
}

impl FaultyTruth {
    /// Wraps `inner`; `markers` maps robot ids to marker ids.
    pub fn new(
        inner: Arc<dyn TruthSource>,
        faults: Arc<CameraFaults>,
        markers: &[(u32, u32)],
    ) -> Self {
        Self {
            inner,
            faults,
            robots: markers
                .iter()
                .map(|(robot, marker)| (*marker, *robot))
                .collect(),
            rng: Mutex::new(ChaCha8Rng::seed_from_u64(8)),
        }
    }
}

impl TruthSource for FaultyTruth {
    fn marker_poses(&self) -> Vec<(u32, Pose)> {
        let now = Instant::now();
        let mut state = self.faults.lock();
        state.expire(now);
        let mut rng = self.rng.lock().unwrap_or_else(|p| p.into_inner());
        self.inner
            .marker_poses()
            .into_iter()
            .filter_map(|(marker, pose)| match self.robots.get(&marker) {
                Some(robot) => state.seen(*robot, pose, &mut rng).map(|p| (marker, p)),
                None => Some((marker, pose)),
            })
            .collect()
    }
}

fn jitter(pose: Pose, noise: &PoseNoise, rng: &mut ChaCha8Rng) -> Pose {
    // Standard deviations are validated finite and non-negative by the API.
    let sample =
        |sigma: f64, rng: &mut ChaCha8Rng| Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(rng));
    Pose::new(
        pose.x + sample(noise.sigma_m, rng),
        pose.y + sample(noise.sigma_m, rng),
        pose.theta + sample(noise.sigma_rad, rng),
    )
}

/// A frame source with camera faults applied: occlusions drawn black over each frame; while
/// frozen, the last frame before the freeze is delivered again with its original capture
/// time (the camera's paced rate is kept, so the capture thread runs as usual).
pub struct FaultyCamera {
    inner: Box<dyn FrameSource>,
    faults: Arc<CameraFaults>,
    last: Option<CapturedFrame>,
}

impl FaultyCamera {
    /// Wraps `inner`.
    pub fn new(inner: Box<dyn FrameSource>, faults: Arc<CameraFaults>) -> Self {
        Self {
            inner,
            faults,
            last: None,
        }
    }
}

impl FrameSource for FaultyCamera {
    fn next_frame(&mut self) -> Result<Option<CapturedFrame>, VisionError> {
        let Some(mut captured) = self.inner.next_frame()? else {
            return Ok(None);
        };
        let now = Instant::now();
        let (frozen, rects) = {
            let mut state = self.faults.lock();
            state.expire(now);
            let rects: Vec<PixelRect> = state.occlusions.iter().map(|(r, _)| *r).collect();
            (state.frozen_until.is_some(), rects)
        };
        if frozen && let Some(last) = &self.last {
            // A copy that fails (out of memory) delivers the live frame instead.
            if let Ok(frame) = last.frame.try_clone() {
                return Ok(Some(CapturedFrame {
                    frame,
                    captured_at: last.captured_at,
                }));
            }
        }
        for r in rects {
            // Rectangles are clamped to the image; drawing cannot fail on a valid frame, and
            // a fault must never stop the camera.
            let _ = captured.frame.fill_rect(r, 0);
        }
        if let Ok(frame) = captured.frame.try_clone() {
            self.last = Some(CapturedFrame {
                frame,
                captured_at: captured.captured_at,
            });
        }
        Ok(Some(captured))
    }

    fn name(&self) -> String {
        format!("{} (fault injection)", self.inner.name())
    }
}

/// Injects faults into a running simulated warehouse.
pub struct FaultInjector {
    warehouse: Arc<Warehouse>,
    camera: Arc<CameraFaults>,
}

impl FaultInjector {
    /// An injector for `warehouse` whose camera reads through `camera`'s wrappers.
    pub fn new(warehouse: Arc<Warehouse>, camera: Arc<CameraFaults>) -> Self {
        Self { warehouse, camera }
    }

    /// The camera faults (hide, occlude, freeze, noise).
    pub fn camera(&self) -> &CameraFaults {
        &self.camera
    }

    /// Whether the warehouse has a robot with this id.
    pub fn has_robot(&self, robot_id: u32) -> bool {
        self.warehouse.robot(robot_id).is_some()
    }

    /// Cuts a robot's serial link (the port vanishes); `restore_after` schedules
    /// [`FaultInjector::restore_link`] on the current tokio runtime.
    pub async fn cut_link(
        self: &Arc<Self>,
        robot_id: u32,
        restore_after: Option<Duration>,
    ) -> Result<(), FaultError> {
        self.warehouse
            .robot(robot_id)
            .ok_or(FaultError::UnknownRobot(robot_id))?
            .cut()
            .await?;
        if let Some(after) = restore_after {
            let me = self.clone();
            tokio::spawn(async move {
                tokio::time::sleep(after).await;
                // The server may be shutting down; nothing to restore then.
                let _ = me.restore_link(robot_id).await;
            });
        }
        Ok(())
    }

    /// Restores a cut link (the port returns).
    pub async fn restore_link(&self, robot_id: u32) -> Result<(), FaultError> {
        self.warehouse
            .robot(robot_id)
            .ok_or(FaultError::UnknownRobot(robot_id))?
            .restore()
            .await?;
        Ok(())
    }

    /// Moves a robot by `(dx, dy)` metres in the simulated world.
    pub fn push(&self, robot_id: u32, dx: f64, dy: f64) -> Result<(), FaultError> {
        let world = self.warehouse.world();
        let mut w = world.lock().unwrap_or_else(|p| p.into_inner());
        w.push(robot_id, dx, dy)?;
        Ok(())
    }
}

/// The kinds of fault [`RandomFaults`] draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// A robot's marker hidden from the camera.
    MarkerHidden,
    /// The camera frozen (every pose ages).
    CameraFrozen,
    /// A robot's link cut, then restored.
    LinkCut,
    /// A robot pushed in the world.
    Pushed,
}

/// One fault drawn by [`RandomFaults`], to apply at the simulated time it was drawn for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RandomFault {
    /// Hide robot `robot_id`'s marker for `duration`.
    HideMarker {
        /// Robot id.
        robot_id: u32,
        /// How long.
        duration: Duration,
    },
    /// Freeze the camera for `duration`.
    FreezeCamera {
        /// How long.
        duration: Duration,
    },
    /// Cut robot `robot_id`'s link and restore it after `duration`.
    CutLink {
        /// Robot id.
        robot_id: u32,
        /// How long the link stays cut.
        duration: Duration,
    },
    /// Push robot `robot_id` by `(dx, dy)` metres.
    Push {
        /// Robot id.
        robot_id: u32,
        /// Shift along x, metres.
        dx: f64,
        /// Shift along y, metres.
        dy: f64,
    },
}

impl RandomFault {
    /// Its kind.
    pub fn kind(&self) -> FaultKind {
        match self {
            RandomFault::HideMarker { .. } => FaultKind::MarkerHidden,
            RandomFault::FreezeCamera { .. } => FaultKind::CameraFrozen,
            RandomFault::CutLink { .. } => FaultKind::LinkCut,
            RandomFault::Push { .. } => FaultKind::Pushed,
        }
    }
}

/// A hidden marker lasts this long, seconds (uniform).
pub const RANDOM_HIDE_S: (f64, f64) = (1.0, 4.0);
/// A frozen camera lasts this long, seconds (uniform).
pub const RANDOM_FREEZE_S: (f64, f64) = (0.5, 3.0);
/// A cut link stays cut this long, seconds (uniform).
pub const RANDOM_CUT_S: (f64, f64) = (1.0, 5.0);
/// A push moves a robot this far, metres (uniform, in a random direction).
pub const RANDOM_PUSH_M: (f64, f64) = (0.02, 0.05);

/// Faults at random times, each of a random kind, robot, duration or shift, drawn from a
/// seed on the caller's time axis (seconds): the intervals between faults are exponential
/// with mean `mean_interval_s`. Pure: the caller applies what [`RandomFaults::due`] returns.
#[derive(Debug, Clone)]
pub struct RandomFaults {
    rng: ChaCha8Rng,
    robots: Vec<u32>,
    mean_interval_s: f64,
    next_s: f64,
}

impl RandomFaults {
    /// Faults among `robots`, one every `mean_interval_s` seconds on average (at least 1 s),
    /// the first after one interval.
    pub fn new(seed: u64, robots: Vec<u32>, mean_interval_s: f64) -> Self {
        let mean_interval_s = if mean_interval_s.is_finite() {
            mean_interval_s.max(1.0)
        } else {
            1.0
        };
        let mut me = Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            robots,
            mean_interval_s,
            next_s: 0.0,
        };
        me.next_s = me.interval();
        me
    }

    fn interval(&mut self) -> f64 {
        let u: f64 = self.rng.random_range(f64::EPSILON..1.0);
        -u.ln() * self.mean_interval_s
    }

    fn seconds(&mut self, (lo, hi): (f64, f64)) -> Duration {
        Duration::from_secs_f64(self.rng.random_range(lo..hi))
    }

    /// The faults due at or before `t_s`, in order (none if there are no robots).
    pub fn due(&mut self, t_s: f64) -> Vec<RandomFault> {
        let mut out = Vec::new();
        while self.next_s <= t_s {
            self.next_s += self.interval();
            if self.robots.is_empty() {
                continue;
            }
            let robot_id = self.robots[self.rng.random_range(0..self.robots.len())];
            out.push(match self.rng.random_range(0..4u8) {
                0 => RandomFault::HideMarker {
                    robot_id,
                    duration: self.seconds(RANDOM_HIDE_S),
                },
                1 => RandomFault::FreezeCamera {
                    duration: self.seconds(RANDOM_FREEZE_S),
                },
                2 => RandomFault::CutLink {
                    robot_id,
                    duration: self.seconds(RANDOM_CUT_S),
                },
                _ => {
                    let r = self.rng.random_range(RANDOM_PUSH_M.0..RANDOM_PUSH_M.1);
                    let a = self
                        .rng
                        .random_range(-std::f64::consts::PI..std::f64::consts::PI);
                    RandomFault::Push {
                        robot_id,
                        dx: r * a.cos(),
                        dy: r * a.sin(),
                    }
                }
            });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::camera::StaticTruth;

    #[test]
    fn hidden_markers_disappear_and_come_back() {
        let faults = Arc::new(CameraFaults::default());
        let truth = FaultyTruth::new(
            Arc::new(StaticTruth(vec![
                (11, Pose::new(1.0, 1.0, 0.0)),
                (12, Pose::default()),
            ])),
            faults.clone(),
            &[(1, 11), (2, 12)],
        );
        faults.hide_marker(1, Instant::now() + Duration::from_millis(50));
        let seen: Vec<u32> = truth.marker_poses().iter().map(|(m, _)| *m).collect();
        assert_eq!(seen, vec![12]);
        std::thread::sleep(Duration::from_millis(60));
        assert_eq!(truth.marker_poses().len(), 2);
    }

    #[test]
    fn random_faults_come_from_the_seed_at_the_mean_rate() {
        let draw = |seed| {
            let mut f = RandomFaults::new(seed, vec![1, 2, 3], 10.0);
            let mut all = Vec::new();
            for t in 0..10_000 {
                all.extend(f.due(f64::from(t)));
            }
            all
        };
        let a = draw(5);
        assert_eq!(a, draw(5), "same seed, same faults");
        assert_ne!(a, draw(6));
        assert!(
            (800..1200).contains(&a.len()),
            "{} faults in 10 000 s",
            a.len()
        );
        for kind in [
            FaultKind::MarkerHidden,
            FaultKind::CameraFrozen,
            FaultKind::LinkCut,
            FaultKind::Pushed,
        ] {
            assert!(
                a.iter().filter(|f| f.kind() == kind).count() > 150,
                "{kind:?}"
            );
        }
        for f in &a {
            if let RandomFault::Push { dx, dy, .. } = f {
                let r = dx.hypot(*dy);
                assert!((RANDOM_PUSH_M.0..=RANDOM_PUSH_M.1).contains(&r), "{r}");
            }
        }
        assert!(RandomFaults::new(1, Vec::new(), 1.0).due(100.0).is_empty());
    }

    #[test]
    fn seen_poses_follow_the_callers_clock() {
        let faults = CameraFaults::default();
        let t0 = Instant::now();
        faults.hide_marker(2, t0 + Duration::from_secs(2));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let poses = vec![(1, Pose::default()), (2, Pose::new(1.0, 0.0, 0.0))];
        let seen = faults.seen_poses(t0 + Duration::from_secs(1), poses.clone(), &mut rng);
        assert_eq!(seen, vec![(1, Pose::default())]);
        let seen = faults.seen_poses(t0 + Duration::from_secs(3), poses.clone(), &mut rng);
        assert_eq!(seen, poses, "the fault ended on the caller's clock");
    }

    #[test]
    fn pose_noise_jitters_only_that_robot() {
        let faults = Arc::new(CameraFaults::default());
        let truth = FaultyTruth::new(
            Arc::new(StaticTruth(vec![
                (11, Pose::new(1.0, 1.0, 0.0)),
                (12, Pose::default()),
            ])),
            faults.clone(),
            &[(1, 11), (2, 12)],
        );
        faults.pose_noise(
            1,
            PoseNoise {
                sigma_m: 0.02,
                sigma_rad: 0.0,
                until: Instant::now() + Duration::from_secs(10),
            },
        );
        let poses = truth.marker_poses();
        assert_ne!(poses[0].1, Pose::new(1.0, 1.0, 0.0));
        assert!((poses[0].1.x - 1.0).abs() < 0.2);
        assert_eq!(poses[1].1, Pose::default());
        faults.clear();
        assert_eq!(truth.marker_poses()[0].1, Pose::new(1.0, 1.0, 0.0));
    }
}
