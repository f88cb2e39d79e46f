//! The embedded simulated warehouse: the physical world that `convoy serve` without a config
//! drives. Simulated robots on their own pseudo-terminals receive wheel speeds from the
//! server's real serial links; a physics thread steps the [`World`] in real time (10 ms steps)
//! with the wheel speeds the robots apply; the simulated camera renders the world's true
//! poses ([`WorldTruth`]) for the real detector. Nothing else is simulated.

use crate::config::RobotConfig;
use crate::control::wheels::{Saturation, WheelParams, WheelSpeeds};
use crate::pose::Pose;
use crate::sim::camera::TruthSource;
use crate::sim::robot::{SimRobot, SimRobotError};
use crate::sim::world::{World, WorldConfig, WorldError};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Longest real-time gap integrated in one go (a stalled thread does not teleport robots).
const MAX_STEP: Duration = Duration::from_millis(50);

/// Errors starting the simulated warehouse.
#[derive(Debug, thiserror::Error)]
pub enum WarehouseError {
    /// A simulated robot's pseudo-terminal could not be created.
    #[error("simulated robot {id}: {error}")]
    Robot {
        /// The robot.
        id: u32,
        /// Why.
        error: SimRobotError,
    },
    /// The world rejected a robot or a setting.
    #[error(transparent)]
    World(#[from] WorldError),
    /// The physics thread could not be started.
    #[error("cannot start the physics thread: {0}")]
    Thread(std::io::Error),
}

/// The world shared by the physics thread, the camera and tests.
pub type SharedWorld = Arc<Mutex<World>>;

fn lock(world: &SharedWorld) -> MutexGuard<'_, World> {
    world.lock().unwrap_or_else(|p| p.into_inner())
}

/// The simulated camera's view of the world: every robot's marker at its true pose.
pub struct WorldTruth {
    world: SharedWorld,
    /// Robot id → marker id.
    markers: Vec<(u32, u32)>,
}

impl TruthSource for WorldTruth {
    fn marker_poses(&self) -> Vec<(u32, Pose)> {
        let world = lock(&self.world);
        self.markers
            .iter()
            .filter_map(|(robot, marker)| world.pose(*robot).map(|p| (*marker, p)))
            .collect()
    }
}

/// A running simulated warehouse. [`Warehouse::stop`] (or dropping it) stops the physics
/// thread and the simulated robots.
pub struct Warehouse {
    robots: Vec<SimRobot>,
    markers: Vec<(u32, u32)>,
    world: SharedWorld,
    stop: Arc<AtomicBool>,
    physics: Option<JoinHandle<()>>,
}

impl Warehouse {
    /// Creates one simulated robot per configured robot (each on its own pty, at its
    /// `sim_start` pose) and starts the physics thread. Must be called inside a tokio
    /// runtime (the simulated robots' serial tasks run on it).
    pub fn spawn(robots: &[RobotConfig], world: WorldConfig) -> Result<Self, WarehouseError> {
        let mut w = World::new(world)?;
        let mut sims = Vec::with_capacity(robots.len());
        for r in robots {
            w.add_robot(r.id, r.sim_start, wheel_params(r))?;
            let sim = SimRobot::spawn_with_key(r.id, r.key.clone())
                .map_err(|error| WarehouseError::Robot { id: r.id, error })?;
            sims.push(sim);
        }
        let world = Arc::new(Mutex::new(w));
        let stop = Arc::new(AtomicBool::new(false));
        let step = Duration::from_secs_f64(world_step(&world));
        let physics = {
            let world = world.clone();
            let stop = stop.clone();
            let commands: Vec<_> = sims.iter().map(|s| (s.id(), s.subscribe())).collect();
            std::thread::Builder::new()
                .name("convoy-sim-physics".into())
                .spawn(move || physics_loop(world, commands, step, stop))
                .map_err(WarehouseError::Thread)?
        };
        Ok(Self {
            robots: sims,
            markers: robots.iter().map(|r| (r.id, r.marker_id)).collect(),
            world,
            stop,
            physics: Some(physics),
        })
    }

    /// The serial port path the server opens for a robot.
    pub fn port_path(&self, robot_id: u32) -> Option<PathBuf> {
        self.robots
            .iter()
            .find(|r| r.id() == robot_id)
            .map(|r| r.port_path().to_path_buf())
    }

    /// The simulated robot (microcontroller) of a robot id: fault hooks, counters.
    pub fn robot(&self, robot_id: u32) -> Option<&SimRobot> {
        self.robots.iter().find(|r| r.id() == robot_id)
    }

    /// The camera's source of true marker poses.
    pub fn truth(&self) -> Arc<dyn TruthSource> {
        Arc::new(WorldTruth {
            world: self.world.clone(),
            markers: self.markers.clone(),
        })
    }

    /// The world itself (true poses, contacts, minimum distance), for tests and benches.
    pub fn world(&self) -> SharedWorld {
        self.world.clone()
    }

    /// Stops the physics thread and the simulated robots.
    pub fn stop(mut self) {
        self.halt();
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.physics.take() {
            // A panicked physics thread leaves nothing to clean up.
            let _ = t.join();
        }
        self.robots.clear();
    }
}

impl Drop for Warehouse {
    fn drop(&mut self) {
        self.halt();
    }
}

fn world_step(world: &SharedWorld) -> f64 {
    lock(world).config().physics_step_s
}

/// The drive geometry of a configured robot, as the world integrates it.
pub fn wheel_params(r: &RobotConfig) -> WheelParams {
    WheelParams {
        radius_m: r.wheel_radius_m,
        track_m: r.wheel_base_m,
        max_wheel_rad_s: r.max_wheel_speed_rad_s,
        saturation: Saturation::Scale,
    }
}

fn physics_loop(
    world: SharedWorld,
    commands: Vec<(
        u32,
        tokio::sync::watch::Receiver<crate::sim::robot::WheelCommand>,
    )>,
    step: Duration,
    stop: Arc<AtomicBool>,
) {
    let mut last = Instant::now();
    let mut next = last + step;
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        next += step;
        let now = Instant::now();
        if next < now {
            // Fell behind (machine busy): skip missed steps rather than bursting.
            next = now + step;
        }
        let dt = (now - last).min(MAX_STEP).as_secs_f64();
        last = now;
        let mut w = lock(&world);
        for (id, rx) in &commands {
            let c = *rx.borrow();
            // Unknown ids cannot happen (robots were added above); ignore if they did.
            let _ = w.set_wheel_command(
                *id,
                WheelSpeeds {
                    left: c.left,
                    right: c.right,
                },
            );
        }
        // dt is finite and non-negative by construction.
        let _ = w.step(dt);
    }
}
