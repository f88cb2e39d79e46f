//! One control tick over the [`FleetState`], in named stages, each a plain function of the
//! state (pure: no tokio, no clock reads, no I/O — the runtime passes the time, the latest
//! camera frame and the links' states in, and does the I/O the [`TickOutput`] asks for):
//!
//! ```text
//! intake (poses, link states) → watchdogs (pose age) → laws (formation steps, waypoints,
//! completion, run samples) → safety (filter, guard, walls) → progress watchdog → outputs
//! (wheel commands, telemetry frame)
//! ```
//!
//! Under the e-stop only intake, the pose watchdog and the outputs run: every command stays
//! zero.

use crate::config::Config;
use crate::fleet::guard::{SafetyInput, with_velocity};
use crate::fleet::lifecycle::{FormationEvent, FormationState};
use crate::fleet::model::MemberView;
use crate::fleet::ports::{MemberStep, ObservedPoses};
use crate::fleet::routing;
use crate::fleet::state::{
    FleetState, FormationRecord, GuardHold, RobotRecord, elapsed_s, ms, telemetry_frame,
};
use crate::fleet::telemetry::{EventKind, FaultCode, LinkStateView, TelemetryFrame};
use crate::map::{Cell, Grid};
use crate::pose::{Point, Pose};
use crate::recording::RobotSample;
use std::time::{Duration, Instant};

/// One command for one robot, produced by a control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelCommand {
    /// Robot id.
    pub robot_id: u32,
    /// Left wheel, rad/s.
    pub left: f64,
    /// Right wheel, rad/s.
    pub right: f64,
}

/// One control tick's signals of one formation.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSample {
    /// The formation.
    pub formation_id: u64,
    /// Seconds since the server started.
    pub t_s: f64,
    /// Robot id and signals, leader first.
    pub robots: Vec<(u32, RobotSample)>,
    /// Whether the formation completed on this tick.
    pub complete: bool,
}

impl RunSample {
    /// The sample of a formation's tick: members, the poses used and the controller's steps.
    pub fn new(
        formation_id: u64,
        t_s: f64,
        members: &[MemberView],
        poses: &[Pose],
        steps: &[MemberStep],
    ) -> Self {
        let robots = members
            .iter()
            .zip(poses)
            .zip(steps)
            .map(|((m, p), s)| {
                (
                    m.robot_id,
                    RobotSample {
                        x: p.x,
                        y: p.y,
                        theta: p.theta,
                        v: s.v,
                        omega: s.omega,
                        // The command after the safety stage: the controller's until
                        // [`RunSample::take_sent`] fills in what the safety stage left.
                        v_safe: s.v,
                        omega_safe: s.omega,
                        e_x: s.error.x,
                        e_y: s.error.y,
                        e_theta: s.error.theta,
                        wheel_left: s.wheels.left,
                        wheel_right: s.wheels.right,
                    },
                )
            })
            .collect();
        Self {
            formation_id,
            t_s,
            robots,
            complete: false,
        }
    }

    /// Fills in each robot's command after the safety stage (`v_safe`, `omega_safe` and the
    /// wheel speeds sent) from `command_of(robot id)`.
    pub fn take_sent(&mut self, command_of: impl Fn(u32) -> Option<MemberStep>) {
        for (id, s) in &mut self.robots {
            if let Some(c) = command_of(*id) {
                s.v_safe = c.v;
                s.omega_safe = c.omega;
                s.wheel_left = c.wheels.left;
                s.wheel_right = c.wheels.right;
            }
        }
    }

    /// Marks the sample as its formation's last (if it is `formation_id`'s).
    pub fn mark_complete(&mut self, formation_id: u64) {
        if self.formation_id == formation_id {
            self.complete = true;
        }
    }
}

/// What a tick is given: the time, the latest camera frame and each linked robot's link state.
#[derive(Debug, Clone, Copy)]
pub struct TickInput<'a> {
    /// The tick's time (from the fleet's clock).
    pub now: Instant,
    /// When the fleet started (telemetry and samples count seconds from it).
    pub started: Instant,
    /// The latest camera frame, if any (a frame already taken in is skipped by its `seq`).
    pub frame: Option<&'a ObservedPoses>,
    /// `(robot id, link state)` of every robot with a serial link.
    pub links: &'a [(u32, LinkStateView)],
    /// The controller's time step, seconds.
    pub dt: f64,
    /// Whether to produce run samples (a run recorder is listening).
    pub record: bool,
}

