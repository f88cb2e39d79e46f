//! Starting and stopping the whole server: hardware (or the embedded simulated warehouse),
//! the capture thread, one serial link per robot, the fleet runtime, the control loop, the
//! telemetry hub and the HTTP server.
//!
//! Shutdown order: zero wheel speeds to every robot first (and time for the links to write
//! them), then the control loop, WebSocket tasks, HTTP server, links, camera, simulator.

use crate::api::access::AccessPolicy;
use crate::api::{self, ApiState};
use crate::app::{self, FleetService, RunArchive};
use crate::config::{CameraSource as CameraSourceConfig, Config};
use crate::fleet::control_loop::{ControlLoop, ControlLoopError};
use crate::fleet::hardware::{SerialLink, VisionFeed};
use crate::fleet::maps::{load_map, shipped_maps};
use crate::fleet::persist::Persist;
use crate::fleet::ports::RobotLink;
use crate::fleet::runs::{self, Recorder, RunRegistry};
use crate::fleet::runtime::Fleet;
use crate::fleet::tasks::TaskRunner;
use crate::link::serial::{LinkConfig, spawn_link};
use crate::map::MapError;
use crate::sim::camera::{SimCamera, SimCameraConfig};
use crate::sim::faults::{CameraFaults, FaultInjector, FaultyCamera, FaultyTruth};
use crate::sim::warehouse::{Warehouse, WarehouseError};
use crate::sim::world::WorldConfig;
use crate::store::{Durability, StoreOptions, now_ms};
use crate::vision::{
    CameraModel, CameraSource, CaptureHandle, CaptureOptions, FrameSource, MarkerAssignment,
    PinholeScaling, Tracker, TrackerConfig, VideoFileSource, VisionError, spawn_capture,
};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// Errors starting the server.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The map could not be loaded.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The simulated warehouse could not start.
    #[error(transparent)]
    Warehouse(#[from] WarehouseError),
    /// The camera or detector could not start.
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// The control loop could not start.
    #[error(transparent)]
    ControlLoop(#[from] ControlLoopError),
    /// The access layers could not be built (e.g. a bad CORS origin).
    #[error(transparent)]
    Access(#[from] crate::api::access::AccessError),
    /// The database could not be opened or recovered (corrupt, foreign, newer, in use).
    #[error(transparent)]
    Store(#[from] crate::fleet::persist::PersistError),
    /// The database's directory cannot be written (a read-only filesystem, or no
    /// permission): SQLite needs it for its journal and WAL files.
    #[error("database directory is read-only: {}", path.display())]
    ReadOnlyDatabase {
        /// The directory.
        path: std::path::PathBuf,
    },
    /// A worker thread could not be started.
    #[error("cannot start a thread: {0}")]
    Thread(#[from] std::io::Error),
    /// The address could not be bound.
    #[error("cannot listen on {addr}: {error}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// Why.
        error: std::io::Error,
    },
}

/// A running server. [`RunningServer::shutdown`] stops it cleanly.
pub struct RunningServer {
    /// The address the HTTP server listens on (port 0 in the config = a free port).
    pub addr: SocketAddr,
    fleet: Arc<Fleet>,
    cancel: CancellationToken,
    link_cancel: CancellationToken,
    tracker: TaskTracker,
    http: JoinHandle<std::io::Result<()>>,
    control: ControlLoop,
    capture: CaptureHandle,
    links: Vec<Arc<SerialLink>>,
    warehouse: Option<Arc<Warehouse>>,
    faults: Option<Arc<FaultInjector>>,
    access: AccessPolicy,
    persist: Persist,
    tasks: TaskRunner,
    service: FleetService,
    recorder: Option<Recorder>,
    temp_db: Option<std::path::PathBuf>,
}

impl RunningServer {
    /// The fleet runtime (state, events, metrics).
    pub fn fleet(&self) -> &Arc<Fleet> {
        &self.fleet
    }

    /// The capture thread's per-frame detect times (p50/p99/max over the newest frames).
    pub fn detect_times(&self) -> &crate::vision::DetectTimes {
        &self.capture.detect_times
    }

    /// The embedded simulated warehouse, when the config runs it.
    pub fn warehouse(&self) -> Option<&Warehouse> {
        self.warehouse.as_deref()
    }

    /// The fault injector of the simulated warehouse.
    pub fn faults(&self) -> Option<&Arc<FaultInjector>> {
        self.faults.as_ref()
    }

    /// The access policy (token, WebSocket client count).
    pub fn access(&self) -> &AccessPolicy {
        &self.access
    }

    /// The serial links, one per robot (status counters).
    pub fn links(&self) -> &[Arc<SerialLink>] {
        &self.links
    }

    /// The capture thread's handle (pose frames, overlay JPEGs).
    pub fn capture(&self) -> &CaptureHandle {
        &self.capture
    }

    /// The store thread.
    pub fn persist(&self) -> &Persist {
        &self.persist
    }

    /// The task runner.
    pub fn tasks(&self) -> &TaskRunner {
        &self.tasks
    }

    /// The application service (every command that changes the fleet).
    pub fn service(&self) -> &FleetService {
        &self.service
    }

    /// `http://ADDR/`.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// Stops robots first, then everything else; waits for WebSocket tasks.
    pub async fn shutdown(self) {
        self.fleet.estop();
        self.fleet.stop_all();
        // Two control periods for the links to put the zero commands on the wire.
        tokio::time::sleep(Duration::from_secs_f64(
            2.0 * self.fleet.config().control_period_s(),
        ))
        .await;
        self.cancel.cancel();
        self.tracker.close();
        let _ = tokio::time::timeout(Duration::from_secs(5), self.tracker.wait()).await;
        let _ = tokio::time::timeout(Duration::from_secs(5), self.http).await;
        // Links command a last stop and end (they run on the control thread's runtime).
        self.link_cancel.cancel();
        for l in &self.links {
            let _ = tokio::time::timeout(Duration::from_secs(1), l.handle().stopped()).await;
        }
        let control = self.control;
        let _ = tokio::task::spawn_blocking(move || control.stop()).await;
        if let Some(r) = self.recorder {
            let _ = tokio::task::spawn_blocking(move || r.stop()).await;
        }
        let capture = self.capture;
        let _ = tokio::task::spawn_blocking(move || capture.stop()).await;
        drop(self.faults);
        // The last holder stops it (Warehouse also stops on drop).
        if let Some(w) = self.warehouse.and_then(Arc::into_inner) {
            let _ = tokio::task::spawn_blocking(move || w.stop()).await;
        }
        if let Some(db) = self.temp_db {
            for suffix in ["", "-wal", "-shm", "-journal"] {
                let mut p = db.clone().into_os_string();
                p.push(suffix);
                let _ = std::fs::remove_file(p);
            }
        }
    }
}

/// The camera model the config describes ([`crate::config::CameraConfig::model`]: the
/// pinhole scaling (4.18) or a floor homography, with lens distortion). A config that
/// [`Config::validate`] accepts always has one; for one it refuses, the thesis's scaling
/// without distortion of the configured focal lengths stands in.
pub fn camera_model(config: &Config) -> CameraModel {
    let c = &config.camera;
    c.model().unwrap_or_else(|_| {
        CameraModel::pinhole(PinholeScaling {
            distance_cm: (c.height_m - c.marker_height_m) * 100.0,
            f_x: c.fx_px,
            f_y: c.fy_px,
            co_x: 0.0,
            co_y: c.height_px as f64,
        })
    })
}

/// The ArUco tracker the configuration describes (dictionary, robot markers, camera model).
pub fn tracker(config: &Config) -> Result<Tracker, VisionError> {
    let tc = TrackerConfig {
        dictionary: config.camera.dictionary,
        markers: config
            .robots
            .iter()
            .map(|r| MarkerAssignment {
                marker_id: r.marker_id,
                robot_id: r.id,
            })
            .collect(),
        ..TrackerConfig::default()
    };
    Tracker::new(tc, camera_model(config))
}

/// Starts everything the config describes and serves HTTP on `config.bind` (port 0 = any
/// free port; see [`RunningServer::addr`]). Must run inside a multi-threaded tokio runtime.
pub async fn start(config: Config) -> Result<RunningServer, ServerError> {
    config.validate()?;
    // Checked before anything starts, so a bad origin leaves nothing running.
    api::access::cors_layer(&config.auth.cors_origins)?;
    // The database first: a refused file stops start-up before anything moves.
    let (db_path, temp_db) = match &config.db {
        Some(p) => (p.clone(), None),
        None => {
            let p = temp_db_path();
            (p.clone(), Some(p))
        }
    };
    check_writable_dir(&db_path)?;
    let persist = Persist::open(&StoreOptions {
        path: db_path,
        durability: Durability::default(),
    })?;
    let recovered = persist.call(|s| s.recover(now_ms())).await?;
    let config = Arc::new(config);
    let map = load_map(&config)?;
    let link_cancel = CancellationToken::new();

    let camera_faults = Arc::new(CameraFaults::default());
    let (warehouse, source): (Option<Warehouse>, Box<dyn FrameSource>) = match &config.camera.source
    {
        CameraSourceConfig::Simulated => {
            // Robots stand where they stood when the server last ran on this database.
            let robots = crate::sim::poses::restored(&persist, &config.robots).await?;
            let w = Warehouse::spawn(&robots, WorldConfig::default())?;
            let markers: Vec<(u32, u32)> =
                config.robots.iter().map(|r| (r.id, r.marker_id)).collect();
            let truth = Arc::new(FaultyTruth::new(w.truth(), camera_faults.clone(), &markers));
            let cam = SimCamera::new(
                SimCameraConfig {
                    width: config.camera.width_px,
                    height: config.camera.height_px,
                    fps: config.camera.fps,
                    paced: true,
                    model: camera_model(&config),
                    dictionary: config.camera.dictionary,
                    marker_side_m: config.camera.marker_side_m,
                    ..SimCameraConfig::default()
                },
                truth,
            )?;
            let cam = FaultyCamera::new(Box::new(cam), camera_faults.clone());
            (Some(w), Box::new(cam))
        }
        CameraSourceConfig::Device { device } => {
            let index = device
                .trim_start_matches("/dev/video")
                .parse::<u32>()
                .map_err(|_| {
                    VisionError::InvalidConfig(format!(
                        "camera device {device:?}: give /dev/videoN or an index N"
                    ))
                })?;
            let cam = CameraSource::open(
                index,
                config.camera.width_px,
                config.camera.height_px,
                config.camera.fps,
            )?;
            (None, Box::new(cam))
        }
        CameraSourceConfig::File { path } => (None, Box::new(VideoFileSource::open(path, true)?)),
    };
    // Every 2nd frame (15 fps at 30 fps) is drawn with the overlay and JPEG-encoded for the
    // dashboard's camera view (`GET /api/v1/camera`).
    let (route_points_tx, route_points) = tokio::sync::watch::channel(Vec::new());
    // The map the overlay draws follows the fleet's (the service publishes every change,
    // starting with the map recovered from the database).
    let (map_tx, map_rx) = tokio::sync::watch::channel(map.clone());
    let camera_viewers = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let capture_options = CaptureOptions {
        jpeg_every: config.camera.jpeg_every,
        grid: Some(map_rx),
        routes: Some(route_points),
        jpeg_demand: Some(camera_viewers.clone()),
        // Poses feed the control loop: detection must not wait behind HTTP and WebSocket work.
        realtime_priority: Some(crate::realtime::CAPTURE_PRIORITY),
        ..CaptureOptions::default()
    };
    let capture = spawn_capture(source, tracker(&config)?, capture_options)?;
    if !capture.realtime {
        tracing::warn!(
            "capture thread runs without real-time priority (needs root or CAP_SYS_NICE)"
        );
    }

    // The control thread first: the serial links run on its runtime.
    let mut control = ControlLoop::new()?;
    if !control.is_realtime() {
        tracing::warn!("control loop runs without real-time priority (needs root or CAP_SYS_NICE)");
    }
    let mut links = Vec::new();
    let mut by_robot: BTreeMap<u32, (Arc<dyn RobotLink>, Option<String>)> = BTreeMap::new();
    for r in &config.robots {
        let path = match (&r.serial, &warehouse) {
            (Some(p), _) => Some(p.clone()),
            (None, Some(w)) => w.port_path(r.id),
            (None, None) => None,
        };
        let Some(path) = path else {
            tracing::info!(robot = r.id, "no serial port: observed only, never driven");
            continue;
        };
        let handle = {
            let _runtime = control.handle().enter();
            spawn_link(
                LinkConfig::new(r.id, &path, r.baud).with_key(r.key.clone()),
                link_cancel.clone(),
            )
        };
        let link = Arc::new(SerialLink::new(handle));
        links.push(link.clone());
        by_robot.insert(r.id, (link, Some(path.display().to_string())));
    }

    let fleet = Fleet::new(config.clone(), map, by_robot, shipped_maps(&config));
    // Subscribed before recovery and the control loop, so the log misses no event.
    let fleet_events = fleet.subscribe_events();
    let report = app::recover(&fleet, &persist, &recovered).await?;
    let next_run = runs::recover_runs(&persist, &recovered.runs).await?;
    let registry = RunRegistry::default();
    let tasks = TaskRunner::new(fleet.clone(), persist.clone(), registry.clone());
    tasks
        .restore(recovered.tasks.clone(), &report.task_formations)
        .await;
    let recorder = Recorder::spawn(fleet.clone(), persist.clone(), registry, next_run)?;
    let service = FleetService::new(fleet.clone(), persist.clone(), tasks.clone(), map_tx)
        .with_history(report.ended_formations.clone());
    control.start(
        fleet.clone(),
        Box::new(VisionFeed::new(capture.poses.clone())),
    );

    let cancel = CancellationToken::new();
    let tracker = TaskTracker::new();
    let telemetry =
        api::telemetry::spawn_hub(&fleet, config.telemetry.rate_hz, cancel.clone(), &tracker);
    tracker.spawn(tasks.clone().run(cancel.clone()));
    tracker.spawn(service.clone().publish_duties(cancel.clone()));
    let events = app::EventLog::new(persist.clone());
    tracker.spawn(events.clone().run_writer(fleet_events, cancel.clone()));
    if let Some(w) = &warehouse {
        tracker.spawn(crate::sim::poses::keep(
            w.world(),
            persist.clone(),
            cancel.clone(),
        ));
    }
    tracker.spawn(publish_route_points(
        fleet.clone(),
        route_points_tx,
        cancel.clone(),
    ));
    let state = ApiState {
        fleet: fleet.clone(),
        telemetry,
        cancel: cancel.clone(),
        tracker: tracker.clone(),
        camera: api::camera::CameraFeed::with_viewers(capture.jpeg.clone(), camera_viewers),
        runs: RunArchive::new(persist.clone(), fleet.clone()),
        tasks: tasks.clone(),
        service: service.clone(),
        events,
        detect_times: capture.detect_times.clone(),
    };
    let warehouse = warehouse.map(Arc::new);
    let faults = warehouse
        .as_ref()
        .map(|w| Arc::new(FaultInjector::new(w.clone(), camera_faults)));
    let mut app = api::router(state, &config.web_dir, config.body_limit_bytes);
    if let Some(f) = &faults {
        app = app.layer(axum::Extension(f.clone()));
    }
    let (app, access) = api::access::apply(app, &config.auth, &config.telemetry, &config.limits)?;
    let listener = tokio::net::TcpListener::bind(config.bind)
        .await
        .map_err(|error| ServerError::Bind {
            addr: config.bind,
            error,
        })?;
    let addr = listener.local_addr().map_err(|error| ServerError::Bind {
        addr: config.bind,
        error,
    })?;
    let http = tokio::spawn(api::serve(
        listener,
        app,
        api::ServeLimits::of(&config.limits),
        cancel.clone().cancelled_owned(),
    ));
    Ok(RunningServer {
        addr,
        fleet,
        cancel,
        link_cancel,
        tracker,
        http,
        control,
        capture,
        links,
        warehouse,
        faults,
        access,
        persist,
        tasks,
        service,
        recorder: Some(recorder),
        temp_db,
    })
}

/// Refuses a database whose directory cannot be written, by creating (and removing) a
/// probe file there: SQLite would otherwise fail later with a bare "disk I/O error".
/// A directory that does not exist is left to the store to report.
fn check_writable_dir(db: &std::path::Path) -> Result<(), ServerError> {
    let dir = match db.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Ok(());
    }
    let probe = dir.join(format!(".convoy-write-probe-{}", std::process::id()));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e)
            if matches!(
                e.raw_os_error(),
                Some(libc::EROFS) | Some(libc::EACCES) | Some(libc::EPERM)
            ) =>
        {
            Err(ServerError::ReadOnlyDatabase { path: dir })
        }
        // Anything else (the probe name taken, a full disk) is the store's to report.
        Err(_) => Ok(()),
    }
}

/// A fresh database path under the system temporary directory.
fn temp_db_path() -> std::path::PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    std::env::temp_dir().join(format!(
        "convoy-{}-{}-{nanos}.db",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ))
}

/// Keeps the camera overlay's route points (trimmed waypoints of every reserved route) in step
/// with the fleet, twice a second; the capture thread reads the latest set when it draws.
async fn publish_route_points(
    fleet: Arc<Fleet>,
    points: tokio::sync::watch::Sender<Vec<Vec<crate::pose::Point>>>,
    cancel: CancellationToken,
) {
    let mut every = tokio::time::interval(Duration::from_millis(500));
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            _ = cancel.cancelled() => return,
            _ = every.tick() => {}
        }
        let routes: Vec<Vec<crate::pose::Point>> = fleet
            .routes()
            .iter()
            .map(|r| {
                r.waypoints_m
                    .iter()
                    .map(|p| crate::pose::Point::new(p[0], p[1]))
                    .collect()
            })
            .collect();
        points.send_if_modified(|current| {
            let changed = *current != routes;
            if changed {
                *current = routes;
            }
            changed
        });
    }
}
