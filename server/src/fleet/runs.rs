//! Run recordings: every formation run's signals (t since the run's first sample, and per
//! robot x, y, θ, v, ω, the command after the safety stage, e_x, e_y, e_θ, ω_l, ω_r — the
//! thesis's plots) and its summary (completion time, RMS errors, minimum
//! distance between robots, faults).
//!
//! The control tick offers one [`RunSample`] per running formation through a [`RunSink`]
//! (a bounded channel, `try_send`: a full channel drops the sample and counts it, the tick
//! never waits). The recorder thread decimates to at most [`MAX_RATE_HZ`], keeps the run in
//! memory for its summary, and appends CSV chunks to the store every [`FLUSH_PERIOD`] (so a
//! run killed mid-way keeps what was flushed). The fleet's event stream closes runs: a
//! formation's `completed` or `aborted` event ends its run, faults are noted in the runs they
//! concern (only when events were lost does the recorder ask the fleet how its formations
//! stand). Plots are drawn on request by [`render_plot`] with the same code as
//! `convoy experiment --out` ([`crate::plot`]).

use crate::fleet::model::{FormationView, RouteView};
use crate::fleet::persist::Persist;
use crate::fleet::telemetry::{Event, EventKind, FormationState};
use crate::fleet::tick::RunSample;
use crate::map::Grid;
use crate::plot::{self, PlotError};
use crate::pose::Point;
use crate::recording::{Recording, RecordingError, RobotSample};
use crate::store::{RunRecord, StoreError, now_ms};
use crate::task::TaskId;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};
use tokio::sync::broadcast;
use utoipa::ToSchema;

/// Highest sample rate kept in a recording (the default control rate).
pub const MAX_RATE_HZ: f64 = 50.0;
/// How often recorded rows are appended to the store.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);
/// Samples the channel holds before the tick starts dropping them (about 10 s at 4 × 50 Hz).
pub const SINK_CAPACITY: usize = 2048;
/// The plots every run offers (`GET /runs/{id}/plots/{name}.png`).
pub const PLOT_NAMES: [&str; 4] = ["paths", "velocities", "errors", "wheels"];

/// The tick's end of the sample channel. Cheap to clone; [`RunSink::offer`] never blocks.
#[derive(Debug, Clone)]
pub struct RunSink {
    tx: mpsc::SyncSender<RunSample>,
    dropped: Arc<AtomicU64>,
}

impl RunSink {
    /// Hands a sample to the recorder, or drops (and counts) it if the channel is full.
    pub fn offer(&self, sample: RunSample) {
        if self.tx.try_send(sample).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Samples dropped so far because the recorder fell behind.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// A sink and the receiving end of its channel, for tests that read the samples a tick
    /// offers.
    #[cfg(test)]
    pub(crate) fn channel(capacity: usize) -> (Self, mpsc::Receiver<RunSample>) {
        let (tx, rx) = mpsc::sync_channel(capacity);
        let sink = Self {
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
        };
        (sink, rx)
    }
}

/// RMS tracking errors of one robot over a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotRms {
    /// Robot id.
    pub robot_id: u32,
    /// RMS of e_x, metres.
    pub e_x: f64,
    /// RMS of e_y, metres.
    pub e_y: f64,
    /// RMS of e_θ, radians.
    pub e_theta: f64,
}

/// The states of a run ([`RunSummary::state`]).
pub const RUN_STATES: [&str; 4] = ["recording", "completed", "aborted", "interrupted"];

/// What `GET /runs` keeps: every run when empty.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RunFilter {
    /// Only runs in one of these states ([`RUN_STATES`]; none: every state).
    pub states: Vec<String>,
    /// Only runs this robot drove in.
    pub robot: Option<u32>,
    /// Only the runs of this task.
    pub task: Option<TaskId>,
}

impl RunFilter {
    /// Whether `run` passes every part of the filter.
    pub fn matches(&self, run: &RunSummary) -> bool {
        (self.states.is_empty() || self.states.contains(&run.state))
            && self.robot.is_none_or(|r| run.robots.contains(&r))
            && self.task.is_none_or(|t| run.task_id == Some(t))
    }
}

