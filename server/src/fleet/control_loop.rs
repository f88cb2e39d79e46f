//! The control loop: a tokio interval at the control rate (default 50 Hz, missed ticks
//! skipped, never bursted) on a dedicated thread with its own current-thread runtime, at
//! real-time priority when the OS allows ([`crate::realtime`]). The serial link tasks
//! run on the same runtime ([`ControlLoop::handle`]), so a tick's commands are written right
//! after the tick, without waiting for a busy shared runtime. Each tick reads the latest
//! poses (never waits), runs [`Fleet::tick`] and hands the wheel commands to the links
//! (never waits either).

use crate::fleet::ports::PoseFeed;
use crate::fleet::runtime::Fleet;
use crate::realtime;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::oneshot;
use tokio::time::MissedTickBehavior;
use tokio_util::sync::CancellationToken;

/// Errors starting the control loop.
#[derive(Debug, thiserror::Error)]
pub enum ControlLoopError {
    /// The thread or its runtime could not be created.
    #[error("cannot start the control loop thread: {0}")]
    Spawn(std::io::Error),
}

type Start = (Arc<Fleet>, Box<dyn PoseFeed>);

/// The control thread: created first (so link tasks can be spawned on its runtime), then
/// started with the fleet. [`ControlLoop::stop`] stops it.
pub struct ControlLoop {
    cancel: CancellationToken,
    handle: tokio::runtime::Handle,
    start: Option<oneshot::Sender<Start>>,
    realtime: bool,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ControlLoop {
    /// Creates the control thread and its runtime (timers and I/O); the loop waits for
    /// [`ControlLoop::start`].
    pub fn new() -> Result<Self, ControlLoopError> {
        let cancel = CancellationToken::new();
        let token = cancel.clone();
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(ControlLoopError::Spawn)?;
        let handle = runtime.handle().clone();
        let (start, started) = oneshot::channel::<Start>();
        let (thread, realtime) = realtime::spawn(
            "convoy-control",
            Some(realtime::CONTROL_PRIORITY),
            move || {
                runtime.block_on(async move {
                    tokio::select! {
                        _ = token.cancelled() => {}
                        s = started => if let Ok((fleet, poses)) = s {
                            run(fleet, poses, token).await;
                        }
                    }
                });
            },
        )
        .map_err(ControlLoopError::Spawn)?;
        Ok(Self {
            cancel,
            handle,
            start: Some(start),
            realtime,
            thread: Some(thread),
        })
    }

    /// The control runtime: spawn the serial link tasks here (`handle.enter()`).
    pub fn handle(&self) -> &tokio::runtime::Handle {
        &self.handle
    }

    /// Whether the control thread got real-time priority.
    pub fn is_realtime(&self) -> bool {
        self.realtime
    }

    /// Starts ticking `fleet` with poses from `poses`.
    pub fn start(&mut self, fleet: Arc<Fleet>, poses: Box<dyn PoseFeed>) {
        if let Some(s) = self.start.take() {
            // The thread only ends after cancellation, which has not happened yet.
            let _ = s.send((fleet, poses));
        }
    }

    /// Stops the loop after commanding zero to every robot, and waits for the thread.
    pub fn stop(mut self) {
        self.cancel.cancel();
        if let Some(t) = self.thread.take() {
            // A panicked control thread has nothing left to clean up.
            let _ = t.join();
        }
    }
}

/// The loop body: runs until `cancel`, then commands zero to every robot.
pub async fn run(fleet: Arc<Fleet>, mut poses: Box<dyn PoseFeed>, cancel: CancellationToken) {
    let period = Duration::from_secs_f64(fleet.config().control_period_s());
    let mut interval = tokio::time::interval(period);
    interval.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut last: Option<Instant> = None;
    loop {
        tokio::select! {
            biased;
            _ = cancel.cancelled() => break,
            _ = interval.tick() => {}
        }
        let now = Instant::now();
        fleet.record_tick(last.map(|l| now - l), last);
        let frame = poses.latest();
        let commands = fleet.tick(now, frame.as_ref(), period.as_secs_f64());
        fleet.send_commands(&commands, now);
        last = Some(now);
    }
    fleet.stop_all();
    // Let the link tasks (on this runtime) write the zero commands before the thread ends.
    tokio::time::sleep(2 * period).await;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::fleet::maps::embedded_map;
    use crate::fleet::ports::ObservedPoses;
    use std::collections::BTreeMap;
    use std::sync::Mutex;

    /// A pose feed that records when each tick reads it and stalls the tick once.
    struct StallingFeed {
        calls: Arc<Mutex<Vec<Instant>>>,
        stall_on: usize,
        stall: Duration,
    }

    impl PoseFeed for StallingFeed {
        fn latest(&mut self) -> Option<ObservedPoses> {
            let mut calls = self.calls.lock().unwrap();
            calls.push(Instant::now());
            if calls.len() == self.stall_on {
                drop(calls);
                // Blocks the control thread's runtime, as a slow tick would.
                std::thread::sleep(self.stall);
            }
            None
        }
    }

    #[tokio::test(flavor = "current_thread")]
    async fn missed_ticks_are_skipped_not_bursted() {
        let config = Arc::new(Config::default());
        let period = Duration::from_secs_f64(config.control_period_s());
        assert_eq!(period, Duration::from_millis(20));
        let fleet = Fleet::new(
            config,
            embedded_map("env1.map").unwrap(),
            BTreeMap::new(),
            Vec::new(),
        );
        let calls = Arc::new(Mutex::new(Vec::new()));
        let stall_on = 10;
        let stall = Duration::from_millis(200);
        let feed = StallingFeed {
            calls: calls.clone(),
            stall_on,
            stall,
        };
        let cancel = CancellationToken::new();
        let stopper = {
            let cancel = cancel.clone();
            tokio::spawn(async move {
                tokio::time::sleep(Duration::from_millis(1200)).await;
                cancel.cancel();
            })
        };
        run(fleet, Box::new(feed), cancel).await;
        stopper.await.unwrap();

        let calls = calls.lock().unwrap().clone();
        assert!(calls.len() > stall_on + 10, "{} ticks", calls.len());
        let periods: Vec<Duration> = calls.windows(2).map(|w| w[1] - w[0]).collect();
        // The stalled tick's period covers the stall.
        assert!(periods[stall_on - 1] >= stall, "{periods:?}");
        // After the stall: the overdue tick fires once at once, then the schedule resumes.
        // A burst would fire the ~9 missed ticks back to back (periods near 0).
        let after = &periods[stall_on..];
        let short = after
            .iter()
            .filter(|p| **p < Duration::from_millis(15))
            .count();
        assert!(
            short <= 2,
            "{short} short periods after the stall: {after:?}"
        );
        let very_short = after
            .iter()
            .filter(|p| **p < Duration::from_millis(5))
            .count();
        assert!(very_short <= 1, "catch-up burst after the stall: {after:?}");
        // Tick count: elapsed / 20 ms minus the ~9 skipped ticks, not elapsed / 20 caught up.
        let elapsed = calls[calls.len() - 1] - calls[0];
        let scheduled = elapsed.as_secs_f64() / period.as_secs_f64();
        let skipped = stall.as_secs_f64() / period.as_secs_f64() - 1.0;
        let ticks = (calls.len() - 1) as f64;
        assert!(
            ticks <= scheduled - skipped / 2.0,
            "{ticks} ticks in {elapsed:?}: missed ticks were caught up"
        );
        assert!(
            ticks >= 0.6 * (scheduled - skipped),
            "{ticks} ticks in {elapsed:?}: the loop fell far behind"
        );
    }
}
