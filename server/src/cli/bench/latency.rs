//! `convoy bench latency`: the embedded simulated warehouse (4 robots, camera at 30 fps) with
//! a 4-robot formation driving and N WebSocket clients connected, measuring
//! - detect: frame capture → poses published by the capture thread,
//! - tick → write: control tick start → last serial byte of that tick's commands written,
//! - pose age at use: age of each pose the controller used,
//! - tick period: measured time between control ticks.

use convoy::config::Config;
use convoy::fleet::metrics::Samples;
use convoy::fleet::model::{FormationRequest, MemberRequest, RouteRequest, Topology};
use convoy::map::Cell;
use convoy::server::{self, ServerError};
use futures_util::StreamExt;
use serde::Serialize;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Settings of the latency benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct LatencyOptions {
    /// WebSocket clients connected to `/api/v1/telemetry` (default 50).
    pub clients: usize,
    /// Warm-up before measuring (default 2 s).
    pub warmup: Duration,
    /// Measurement window (default 20 s; the route takes about 40 s).
    pub duration: Duration,
}

impl Default for LatencyOptions {
    fn default() -> Self {
        Self {
            clients: 50,
            warmup: Duration::from_secs(2),
            duration: Duration::from_secs(20),
        }
    }
}

/// Errors running the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum LatencyError {
    /// The server did not start.
    #[error(transparent)]
    Server(#[from] ServerError),
    /// A fleet command was refused.
    #[error("fleet: {0}")]
    Fleet(#[from] convoy::fleet::FleetError),
    /// A WebSocket client could not connect.
    #[error("websocket client: {0}")]
    WebSocket(String),
    /// The robots were not all seen and online in time.
    #[error("robots not ready: {0}")]
    NotReady(String),
    /// Nothing was measured (no samples).
    #[error("no samples for {0}")]
    NoSamples(&'static str),
}

/// The measured percentiles (milliseconds); the JSON `convoy bench latency --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LatencyReport {
    /// Frame capture → poses published, p99.
    pub detect_p99_ms: f64,
    /// Control tick start → last serial byte written, p99.
    pub tick_to_write_p99_ms: f64,
    /// Pose age when the controller used it, p99.
    pub pose_age_at_use_p99_ms: f64,
    /// Measured control tick period, p99.
    pub tick_period_p99_ms: f64,
}

/// Everything measured, with medians and sample counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LatencyDetails {
    /// The p99 figures.
    pub report: LatencyReport,
    /// Medians in the same order.
    pub detect_p50_ms: f64,
    /// Median tick → write.
    pub tick_to_write_p50_ms: f64,
    /// Median pose age at use.
    pub pose_age_at_use_p50_ms: f64,
    /// Median tick period.
    pub tick_period_p50_ms: f64,
    /// Maximum tick period.
    pub tick_period_max_ms: f64,
    /// Nominal tick period.
    pub tick_period_nominal_ms: f64,
    /// Nominal frame period.
    pub frame_period_ms: f64,
    /// Detection time alone (the detector's own measure), p99.
    pub detect_only_p99_ms: f64,
    /// Capture → published, p99, over the frames searched only in tracking windows.
    pub detect_windowed_p99_ms: f64,
    /// Capture → published, p99, over the frames that ran a full-frame search.
    pub detect_full_search_p99_ms: Option<f64>,
    /// Fraction of the measured frames that ran a full-frame search.
    pub full_search_fraction: f64,
    /// Control ticks measured.
    pub ticks: usize,
    /// Frames measured.
    pub frames: usize,
    /// WebSocket messages received by all clients during the window.
    pub ws_messages: u64,
    /// WebSocket clients.
    pub clients: usize,
}

/// Per-frame detection samples, split by search kind.
struct DetectSamples {
    /// Capture → published, every frame.
    all: Samples,
    /// The detector's own time, every frame.
    detector: Samples,
    /// Capture → published, frames searched in windows only.
    windowed: Samples,
    /// Capture → published, frames with a full-frame search.
    full: Samples,
}

impl Default for DetectSamples {
    fn default() -> Self {
        Self {
            all: Samples::new(100_000),
            detector: Samples::new(100_000),
            windowed: Samples::new(100_000),
            full: Samples::new(100_000),
        }
    }
}

impl DetectSamples {
    fn push(&mut self, latency_ms: f64, detector_ms: f64, full_search: bool) {
        self.all.push(latency_ms);
        self.detector.push(detector_ms);
        if full_search {
            self.full.push(latency_ms);
        } else {
            self.windowed.push(latency_ms);
        }
    }
}

fn p(samples: &Samples, q: f64, what: &'static str) -> Result<f64, LatencyError> {
    samples.quantile(q).ok_or(LatencyError::NoSamples(what))
}