/// A run's summary (`GET /api/v1/runs/{id}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RunSummary {
    /// Run id.
    pub id: u64,
    /// The formation that drove it.
    pub formation_id: u64,
    /// The task it served, if any.
    pub task_id: Option<TaskId>,
    /// Robots, leader first.
    pub robots: Vec<u32>,
    /// `recording`, `completed`, `aborted`, or `interrupted` (the server stopped mid-run).
    pub state: String,
    /// Start, ms since the Unix epoch.
    pub started_ms: u64,
    /// End, ms since the Unix epoch.
    pub finished_ms: Option<u64>,
    /// Completion time: seconds from the first to the last recorded sample.
    pub duration_s: f64,
    /// Rows recorded.
    pub samples: usize,
    /// RMS errors per robot.
    pub rms: Vec<RobotRms>,
    /// Smallest distance between any two robots of the formation during the run, metres.
    pub min_pair_distance_m: Option<f64>,
    /// Why an aborted run ended, as its formation said: `aborted by request` for an
    /// operator's abort, `task 3 is blocked: …`, `task 3 failed: …` or `task 3 was cancelled`
    /// for the task runner's; `None` otherwise (and for runs recorded before it was kept).
    #[serde(default)]
    pub reason: Option<String>,
    /// Faults reported for the formation or its robots during the run.
    pub faults: Vec<String>,
    /// Samples lost because the recorder fell behind (the control loop never waits).
    pub dropped_samples: u64,
    /// Collision-guard trips and safety-filter interventions of the formation.
    #[serde(default)]
    pub safety: crate::fleet::guard::SafetyCounters,
    /// The route driven, metres (for the `paths` plot).
    pub route_m: Vec<[f64; 2]>,
    /// The name of the map the run was driven on (the `paths` plot draws that map, kept with
    /// the run; `None` for runs recorded before maps were kept).
    #[serde(default)]
    pub map: Option<String>,
    /// Plot names: `GET /api/v1/runs/{id}/plots/{name}.png`.
    pub plots: Vec<String>,
}

impl RunSummary {
    /// The summary stored in a run record (`None` if it does not decode).
    pub fn from_record(record: &RunRecord) -> Option<Self> {
        serde_json::from_value(record.summary.clone()).ok()
    }

    fn record(&self) -> RunRecord {
        RunRecord {
            id: self.id,
            formation_id: Some(self.formation_id),
            task_id: self.task_id,
            started_ms: self.started_ms,
            finished_ms: self.finished_ms,
            summary: serde_json::to_value(self).unwrap_or_default(),
        }
    }
}

/// Formation → task, filled by the task runner so runs name their task.
#[derive(Debug, Clone, Default)]
pub struct RunRegistry(Arc<Mutex<BTreeMap<u64, TaskId>>>);

impl RunRegistry {
    /// Notes that `formation` works for `task`.
    pub fn register(&self, formation: u64, task: TaskId) {
        self.0
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(formation, task);
    }

    fn task_of(&self, formation: u64) -> Option<TaskId> {
        self.0
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(&formation)
            .copied()
    }
}

struct ActiveRun {
    summary: RunSummary,
    /// Rows on the run's own time: seconds since its first sample.
    recording: Recording,
    flushed: usize,
    /// The server time of the run's first sample, seconds.
    t_start: Option<f64>,
    /// The server time of the last sample kept, seconds.
    last_t: f64,
    sum_sq: Vec<[f64; 3]>,
}

impl ActiveRun {
    fn push(&mut self, sample: &RunSample) -> Result<(), RecordingError> {
        let row: Vec<RobotSample> = sample.robots.iter().map(|(_, s)| *s).collect();
        let t_start = *self.t_start.get_or_insert(sample.t_s);
        self.recording.push(sample.t_s - t_start, &row)?;
        self.last_t = sample.t_s;
        for (acc, s) in self.sum_sq.iter_mut().zip(&row) {
            acc[0] += s.e_x * s.e_x;
            acc[1] += s.e_y * s.e_y;
            acc[2] += s.e_theta * s.e_theta;
        }
        for i in 0..row.len() {
            for j in i + 1..row.len() {
                let d = Point::new(row[i].x, row[i].y).distance(Point::new(row[j].x, row[j].y));
                let m = self.summary.min_pair_distance_m.get_or_insert(d);
                *m = m.min(d);
            }
        }
        let n = self.recording.len();
        self.summary.samples = n;
        self.summary.duration_s = sample.t_s - t_start;
        self.summary.rms = self
            .summary
            .robots
            .iter()
            .zip(&self.sum_sq)
            .map(|(id, acc)| RobotRms {
                robot_id: *id,
                e_x: (acc[0] / n as f64).sqrt(),
                e_y: (acc[1] / n as f64).sqrt(),
                e_theta: (acc[2] / n as f64).sqrt(),
            })
            .collect();
        Ok(())
    }

