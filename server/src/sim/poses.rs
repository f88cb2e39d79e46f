//! Where the embedded simulator's robots stand, kept in the store: a restarted server's
//! simulated warehouse puts every robot back where it stood (after a clean shutdown or a
//! `kill -9`), not at its configured start pose. On hardware the camera gives the poses anyway.
//!
//! [`keep`] saves the world's true poses every [`SAVE_PERIOD`] when they changed, and once
//! more when the server shuts down; [`restored`] reads them back before the warehouse starts.

use crate::config::RobotConfig;
use crate::fleet::persist::{Persist, PersistError};
use crate::pose::Pose;
use crate::sim::warehouse::SharedWorld;
use crate::store::now_ms;
use std::time::Duration;
use tokio_util::sync::CancellationToken;

/// How often the poses are saved while they change.
pub const SAVE_PERIOD: Duration = Duration::from_millis(500);

/// `robots` with each `sim_start` replaced by the pose stored for that robot, if any.
pub async fn restored(
    persist: &Persist,
    robots: &[RobotConfig],
) -> Result<Vec<RobotConfig>, PersistError> {
    let stored = persist.call(|s| s.sim_poses()).await?;
    Ok(robots
        .iter()
        .map(|r| {
            let mut r = r.clone();
            if let Some((_, pose)) = stored.iter().find(|(id, _)| *id == r.id) {
                r.sim_start = *pose;
            }
            r
        })
        .collect())
}

/// Saves the world's poses every [`SAVE_PERIOD`] while they change, and once more when
/// `cancel` fires (the server's shutdown, after the robots were stopped). A failed save is
/// logged and retried at the next period.
pub async fn keep(world: SharedWorld, persist: Persist, cancel: CancellationToken) {
    let mut every = tokio::time::interval(SAVE_PERIOD);
    every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut saved: Vec<(u32, Pose)> = Vec::new();
    loop {
        let last = tokio::select! {
            _ = cancel.cancelled() => true,
            _ = every.tick() => false,
        };
        let poses = world.lock().unwrap_or_else(|p| p.into_inner()).poses();
        if poses != saved {
            let to_save = poses.clone();
            match persist
                .call(move |s| s.put_sim_poses(&to_save, now_ms()))
                .await
            {
                Ok(()) => saved = poses,
                Err(e) => tracing::warn!("cannot save the simulated robots' poses: {e}"),
            }
        }
        if last {
            return;
        }
    }
}