/// Runs the benchmark (inside a multi-threaded tokio runtime).
pub async fn run(options: &LatencyOptions) -> Result<LatencyDetails, LatencyError> {
    let config = Config {
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        ..Config::default()
    };
    let nominal_ms = 1000.0 / config.control.rate_hz;
    let frame_ms = 1000.0 / config.camera.fps;
    let running = server::start(config).await?;
    let fleet = running.fleet().clone();

    // Wait until every robot is seen and online.
    let ready_by = Instant::now() + Duration::from_secs(15);
    loop {
        let robots = fleet.robots();
        if robots.iter().all(|r| {
            r.link == convoy::fleet::telemetry::LinkStateView::Online
                && r.pose_age_ms.is_some_and(|a| a < 200.0)
        }) {
            break;
        }
        if Instant::now() > ready_by {
            let r = format!("{robots:?}");
            running.shutdown().await;
            return Err(LatencyError::NotReady(r));
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // WebSocket clients that read everything (like dashboards).
    let url = format!("ws://{}/api/v1/telemetry", running.addr);
    let messages = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut clients = Vec::with_capacity(options.clients);
    for _ in 0..options.clients {
        let (ws, _) = tokio_tungstenite::connect_async(url.as_str())
            .await
            .map_err(|e| LatencyError::WebSocket(e.to_string()))?;
        let counter = messages.clone();
        clients.push(tokio::spawn(async move {
            let (_tx, mut rx) = ws.split();
            while let Some(Ok(_)) = rx.next().await {
                counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        }));
    }

    // Drive: a four-robot formation along environment 1's corridor.
    let route = fleet.create_route(&RouteRequest::between(Cell::new(0, 3), Cell::new(10, 5)))?;
    let formation = fleet.create_formation(&FormationRequest {
        route_id: route.id,
        members: (1..=4u32)
            .map(|i| MemberRequest {
                robot_id: i,
                offset_m: -0.25 * (i - 1) as f64,
                gains: None,
            })
            .collect(),
        topology: Some(Topology::Unidirectional),
        links: None,
        coupling: None,
        tolerances: None,
        direction: None,
    })?;
    fleet.start_formation(formation.id)?;

    // Detect latency: capture instant → the capture thread publishing the frame's poses
    // (stamped on that thread, so this observer task's own wake-up delay is not counted).
    let detect = Arc::new(Mutex::new(DetectSamples::default()));
    let mut poses = running.capture().poses.clone();
    let detect_task = {
        let detect = detect.clone();
        tokio::spawn(async move {
            while poses.changed().await.is_ok() {
                let f = poses.borrow_and_update();
                let latency_ms = f
                    .published_at
                    .saturating_duration_since(f.captured_at)
                    .as_secs_f64()
                    * 1e3;
                let mut d = detect.lock().unwrap_or_else(|p| p.into_inner());
                d.push(latency_ms, f.detect_ms, f.full_search);
            }
        })
    };

    tokio::time::sleep(options.warmup).await;
    fleet.clear_metrics();
    {
        let mut d = detect.lock().unwrap_or_else(|p| p.into_inner());
        *d = DetectSamples::default();
    }
    let before = messages.load(std::sync::atomic::Ordering::Relaxed);
    tokio::time::sleep(options.duration).await;
    let ws_messages = messages.load(std::sync::atomic::Ordering::Relaxed) - before;
    let metrics = fleet.metrics();
    let d = {
        let mut d = detect.lock().unwrap_or_else(|p| p.into_inner());
        std::mem::take(&mut *d)
    };
    detect_task.abort();
    running.shutdown().await;
    for c in clients {
        c.abort();
    }

    Ok(LatencyDetails {
        report: LatencyReport {
            detect_p99_ms: p(&d.all, 0.99, "detect")?,
            tick_to_write_p99_ms: p(&metrics.tick_to_write_ms, 0.99, "tick to write")?,
            pose_age_at_use_p99_ms: p(&metrics.pose_age_at_use_ms, 0.99, "pose age")?,
            tick_period_p99_ms: p(&metrics.tick_period_ms, 0.99, "tick period")?,
        },
        detect_p50_ms: p(&d.all, 0.5, "detect")?,
        tick_to_write_p50_ms: p(&metrics.tick_to_write_ms, 0.5, "tick to write")?,
        pose_age_at_use_p50_ms: p(&metrics.pose_age_at_use_ms, 0.5, "pose age")?,
        tick_period_p50_ms: p(&metrics.tick_period_ms, 0.5, "tick period")?,
        tick_period_max_ms: p(&metrics.tick_period_ms, 1.0, "tick period")?,
        tick_period_nominal_ms: nominal_ms,
        frame_period_ms: frame_ms,
        detect_only_p99_ms: p(&d.detector, 0.99, "detect")?,
        detect_windowed_p99_ms: p(&d.windowed, 0.99, "windowed detect")?,
        detect_full_search_p99_ms: d.full.quantile(0.99),
        full_search_fraction: d.full.len() as f64 / d.all.len().max(1) as f64,
        ticks: metrics.tick_period_ms.len(),
        frames: d.all.len(),
        ws_messages,
        clients: options.clients,
    })
}
