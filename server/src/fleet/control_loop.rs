//! The control loop: a tokio interval at the control rate (default 50 Hz, missed ticks
//! skipped, never bursted) on a dedicated thread, so no HTTP or WebSocket work can delay a
//! tick. Each tick reads the latest poses (never waits), runs [`Fleet::tick`] and hands the
//! wheel commands to the links (never waits either).

use crate::fleet::ports::PoseFeed;
use crate::fleet::runtime::Fleet;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::time::MissedTickBehavior;
use tokio_util::sync::CancellationToken;

/// Errors starting the control loop.
#[derive(Debug, thiserror::Error)]
pub enum ControlLoopError {
    /// The thread or its runtime could not be created.
    #[error("cannot start the control loop thread: {0}")]
    Spawn(#[from] std::io::Error),
}

/// The running control loop; dropping it does not stop it, [`ControlLoop::stop`] does.
pub struct ControlLoop {
    cancel: CancellationToken,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ControlLoop {
    /// Starts the loop on its own thread (a current-thread tokio runtime with timers).
    pub fn spawn(fleet: Arc<Fleet>, poses: Box<dyn PoseFeed>) -> Result<Self, ControlLoopError> {
        let cancel = CancellationToken::new();
        let token = cancel.clone();
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()?;
        let thread = std::thread::Builder::new()
            .name("convoy-control".into())
            .spawn(move || runtime.block_on(run(fleet, poses, token)))?;
        Ok(Self {
            cancel,
            thread: Some(thread),
        })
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
}