    /// The rows not yet flushed, as CSV (with the header only in the first chunk).
    fn pending_csv(&mut self) -> Option<String> {
        if self.flushed >= self.recording.len() {
            return None;
        }
        let mut buf = Vec::new();
        self.recording
            .write_csv_from(self.flushed, self.flushed == 0, &mut buf)
            .ok()?;
        let text = String::from_utf8(buf).ok()?;
        self.flushed = self.recording.len();
        Some(text)
    }
}

/// What the recorder reads from the fleet it records, and where it installs its sample sink.
/// The fleet runtime implements it (in `app`), so the recorder does not depend on the runtime
/// whose ticks feed it.
pub trait RunSource: Send + Sync + 'static {
    /// Installs the sink each control tick offers its run samples to.
    fn set_run_sink(&self, sink: RunSink);
    /// The fleet's discrete events (faults are noted in the runs they concern).
    fn subscribe_events(&self) -> broadcast::Receiver<Event>;
    /// The map in use.
    fn grid(&self) -> Grid;
    /// A formation, if it exists.
    fn formation(&self, id: u64) -> Option<FormationView>;
    /// A reserved route, if it exists.
    fn route(&self, id: u64) -> Option<RouteView>;
}

/// The running recorder thread; [`Recorder::stop`] flushes every open run and ends it.
pub struct Recorder {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Recorder {
    /// Starts the recorder and installs its sink in `fleet`. New run ids start at `next_id`.
    pub fn spawn(
        fleet: Arc<dyn RunSource>,
        persist: Persist,
        registry: RunRegistry,
        next_id: u64,
    ) -> std::io::Result<Self> {
        let (tx, rx) = mpsc::sync_channel(SINK_CAPACITY);
        let sink = RunSink {
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
        };
        fleet.set_run_sink(sink.clone());
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("convoy-runs".into())
            .spawn(move || {
                let mut worker = Worker {
                    fleet,
                    persist,
                    registry,
                    sink,
                    next_id,
                    active: BTreeMap::new(),
                    last_flush: Instant::now(),
                };
                worker.run(&rx, &flag);
            })?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }

    /// Flushes and closes the open runs (as `interrupted`) and waits for the thread.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

struct Worker {
    fleet: Arc<dyn RunSource>,
    persist: Persist,
    registry: RunRegistry,
    sink: RunSink,
    next_id: u64,
    active: BTreeMap<u64, ActiveRun>,
    last_flush: Instant,
}

impl Worker {
    fn run(&mut self, rx: &mpsc::Receiver<RunSample>, stop: &AtomicBool) {
        let mut events = self.fleet.subscribe_events();
        while !stop.load(Ordering::Relaxed) {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(sample) => self.take(sample),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            while let Ok(sample) = rx.try_recv() {
                self.take(sample);
            }
            loop {
                match events.try_recv() {
                    Ok(event) => self.on_event(&event.event, rx),
                    // Events were lost: ask the fleet how each open run's formation stands.
                    Err(broadcast::error::TryRecvError::Lagged(_)) => self.reconcile(),
                    Err(_) => break,
                }
            }
            if self.last_flush.elapsed() >= FLUSH_PERIOD {
                self.flush_all();
            }
        }
        let ids: Vec<u64> = self.active.keys().copied().collect();
        for id in ids {
            self.finish(id, "interrupted");
        }
    }

    fn take(&mut self, sample: RunSample) {
        let fid = sample.formation_id;
        if !self.active.contains_key(&fid) {
            self.open(&sample);
        }
        let complete = sample.complete;
        if let Some(run) = self.active.get_mut(&fid) {
            let due = sample.t_s - run.last_t >= 1.0 / MAX_RATE_HZ - 1e-3;
            if (due || complete) && sample.robots.len() == run.recording.robots() {
                // A non-increasing time (clock oddity) only loses that row.
                let _ = run.push(&sample);
            }
        }
        if complete {
            self.finish(fid, "completed");
        }
    }