/// What a tick produced, for the runtime to send out after it releases the state.
#[derive(Debug, Clone)]
pub struct TickOutput {
    /// One wheel command per robot, in the fleet's robot order.
    pub commands: Vec<WheelCommand>,
    /// Discrete events, in the order they happened.
    pub events: Vec<EventKind>,
    /// One sample per stepped formation (only when [`TickInput::record`]).
    pub samples: Vec<RunSample>,
    /// Age of every pose a law used this tick, milliseconds.
    pub pose_ages_ms: Vec<f64>,
    /// The telemetry frame after the tick.
    pub telemetry: TelemetryFrame,
}

impl FleetState {
    /// One control tick: takes in the latest poses and link states, stops robots whose pose
    /// is too old, steps every running formation's controller, filters the commands for
    /// safety, watches progress, and returns one wheel command per robot — zero for robots
    /// not driving, under e-stop, or whose pose is older than the timeout — with the tick's
    /// events, samples and telemetry.
    pub fn tick(&mut self, config: &Config, input: &TickInput<'_>) -> TickOutput {
        let mut events = Vec::new();
        let mut samples = Vec::new();
        let mut pose_ages_ms = Vec::new();
        self.tick += 1;
        self.intake(input, &mut events);
        self.watch_poses(config, input.now, &mut events);
        if !self.estop {
            self.step_laws(config, input, &mut events, &mut samples, &mut pose_ages_ms);
            apply_safety(self, input.now, &mut events);
            for sample in &mut samples {
                sample.take_sent(|id| {
                    self.robots
                        .iter()
                        .find(|r| r.config.id == id)
                        .map(|r| r.command)
                });
            }
            watch_progress(self, input.now, config, &mut events);
        }
        TickOutput {
            commands: self.commands(),
            events,
            samples,
            pose_ages_ms,
            telemetry: telemetry_frame(
                self,
                input.started,
                input.now,
                config.control.pose_timeout_ms as f64,
            ),
        }
    }

    /// Intake: the frame's poses (once per frame) and every robot's link state, with a
    /// `link_offline` fault or its recovery when a link changes.
    fn intake(&mut self, input: &TickInput<'_>, events: &mut Vec<EventKind>) {
        if let Some(frame) = input.frame
            && self.last_frame_seq != Some(frame.seq)
        {
            self.last_frame_seq = Some(frame.seq);
            for seen in &frame.robots {
                if let Some(r) = self
                    .robots
                    .iter_mut()
                    .find(|r| r.config.id == seen.robot_id)
                {
                    r.pose = Some(seen.pose);
                    r.seen_at = Some(frame.captured_at);
                }
            }
        }
        for r in self.robots.iter_mut() {
            let link_was = r.link_state;
            r.link_state = input
                .links
                .iter()
                .find(|(id, _)| *id == r.config.id)
                .map_or(LinkStateView::Offline, |(_, state)| *state);
            if let Some(e) = crate::fleet::guard::link_event(
                r.config.id,
                r.formation,
                link_was,
                r.link_state,
                &mut r.link_lost,
            ) {
                events.push(e);
            }
        }
    }

