//! Lockstep fleet simulation: the whole fleet — runtime, task runner, planner,
//! reservations, safety stage and watchdogs — against [`World`] on a simulated clock, as fast
//! as the CPU allows (`convoy soak`).
//!
//! One loop does, every control step `dt` (the configured control rate):
//! 1. the world integrates the wheel commands of the last step and the clock advances `dt`;
//! 2. poses are observed — the simulator's poses with its noise (`truth`), or a frame
//!    rendered by the simulated camera and read by the real tracker (`camera`, at the camera's
//!    frame rate);
//! 3. [`Fleet::tick`] steps every formation and returns the wheel commands;
//! 4. every [`TaskRunner`] pass period, one runner pass runs (awaited in place, so the
//!    runner sees the fleet exactly when the real server's would).
//!
//! A line on standard error reports progress every tenth of the tasks.
//!
//! Random tasks arrive in waves (one wave = as many tasks as there are robots; the next wave
//! comes when the last has ended). A task that is still not ended when the simulated-time
//! limit passes, that runs for [`STALL_S`] simulated seconds without its state or progress
//! changing (a blocked one: for the runner's `tasks.traffic_limit_s` more, as long as it may
//! wait for driving formations), or that waits in the queue for [`QUEUE_STALL_S`] while no
//! task starts, ends or makes progress, is counted `stuck` (and cancelled, so the soak can go on). Everything
//! random comes from the seed: the same seed gives the same report, but for `wall_seconds`.
//!
//! With [`SoakConfig::faults`], faults arrive at random on the simulated clock
//! ([`RandomFaults`]) and act where they would in the embedded warehouse: a hidden marker and
//! a frozen camera through the warehouse's own [`CameraFaults`] (the camera sees what they
//! leave it), a cut link through the lockstep link (offline; the robot's firmware stops its
//! wheels after [`WATCHDOG_TIMEOUT`] without a command, as the simulated robot does), a push
//! through [`World::push`].

use crate::clock::{Clock, SimClock};
use crate::config::{Config, RobotConfig};
use crate::control::wheels::WheelSpeeds;
use crate::fleet::persist::{Persist, PersistError};
use crate::fleet::ports::{ObservedPoses, RobotLink, SeenRobot};
use crate::fleet::runs::RunRegistry;
use crate::fleet::tasks::{PASS_PERIOD, TaskRunner, TaskView, wakes_runner};
use crate::fleet::telemetry::LinkStateView;
use crate::fleet::{Fleet, WheelCommand};
use crate::link::protocol::WATCHDOG_TIMEOUT;
use crate::map::{Cell, Grid};
use crate::pose::{Point, Pose};
use crate::sim::camera::{SimCamera, SimCameraConfig, TruthSource};
use crate::sim::faults::{CameraFaults, FaultKind, RandomFault, RandomFaults};
use crate::sim::warehouse::wheel_params;
use crate::sim::world::{World, WorldConfig, WorldError};
use crate::store::{Durability, StoreOptions};
use crate::task::{Place, RobotChoice, TaskId, TaskSpec, TaskState, Topology};
use crate::vision::{Tracker, VisionError};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A task whose state and progress have not changed for this long (simulated seconds) while
/// it is not queued counts as stuck.
pub const STALL_S: f64 = 60.0;
/// A queued task that has waited this long (simulated seconds) while no task started, ended
/// or gained route points counts as stuck: the fleet is deadlocked. (A queue that turns over is busy, not
/// stuck; the longest wait is reported as [`SoakReport::max_queue_wait_s`].) The limit is at
/// least the runner's `tasks.traffic_limit_s` plus [`STALL_S`]: for that long a blocked task
/// may keep its robots while it waits for driving formations.
pub const QUEUE_STALL_S: f64 = 300.0;

/// Mean simulated time between two random faults with `--faults`, seconds.
pub const FAULT_MEAN_INTERVAL_S: f64 = 20.0;
/// A push is applied only if it leaves the robot at least this far beyond one diameter from
/// every other robot, metres (a shove into another robot is not the fleet's contact).
pub const PUSH_CLEARANCE_M: f64 = 0.01;
/// How often the soak reads the task list for its report (stuck, waits, turnover).
pub const WATCH_PERIOD: Duration = Duration::from_millis(100);

/// Where the control loop's poses come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// The simulator's poses, with its configured noise.
    #[default]
    Truth,
    /// Frames rendered by the simulated camera, read by the real ArUco tracker.
    Camera,
}

