//! One status per robot, from what the fleet and the task runner know of it (pure).
//!
//! The first status that holds wins, in this order:
//!
//! 1. `estopped` — the emergency stop is engaged (every robot is held);
//! 2. `observed` — it has no serial port: the camera tracks it, the fleet never drives it
//!    (`lost` instead while the camera does not see it);
//! 3. `offline` — its serial link is not online;
//! 4. `lost` — its pose is older than the pose limit (`control.pose_timeout_ms`, the limit
//!    after which the control tick commands it zero), or the camera never saw it;
//! 5. `blocked` — its formation is blocked (progress watchdog), paused by the fleet for a
//!    lost member, or held running because another member is lost or offline; or its task
//!    is blocked;
//! 6. `yielding` / `parking` — the task runner moves it out of a task's way / to a parking
//!    station;
//! 7. `driving` — in a running formation;
//! 8. `assigned` — held by a task, or in a formation that is not running;
//! 9. `idle`.
//!
//! Each status but `idle` comes with a reason in the operator's words.

use crate::fleet::telemetry::{FormationState, LinkStateView, RobotStatus};
use std::collections::BTreeMap;

/// Why the task runner drives a robot on its own, outside any task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MovePurpose {
    /// Out of a task's way.
    Yield,
    /// To a parking station, its task over.
    Park,
}

/// One of the task runner's own single-robot moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunnerMove {
    /// Why it moves.
    pub purpose: MovePurpose,
    /// The single-robot formation driving it.
    pub formation: u64,
    /// The cell it drives to, `[column, row]`.
    pub target: [u32; 2],
}

impl RunnerMove {
    /// A move for `purpose` by the single-robot `formation` to `target`.
    pub fn new(purpose: MovePurpose, formation: u64, target: [u32; 2]) -> Self {
        Self {
            purpose,
            formation,
            target,
        }
    }
}

/// A task that waits (queued, or blocked after it started), with why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TaskBlock {
    /// Whether the task had started (state `blocked`, keeping its robots); otherwise it waits
    /// in the queue while robots in its way move aside.
    pub started: bool,
    /// The cause in the operator's words (`robot 1 at (0,3) stands on the route`).
    pub reason: String,
}

impl TaskBlock {
    /// A waiting task, started (state `blocked`) or not, for `reason`.
    pub fn new(started: bool, reason: String) -> Self {
        Self { started, reason }
    }
}

/// What the task runner does with robots: the part of a robot's status the fleet cannot see.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Duties {
    /// The runner's own moves, by robot.
    pub moves: BTreeMap<u32, RunnerMove>,
    /// Robots held by tasks that have started and not ended: robot → task.
    pub held: BTreeMap<u32, u64>,
    /// Tasks that wait (queued or blocked), by task id.
    pub blocked: BTreeMap<u64, TaskBlock>,
}

impl Duties {
    /// The runner's `moves`, the robots its tasks `held`, its `blocked` tasks.
    pub fn new(
        moves: BTreeMap<u32, RunnerMove>,
        held: BTreeMap<u32, u64>,
        blocked: BTreeMap<u64, TaskBlock>,
    ) -> Self {
        Self {
            moves,
            held,
            blocked,
        }
    }
}

/// What the fleet knows of one robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotFacts {
    /// Robot id.
    pub id: u32,
    /// Its serial link's state.
    pub link: LinkStateView,
    /// Age of its last pose, ms (`None`: never seen by the camera).
    pub pose_age_ms: Option<f64>,
    /// The formation it belongs to, if any.
    pub formation: Option<u64>,
    /// Only observed: it has no serial port, so it is tracked but never driven.
    pub observed_only: bool,
}

/// What the fleet knows of one formation.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationFacts<'a> {
    /// Formation id.
    pub id: u64,
    /// Life-cycle state.
    pub state: FormationState,
    /// Its members' robot ids, leader first.
    pub members: Vec<u32>,
    /// Why it makes no progress, while the progress watchdog says so.
    pub blocked: Option<&'a str>,
    /// Why the fleet paused it by itself (a member unseen or offline).
    pub paused_for: Option<&'a str>,
}