    fn open(&mut self, sample: &RunSample) {
        let id = self.next_id;
        self.next_id += 1;
        let robots: Vec<u32> = sample.robots.iter().map(|(r, _)| *r).collect();
        let grid = self.fleet.grid();
        let route_m = self
            .fleet
            .formation(sample.formation_id)
            .and_then(|f| self.fleet.route(f.route_id).map(|r| (f, r)))
            .map(|(f, r)| {
                let mut w = r.waypoints_m;
                if f.direction == crate::fleet::model::Direction::Reverse {
                    w.reverse();
                }
                w
            })
            .unwrap_or_default();
        let summary = RunSummary {
            id,
            formation_id: sample.formation_id,
            task_id: self.registry.task_of(sample.formation_id),
            robots: robots.clone(),
            state: "recording".into(),
            started_ms: now_ms(),
            finished_ms: None,
            duration_s: 0.0,
            samples: 0,
            rms: Vec::new(),
            min_pair_distance_m: None,
            reason: None,
            faults: Vec::new(),
            dropped_samples: 0,
            safety: Default::default(),
            route_m,
            // No map can replace this one while the formation drives (`PUT /map` is refused
            // then), so the map in use now is the run's.
            map: Some(grid.name().to_string()),
            plots: PLOT_NAMES.iter().map(|s| s.to_string()).collect(),
        };
        let record = summary.record();
        let map = crate::fleet::persist::map_record(&grid);
        // A failed write is retried at the next flush (put_run is idempotent); the map then
        // is missing and the plot falls back to the map in use.
        let _ = self.persist.call_blocking(move |s| {
            s.write(|w| {
                w.put_run(&record)?;
                w.put_run_map(record.id, &map)
            })
        });
        let labels = robots.iter().map(|r| format!("r{r}")).collect();
        self.active.insert(
            sample.formation_id,
            ActiveRun {
                sum_sq: vec![[0.0; 3]; robots.len()],
                summary,
                recording: Recording::new(labels),
                flushed: 0,
                t_start: None,
                last_t: f64::NEG_INFINITY,
            },
        );
    }

    fn fault(&mut self, event: &EventKind) {
        if let EventKind::Fault {
            message,
            robot_id,
            formation_id,
            ..
        } = event
        {
            for run in self.active.values_mut() {
                let mine = *formation_id == Some(run.summary.formation_id)
                    || robot_id.is_some_and(|r| run.summary.robots.contains(&r));
                if mine {
                    run.summary.faults.push(message.clone());
                }
            }
        }
    }

    /// A fleet event: a fault is noted in the runs it concerns; a formation that completed
    /// or aborted closes its run, once the samples its last tick offered (sent before the
    /// event) are taken.
    fn on_event(&mut self, event: &EventKind, rx: &mpsc::Receiver<RunSample>) {
        let (fid, state, reason) = match event {
            EventKind::Completed { formation_id, .. } => (*formation_id, "completed", None),
            EventKind::Aborted {
                formation_id,
                reason,
            } => (*formation_id, "aborted", Some(reason.clone())),
            _ => {
                self.fault(event);
                return;
            }
        };
        while let Ok(sample) = rx.try_recv() {
            self.take(sample);
        }
        if let Some(run) = self.active.get_mut(&fid) {
            run.summary.reason = reason;
            self.finish(fid, state);
        }
    }

    /// Closes the runs whose formation has ended or is gone, read from the fleet (after
    /// events were lost).
    fn reconcile(&mut self) {
        let open: Vec<u64> = self.active.keys().copied().collect();
        for fid in open {
            let formation = self.fleet.formation(fid);
            match formation.as_ref().map(|f| f.state) {
                Some(FormationState::Completed) => self.finish(fid, "completed"),
                Some(FormationState::Aborted) | None => {
                    if let Some(run) = self.active.get_mut(&fid) {
                        run.summary.reason = formation.and_then(|f| f.reason);
                    }
                    self.finish(fid, "aborted");
                }
                Some(_) => {}
            }
        }
    }

