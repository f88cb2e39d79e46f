//! Adapters from the real I/O modules to the runtime's ports: the vision capture task's
//! `watch<PoseFrame>` as a [`PoseFeed`], a serial [`LinkHandle`] as a [`RobotLink`].

use crate::fleet::ports::{ObservedPoses, PoseFeed, RobotLink, SeenRobot};
use crate::fleet::telemetry::LinkStateView;
use crate::link::serial::{LinkHandle, LinkState, WriteRecord};
use crate::vision::PoseFrame;
use std::sync::Mutex;
use std::time::Instant;
use tokio::sync::{broadcast, watch};

/// The capture task's latest frame, read without waiting.
pub struct VisionFeed {
    poses: watch::Receiver<PoseFrame>,
}

impl VisionFeed {
    /// A feed over the capture task's pose channel.
    pub fn new(poses: watch::Receiver<PoseFrame>) -> Self {
        Self { poses }
    }
}

impl PoseFeed for VisionFeed {
    fn latest(&mut self) -> Option<ObservedPoses> {
        let frame = self.poses.borrow();
        if frame.seq == 0 {
            return None;
        }
        Some(ObservedPoses {
            seq: frame.seq,
            captured_at: frame.captured_at,
            robots: frame
                .robots
                .iter()
                .map(|r| SeenRobot {
                    robot_id: r.robot_id,
                    pose: r.pose,
                })
                .collect(),
        })
    }
}

/// A serial link as the runtime sees it; remembers when the last command byte was written.
pub struct SerialLink {
    handle: LinkHandle,
    writes: Mutex<(broadcast::Receiver<WriteRecord>, Option<Instant>)>,
}

impl SerialLink {
    /// Wraps a running link task.
    pub fn new(handle: LinkHandle) -> Self {
        let writes = handle.subscribe_writes();
        Self {
            handle,
            writes: Mutex::new((writes, None)),
        }
    }

    /// The underlying link handle (status counters).
    pub fn handle(&self) -> &LinkHandle {
        &self.handle
    }
}

impl RobotLink for SerialLink {
    fn send(&self, left_rad_s: f64, right_rad_s: f64, tick: Instant) {
        self.handle.send(left_rad_s, right_rad_s, tick);
    }

    fn state(&self) -> LinkStateView {
        match self.handle.state().state {
            LinkState::Online => LinkStateView::Online,
            LinkState::Offline => LinkStateView::Offline,
        }
    }

    fn last_write(&self) -> Option<Instant> {
        let mut guard = self.writes.lock().unwrap_or_else(|p| p.into_inner());
        let (rx, last) = &mut *guard;
        loop {
            match rx.try_recv() {
                Ok(record) => *last = Some(record.written),
                Err(broadcast::error::TryRecvError::Lagged(_)) => continue,
                Err(_) => break,
            }
        }
        *last
    }
}
