//! The fleet's state as plain data ([`FleetState`]) and the queries every stage shares:
//! which cells standing robots cover, each robot's status, the telemetry frame. Pure: no
//! tokio, no locks, no I/O.

use crate::config::RobotConfig;
use crate::fleet::guard::{SafetyCounters, SafetyStage};
use crate::fleet::lifecycle::{FormationEvent, FormationState};
use crate::fleet::model::{Coupling, Direction, MemberView, Tolerances};
use crate::fleet::ports::{FormationLaw, MemberStep};
use crate::fleet::routing::{self, StandingRobot};
use crate::fleet::status::{Duties, FleetFacts, FormationFacts, RobotFacts, StatusReport};
use crate::fleet::telemetry::{FormationProgress, LinkStateView, RobotTelemetry, TelemetryFrame};
use crate::fleet::watchdog::ProgressWatch;
use crate::map::{Cell, Grid};
use crate::pose::{Point, Pose};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// A reserved route: its cells (Alg. 2) and trimmed points (Alg. 3).
pub(crate) struct RouteRecord {
    pub(crate) id: u64,
    pub(crate) start: Cell,
    pub(crate) goal: Cell,
    pub(crate) cells: Vec<Cell>,
    pub(crate) waypoints: Vec<Point>,
    pub(crate) cost: f64,
}

/// One robot as the fleet knows it: its configuration, last pose and command, and what it
/// belongs to.
pub(crate) struct RobotRecord {
    pub(crate) config: RobotConfig,
    /// Whether the robot has a serial link (its state comes in with each tick); a robot
    /// without one (tests) is never held for an offline link.
    pub(crate) has_link: bool,
    pub(crate) serial: Option<String>,
    pub(crate) pose: Option<Pose>,
    pub(crate) seen_at: Option<Instant>,
    pub(crate) command: MemberStep,
    pub(crate) formation: Option<u64>,
    /// No serial port: tracked, never driven (`Config::is_observed_only`).
    pub(crate) observed_only: bool,
    pub(crate) stale: bool,
    pub(crate) link_state: LinkStateView,
    pub(crate) link_lost: bool,
    pub(crate) safety: SafetyCounters,
    /// While the collision guard holds it (it drove towards a robot too close): since when,
    /// without a break, and the robot it is too close to.
    pub(crate) guard_hold: Option<GuardHold>,
}

/// The collision guard holding a robot (see `tick::GUARD_HOLD_LIMIT`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct GuardHold {
    /// Since when it has been held without a break.
    pub(crate) since: Instant,
    /// The robot too close and the distance to it, metres, this tick.
    pub(crate) near: Option<(u32, f64)>,
}

/// One formation: members, links, its controller and where it stands in its life cycle.
pub(crate) struct FormationRecord {
    pub(crate) id: u64,
    pub(crate) route_id: u64,
    pub(crate) members: Vec<MemberView>,
    pub(crate) links: Vec<[u32; 2]>,
    pub(crate) coupling: Coupling,
    pub(crate) tolerances: Tolerances,
    pub(crate) direction: Direction,
    pub(crate) state: FormationState,
    pub(crate) law: Box<dyn FormationLaw>,
    pub(crate) started_at: Option<Instant>,
    pub(crate) finished_at: Option<Instant>,
    pub(crate) reached: usize,
    pub(crate) reason: Option<String>,
    pub(crate) safety: SafetyCounters,
    /// Route cells and trimmed points in driving order (for the progress watchdog).
    pub(crate) cells: Vec<Cell>,
    pub(crate) path: Vec<Point>,
    pub(crate) watch: ProgressWatch,
    /// Why it makes no progress, while the watchdog says so.
    pub(crate) blocked: Option<String>,
    /// Why the fleet paused it by itself (a member unseen or offline), until it runs again.
    pub(crate) paused_for: Option<String>,
    /// Each member's safety-filter interventions when the leader last gained ground.
    pub(crate) filter_mark: Vec<u64>,
    /// The leader's waypoint index when the watchdog last saw it advance.
    pub(crate) watched_index: usize,
    /// Route points behind the leader when the formation was created, not driven (its law
    /// starts after them; indices and counts reported include them, as reached).
    pub(crate) skipped: usize,
}

/// The fleet as plain data: map, routes, robots, formations and the e-stop. No I/O and no
/// locks: the runtime ([`crate::fleet::runtime::Fleet`]) holds it behind one mutex and does
/// the I/O a tick asks for ([`crate::fleet::tick`]).
pub struct FleetState {
    pub(crate) map: Grid,
    pub(crate) routes: BTreeMap<u64, RouteRecord>,
    pub(crate) next_route_id: u64,
    pub(crate) robots: Vec<RobotRecord>,
    pub(crate) formations: BTreeMap<u64, FormationRecord>,
    pub(crate) next_formation_id: u64,
    pub(crate) estop: bool,
    pub(crate) tick: u64,
    pub(crate) last_frame_seq: Option<u64>,
    /// Formations the e-stop paused, waiting for an operator's "resume all".
    pub(crate) estop_paused: Vec<u64>,
    /// The safety filter and collision guard, run every tick; `None` (invalid
    /// parameters, which `Config::validate` rejects first) stops every robot.
    pub(crate) safety: Option<SafetyStage>,
    /// Radius of the disc a robot's body covers on the map, metres (half the diameter plus
    /// a margin for pose noise).
    pub(crate) body_radius_m: f64,
    /// The map's walls and edge, for the safety stage.
    pub(crate) walls: crate::safety::Walls,
    /// What the task runner does with robots, as it last told (for their status).
    pub(crate) duties: Duties,
}