    fn flush(&mut self, fid: u64) {
        let dropped = self.sink.dropped();
        let safety = self.fleet.formation(fid).map(|f| f.safety);
        let Some(run) = self.active.get_mut(&fid) else {
            return;
        };
        if let Some(safety) = safety {
            run.summary.safety = safety;
        }
        run.summary.dropped_samples = dropped;
        let record = run.summary.record();
        let chunk = run.pending_csv();
        let id = run.summary.id;
        let result = self.persist.call_blocking(move |s| {
            s.write(|w| {
                w.put_run(&record)?;
                if let Some(chunk) = chunk {
                    w.append_recording(id, &chunk)?;
                }
                Ok::<(), StoreError>(())
            })
        });
        if result.is_err() {
            tracing::warn!(run = id, "run recording could not be stored");
        }
    }

    fn flush_all(&mut self) {
        let ids: Vec<u64> = self.active.keys().copied().collect();
        for id in ids {
            self.flush(id);
        }
        self.last_flush = Instant::now();
    }

    fn finish(&mut self, fid: u64, state: &str) {
        if let Some(run) = self.active.get_mut(&fid) {
            run.summary.state = state.to_string();
            run.summary.finished_ms = Some(now_ms());
        }
        self.flush(fid);
        self.active.remove(&fid);
    }
}

/// Errors serving a run's CSV or plots.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// No plot of that name.
    #[error("no plot named {name:?}; this run has: {}", PLOT_NAMES.join(", "))]
    UnknownPlot {
        /// The name asked for.
        name: String,
    },
    /// The recording has no rows yet.
    #[error("the run has no recorded samples yet")]
    Empty,
    /// The stored CSV does not parse.
    #[error("stored recording line {line}: {message}")]
    BadCsv {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Drawing failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The temporary PNG file could not be written or read.
    #[error("plot file: {0}")]
    Io(#[from] std::io::Error),
}

/// Parses a recording's CSV (as [`Recording::write_csv`] writes it) back into a table.
pub fn parse_csv(text: &str) -> Result<Recording, RunError> {
    let recording = Recording::read_csv(text).map_err(|e| match e {
        RecordingError::NoHeader => RunError::Empty,
        RecordingError::BadCsv { line, message } => RunError::BadCsv { line, message },
        other => RunError::BadCsv {
            line: 0,
            message: other.to_string(),
        },
    })?;
    if recording.is_empty() {
        return Err(RunError::Empty);
    }
    Ok(recording)
}

static PLOT_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Draws plot `name` of a run (one of [`PLOT_NAMES`]) as PNG bytes, with the plotting code of
/// `convoy experiment --out`. Blocking (CPU work): call it off the async workers.
pub fn render_plot(
    name: &str,
    summary: &RunSummary,
    csv: &str,
    grid: &Grid,
) -> Result<Vec<u8>, RunError> {
    if !PLOT_NAMES.contains(&name) {
        return Err(RunError::UnknownPlot {
            name: name.to_string(),
        });
    }
    let recording = parse_csv(csv)?;
    let file = std::env::temp_dir().join(format!(
        "convoy-plot-{}-{}.png",
        std::process::id(),
        PLOT_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let title = format!("Run {}", summary.id);
    let drawn = if name == "paths" {
        let route: Vec<Point> = summary
            .route_m
            .iter()
            .map(|p| Point::new(p[0], p[1]))
            .collect();
        plot::plot_paths(&recording, grid, &[route], &title, &file)
    } else {
        let panels = plot::thesis_panels();
        match panels.iter().find(|(stem, _, _)| *stem == name) {
            Some((_, panel_title, signals)) => plot::plot_signals(
                &recording,
                signals,
                &format!("{title} - {panel_title}"),
                &file,
            ),
            None => {
                return Err(RunError::UnknownPlot {
                    name: name.to_string(),
                });
            }
        }
    };
    let bytes = drawn
        .map_err(RunError::from)
        .and_then(|()| Ok(std::fs::read(&file)?));
    let _ = std::fs::remove_file(&file);
    bytes
}

/// Marks runs the store holds as still `recording` (the server died mid-run) as
/// `interrupted`; returns the next free run id.
pub async fn recover_runs(
    persist: &Persist,
    runs: &[RunRecord],
) -> Result<u64, crate::fleet::persist::PersistError> {
    let next = runs.iter().map(|r| r.id + 1).max().unwrap_or(1);
    let stale: Vec<RunRecord> = runs
        .iter()
        .filter_map(|r| {
            let mut s = RunSummary::from_record(r)?;
            (s.state == "recording").then(|| {
                s.state = "interrupted".into();
                s.record()
            })
        })
        .collect();
    if !stale.is_empty() {
        persist
            .call(move |s| {
                s.write(|w| {
                    for r in &stale {
                        w.put_run(r)?;
                    }
                    Ok(())
                })
            })
            .await?;
    }
    Ok(next)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, x: f64, e_x: f64) -> RunSample {
        let s = |x: f64, e_x: f64| RobotSample {
            x,
            y: 1.0,
            e_x,
            ..RobotSample::default()
        };
        RunSample {
            formation_id: 3,
            t_s: t,
            robots: vec![(1, s(x, e_x)), (2, s(x - 0.25, -e_x))],
            complete: false,
        }
    }

    fn run() -> ActiveRun {
        ActiveRun {
            summary: RunSummary {
                id: 1,
                formation_id: 3,
                task_id: None,
                robots: vec![1, 2],
                state: "recording".into(),
                started_ms: 0,
                finished_ms: None,
                duration_s: 0.0,
                samples: 0,
                rms: Vec::new(),
                min_pair_distance_m: None,
                reason: None,
                faults: Vec::new(),
                dropped_samples: 0,
                safety: Default::default(),
                route_m: Vec::new(),
                map: None,
                plots: Vec::new(),
            },
            recording: Recording::new(vec!["r1".into(), "r2".into()]),
            flushed: 0,
            t_start: None,
            last_t: f64::NEG_INFINITY,
            sum_sq: vec![[0.0; 3]; 2],
        }
    }

    #[test]
    fn summary_has_rms_errors_min_pair_distance_and_duration() {
        let mut r = run();
        r.push(&sample(10.0, 1.0, 0.3)).expect("row");
        r.push(&sample(10.5, 1.1, 0.4)).expect("row");
        let s = &r.summary;
        assert_eq!(s.samples, 2);
        assert!((s.duration_s - 0.5).abs() < 1e-12);
        // RMS of 0.3 and 0.4 = sqrt((0.09 + 0.16) / 2).
        assert!((s.rms[0].e_x - (0.125f64).sqrt()).abs() < 1e-12);
        assert!((s.rms[1].e_x - (0.125f64).sqrt()).abs() < 1e-12);
        assert!((s.min_pair_distance_m.expect("pair") - 0.25).abs() < 1e-9);
    }

    #[test]
    fn csv_chunks_concatenate_to_one_table_that_parses_back() {
        let mut r = run();
        r.push(&sample(1.0, 1.0, 0.1)).expect("row");
        let first = r.pending_csv().expect("first chunk");
        assert!(first.starts_with("t [s],r1_x [m],"), "{first}");
        assert!(r.pending_csv().is_none(), "nothing new");
        r.push(&sample(1.02, 1.5, 0.2)).expect("row");
        r.push(&sample(1.04, 2.0, 0.3)).expect("row");
        let second = r.pending_csv().expect("second chunk");
        assert!(!second.starts_with('t'), "header only once");
        let table = parse_csv(&(first + &second)).expect("parses");
        assert_eq!(table.len(), 3);
        assert_eq!(table.times(), [0.0, 0.02, 0.04], "on the run's own time");
        assert_eq!(table.labels(), ["r1", "r2"]);
        assert_eq!(table.row(2).expect("row")[0].x, 2.0);
        assert_eq!(table.row(2).expect("row")[1].e_x, -0.3);
    }

    #[test]
    fn bad_csv_and_unknown_plots_are_refused() {
        assert!(matches!(parse_csv(""), Err(RunError::Empty)));
        assert!(matches!(
            parse_csv("t,a,b\n1,2,3\n"),
            Err(RunError::BadCsv { line: 1, .. })
        ));
        let grid = crate::fleet::maps::embedded_map("env1.map").expect("env1");
        let summary = run().summary;
        let err = render_plot("speed", &summary, "t\n", &grid).expect_err("unknown");
        assert!(err.to_string().contains("velocities"), "{err}");
    }
}