    /// The pose watchdog: a robot driven last tick (or already stopped for it) must be seen
    /// within `control.moving_unseen_frames` camera frames; one standing still, within
    /// `control.pose_timeout_ms`. A robot that is not is marked stale (a `pose_stale`
    /// fault) until it is seen again. Every command starts the tick at zero.
    fn watch_poses(&mut self, config: &Config, now: Instant, events: &mut Vec<EventKind>) {
        let timeout = Duration::from_millis(config.control.pose_timeout_ms);
        let moving_timeout = config.moving_pose_timeout();
        for r in self.robots.iter_mut() {
            let moving = r.command.v != 0.0 || r.command.omega != 0.0;
            let limit = if moving || r.stale {
                moving_timeout
            } else {
                timeout
            };
            let age = r.seen_at.map(|t| now.saturating_duration_since(t));
            let fresh = age.is_some_and(|a| a <= limit);
            if !fresh && !r.stale && r.seen_at.is_some() {
                r.stale = true;
                let message = if limit < timeout {
                    format!(
                        "robot {} was driving and has not been seen for {} camera frames ({} ms): wheels stopped",
                        r.config.id,
                        config.control.moving_unseen_frames,
                        limit.as_millis()
                    )
                } else {
                    format!(
                        "robot {} has not been seen for more than {} ms: wheels stopped",
                        r.config.id, config.control.pose_timeout_ms
                    )
                };
                events.push(EventKind::Fault {
                    code: FaultCode::PoseStale,
                    message,
                    robot_id: Some(r.config.id),
                    formation_id: r.formation,
                });
            } else if fresh && r.stale {
                r.stale = false;
                events.push(EventKind::Recovered {
                    code: FaultCode::PoseStale,
                    robot_id: r.config.id,
                });
            }
            r.command = MemberStep::default();
        }
    }

    /// The laws: every running formation whose members are all seen and online steps its
    /// controller (4.1)–(4.4); its members take the steps as commands. Reports the route
    /// points reached and completion, and (when recording) one sample per formation. A
    /// formation with a member unseen or offline is held at zero, or paused when
    /// `control.resume_when_seen` is off.
    fn step_laws(
        &mut self,
        config: &Config,
        input: &TickInput<'_>,
        events: &mut Vec<EventKind>,
        samples: &mut Vec<RunSample>,
        pose_ages_ms: &mut Vec<f64>,
    ) {
        let now = input.now;
        let FleetState {
            robots, formations, ..
        } = self;
        for f in formations.values_mut() {
            if f.state != FormationState::Running {
                continue;
            }
            let mut poses = Vec::with_capacity(f.members.len());
            let mut missing: Vec<String> = Vec::new();
            for m in &f.members {
                match robots.iter().find(|r| r.config.id == m.robot_id) {
                    Some(r)
                        if !r.stale
                            && r.pose.is_some()
                            && r.seen_at.is_some()
                            && (!r.has_link || r.link_state == LinkStateView::Online) =>
                    {
                        poses.push(r.pose.unwrap_or_default());
                        if let Some(t) = r.seen_at {
                            pose_ages_ms.push(ms(now.saturating_duration_since(t)));
                        }
                    }
                    Some(r) if r.has_link && r.link_state != LinkStateView::Online => {
                        missing.push(format!("the link to robot {} is offline", m.robot_id));
                    }
                    _ => missing.push(format!("robot {} is not seen by the camera", m.robot_id)),
                }
            }
            if !missing.is_empty() {
                // Held (zero wheel speeds) while a member is unseen or offline; resumes by
                // itself when all are back, unless configured to pause for an operator.
                if !config.control.resume_when_seen && f.apply(FormationEvent::Hold) {
                    f.paused_for = Some(missing.join(", "));
                    events.push(EventKind::Paused { formation_id: f.id });
                }
                continue;
            }
            let steps = f.law.step(&poses, input.dt);
            if input.record {
                samples.push(RunSample::new(
                    f.id,
                    now.saturating_duration_since(input.started).as_secs_f64(),
                    &f.members,
                    &poses,
                    &steps,
                ));
            }
            for (m, step) in f.members.iter_mut().zip(&steps) {
                m.error = step.error;
                if let Some(r) = robots.iter_mut().find(|r| r.config.id == m.robot_id) {
                    r.command = *step;
                }
            }
            let index = f.law.waypoint_index() + f.skipped;
            let count = f.law.waypoint_count() + f.skipped;
            let reached = if f.law.is_complete() { count } else { index };
            while f.reached < reached {
                events.push(EventKind::WaypointReached {
                    formation_id: f.id,
                    index: f.reached,
                    count,
                });
                f.reached += 1;
            }
            if f.law.is_complete() && f.apply(FormationEvent::Complete) {
                if let Some(last) = samples.last_mut() {
                    last.mark_complete(f.id);
                }
                f.finished_at = Some(now);
                events.push(EventKind::Completed {
                    formation_id: f.id,
                    duration_s: elapsed_s(f, now),
                });
                for m in &f.members {
                    if let Some(r) = robots.iter_mut().find(|r| r.config.id == m.robot_id) {
                        r.command = MemberStep::default();
                        r.formation = None;
                    }
                }
            }
        }
    }

