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
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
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
            .filter_map(|(marker, pose)| {
                let Some(robot) = self.robots.get(&marker) else {
                    return Some((marker, pose));
                };
                if state.hidden.contains_key(robot) {
                    return None;
                }
                let Some(noise) = state.noise.get(robot) else {
                    return Some((marker, pose));
                };
                Some((marker, jitter(pose, noise, &mut rng)))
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