/// What to simulate.
#[derive(Debug, Clone)]
pub struct SoakConfig {
    /// The map (with its stations).
    pub map: Grid,
    /// Number of robots (ids 1..=N, markers 1..=N).
    pub robots: usize,
    /// Number of random tasks to submit.
    pub tasks: usize,
    /// Seed of every random choice (placement, tasks, noise).
    pub seed: u64,
    /// Pose source.
    pub poses: PoseSource,
    /// Simulated-time limit, seconds.
    pub time_limit_s: f64,
    /// Standard deviation of the observed position noise (truth poses), metres.
    pub pose_noise_m: f64,
    /// Print every fleet event (simulated time, JSON) on standard error.
    pub trace: bool,
    /// Inject random faults (hidden markers, frozen camera, cut links, pushes), one every
    /// [`SoakConfig::fault_interval_s`] simulated seconds on average.
    pub faults: bool,
    /// Mean simulated time between two faults, seconds.
    pub fault_interval_s: f64,
}

/// Faults injected in one soak, by kind.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultsInjected {
    /// Markers hidden from the camera.
    pub marker_hidden: u64,
    /// Camera freezes.
    pub camera_frozen: u64,
    /// Links cut (each restored after a few seconds).
    pub link_cut: u64,
    /// Robots pushed.
    pub pushed: u64,
    /// Pushes drawn but not applied: every direction would have put the robot into contact
    /// with another robot or over a wall.
    pub pushes_skipped: u64,
}

impl FaultsInjected {
    fn count(&mut self, kind: FaultKind) {
        match kind {
            FaultKind::MarkerHidden => self.marker_hidden += 1,
            FaultKind::CameraFrozen => self.camera_frozen += 1,
            FaultKind::LinkCut => self.link_cut += 1,
            FaultKind::Pushed => self.pushed += 1,
        }
    }
}

/// How one soak went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SoakReport {
    /// Map name.
    pub map: String,
    /// Robots simulated.
    pub robots: usize,
    /// Seed.
    pub seed: u64,
    /// Pose source.
    pub poses: PoseSource,
    /// Tasks submitted (accepted by the server).
    pub tasks_submitted: usize,
    /// Tasks the server refused at submission (invalid for the map or fleet).
    pub rejected: usize,
    /// Why tasks were refused (digits replaced by `#`), and how often.
    pub rejection_reasons: BTreeMap<String, usize>,
    /// Tasks that ended `completed`.
    pub completed: usize,
    /// Tasks that ended `failed`.
    pub failed: usize,
    /// Failure reasons (digits replaced by `#`) and how often each occurred.
    pub failure_reasons: BTreeMap<String, usize>,
    /// Tasks still not ended at the time limit, running without progress for [`STALL_S`]
    /// simulated seconds, or queued while no task started, ended or made progress for
    /// [`QUEUE_STALL_S`].
    pub stuck: usize,
    /// State of each stuck task when it was found stuck, with its last message.
    pub stuck_tasks: Vec<StuckTask>,
    /// Contact events between robots (centres closer than one diameter).
    pub collisions: u64,
    /// Smallest centre-to-centre distance seen, metres.
    pub min_pair_distance_m: f64,
    /// Episodes of a robot's centre leaving the free cells (a blocked cell or off the map).
    pub robots_outside_free_cells: u64,
    /// Episodes of a robot's body (a disc) overlapping a blocked cell or the map's edge.
    pub wall_overlaps: u64,
    /// Simulated seconds.
    pub sim_seconds: f64,
    /// Wall-clock seconds the soak took.
    pub wall_seconds: f64,
    /// `sim_seconds / wall_seconds`.
    pub speedup: f64,
    /// Completed tasks per simulated hour.
    pub tasks_per_hour: f64,
    /// Faults injected, by kind (all 0 without `--faults`).
    pub faults_injected: FaultsInjected,
    /// Longest time a task waited in the queue before it started (or ended), simulated
    /// seconds.
    pub max_queue_wait_s: f64,
    /// Longest time a task stayed `blocked` at a stretch, simulated seconds.
    pub max_blocked_s: f64,
}

/// A task counted as stuck.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StuckTask {
    /// Task id.
    pub id: TaskId,
    /// Its state then.
    pub state: TaskState,
    /// Its wait, pause or failure message, if any.
    pub message: Option<String>,
    /// Its progress fraction then.
    pub progress: f64,
}