/// Everything a robot's status is read from.
#[derive(Debug, Clone, Copy)]
pub struct FleetFacts<'a> {
    /// Whether the emergency stop is engaged.
    pub estop: bool,
    /// A pose older than this is lost, ms (`control.pose_timeout_ms`).
    pub pose_limit_ms: f64,
    /// Every robot.
    pub robots: &'a [RobotFacts],
    /// Every formation the fleet holds.
    pub formations: &'a [FormationFacts<'a>],
    /// What the task runner does with robots.
    pub duties: &'a Duties,
}

/// A robot's status and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StatusReport {
    /// The status.
    pub status: RobotStatus,
    /// Why, in the operator's words (`None` for `idle`).
    pub reason: Option<String>,
}

impl StatusReport {
    fn new(status: RobotStatus, reason: impl Into<String>) -> Self {
        Self {
            status,
            reason: Some(reason.into()),
        }
    }
}

/// The status of every robot of `fleet.robots`, in the same order.
pub fn robot_statuses(fleet: &FleetFacts<'_>) -> Vec<StatusReport> {
    let own: Vec<Option<StatusReport>> =
        fleet.robots.iter().map(|r| own_trouble(fleet, r)).collect();
    fleet
        .robots
        .iter()
        .zip(&own)
        .map(|(r, trouble)| match trouble {
            Some(t) => t.clone(),
            None => duty_status(fleet, r, &own),
        })
        .collect()
}

/// E-stopped, only observed, offline or lost: what holds the robot whatever its duty.
fn own_trouble(fleet: &FleetFacts<'_>, r: &RobotFacts) -> Option<StatusReport> {
    if fleet.estop {
        return Some(StatusReport::new(
            RobotStatus::Estopped,
            "emergency stop engaged",
        ));
    }
    if r.observed_only {
        return Some(lost(fleet, r).unwrap_or_else(|| {
            StatusReport::new(
                RobotStatus::Observed,
                "only observed: no serial port configured, never driven",
            )
        }));
    }
    if r.link != LinkStateView::Online {
        return Some(StatusReport::new(RobotStatus::Offline, "link offline"));
    }
    lost(fleet, r)
}

/// `lost` with its reason, when the robot's pose is older than the limit or it was never seen.
fn lost(fleet: &FleetFacts<'_>, r: &RobotFacts) -> Option<StatusReport> {
    match r.pose_age_ms {
        None => Some(StatusReport::new(
            RobotStatus::Lost,
            "not seen by the camera yet",
        )),
        Some(age) if age > fleet.pose_limit_ms => Some(StatusReport::new(
            RobotStatus::Lost,
            format!("pose {:.1} s old", age / 1000.0),
        )),
        Some(_) => None,
    }
}