    /// Outputs: each robot's wheel speeds as the stages left them.
    fn commands(&self) -> Vec<WheelCommand> {
        self.robots
            .iter()
            .map(|r| WheelCommand {
                robot_id: r.config.id,
                left: r.command.wheels.left,
                right: r.command.wheels.right,
            })
            .collect()
    }
}

/// How long the collision guard may hold a formation's member without a break before the
/// formation is reported blocked (`formation_blocked`, as by the progress watchdog): time
/// for a robot that faces the other to turn in place and drive off.
pub const GUARD_HOLD_LIMIT: Duration = Duration::from_secs(2);

/// The safety stage: runs the safety filter and guard on every robot with a known pose, rewrites
/// the commands it changed, counts interventions and trips, and notes which robots the guard
/// holds (for the progress watchdog, [`GUARD_HOLD_LIMIT`]).
fn apply_safety(s: &mut FleetState, now: Instant, events: &mut Vec<EventKind>) {
    let members: Vec<usize> = (0..s.robots.len())
        .filter(|&k| s.robots[k].pose.is_some())
        .collect();
    let inputs: Vec<SafetyInput> = members
        .iter()
        .map(|&k| {
            let r = &s.robots[k];
            SafetyInput {
                robot_id: r.config.id,
                pose: r.pose.unwrap_or_default(),
                command: (r.command.v, r.command.omega),
            }
        })
        .collect();
    let Some(stage) = s.safety.as_mut() else {
        s.robots
            .iter_mut()
            .for_each(|r| r.command = MemberStep::default());
        return;
    };
    if inputs.is_empty() {
        return;
    }
    let out = stage.apply_with_walls(&inputs, &s.walls);
    let guard_m = stage.config().guard_distance_m();
    for (&k, (input, &cmd)) in members.iter().zip(inputs.iter().zip(&out.commands)) {
        if cmd != input.command {
            let r = &mut s.robots[k];
            r.command = with_velocity(r.command, &r.config, cmd);
        }
    }
    for id in &out.filtered {
        if let Some(r) = s.robots.iter_mut().find(|r| r.config.id == *id) {
            r.safety.filter_interventions += 1;
            if let Some(f) = r.formation.and_then(|f| s.formations.get_mut(&f)) {
                f.safety.filter_interventions += 1;
            }
        }
    }
    // A trip is reported and counted; the guard itself holds each robot that drives closer
    // (it may turn in place, and drive off once it faces away), and the formation is not
    // paused at once: that would lock a pair that came too close together for ever. The
    // progress watchdog reports blocked a formation whose member it has held for
    // [`GUARD_HOLD_LIMIT`] without a break.
    for r in s.robots.iter_mut() {
        let id = r.config.id;
        r.guard_hold = out.guard_stopped.contains(&id).then(|| GuardHold {
            since: r.guard_hold.map_or(now, |h| h.since),
            near: out
                .trips
                .iter()
                .find(|t| t.a == id || t.b == id)
                .map(|t| (if t.a == id { t.b } else { t.a }, t.distance_m)),
        });
    }
    for trip in &out.new_trips {
        for id in [trip.a, trip.b] {
            if let Some(r) = s.robots.iter_mut().find(|r| r.config.id == id) {
                r.safety.guard_trips += 1;
                if let Some(f) = r.formation.and_then(|f| s.formations.get_mut(&f)) {
                    f.safety.guard_trips += 1;
                }
            }
        }
        let formation_id = s
            .robots
            .iter()
            .filter(|r| r.config.id == trip.a || r.config.id == trip.b)
            .find_map(|r| r.formation);
        let held: Vec<u32> = [trip.a, trip.b]
            .into_iter()
            .filter(|id| out.guard_stopped.contains(id))
            .collect();
        let held = match held.as_slice() {
            [] => "neither drives closer".to_string(),
            [one] => format!("robot {one} held (it may turn in place or move away)"),
            _ => "both held (they may turn in place or move away)".to_string(),
        };
        events.push(EventKind::Fault {
            code: FaultCode::CollisionGuard,
            message: format!(
                "robots {} and {} are {:.3} m apart (below 1.25·D = {:.3} m): {held}",
                trip.a, trip.b, trip.distance_m, guard_m,
            ),
            robot_id: Some(trip.a),
            formation_id,
        });
    }
}