/// Why a soak could not run.
#[derive(Debug, thiserror::Error)]
pub enum SoakError {
    /// A setting is out of range.
    #[error("invalid soak setting: {0}")]
    Invalid(String),
    /// The simulator refused a robot or a step.
    #[error(transparent)]
    World(#[from] WorldError),
    /// The database could not be opened.
    #[error(transparent)]
    Store(#[from] PersistError),
    /// The simulated camera or the tracker failed.
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// The async runtime could not be built.
    #[error("cannot build the runtime: {0}")]
    Runtime(std::io::Error),
}

/// A link that is online unless a fault cut it; the soak applies the tick's commands to the
/// world itself.
struct LockstepLink {
    online: AtomicBool,
}

impl RobotLink for LockstepLink {
    fn send(&self, _left: f64, _right: f64, _tick: Instant) {}
    fn state(&self) -> LinkStateView {
        if self.online.load(Ordering::Relaxed) {
            LinkStateView::Online
        } else {
            LinkStateView::Offline
        }
    }
    fn last_write(&self) -> Option<Instant> {
        None
    }
}

/// The robots' configs: ids and markers 1..=n, placed on distinct free cells — parking
/// stations first, then random free cells — with a random right-angle heading.
fn place_robots(map: &Grid, n: usize, rng: &mut ChaCha8Rng) -> Result<Vec<RobotConfig>, SoakError> {
    let mut cells: Vec<Cell> = map.parking_cells();
    cells.shuffle(rng);
    let mut others: Vec<Cell> = free_cells(map)
        .into_iter()
        .filter(|c| !cells.contains(c))
        .collect();
    others.shuffle(rng);
    cells.extend(others);
    if cells.len() < n {
        return Err(SoakError::Invalid(format!(
            "{n} robots do not fit on the {} free cells of {}",
            cells.len(),
            map.name()
        )));
    }
    Ok(cells[..n]
        .iter()
        .enumerate()
        .map(|(k, &cell)| {
            let c = map.cell_center_m(cell);
            let heading = f64::from(rng.random_range(0..4u8)) * std::f64::consts::FRAC_PI_2
                - std::f64::consts::PI;
            RobotConfig {
                id: k as u32 + 1,
                marker_id: k as u32 + 1,
                sim_start: Pose::new(c.x, c.y, heading),
                ..RobotConfig::default()
            }
        })
        .collect())
}

fn free_cells(map: &Grid) -> Vec<Cell> {
    (0..map.width() * map.height())
        .map(|i| map.cell_of_index(i as usize))
        .filter(|c| map.is_free(*c))
        .collect()
}

/// One random task: pickup and drop-off distinct free cells or stations, 1–3 robots (at most
/// the fleet), either topology, with or without a return trip.
fn random_task(map: &Grid, free: &[Cell], robots: usize, rng: &mut ChaCha8Rng) -> TaskSpec {
    let stations: Vec<&String> = map
        .stations()
        .keys()
        .filter(|k| map.station_kind(k) != crate::map::StationKind::Parking)
        .collect();
    let place = |rng: &mut ChaCha8Rng| -> (Place, Cell) {
        if !stations.is_empty() && rng.random_bool(0.3) {
            let name = stations[rng.random_range(0..stations.len())];
            let cell = map.station(name).unwrap_or(free[0]);
            (Place::Station(name.clone()), cell)
        } else {
            let c = free[rng.random_range(0..free.len())];
            (Place::Cell([c.x, c.y]), c)
        }
    };
    let (from, from_cell) = place(rng);
    let (mut to, mut to_cell) = place(rng);
    while to_cell == from_cell && free.len() > 1 {
        (to, to_cell) = place(rng);
    }
    TaskSpec {
        from,
        to,
        robots: RobotChoice::Count(rng.random_range(1..=robots.clamp(1, 3))),
        topology: if rng.random_bool(0.5) {
            Topology::Unidirectional
        } else {
            Topology::Bidirectional
        },
        offset_m: crate::task::DEFAULT_OFFSET_M,
        return_trip: rng.random_bool(0.5),
        priority: 0,
    }
}

/// Counts episodes of a condition per robot (a robot that stays outside counts once).
#[derive(Default)]
struct Episodes {
    inside: BTreeMap<u32, bool>,
    count: u64,
}

impl Episodes {
    fn observe(&mut self, robot: u32, outside: bool) {
        let was_outside = self.inside.insert(robot, outside).unwrap_or(false);
        if outside && !was_outside {
            self.count += 1;
        }
    }
}

/// Whether a body disc of `radius` at `p` overlaps a blocked cell or leaves the map.
fn body_overlaps_walls(map: &Grid, p: Point, radius: f64) -> bool {
    let (w, h) = map.size_m();
    let o = map.origin_m();
    if p.x - radius < o.x || p.y - radius < o.y || p.x + radius > o.x + w || p.y + radius > o.y + h
    {
        return true;
    }
    let s = map.cell_size_m();
    let lo = |v: f64, o: f64| ((v - radius - o) / s).floor() as i64;
    let hi = |v: f64, o: f64| ((v + radius - o) / s).floor() as i64;
    for gx in lo(p.x, o.x)..=hi(p.x, o.x) {
        for gy in lo(p.y, o.y)..=hi(p.y, o.y) {
            let probe = Point::new(o.x + (gx as f64 + 0.5) * s, o.y + (gy as f64 + 0.5) * s);
            let blocked = match map.cell_at_m(probe) {
                Some(c) => map.is_blocked(c),
                None => true,
            };
            if !blocked {
                continue;
            }
            // Distance from the centre to the cell's square.
            let (x0, y0) = (o.x + gx as f64 * s, o.y + gy as f64 * s);
            let dx = (x0 - p.x).max(0.0).max(p.x - (x0 + s));
            let dy = (y0 - p.y).max(0.0).max(p.y - (y0 + s));
            if dx * dx + dy * dy < radius * radius {
                return true;
            }
        }
    }
    false
}

/// The truth a simulated camera renders in camera mode: set before every frame.
struct FrameTruth(std::sync::Mutex<Vec<(u32, Pose)>>);

impl TruthSource for FrameTruth {
    fn marker_poses(&self) -> Vec<(u32, Pose)> {
        self.0.lock().map(|v| v.clone()).unwrap_or_default()
    }
}

/// Where the soak reads poses from.
enum Observer {
    Truth,
    Camera {
        camera: Box<SimCamera>,
        tracker: Box<Tracker>,
        period_s: f64,
        next_s: f64,
    },
}

/// The faults in force and the random stream that brings new ones.
struct Faults {
    /// Hidden markers and the frozen camera, as in the embedded warehouse.
    camera: CameraFaults,
    /// New faults (`None` without `--faults`).
    random: Option<RandomFaults>,
    /// Jitter of noisy markers.
    rng: ChaCha8Rng,
    /// Robot id → simulated second its cut link returns.
    cut_until: BTreeMap<u32, f64>,
    /// Robot id → simulated second its firmware last received a command.
    commanded_at: BTreeMap<u32, f64>,
}

/// Runs one soak to its end and reports.
pub fn run(cfg: &SoakConfig) -> Result<SoakReport, SoakError> {
    if cfg.robots == 0 {
        return Err(SoakError::Invalid("at least one robot".into()));
    }
    if !(cfg.time_limit_s.is_finite() && cfg.time_limit_s > 0.0) {
        return Err(SoakError::Invalid("the time limit must be positive".into()));
    }
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(SoakError::Runtime)?;
    runtime.block_on(soak(cfg))
}

async fn soak(cfg: &SoakConfig) -> Result<SoakReport, SoakError> {
    let wall = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let robots = place_robots(&cfg.map, cfg.robots, &mut rng)?;
    let config = Arc::new(Config {
        robots: robots.clone(),
        ..Config::default()
    });
    let dt = 1.0 / config.control.rate_hz;
    let traffic_limit_s = config.tasks.traffic_limit_s;
    let mut world = World::new(WorldConfig {
        seed: cfg.seed,
        pose_noise_m: cfg.pose_noise_m,
        ..WorldConfig::default()
    })?;
    for r in &robots {
        world.add_robot(r.id, r.sim_start, wheel_params(r))?;
    }
    let radius = world.config().robot_diameter_m / 2.0;
    let clock = Arc::new(SimClock::new());
    let lockstep: BTreeMap<u32, Arc<LockstepLink>> = robots
        .iter()
        .map(|r| {
            let link = Arc::new(LockstepLink {
                online: AtomicBool::new(true),
            });
            (r.id, link)
        })
        .collect();
    let links = lockstep
        .iter()
        .map(|(id, l)| (*id, (l.clone() as Arc<dyn RobotLink>, None)))
        .collect();
    let fleet = Fleet::with_clock(
        config.clone(),
        cfg.map.clone(),
        links,
        Vec::new(),
        clock.clone(),
    );
    let db = tempfile_path(cfg.seed);
    let persist = Persist::open(&StoreOptions {
        path: db.clone(),
        durability: Durability::Normal,
    })?;
    let runner = TaskRunner::new(fleet.clone(), persist.clone(), RunRegistry::default());
    let mut events = fleet.subscribe_events();
    let mut observer = match cfg.poses {
        PoseSource::Truth => Observer::Truth,
        PoseSource::Camera => {
            // The soak is one thread in lockstep: OpenCV's worker pool would only spin
            // beside it (a third of the camera soak's time went to TBB yielding).
            crate::vision::aruco::set_opencv_threads(1)?;
            let truth = Arc::new(FrameTruth(std::sync::Mutex::new(Vec::new())));
            let camera = SimCamera::new(
                SimCameraConfig {
                    width: config.camera.width_px,
                    height: config.camera.height_px,
                    fps: config.camera.fps,
                    paced: false,
                    model: crate::server::camera_model(&config),
                    dictionary: config.camera.dictionary,
                    marker_side_m: config.camera.marker_side_m,
                    seed: cfg.seed,
                    ..SimCameraConfig::default()
                },
                truth,
            )?;
            Observer::Camera {
                camera: Box::new(camera),
                tracker: Box::new(crate::server::tracker(&config)?),
                period_s: 1.0 / config.camera.fps,
                next_s: 0.0,
            }
        }
    };
    let mut faults = Faults {
        camera: CameraFaults::default(),
        random: cfg.faults.then(|| {
            RandomFaults::new(
                cfg.seed ^ 0xFA17_5EED,
                robots.iter().map(|r| r.id).collect(),
                cfg.fault_interval_s,
            )
        }),
        rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x0015_E000),
        cut_until: BTreeMap::new(),
        commanded_at: BTreeMap::new(),
    };
    let mut last_frame: Option<ObservedPoses> = None;

    let free = free_cells(&cfg.map);
    let pass_every = (PASS_PERIOD.as_secs_f64() / dt).round().max(1.0) as u64;
    let watch_every = (WATCH_PERIOD.as_secs_f64() / dt).round().max(1.0) as u64;
    let mut woken = false;
    let mut due: Option<Instant> = None;
    let mut report = SoakReport {
        map: cfg.map.name().to_string(),
        robots: cfg.robots,
        seed: cfg.seed,
        poses: cfg.poses,
        tasks_submitted: 0,
        rejected: 0,
        rejection_reasons: BTreeMap::new(),
        completed: 0,
        failed: 0,
        failure_reasons: BTreeMap::new(),
        stuck: 0,
        stuck_tasks: Vec::new(),
        collisions: 0,
        min_pair_distance_m: f64::INFINITY,
        robots_outside_free_cells: 0,
        wall_overlaps: 0,
        sim_seconds: 0.0,
        wall_seconds: 0.0,
        speedup: 0.0,
        tasks_per_hour: 0.0,
        faults_injected: FaultsInjected::default(),
        max_queue_wait_s: 0.0,
        max_blocked_s: 0.0,
    };
    let mut offered = 0usize;
    let mut wave: Vec<TaskId> = Vec::new();
    let mut watch: BTreeMap<TaskId, (String, f64)> = BTreeMap::new();
    let mut ended: BTreeMap<TaskId, TaskState> = BTreeMap::new();
    // Submission time of the tasks still queued; when a task last started or ended; when
    // each blocked task became blocked.
    let mut queued_at: BTreeMap<TaskId, f64> = BTreeMap::new();
    let mut turnover = 0.0f64;
    let mut blocked_at: BTreeMap<TaskId, f64> = BTreeMap::new();
    let mut outside = Episodes::default();
    let mut overlaps = Episodes::default();
    let mut commands: Vec<WheelCommand> = Vec::new();
    let mut seq = 0u64;
    let mut step = 0u64;
    loop {
        let t = clock.elapsed().as_secs_f64();
        // A new wave once the last one has ended.
        if wave.iter().all(|id| ended.contains_key(id)) && offered < cfg.tasks {
            wave.clear();
            let n = cfg.robots.min(cfg.tasks - offered);
            for _ in 0..n {
                offered += 1;
                let spec = random_task(&cfg.map, &free, cfg.robots, &mut rng);
                match runner.submit(spec).await {
                    Ok(v) => {
                        woken = true;
                        report.tasks_submitted += 1;
                        wave.push(v.id);
                        watch.insert(v.id, (fingerprint(&v), t));
                        queued_at.insert(v.id, t);
                    }
                    Err(e) => {
                        report.rejected += 1;
                        *report
                            .rejection_reasons
                            .entry(generalise(&e.to_string()))
                            .or_default() += 1;
                    }
                }
            }
        }
        if offered >= cfg.tasks && wave.iter().all(|id| ended.contains_key(id)) {
            break;
        }
        if t >= cfg.time_limit_s {
            for v in runner.list().await {
                if !v.state.is_terminal() {
                    mark_stuck(&mut report, &v);
                    ended.insert(v.id, v.state);
                }
            }
            break;
        }

        for c in &commands {
            let wheels = if faults.cut_until.contains_key(&c.robot_id) {
                // Nothing reaches the robot: it keeps its last command until its watchdog
                // stops the wheels.
                let last = faults.commanded_at.get(&c.robot_id).copied().unwrap_or(0.0);
                if t - last < WATCHDOG_TIMEOUT.as_secs_f64() {
                    continue;
                }
                WheelSpeeds::default()
            } else {
                faults.commanded_at.insert(c.robot_id, t);
                WheelSpeeds {
                    left: c.left,
                    right: c.right,
                }
            };
            world.set_wheel_command(c.robot_id, wheels)?;
        }
        world.step(dt)?;
        clock.advance(Duration::from_secs_f64(dt));
        let t = clock.elapsed().as_secs_f64();
        let now = clock.now();
        inject_faults(
            &mut faults,
            &mut world,
            &lockstep,
            &cfg.map,
            t,
            now,
            &mut report.faults_injected,
        )?;
        for (id, pose) in world.poses() {
            let p = Point::new(pose.x, pose.y);
            let centre_out = cfg.map.cell_at_m(p).is_none_or(|c| cfg.map.is_blocked(c));
            outside.observe(id, centre_out);
            overlaps.observe(id, body_overlaps_walls(&cfg.map, p, radius));
        }
        // A frozen camera delivers its last frame again, with that frame's capture time.
        let frozen = faults.camera.is_frozen(now);
        match &mut observer {
            Observer::Truth => {
                if !frozen {
                    seq += 1;
                    last_frame = Some(ObservedPoses {
                        seq,
                        captured_at: now,
                        robots: faults
                            .camera
                            .seen_poses(now, world.observe(), &mut faults.rng)
                            .into_iter()
                            .map(|(robot_id, pose)| SeenRobot { robot_id, pose })
                            .collect(),
                    });
                }
            }
            Observer::Camera {
                camera,
                tracker,
                period_s,
                next_s,
            } => {
                if t + 1e-9 >= *next_s {
                    *next_s += *period_s;
                    if !frozen {
                        seq += 1;
                        let markers: Vec<(u32, Pose)> = faults
                            .camera
                            .seen_poses(now, world.poses(), &mut faults.rng)
                            .into_iter()
                            .filter_map(|(id, p)| {
                                robots.iter().find(|r| r.id == id).map(|r| (r.marker_id, p))
                            })
                            .collect();
                        let image = camera.render(&markers)?;
                        let seen = tracker.process(&image)?;
                        last_frame = Some(ObservedPoses {
                            seq,
                            captured_at: now,
                            robots: seen
                                .robots
                                .iter()
                                .map(|o| SeenRobot {
                                    robot_id: o.robot_id,
                                    pose: o.pose,
                                })
                                .collect(),
                        });
                    }
                }
            }
        }
        let frame = last_frame.as_ref();
        commands = fleet.tick(now, frame, dt);
        step += 1;
        while let Ok(e) = events.try_recv() {
            woken |= wakes_runner(&e.event);
            if cfg.trace {
                eprintln!(
                    "{t:9.2} {}",
                    serde_json::to_string(&e.event).unwrap_or_default()
                );
                if let crate::fleet::telemetry::EventKind::TaskChanged { task_id, .. } = &e.event {
                    trace_task(&fleet, &runner, *task_id).await;
                }
            }
        }
        // As the server's runner: a pass on the events that wake it, on a submission, when a
        // retry falls due, and on its clock.
        if woken || step.is_multiple_of(pass_every) || due.is_some_and(|t| now >= t) {
            woken = false;
            due = runner.pass().await;
        }
        if step.is_multiple_of(watch_every) {
            for v in runner.list().await {
                if ended.contains_key(&v.id) {
                    continue;
                }
                if v.state != TaskState::Queued
                    && let Some(at) = queued_at.remove(&v.id)
                {
                    report.max_queue_wait_s = report.max_queue_wait_s.max(t - at);
                    turnover = t;
                }
                if v.state == TaskState::Blocked {
                    let at = *blocked_at.entry(v.id).or_insert(t);
                    report.max_blocked_s = report.max_blocked_s.max(t - at);
                } else {
                    blocked_at.remove(&v.id);
                }
                if v.state.is_terminal() {
                    turnover = t;
                    ended.insert(v.id, v.state);
                    match v.state {
                        TaskState::Completed => report.completed += 1,
                        TaskState::Failed => {
                            report.failed += 1;
                            let reason = v.failure.clone().unwrap_or_default();
                            *report
                                .failure_reasons
                                .entry(generalise(&reason))
                                .or_default() += 1;
                        }
                        _ => {}
                    }
                    // A progress line on standard error every tenth of the tasks.
                    let step = (cfg.tasks / 10).max(1);
                    if ended.len().is_multiple_of(step) {
                        eprintln!(
                            "soak: {}/{} tasks ended ({} completed, {} failed, {} stuck), \
                             {t:.0} s simulated",
                            ended.len(),
                            cfg.tasks,
                            report.completed,
                            report.failed,
                            report.stuck
                        );
                    }
                    continue;
                }
                let print = fingerprint(&v);
                let entry = watch.entry(v.id).or_insert((print.clone(), t));
                if entry.0 != print {
                    *entry = (print, t);
                    // A started task that gains route points or a new leg moves the fleet on:
                    // the tasks queued behind the way it holds are waiting, not stuck.
                    if v.state != TaskState::Queued {
                        turnover = t;
                    }
                    continue;
                }
                // How long it has shown no change, against how long it may.
                let (unchanged_s, limit_s) = match v.state {
                    // Queued: while no task started, ended or made progress; the queue may
                    // stand still while a blocked task waits for traffic.
                    TaskState::Queued => (
                        t - entry.1.max(turnover),
                        QUEUE_STALL_S.max(traffic_limit_s + STALL_S),
                    ),
                    // Blocked: it may wait for driving formations up to the traffic limit.
                    TaskState::Blocked => (t - entry.1, traffic_limit_s + STALL_S),
                    _ => (t - entry.1, STALL_S),
                };
                if unchanged_s > limit_s {
                    mark_stuck(&mut report, &v);
                    ended.insert(v.id, v.state);
                    // Cancelled so that its robots and reservations free the way for the rest.
                    let _ = runner.cancel(v.id).await;
                }
            }
        }
    }
    drop(runner);
    drop(persist);
    let _ = std::fs::remove_file(&db);
    report.collisions = world.contact_events();
    report.min_pair_distance_m = world.min_distance_m();
    report.robots_outside_free_cells = outside.count;
    report.wall_overlaps = overlaps.count;
    report.sim_seconds = clock.elapsed().as_secs_f64();
    report.wall_seconds = wall.elapsed().as_secs_f64();
    report.speedup = report.sim_seconds / report.wall_seconds.max(1e-9);
    report.tasks_per_hour = report.completed as f64 * 3600.0 / report.sim_seconds.max(1e-9);
    Ok(report)
}

/// Ends the faults whose time is up and applies the new ones due at `t` (simulated seconds).
fn inject_faults(
    faults: &mut Faults,
    world: &mut World,
    links: &BTreeMap<u32, Arc<LockstepLink>>,
    map: &Grid,
    t: f64,
    now: Instant,
    counts: &mut FaultsInjected,
) -> Result<(), SoakError> {
    faults.cut_until.retain(|id, until| {
        let cut = *until > t;
        if !cut && let Some(l) = links.get(id) {
            l.online.store(true, Ordering::Relaxed);
        }
        cut
    });
    let Some(random) = faults.random.as_mut() else {
        return Ok(());
    };
    for fault in random.due(t) {
        match fault {
            RandomFault::HideMarker { robot_id, duration } => {
                faults.camera.hide_marker(robot_id, now + duration);
            }
            RandomFault::FreezeCamera { duration } => faults.camera.freeze(now + duration),
            RandomFault::CutLink { robot_id, duration } => {
                if let Some(l) = links.get(&robot_id) {
                    l.online.store(false, Ordering::Relaxed);
                }
                let until = t + duration.as_secs_f64();
                let entry = faults.cut_until.entry(robot_id).or_insert(until);
                *entry = entry.max(until);
            }
            RandomFault::Push { robot_id, dx, dy } => {
                match safe_push(world, map, robot_id, dx, dy) {
                    Some((dx, dy)) => world.push(robot_id, dx, dy)?,
                    None => {
                        counts.pushes_skipped += 1;
                        continue;
                    }
                }
            }
        }
        counts.count(fault.kind());
    }
    Ok(())
}

/// The push `(dx, dy)`, or the first of its quarter turns, that leaves the robot's centre
/// on a free cell, its body off the walls (unless it was already over one) and at least one
/// diameter plus [`PUSH_CLEARANCE_M`] from every other robot; `None` if no direction does.
fn safe_push(world: &World, map: &Grid, robot_id: u32, dx: f64, dy: f64) -> Option<(f64, f64)> {
    let pose = world.pose(robot_id)?;
    let radius = world.config().robot_diameter_m / 2.0;
    let keep = world.config().robot_diameter_m + PUSH_CLEARANCE_M;
    let was_over_wall = body_overlaps_walls(map, pose.point(), radius);
    let others: Vec<Point> = world
        .poses()
        .into_iter()
        .filter(|(id, _)| *id != robot_id)
        .map(|(_, p)| p.point())
        .collect();
    [(dx, dy), (-dy, dx), (-dx, -dy), (dy, -dx)]
        .into_iter()
        .find(|&(dx, dy)| {
            let p = Point::new(pose.x + dx, pose.y + dy);
            map.cell_at_m(p).is_some_and(|c| map.is_free(c))
                && (was_over_wall || !body_overlaps_walls(map, p, radius))
                && others.iter().all(|o| o.distance(p) >= keep)
        })
}

fn mark_stuck(report: &mut SoakReport, v: &TaskView) {
    report.stuck += 1;
    report.stuck_tasks.push(StuckTask {
        id: v.id,
        state: v.state,
        message: v
            .failure
            .clone()
            .or_else(|| v.wait_message.clone())
            .or_else(|| v.pause_cause.map(|c| format!("{c:?}"))),
        progress: v.progress.fraction(),
    });
}

/// What changes when a task moves on: its state, phase and route points reached.
fn fingerprint(v: &TaskView) -> String {
    format!(
        "{:?} {:?} {:?} {:?}",
        v.state,
        v.progress.phase(),
        v.progress.waypoints(),
        v.formation_id
    )
}

/// A failure message with its numbers replaced by `#`, so that reasons can be counted.
fn generalise(reason: &str) -> String {
    let mut out = String::with_capacity(reason.len());
    let mut in_number = false;
    for ch in reason.chars() {
        if ch.is_ascii_digit() || (in_number && ch == '.') {
            if !in_number {
                out.push('#');
            }
            in_number = true;
        } else {
            in_number = false;
            out.push(ch);
        }
    }
    out
}

fn tempfile_path(seed: u64) -> std::path::PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    std::env::temp_dir().join(format!(
        "convoy-soak-{}-{seed}-{nanos}.db",
        std::process::id()
    ))
}