/// The status from the robot's formation and the task runner's duties, the robot itself
/// being fine (`own[k]` is robot `k`'s own trouble, for the other members of a formation).
fn duty_status(
    fleet: &FleetFacts<'_>,
    r: &RobotFacts,
    own: &[Option<StatusReport>],
) -> StatusReport {
    let formation = r
        .formation
        .and_then(|id| fleet.formations.iter().find(|f| f.id == id))
        .filter(|f| !f.state.is_terminal());
    let task = fleet.duties.held.get(&r.id).copied();
    if let Some(f) = formation {
        if let Some(why) = f.blocked {
            return StatusReport::new(
                RobotStatus::Blocked,
                format!("formation {} blocked: {why}", f.id),
            );
        }
        if let (FormationState::Paused, Some(why)) = (f.state, f.paused_for) {
            return StatusReport::new(
                RobotStatus::Blocked,
                format!("formation {} paused: {why}", f.id),
            );
        }
        if f.state == FormationState::Running
            && let Some((other, trouble)) = troubled_member(fleet, f, r.id, own)
        {
            return StatusReport::new(
                RobotStatus::Blocked,
                format!(
                    "formation {} held: robot {other} is {}",
                    f.id,
                    trouble.as_str()
                ),
            );
        }
    }
    if let Some(t) = task
        && let Some(b) = fleet.duties.blocked.get(&t).filter(|b| b.started)
    {
        return StatusReport::new(
            RobotStatus::Blocked,
            format!("task {t} blocked: {}", b.reason),
        );
    }
    if let Some(m) = fleet
        .duties
        .moves
        .get(&r.id)
        .filter(|m| r.formation == Some(m.formation))
    {
        return match m.purpose {
            MovePurpose::Yield => StatusReport::new(
                RobotStatus::Yielding,
                match yield_requester(fleet.duties, r.id) {
                    Some(t) => format!("moving out of the way of task {t}"),
                    None => "moving out of the way of another task".to_string(),
                },
            ),
            MovePurpose::Park => StatusReport::new(
                RobotStatus::Parking,
                format!(
                    "driving to a parking station at ({},{})",
                    m.target[0], m.target[1]
                ),
            ),
        };
    }
    let for_task = task.map_or_else(String::new, |t| format!(" for task {t}"));
    match formation {
        Some(f) if f.state == FormationState::Running => StatusReport::new(
            RobotStatus::Driving,
            format!("driving in formation {}{for_task}", f.id),
        ),
        Some(f) => {
            let what = if f.state == FormationState::Paused {
                "paused"
            } else {
                "not started"
            };
            StatusReport::new(
                RobotStatus::Assigned,
                format!("in formation {} ({what}){for_task}", f.id),
            )
        }
        None => match task {
            Some(t) => StatusReport::new(RobotStatus::Assigned, format!("held by task {t}")),
            None => StatusReport {
                status: RobotStatus::Idle,
                reason: None,
            },
        },
    }
}

/// Another member of `f` (not `me`) that is offline or lost, with that status.
fn troubled_member(
    fleet: &FleetFacts<'_>,
    f: &FormationFacts<'_>,
    me: u32,
    own: &[Option<StatusReport>],
) -> Option<(u32, RobotStatus)> {
    f.members.iter().filter(|m| **m != me).find_map(|m| {
        let k = fleet.robots.iter().position(|r| r.id == *m)?;
        let status = own.get(k)?.as_ref()?.status;
        matches!(status, RobotStatus::Offline | RobotStatus::Lost).then_some((*m, status))
    })
}

/// The task whose way robot `id` is moving out of: the lowest-numbered waiting task whose
/// reason says it moves the robot (`robot 1 at (0,3) stands on the route: moving robot 1 out
/// of the way`), else the only task that waits (while the robot moves, its move's route may be what
/// the task waits for: "the pickup lies in reserved route 5").
fn yield_requester(duties: &Duties, id: u32) -> Option<u64> {
    let named = duties
        .blocked
        .iter()
        .find(|(_, b)| b.reason.contains("out of the way") && names_robot(&b.reason, id))
        .map(|(t, _)| *t);
    let mut waiting = duties.blocked.keys();
    named.or_else(|| match (waiting.next(), waiting.next()) {
        (Some(t), None) => Some(*t),
        _ => None,
    })
}