/// The progress watchdog stage: a running formation whose members have gained no distance
/// along its route for `control.stall_timeout_s` is marked blocked, with the cause (a
/// `formation_blocked` fault); it is unmarked (`recovered`) when they gain ground.
fn watch_progress(s: &mut FleetState, now: Instant, config: &Config, events: &mut Vec<EventKind>) {
    let timeout = Duration::from_secs_f64(config.control.stall_timeout_s);
    let pose_timeout = Duration::from_millis(config.control.pose_timeout_ms);
    let FleetState {
        robots,
        formations,
        map,
        body_radius_m,
        ..
    } = s;
    for f in formations.values_mut() {
        if f.state != FormationState::Running {
            continue;
        }
        let Some(leader) = f
            .members
            .first()
            .and_then(|m| robots.iter().find(|r| r.config.id == m.robot_id))
        else {
            continue;
        };
        let leader_id = leader.config.id;
        // The formation gains ground when its members do, together: the sum of their arc
        // positions along the route (a leader waiting at a corner for its followers to catch
        // up is not a stall while they move up).
        let arcs = f
            .members
            .iter()
            .map(|m| {
                let r = robots.iter().find(|r| r.config.id == m.robot_id)?;
                let p = r.pose.filter(|_| !r.stale)?;
                crate::task::arc_position(&f.path, Point::new(p.x, p.y)).map(|(arc, _)| arc)
            })
            .collect::<Option<Vec<f64>>>();
        let offsets: Vec<f64> = f.members.iter().map(|m| m.offset_m).collect();
        let arc = arcs.map(|arcs| crate::fleet::watchdog::formation_arc(&arcs, &offsets));
        // Reaching a route point is progress too (the arc sum can dip while followers close
        // up behind a leader that rounds a corner).
        let index = f.law.waypoint_index() + f.skipped;
        if index > f.watched_index {
            f.watched_index = index;
            f.watch.restart(now);
        }
        let stalled = f.watch.observe(arc, now, timeout);
        // A member the collision guard holds keeps the formation from recovering whatever
        // the others gain, and one held for [`GUARD_HOLD_LIMIT`] blocks it.
        let holds: Vec<(u32, GuardHold)> = f
            .members
            .iter()
            .filter_map(|m| {
                let r = robots.iter().find(|r| r.config.id == m.robot_id)?;
                r.guard_hold.map(|h| (m.robot_id, h))
            })
            .collect();
        let held_long = holds
            .iter()
            .find(|(_, h)| now.saturating_duration_since(h.since) >= GUARD_HOLD_LIMIT);
        if f.watch.stalled_for(now).is_zero() && holds.is_empty() {
            f.filter_mark = f
                .members
                .iter()
                .map(|m| {
                    robots
                        .iter()
                        .find(|r| r.config.id == m.robot_id)
                        .map_or(0, |r| r.safety.filter_interventions)
                })
                .collect();
            if f.blocked.take().is_some() {
                events.push(EventKind::Recovered {
                    code: FaultCode::FormationBlocked,
                    robot_id: leader_id,
                });
            }
        }
        if (stalled || held_long.is_some()) && f.blocked.is_none() {
            let (reason, robot) = match held_long {
                Some(&(id, hold)) => {
                    let near = hold.near.map_or(String::new(), |(other, d)| {
                        format!(" ({d:.3} m from robot {other})")
                    });
                    (format!("collision guard holding robot {id}{near}"), id)
                }
                None => (
                    stall_reason(robots, f, map, *body_radius_m, now, pose_timeout, timeout),
                    leader_id,
                ),
            };
            events.push(EventKind::Fault {
                code: FaultCode::FormationBlocked,
                message: format!("formation {} is blocked: {reason}", f.id),
                robot_id: Some(robot),
                formation_id: Some(f.id),
            });
            f.blocked = Some(reason);
        }
    }
}