/// `--trace`: where every robot stands, and what task `id` asks for and holds.
async fn trace_task(fleet: &Fleet, runner: &TaskRunner, id: TaskId) {
    let grid = fleet.grid();
    let cells: Vec<String> = fleet
        .robots()
        .iter()
        .map(|r| {
            let cell = r
                .pose
                .as_ref()
                .and_then(|p| grid.free_cell_near_m(Point::new(p.x, p.y)));
            match cell {
                Some(c) => format!("{}@({},{})", r.id, c.x, c.y),
                None => format!("{}@?", r.id),
            }
        })
        .collect();
    let task = match runner.get(id).await {
        Ok(v) => format!(
            "{} robots {:?}",
            serde_json::to_string(&v.spec).unwrap_or_default(),
            v.robots
        ),
        Err(_) => String::new(),
    };
    eprintln!("          robots {}  task {id}: {task}", cells.join(" "));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failure_reasons_are_counted_without_their_numbers() {
        assert_eq!(
            generalise("robot 12 at (0,3) stands on the route after 1.5 s"),
            "robot # at (#,#) stands on the route after # s"
        );
    }

    #[test]
    fn a_disc_in_a_free_corridor_does_not_touch_the_walls_but_one_at_the_edge_does() {
        let map = crate::fleet::maps::embedded_map("env1.map").expect("env1");
        let c = map.cell_center_m(Cell::new(0, 2));
        assert!(!body_overlaps_walls(&map, c, 0.075));
        assert!(body_overlaps_walls(&map, Point::new(c.x, c.y), 0.2));
        assert!(body_overlaps_walls(&map, Point::new(0.05, c.y), 0.075));
    }
}