/// Whether `text` names robot `id`: `robot 1`, `robots 1, 2 and 3`.
pub fn names_robot(text: &str, id: u32) -> bool {
    let mut in_list = false;
    for word in text
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
    {
        match word {
            "robot" | "robots" => in_list = true,
            "and" if in_list => {}
            number if in_list => match number.parse::<u32>() {
                Ok(n) if n == id => return true,
                Ok(_) => {}
                Err(_) => in_list = false,
            },
            _ => {}
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(id: u32) -> RobotFacts {
        RobotFacts {
            id,
            link: LinkStateView::Online,
            pose_age_ms: Some(40.0),
            formation: None,
            observed_only: false,
        }
    }

    #[test]
    fn a_robot_without_a_serial_port_is_observed_while_seen_and_lost_when_not() {
        let mut r = robot(1);
        r.observed_only = true;
        r.link = LinkStateView::Offline;
        let s = statuses(false, &[r], &[], &Duties::default());
        assert_eq!(s[0].status, RobotStatus::Observed);
        assert!(
            s[0].reason
                .as_deref()
                .is_some_and(|w| w.contains("no serial port"))
        );
        r.pose_age_ms = Some(5000.0);
        assert_eq!(status_of(&[r], &[], &Duties::default()), RobotStatus::Lost);
        let s = statuses(true, &[r], &[], &Duties::default());
        assert_eq!(s[0].status, RobotStatus::Estopped);
    }

    fn formation(id: u64, state: FormationState, members: &[u32]) -> FormationFacts<'static> {
        FormationFacts {
            id,
            state,
            members: members.to_vec(),
            blocked: None,
            paused_for: None,
        }
    }

    fn statuses(
        estop: bool,
        robots: &[RobotFacts],
        formations: &[FormationFacts<'_>],
        duties: &Duties,
    ) -> Vec<StatusReport> {
        robot_statuses(&FleetFacts {
            estop,
            pose_limit_ms: 250.0,
            robots,
            formations,
            duties,
        })
    }

    fn status_of(
        robots: &[RobotFacts],
        formations: &[FormationFacts<'_>],
        d: &Duties,
    ) -> RobotStatus {
        statuses(false, robots, formations, d)[0].status
    }

    #[test]
    fn a_robot_in_nothing_is_idle_without_a_reason() {
        let s = statuses(false, &[robot(1)], &[], &Duties::default());
        assert_eq!(
            s,
            vec![StatusReport {
                status: RobotStatus::Idle,
                reason: None
            }]
        );
    }

    #[test]
    fn estop_wins_over_everything_else() {
        let mut r = robot(1);
        r.link = LinkStateView::Offline;
        r.pose_age_ms = None;
        r.formation = Some(3);
        let mut f = formation(3, FormationState::Running, &[1]);
        f.blocked = Some("no distance gained");
        let s = statuses(true, &[r, robot(2)], &[f], &Duties::default());
        assert!(s.iter().all(|s| s.status == RobotStatus::Estopped), "{s:?}");
        assert_eq!(s[0].reason.as_deref(), Some("emergency stop engaged"));
    }

    #[test]
    fn offline_wins_over_lost_and_lost_over_blocked() {
        let mut r = robot(1);
        r.link = LinkStateView::Offline;
        r.pose_age_ms = Some(5000.0);
        let s = statuses(false, &[r], &[], &Duties::default());
        assert_eq!(s[0].status, RobotStatus::Offline);
        assert_eq!(s[0].reason.as_deref(), Some("link offline"));

        let mut r = robot(1);
        r.pose_age_ms = Some(5000.0);
        r.formation = Some(3);
        let mut f = formation(3, FormationState::Running, &[1]);
        f.blocked = Some("no distance gained");
        let s = statuses(false, &[r], &[f], &Duties::default());
        assert_eq!(s[0].status, RobotStatus::Lost);
        assert_eq!(s[0].reason.as_deref(), Some("pose 5.0 s old"));
    }

    #[test]
    fn lost_means_older_than_the_pose_limit_or_never_seen() {
        let mut r = robot(1);
        r.pose_age_ms = Some(250.0);
        assert_eq!(status_of(&[r], &[], &Duties::default()), RobotStatus::Idle);
        r.pose_age_ms = Some(251.0);
        assert_eq!(status_of(&[r], &[], &Duties::default()), RobotStatus::Lost);
        r.pose_age_ms = None;
        let s = statuses(false, &[r], &[], &Duties::default());
        assert_eq!(s[0].status, RobotStatus::Lost);
        assert_eq!(s[0].reason.as_deref(), Some("not seen by the camera yet"));
    }

    #[test]
    fn a_blocked_formation_or_task_blocks_and_wins_over_moves_and_driving() {
        let mut r = robot(1);
        r.formation = Some(3);
        let mut f = formation(3, FormationState::Running, &[1]);
        f.blocked = Some("robot 4 at (0,3) stands on the route");
        let mut d = Duties::default();
        d.moves.insert(
            1,
            RunnerMove {
                purpose: MovePurpose::Yield,
                formation: 3,
                target: [1, 1],
            },
        );
        let s = statuses(false, &[r], &[f], &d);
        assert_eq!(s[0].status, RobotStatus::Blocked);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("formation 3 blocked: robot 4 at (0,3) stands on the route")
        );

        let mut d = Duties::default();
        d.held.insert(1, 7);
        d.blocked.insert(
            7,
            TaskBlock {
                started: true,
                reason: "the way is reserved".into(),
            },
        );
        let s = statuses(false, &[robot(1)], &[], &d);
        assert_eq!(s[0].status, RobotStatus::Blocked);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("task 7 blocked: the way is reserved")
        );
    }

    #[test]
    fn a_formation_paused_by_the_fleet_for_a_lost_member_blocks_its_other_members() {
        let mut a = robot(1);
        a.formation = Some(3);
        let mut b = robot(2);
        b.formation = Some(3);
        b.pose_age_ms = Some(900.0);
        let mut f = formation(3, FormationState::Paused, &[1, 2]);
        f.paused_for = Some("robot 2 is not seen by the camera");
        let s = statuses(false, &[a, b], &[f], &Duties::default());
        assert_eq!(s[0].status, RobotStatus::Blocked);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("formation 3 paused: robot 2 is not seen by the camera")
        );
        assert_eq!(s[1].status, RobotStatus::Lost);
    }

    #[test]
    fn a_running_formation_held_for_a_lost_or_offline_member_blocks_the_others() {
        let mut a = robot(1);
        a.formation = Some(3);
        let mut b = robot(2);
        b.formation = Some(3);
        b.pose_age_ms = Some(900.0);
        let f = formation(3, FormationState::Running, &[1, 2]);
        let s = statuses(false, &[a, b], std::slice::from_ref(&f), &Duties::default());
        assert_eq!(s[0].status, RobotStatus::Blocked);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("formation 3 held: robot 2 is lost")
        );
        b.pose_age_ms = Some(10.0);
        b.link = LinkStateView::Offline;
        let s = statuses(false, &[a, b], &[f], &Duties::default());
        assert_eq!(
            s[0].reason.as_deref(),
            Some("formation 3 held: robot 2 is offline")
        );
    }

    #[test]
    fn runner_moves_yield_or_park_and_win_over_driving() {
        let mut r = robot(1);
        r.formation = Some(9);
        let f = formation(9, FormationState::Running, &[1]);
        let mut d = Duties::default();
        d.moves.insert(
            1,
            RunnerMove {
                purpose: MovePurpose::Yield,
                formation: 9,
                target: [2, 5],
            },
        );
        d.blocked.insert(
            6,
            TaskBlock {
                started: false,
                reason: "robot 1 busy".into(),
            },
        );
        d.blocked.insert(
            7,
            TaskBlock {
                started: false,
                reason: "robot 1 at (0,3) stands on the route: moving robot 1 out of the way"
                    .into(),
            },
        );
        let s = statuses(false, &[r], std::slice::from_ref(&f), &d);
        assert_eq!(s[0].status, RobotStatus::Yielding);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("moving out of the way of task 7")
        );
        // No reason names it: the only waiting task is the one, two leave it open.
        d.blocked.remove(&7);
        let s = statuses(false, &[r], std::slice::from_ref(&f), &d);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("moving out of the way of task 6")
        );
        d.blocked.insert(
            8,
            TaskBlock {
                started: false,
                reason: "no route avoids the reserved cells".into(),
            },
        );
        let s = statuses(false, &[r], std::slice::from_ref(&f), &d);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("moving out of the way of another task")
        );
        d.moves.insert(
            1,
            RunnerMove {
                purpose: MovePurpose::Park,
                formation: 9,
                target: [2, 5],
            },
        );
        let s = statuses(false, &[r], std::slice::from_ref(&f), &d);
        assert_eq!(s[0].status, RobotStatus::Parking);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("driving to a parking station at (2,5)")
        );
    }

    #[test]
    fn a_move_of_a_formation_the_robot_is_no_longer_in_is_ignored() {
        let mut d = Duties::default();
        d.moves.insert(
            1,
            RunnerMove {
                purpose: MovePurpose::Park,
                formation: 9,
                target: [2, 5],
            },
        );
        assert_eq!(status_of(&[robot(1)], &[], &d), RobotStatus::Idle);
    }

    #[test]
    fn driving_wins_over_assigned_and_assigned_over_idle() {
        let mut r = robot(1);
        r.formation = Some(3);
        let mut d = Duties::default();
        d.held.insert(1, 7);
        let running = formation(3, FormationState::Running, &[1]);
        let s = statuses(false, &[r], &[running], &d);
        assert_eq!(s[0].status, RobotStatus::Driving);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("driving in formation 3 for task 7")
        );
        let paused = formation(3, FormationState::Paused, &[1]);
        let s = statuses(false, &[r], &[paused], &d);
        assert_eq!(s[0].status, RobotStatus::Assigned);
        assert_eq!(
            s[0].reason.as_deref(),
            Some("in formation 3 (paused) for task 7")
        );
        let created = formation(3, FormationState::Created, &[1]);
        let s = statuses(false, &[r], &[created], &Duties::default());
        assert_eq!(s[0].status, RobotStatus::Assigned);
        assert_eq!(s[0].reason.as_deref(), Some("in formation 3 (not started)"));
        let s = statuses(false, &[robot(1)], &[], &d);
        assert_eq!(s[0].status, RobotStatus::Assigned);
        assert_eq!(s[0].reason.as_deref(), Some("held by task 7"));
        // A queued task's wait reason does not block a robot it does not hold.
        d.held.clear();
        d.blocked.insert(
            7,
            TaskBlock {
                started: false,
                reason: "robot 1 stands on the route".into(),
            },
        );
        assert_eq!(status_of(&[robot(1)], &[], &d), RobotStatus::Idle);
    }

    #[test]
    fn an_ended_formation_counts_as_none() {
        let mut r = robot(1);
        r.formation = Some(3);
        let done = formation(3, FormationState::Completed, &[1]);
        assert_eq!(
            status_of(&[r], &[done], &Duties::default()),
            RobotStatus::Idle
        );
    }

    #[test]
    fn names_robot_reads_robot_lists() {
        assert!(names_robot("robot 1 at (0,3) stands on the route", 1));
        assert!(!names_robot("robot 1 at (0,3) stands on the route", 3));
        assert!(!names_robot("robot 12 stands on the route", 1));
        assert!(names_robot("safety filter holding robots 2, 3 and 4", 4));
        assert!(names_robot("moving robot 2, 5 out of the way", 5));
        assert!(!names_robot("formation 5 is blocked", 5));
    }

    #[test]
    fn status_names_are_the_json_names() {
        use RobotStatus::*;
        for s in [
            Estopped, Offline, Lost, Blocked, Yielding, Parking, Driving, Assigned, Idle,
        ] {
            let json = serde_json::to_value(s).expect("serialises");
            assert_eq!(json, serde_json::Value::from(s.as_str()));
        }
    }

    #[test]
    fn needs_operator_is_exactly_the_four_trouble_statuses() {
        use RobotStatus::*;
        for s in [Estopped, Offline, Lost, Blocked] {
            assert!(s.needs_operator(), "{s:?}");
        }
        for s in [Yielding, Parking, Driving, Assigned, Idle] {
            assert!(!s.needs_operator(), "{s:?}");
        }
    }
}
