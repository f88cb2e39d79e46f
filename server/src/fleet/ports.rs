//! The fleet runtime's boundaries, as small traits: where poses come from, where wheel
//! commands go, and the formation control law. The server wires the real implementations
//! (the vision capture task, the serial links, `control::formation`); the runtime itself
//! depends only on these.

use crate::fleet::telemetry::{ErrorView, LinkStateView, WheelsView};
use crate::pose::Pose;
use std::time::Instant;

/// One robot seen in a camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenRobot {
    /// Fleet robot id.
    pub robot_id: u32,
    /// Its pose in the world frame.
    pub pose: Pose,
}

/// The latest camera frame's poses.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedPoses {
    /// Frame sequence number (increases with every frame).
    pub seq: u64,
    /// When the frame was captured.
    pub captured_at: Instant,
    /// Robots seen in the frame; robots not seen are absent.
    pub robots: Vec<SeenRobot>,
}

/// Where the control loop reads poses: the latest frame, never waiting.
pub trait PoseFeed: Send {
    /// The latest frame, or `None` before the first one.
    fn latest(&mut self) -> Option<ObservedPoses>;
}

/// Where the control loop sends one robot's wheel speeds; never blocks.
pub trait RobotLink: Send + Sync {
    /// Replaces the robot's latest command (rad/s); `tick` is the control tick's start.
    fn send(&self, left_rad_s: f64, right_rad_s: f64, tick: Instant);
    /// Online or offline.
    fn state(&self) -> LinkStateView;
    /// When the last byte of the latest command was written to the port.
    fn last_write(&self) -> Option<Instant>;
}

/// What the formation law computes for one member in one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MemberStep {
    /// Linear speed v, m/s, after saturation.
    pub v: f64,
    /// Angular speed ω, rad/s, after saturation.
    pub omega: f64,
    /// Tracking errors (3.14).
    pub error: ErrorView,
    /// Saturated wheel speeds, rad/s.
    pub wheels: WheelsView,
    /// Whether saturation changed the wheel speeds.
    pub saturated: bool,
}

/// A formation's coupled controller (thesis 4.1–4.4), stepped once per control tick.
pub trait FormationLaw: Send {
    /// One step: `poses` has one pose per member, leader first; returns one command per
    /// member in the same order.
    fn step(&mut self, poses: &[Pose], dt: f64) -> Vec<MemberStep>;
    /// Index of the route point the leader is regulating to.
    fn waypoint_index(&self) -> usize;
    /// Number of route points.
    fn waypoint_count(&self) -> usize;
    /// Whether the leader has reached the last route point.
    fn is_complete(&self) -> bool;
}