impl FormationRecord {
    /// Moves the formation by `event` if the life cycle allows it
    /// ([`FormationState::next`]); says whether it moved.
    pub(crate) fn apply(&mut self, event: FormationEvent) -> bool {
        match self.state.next(event) {
            Ok(to) => {
                self.state = to;
                true
            }
            Err(_) => false,
        }
    }
}

/// The robots with a known pose for which `include` holds, with the cells their bodies
/// cover.
pub(crate) fn standing_robots(
    s: &FleetState,
    include: impl Fn(&RobotRecord) -> bool,
) -> Vec<StandingRobot> {
    s.robots
        .iter()
        .filter(|r| include(r))
        .filter_map(|r| {
            let p = r.pose?;
            let centre = Point::new(p.x, p.y);
            let cell = s.map.free_cell_near_m(centre)?;
            Some(StandingRobot {
                id: r.config.id,
                cell,
                covers: routing::cells_covered(&s.map, centre, s.body_radius_m),
            })
        })
        .collect()
}

/// Frees the members of `formation`: no formation, zero command.
pub(crate) fn release_members(s: &mut FleetState, formation: u64) {
    for r in s.robots.iter_mut() {
        if r.formation == Some(formation) {
            r.formation = None;
            r.command = MemberStep::default();
        }
    }
}

/// A duration in milliseconds.
pub(crate) fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1000.0
}

/// The fraction of route points reached (1 once completed).
pub(crate) fn progress(reached: usize, count: usize, state: FormationState) -> f64 {
    if state == FormationState::Completed {
        1.0
    } else if count == 0 {
        0.0
    } else {
        reached as f64 / count as f64
    }
}

/// Seconds a formation has run (to its end, once it has ended).
pub(crate) fn elapsed_s(f: &FormationRecord, now: Instant) -> f64 {
    match (f.started_at, f.finished_at) {
        (Some(s), Some(e)) => (e - s).as_secs_f64(),
        (Some(s), None) => now.saturating_duration_since(s).as_secs_f64(),
        _ => 0.0,
    }
}

/// Every robot's status at `now` ([`crate::fleet::status`]), in the order of `s.robots`.
pub(crate) fn robot_statuses(
    s: &FleetState,
    now: Instant,
    pose_limit_ms: f64,
) -> Vec<StatusReport> {
    let robots: Vec<RobotFacts> = s
        .robots
        .iter()
        .map(|r| RobotFacts {
            id: r.config.id,
            link: r.link_state,
            pose_age_ms: r.seen_at.map(|t| ms(now.saturating_duration_since(t))),
            formation: r.formation,
            observed_only: r.observed_only,
        })
        .collect();
    let formations: Vec<FormationFacts<'_>> = s
        .formations
        .values()
        .filter(|f| !f.state.is_terminal())
        .map(|f| FormationFacts {
            id: f.id,
            state: f.state,
            members: f.members.iter().map(|m| m.robot_id).collect(),
            blocked: f.blocked.as_deref(),
            paused_for: f.paused_for.as_deref(),
        })
        .collect();
    crate::fleet::status::robot_statuses(&FleetFacts {
        estop: s.estop,
        pose_limit_ms,
        robots: &robots,
        formations: &formations,
        duties: &s.duties,
    })
}

/// The telemetry frame of the state at `now`.
pub(crate) fn telemetry_frame(
    s: &FleetState,
    started: Instant,
    now: Instant,
    pose_limit_ms: f64,
) -> TelemetryFrame {
    let statuses = robot_statuses(s, now, pose_limit_ms);
    TelemetryFrame {
        tick: s.tick,
        t_s: now.saturating_duration_since(started).as_secs_f64(),
        estop: s.estop,
        robots: s
            .robots
            .iter()
            .zip(statuses)
            .map(|(r, status)| RobotTelemetry {
                id: r.config.id,
                marker_id: r.config.marker_id,
                link: r.link_state,
                pose: r.pose.map(Into::into),
                pose_age_ms: r.seen_at.map(|t| ms(now.saturating_duration_since(t))),
                v: r.command.v,
                omega: r.command.omega,
                error: r.command.error,
                wheels: r.command.wheels,
                saturated: r.command.saturated,
                formation_id: r.formation,
                status: status.status,
                status_reason: status.reason,
            })
            .collect(),
        formations: s
            .formations
            .values()
            .map(|f| {
                let count = f.law.waypoint_count() + f.skipped;
                FormationProgress {
                    id: f.id,
                    state: f.state,
                    waypoint_index: f.law.waypoint_index() + f.skipped,
                    waypoint_count: count,
                    progress: progress(f.reached, count, f.state),
                    elapsed_s: elapsed_s(f, now),
                }
            })
            .collect(),
    }
}