/// Grid steps beyond its slot (its offset from the member ahead, in cells) at which a
/// stalled follower is reported left behind.
const LEFT_BEHIND_STEPS: u32 = 3;

/// Why a formation makes no progress, in the operator's words: a member's stale pose or
/// offline link first, then a robot standing on the rest of its route, then a follower left
/// behind (more than [`LEFT_BEHIND_STEPS`] beyond its slot), then the safety filter
/// holding members.
fn stall_reason(
    robots: &[RobotRecord],
    f: &FormationRecord,
    map: &Grid,
    body_radius_m: f64,
    now: Instant,
    pose_timeout: Duration,
    timeout: Duration,
) -> String {
    let members: Vec<&RobotRecord> = f
        .members
        .iter()
        .filter_map(|m| robots.iter().find(|r| r.config.id == m.robot_id))
        .collect();
    for r in &members {
        match r.seen_at {
            None => return format!("robot {} has not been seen by the camera", r.config.id),
            Some(t) if now.saturating_duration_since(t) > pose_timeout => {
                return format!(
                    "pose of robot {} is {:.1} s old",
                    r.config.id,
                    now.saturating_duration_since(t).as_secs_f64()
                );
            }
            Some(_) => {}
        }
        if r.has_link && r.link_state != LinkStateView::Online {
            return format!("link to robot {} is offline", r.config.id);
        }
    }
    let from = members
        .first()
        .and_then(|r| r.pose)
        .and_then(|p| map.cell_at_m(Point::new(p.x, p.y)))
        .and_then(|c| f.cells.iter().position(|x| *x == c))
        .unwrap_or(0);
    let ahead = &f.cells[from.min(f.cells.len())..];
    for r in robots {
        if f.members.iter().any(|m| m.robot_id == r.config.id) {
            continue;
        }
        let Some(p) = r.pose else { continue };
        let centre = Point::new(p.x, p.y);
        if routing::cells_covered(map, centre, body_radius_m)
            .iter()
            .any(|c| ahead.contains(c))
            && let Some(c) = map.cell_at_m(centre)
        {
            return format!(
                "robot {} at ({},{}) stands on the route",
                r.config.id, c.x, c.y
            );
        }
    }
    // A follower left behind (a formation started where its members stood apart, or one that
    // lost the trail round a shelf) follows no trail it can reach: say so, rather than that
    // the filter holds it (any intervention since the mark counts as holding).
    let placed: Vec<(u32, f64, Option<Cell>)> = f
        .members
        .iter()
        .map(|m| {
            let cell = robots
                .iter()
                .find(|r| r.config.id == m.robot_id)
                .and_then(|r| r.pose)
                .and_then(|p| map.free_cell_near_m(Point::new(p.x, p.y)));
            (m.robot_id, m.offset_m, cell)
        })
        .collect();
    for pair in placed.windows(2) {
        let [
            (ahead_id, ahead_offset, Some(ahead)),
            (id, offset, Some(cell)),
        ] = pair
        else {
            continue;
        };
        let slot_steps = ((ahead_offset - offset).abs() / map.cell_size_m()).ceil() as u32;
        let steps = crate::plan::steps_between(map, *cell, *ahead);
        if steps.is_none_or(|s| s > slot_steps + LEFT_BEHIND_STEPS) {
            let apart = steps.map_or("no way".to_string(), |s| format!("{s} cells"));
            return format!(
                "robot {id} at ({},{}) is left behind: {apart} from robot {ahead_id} at \
                 ({},{}) ahead of it",
                cell.x, cell.y, ahead.x, ahead.y
            );
        }
    }
    let held: Vec<String> = members
        .iter()
        .zip(&f.filter_mark)
        .filter(|(r, mark)| r.safety.filter_interventions > **mark)
        .map(|(r, _)| r.config.id.to_string())
        .collect();
    match held.len() {
        0 => format!(
            "no distance gained along the route for {:.0} s",
            timeout.as_secs_f64()
        ),
        1 => format!("safety filter holding robot {}", held[0]),
        _ => format!(
            "safety filter holding robots {} and {}",
            held[..held.len() - 1].join(", "),
            held[held.len() - 1]
        ),
    }
}
