//! The task runner: turns accepted [`TaskSpec`]s into formations driving reserved routes.
//!
//! One async worker is driven by the fleet's event stream: it runs a pass at once when a
//! formation starts, pauses, resumes, completes or aborts, on a fault or its recovery, on the
//! e-stop ([`wakes_runner`]), when a task is submitted, cancelled or resumed, and when a
//! blocked task's retry falls due; and every [`PASS_PERIOD`] when nothing happens, for its
//! time limits. A pass
//! 1. follows every running task's formation: progress, phase ends, pauses and resumes done
//!    on the formation (e-stop, operator), aborts (the task fails), and the progress
//!    watchdog: a formation that gains no ground is aborted and its task `blocked`;
//! 2. retries every blocked task (at most once a second): it is planned again from where its
//!    robots stand, idle robots standing on its route are moved out of the way (a *yield*
//!    move to the nearest free cell off the route), and after `tasks.recovery_limit_s`
//!    without recovering it fails with the reason;
//! 3. runs the queue policy ([`plan_starts`]) over the queued tasks and starts those that may
//!    start;
//! 4. sends robots whose task is over to the nearest free parking station (`tasks.idle`).
//!
//! Every leg (to the pickup, to the drop-off, back) is planned when it starts, from where the
//! robots stand then: the robot nearest the leg's target along the map's corridors leads,
//! the others follow in that order, and every robot outside the formation is an obstacle
//! ([`Fleet::create_route_chain`]). A task that cannot reach its places on the map at all
//! fails (`unroutable`) instead of waiting for ever.
//!
//! Every change is committed to the store (through [`Persist`]) before an API command
//! answers; state changes go out as `task_changed` events. A task the store paused at a
//! restart (robots may have moved) is replanned from where its robots stand when resumed.

use crate::config::IdlePolicy;
use crate::fleet::error::FleetError;
use crate::fleet::law::DEFAULT_TOLERANCES;
use crate::fleet::model::{
    Direction, FormationRequest, FormationView, MemberRequest, RobotView, RouteRequest, Tolerances,
};
use crate::fleet::persist::{Persist, PersistError, formation_record, route_record};
use crate::fleet::routing;
use crate::fleet::runs::RunRegistry;
use crate::fleet::runtime::Fleet;
use crate::fleet::telemetry::{EventKind, FormationState, LinkStateView};
use crate::map::{Cell, Grid};
use crate::paging::{self, Page};
use crate::pose::Point;
use crate::store::{StoreError, now_ms};
use crate::task::assembly;
use crate::task::listing::{self, TaskFilter};
use crate::task::{
    Decision, FleetView, PauseCause, Phase, QueueEntry, RobotChoice, RobotStatus, Task, TaskError,
    TaskEvent, TaskId, TaskSpec, TaskState, TaskTimes, WaitReason, corridor_distance_on,
    plan_starts,
};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{Mutex, Notify, broadcast};
use tokio_util::sync::CancellationToken;
use utoipa::ToSchema;

/// How often the runner passes when no event wakes it: the clock of its time limits (retries,
/// the recovery and traffic limits, cooldowns) and of robots coming into view.
pub const PASS_PERIOD: Duration = Duration::from_secs(1);
/// Whether a fleet event can change what the task runner decides: everything but a route
/// point reached (progress within a leg) and a task change (the runner's own).
pub fn wakes_runner(event: &EventKind) -> bool {
    !matches!(
        event,
        EventKind::WaypointReached { .. } | EventKind::TaskChanged { .. }
    )
}

/// A pose older than this makes a robot unavailable for new tasks, ms.
pub const FRESH_POSE_MS: f64 = 1000.0;
/// A blocked task is planned again at most this often.
pub const BLOCKED_RETRY: Duration = Duration::from_secs(1);
/// How close a robot moving aside or to parking comes to its cell's centre, metres: a
/// robot inside `cota_xy` (10 cm) of a centre can still cover the next cell, and would
/// stand in the way of routes through it.
pub const MOVE_TOLERANCE_M: f64 = 0.04;
/// How many robots deep one yield may push: a robot whose way out is blocked by idle
/// robots pushes them on first, and so on.
pub const PUSH_DEPTH: usize = 4;
/// Attempts to send an idle robot to parking before it is left where it stands.
pub const PARK_ATTEMPTS: u32 = 3;
/// Yield moves of one robot blocked in a row after which it is not sent on another for
/// [`YIELD_COOLDOWN`]: moves that keep being blocked (two robots in one cell, each in the
/// other's way) would otherwise go on for ever, and the tasks waiting for them never fail.
pub const MAX_BLOCKED_YIELDS: u32 = 2;
/// How long a robot whose yield moves kept being blocked is left where it stands (longer
/// than `tasks.recovery_limit_s`'s default, so that a queued task waiting only for it fails
/// with its reason, see `TaskRunner::pass`).
pub const YIELD_COOLDOWN: Duration = Duration::from_secs(60);
/// Yield moves one robot may complete within [`YIELD_COOLDOWN`] before it is left where it
/// stands until that window has passed: two waiting tasks whose ways cross can send the
/// same robot from one's way into the other's and back for ever (a 200-task soak on
/// environment 1, seed 9, moved robot 2 ten times in 300 s while both tasks stayed queued).
pub const MAX_YIELDS_PER_COOLDOWN: usize = 4;
/// Assembly moves a task's pickup leg may make per member before its formation drives from
/// where the members stand (so that members that cannot get closer do not move for ever).
pub const MAX_ASSEMBLY_MOVES: usize = 2;
/// Consecutive members of a standing task at most this many grid steps apart keep the cells
/// between them free of robots moved out of other tasks' way.
pub const GAP_STEPS: u32 = 4;

/// A task as the API returns it (`GET /api/v1/tasks/{id}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TaskView {
    /// Task id.
    pub id: TaskId,
    /// What was asked.
    pub spec: TaskSpec,
    /// `queued`, `planning`, `running`, `paused`, `completed`, `failed` or `aborted`.
    pub state: TaskState,
    /// Current phase, route points reached, overall fraction.
    pub progress: crate::task::Progress,
    /// Assigned robots, leader first (empty until planned).
    pub robots: Vec<u32>,
    /// Reserved routes of the task (empty until planned; released at the end).
    pub route_ids: Vec<u64>,
    /// The formation driving the current leg, if any.
    pub formation_id: Option<u64>,
    /// Timestamps, ms since the Unix epoch.
    pub times: TaskTimes,
    /// Why it failed (state `failed`).
    pub failure: Option<String>,
    /// Why it is paused (state `paused`).
    pub pause_cause: Option<PauseCause>,
    /// Why it waits (state `queued`), structured.
    pub wait_reason: Option<WaitReason>,
    /// Why it waits, as a sentence ("robots 2, 3 busy").
    pub wait_message: Option<String>,
    /// The `Idempotency-Key` it was submitted with, if any.
    pub idempotency_key: Option<String>,
}

/// The answer to a task submission.
#[derive(Debug, Clone, PartialEq)]
pub struct Submitted {
    /// The task.
    pub view: TaskView,
    /// Whether an earlier request with the same idempotency key created it (nothing new
    /// was created).
    pub replayed: bool,
}

/// Why a task command was refused.
#[derive(Debug, thiserror::Error)]
pub enum TaskCommandError {
    /// The spec does not fit the map or fleet (422 with the task error's code).
    #[error(transparent)]
    Invalid(#[from] TaskError),
    /// Not found, or not allowed in the task's state.
    #[error(transparent)]
    Fleet(#[from] FleetError),
    /// The database did not take the change (nothing was acknowledged).
    #[error(transparent)]
    Persist(#[from] PersistError),
}

impl From<StoreError> for TaskCommandError {
    fn from(e: StoreError) -> Self {
        Self::Persist(PersistError::Store(e))
    }
}

#[derive(Debug, Clone)]
struct Entry {
    task: Task,
    formation: Option<u64>,
    /// When the task was first blocked since it last made progress (fleet clock).
    blocked_since: Option<Instant>,
    /// When a blocked task is planned again next.
    retry_at: Option<Instant>,
    /// Since when a queued task has waited for its way while nothing in the fleet drove.
    quiet_since: Option<Instant>,
    /// A blocked task whose way only other formations' reserved routes hold.
    traffic: Option<TrafficWait>,
    /// When the last traffic this blocked task waited for stopped driving: its recovery
    /// limit runs from then, not from when it was first blocked (see
    /// [`Entry::end_traffic`]).
    traffic_ended: Option<Instant>,
    /// The member driving alone to gather near the pickup (see [`crate::task::assembly`]).
    assembling: Option<u32>,
    /// Assembly moves made in this task's pickup leg (at most [`MAX_ASSEMBLY_MOVES`] per
    /// member).
    assembly_moves: usize,
}

/// A started task waiting for the reserved routes in its way to be released.
#[derive(Debug, Clone)]
struct TrafficWait {
    /// The reserved routes in its way.
    routes: Vec<u64>,
    /// When one of their formations was last seen driving (fleet clock).
    moving_at: Instant,
}

impl Entry {
    /// The task no longer waits for traffic (its way is now held by something else, or
    /// free): the time traffic was last seen driving is kept, so that the recovery limit for
    /// the new cause counts from then. A task that waited out a long formation ahead is not
    /// failed a second after it passes for having been blocked long.
    fn end_traffic(&mut self) {
        if let Some(t) = self.traffic.take() {
            self.traffic_ended = Some(
                self.traffic_ended
                    .map_or(t.moving_at, |e| e.max(t.moving_at)),
            );
        }
    }

    /// The task gained ground (a route point, or a leg ended): nothing blocks it any more.
    fn clear_block(&mut self) {
        self.blocked_since = None;
        self.traffic = None;
        self.traffic_ended = None;
    }

    /// Where the recovery limit of a task blocked since `since`, and not waiting for
    /// traffic now, runs from: `since`, or when the traffic it waited for last drove.
    fn recovery_from(&self, since: Instant) -> Instant {
        self.traffic_ended.map_or(since, |t| t.max(since))
    }

    fn new(task: Task, formation: Option<u64>) -> Self {
        Self {
            task,
            formation,
            blocked_since: None,
            retry_at: None,
            quiet_since: None,
            traffic: None,
            traffic_ended: None,
            assembling: None,
            assembly_moves: 0,
        }
    }
}

/// Why a robot drives on its own, outside any task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MoveKind {
    /// Out of a task's way.
    Yield,
    /// To a parking station, its task over.
    Park,
}

/// A single-robot formation the runner drives on its own account.
#[derive(Debug, Clone, Copy)]
struct Move {
    kind: MoveKind,
    formation: u64,
    route: u64,
    target: Cell,
}

/// How much further apart than the safety filter's distance `D_s` two standing robots must
/// be for the runner to leave them where they are, metres ([`TaskRunner::separate_close`]).
pub const SEPARATION_MARGIN_M: f64 = 0.03;

/// Yield and park moves, and the robots waiting to park (with the attempts made).
#[derive(Debug, Default)]
struct Moves {
    active: BTreeMap<u32, Move>,
    to_park: BTreeMap<u32, u32>,
    /// Robots that started tasks keep (see [`held_robots`]), as of the last pass.
    held: BTreeMap<u32, TaskId>,
    /// Those of them whose task is blocked with no formation, or that wait while another
    /// member of their task drives alone to assemble: they stand still, and an older task
    /// may move them out of its way (their task replans from where they end).
    standing: BTreeSet<u32>,
    /// The corridor between consecutive standing members of each such task: no robot is
    /// moved into it out of another task's way (it would be boxed in between them).
    gaps: Vec<Cell>,
    /// Per robot: its recent yield moves.
    yields: BTreeMap<u32, YieldHistory>,
}

/// One robot's recent yield moves: whether it is left where it stands for a while
/// ([`YieldHistory::cooling`]).
#[derive(Debug, Default, Clone, PartialEq)]
struct YieldHistory {
    /// Yield moves blocked in a row, and when the last one was.
    blocked: Option<(u32, Instant)>,
    /// When its yield moves of the last [`YIELD_COOLDOWN`] were completed.
    completed: Vec<Instant>,
}

impl YieldHistory {
    /// A yield move of the robot's was blocked (and aborted) at `now`.
    fn record_blocked(&mut self, now: Instant) {
        let n = self.blocked.map_or(0, |(n, _)| n);
        self.blocked = Some((n + 1, now));
    }

    /// A move of the robot's was completed at `now` (`a_yield`: a move out of a task's way,
    /// else a move to parking): its blocked moves no longer count.
    fn record_completed(&mut self, now: Instant, a_yield: bool) {
        self.blocked = None;
        if a_yield {
            self.completed
                .retain(|at| now.saturating_duration_since(*at) < YIELD_COOLDOWN);
            self.completed.push(now);
        }
    }

    /// Whether the robot's yield moves were blocked [`MAX_BLOCKED_YIELDS`] times in a row
    /// within the last [`YIELD_COOLDOWN`], or [`MAX_YIELDS_PER_COOLDOWN`] of them completed
    /// within it: it is not asked to move again until then.
    fn cooling(&self, now: Instant) -> bool {
        let recent = |at: Instant| now.saturating_duration_since(at) < YIELD_COOLDOWN;
        let blocked = self
            .blocked
            .is_some_and(|(n, at)| n >= MAX_BLOCKED_YIELDS && recent(at));
        let completed = self.completed.iter().filter(|at| recent(**at)).count();
        blocked || completed >= MAX_YIELDS_PER_COOLDOWN
    }
}

/// The robots of tasks that have started and not ended (planning, running, paused,
/// blocked): not free for other tasks, and never moved aside for them.
fn held_robots(tasks: &BTreeMap<TaskId, Entry>) -> BTreeMap<u32, TaskId> {
    tasks
        .values()
        .filter(|e| {
            matches!(
                e.task.state,
                TaskState::Planning | TaskState::Running | TaskState::Paused | TaskState::Blocked
            )
        })
        .flat_map(|e| e.task.robots.iter().map(move |r| (*r, e.task.id)))
        .collect()
}

/// The held robots of blocked tasks without a formation, and the members of assembling
/// tasks that wait for the one driving (see [`Moves::standing`]).
fn standing_robots(tasks: &BTreeMap<TaskId, Entry>) -> BTreeSet<u32> {
    tasks
        .values()
        .filter(|e| {
            (e.task.state == TaskState::Blocked && e.formation.is_none()) || e.assembling.is_some()
        })
        .flat_map(|e| {
            e.task
                .robots
                .iter()
                .copied()
                .filter(move |r| e.assembling != Some(*r))
        })
        .collect()
}

impl Entry {
    fn view(&self) -> TaskView {
        let t = &self.task;
        TaskView {
            id: t.id,
            spec: t.spec.clone(),
            state: t.state,
            progress: t.progress.clone(),
            robots: t.robots.clone(),
            route_ids: t.route_ids.clone(),
            formation_id: self.formation,
            times: t.times,
            failure: t.failure.clone(),
            pause_cause: t.pause_cause,
            wait_reason: t.wait_reason.clone(),
            wait_message: t.wait_reason.as_ref().map(|r| r.to_string()),
            idempotency_key: t.idempotency_key.clone(),
        }
    }
}

struct Inner {
    fleet: Arc<Fleet>,
    persist: Persist,
    registry: RunRegistry,
    tasks: Mutex<BTreeMap<TaskId, Entry>>,
    moves: std::sync::Mutex<Moves>,
    wake: Notify,
}

/// The task runner; cheap to clone (shared state).
#[derive(Clone)]
pub struct TaskRunner {
    inner: Arc<Inner>,
}

/// A leg to drive: from the leader's cell to the phase's target.
pub type Leg = (Cell, Cell);

/// The leg a task drives in `phase`, with its robots' cells: the robots ordered by their
/// distance along the map's corridors to the phase's target (the nearest leads; ties by
/// straight-line distance, then id), and the leg as the leader's cell and the target —
/// `None` when the leader already stands on it (the phase is done). Robots without a cell
/// are refused.
pub fn plan_leg(
    phase: Phase,
    from: Cell,
    to: Cell,
    robots: &[(u32, Cell)],
    grid: &Grid,
) -> Result<(Vec<u32>, Option<Leg>), String> {
    let target = match phase {
        Phase::ToPickup | Phase::Return => from,
        Phase::ToDropoff => to,
    };
    let steps = crate::plan::distances_to(grid, target);
    let goal_m = grid.cell_center_m(target);
    let mut ordered: Vec<(u32, Cell)> = robots.to_vec();
    ordered.sort_by(|a, b| {
        let sa = steps
            .get(grid.index(a.1))
            .copied()
            .flatten()
            .unwrap_or(u32::MAX);
        let sb = steps
            .get(grid.index(b.1))
            .copied()
            .flatten()
            .unwrap_or(u32::MAX);
        let da = grid.cell_center_m(a.1).distance(goal_m);
        let db = grid.cell_center_m(b.1).distance(goal_m);
        sa.cmp(&sb).then(da.total_cmp(&db)).then(a.0.cmp(&b.0))
    });
    let Some(&(_, lead)) = ordered.first() else {
        return Err("the task has no robots".into());
    };
    let leg = (lead != target).then_some((lead, target));
    Ok((ordered.into_iter().map(|(id, _)| id).collect(), leg))
}

/// The formation request of one leg: members in the task's order (leader first), each
/// `offset_m` behind the one ahead (Δ = 0, −d, −2d, … along the route).
pub fn leg_request(task: &Task, route_id: u64) -> FormationRequest {
    let robots = &task.robots;
    FormationRequest {
        route_id,
        members: robots
            .iter()
            .enumerate()
            .map(|(k, id)| MemberRequest {
                robot_id: *id,
                offset_m: -(k as f64) * task.spec.offset_m,
                gains: None,
            })
            .collect(),
        topology: Some(task.spec.topology),
        links: None,
        coupling: None,
        tolerances: None,
        direction: Some(Direction::Forward),
    }
}

/// The request of a single robot's own move along `route_id`.
fn move_request(robot: u32, route_id: u64) -> FormationRequest {
    FormationRequest {
        route_id,
        members: vec![MemberRequest {
            robot_id: robot,
            offset_m: 0.0,
            gains: None,
        }],
        topology: None,
        links: None,
        coupling: None,
        tolerances: Some(Tolerances {
            xy_m: MOVE_TOLERANCE_M,
            ..DEFAULT_TOLERANCES
        }),
        direction: Some(Direction::Forward),
    }
}

fn robot_status(r: &RobotView, task_of: &BTreeMap<u64, TaskId>) -> RobotStatus {
    if let Some(f) = r.formation_id {
        return RobotStatus::Busy {
            task: task_of.get(&f).copied(),
        };
    }
    match (r.link, r.pose, r.pose_age_ms) {
        (LinkStateView::Online, Some(p), Some(age)) if age <= FRESH_POSE_MS => RobotStatus::Free {
            position: Point::new(p.x, p.y),
        },
        _ => RobotStatus::Offline,
    }
}

impl TaskRunner {
    /// A runner over `fleet`, committing to `persist`, naming runs in `registry`.
    pub fn new(fleet: Arc<Fleet>, persist: Persist, registry: RunRegistry) -> Self {
        Self {
            inner: Arc::new(Inner {
                fleet,
                persist,
                registry,
                tasks: Mutex::new(BTreeMap::new()),
                moves: std::sync::Mutex::new(Moves::default()),
                wake: Notify::new(),
            }),
        }
    }

    /// Puts back the tasks the store recovered, with the formations of those not ended
    /// (task id → formation id, already restored in the fleet).
    pub async fn restore(&self, tasks: Vec<Task>, formations: &[(TaskId, u64)]) {
        let mut map = self.inner.tasks.lock().await;
        for task in tasks {
            let formation = if task.state.is_terminal() {
                None
            } else {
                formations
                    .iter()
                    .filter(|(t, _)| *t == task.id)
                    .map(|(_, f)| *f)
                    .max()
            };
            if let Some(f) = formation {
                self.inner.registry.register(f, task.id);
            }
            map.insert(task.id, Entry::new(task, formation));
        }
    }

    /// Runs passes until `cancel`: on each fleet event that [`wakes_runner`], on each task
    /// command, and every [`PASS_PERIOD`] otherwise.
    pub async fn run(self, cancel: CancellationToken) {
        let mut events = self.inner.fleet.subscribe_events();
        let mut interval = tokio::time::interval(PASS_PERIOD);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut due: Option<Instant> = None;
        loop {
            // A retry falls due on the fleet's clock; the server's is the system clock.
            let wait = due.map(|t| t.saturating_duration_since(self.inner.fleet.now()));
            tokio::select! {
                _ = cancel.cancelled() => break,
                _ = interval.tick() => {}
                _ = tokio::time::sleep(wait.unwrap_or(PASS_PERIOD)), if wait.is_some() => {}
                _ = self.inner.wake.notified() => {}
                event = events.recv() => match event {
                    Ok(e) if !wakes_runner(&e.event) => continue,
                    // A lagged receiver lost events: a pass catches up on all of them.
                    Ok(_) | Err(broadcast::error::RecvError::Lagged(_)) => {}
                    Err(broadcast::error::RecvError::Closed) => break,
                },
            }
            // Events that came together make one pass.
            while events.try_recv().is_ok() {}
            due = self.pass().await;
            interval.reset();
        }
    }

    /// Every task, by id.
    pub async fn list(&self) -> Vec<TaskView> {
        self.inner
            .tasks
            .lock()
            .await
            .values()
            .map(Entry::view)
            .collect()
    }

    /// One task.
    pub async fn get(&self, id: TaskId) -> Result<TaskView, TaskCommandError> {
        self.inner
            .tasks
            .lock()
            .await
            .get(&id)
            .map(Entry::view)
            .ok_or_else(|| FleetError::not_found("task", id).into())
    }

    /// Accepts a task: validated against the map and fleet, stored (queued) before this
    /// returns; the runner starts it as soon as the queue policy allows.
    pub async fn submit(&self, spec: TaskSpec) -> Result<TaskView, TaskCommandError> {
        Ok(self.submit_keyed(spec, None).await?.view)
    }

    /// Submits a task under the client's idempotency key `key`: the first request with a
    /// key is accepted as by [`TaskRunner::submit`] (the key stored with the task); a later
    /// one with the same key and the same spec gets that task back, whatever its state, and
    /// creates nothing (`replayed`); the same key with another spec is refused (422
    /// `idempotency_key_reused`). A key is free again once its task is pruned.
    pub async fn submit_keyed(
        &self,
        spec: TaskSpec,
        key: Option<String>,
    ) -> Result<Submitted, TaskCommandError> {
        let fleet = &self.inner.fleet;
        let mut tasks = self.inner.tasks.lock().await;
        if let Some(key) = &key
            && let Some(entry) = tasks
                .values()
                .find(|e| e.task.idempotency_key.as_ref() == Some(key))
        {
            if entry.task.spec != spec {
                return Err(FleetError::invalid(
                    "idempotency_key_reused",
                    format!(
                        "Idempotency-Key {key:?} was used for task {} with another request; \
                         send a new key for a new task",
                        entry.task.id
                    ),
                )
                .into());
            }
            return Ok(Submitted {
                view: entry.view(),
                replayed: true,
            });
        }
        if let RobotChoice::Ids(ids) = &spec.robots
            && let Some(&id) = ids.iter().find(|&&id| fleet.is_observed_only(id))
        {
            return Err(TaskError::ObservedRobot { id }.into());
        }
        let grid = fleet.grid();
        let drivable = fleet.drivable_robots();
        spec.validate(&grid, &drivable)?
            .check_room(&grid, drivable.len())?;
        let task = self
            .inner
            .persist
            .call(move |s| s.insert_keyed_task(&spec, key.as_deref(), now_ms()))
            .await?;
        let entry = Entry::new(task, None);
        let view = entry.view();
        tasks.insert(view.id, entry);
        drop(tasks);
        self.changed(&view);
        self.inner.wake.notify_one();
        Ok(Submitted {
            view,
            replayed: false,
        })
    }

    /// One page of the tasks `filter` keeps, in id order, after id `after`, at most `limit`.
    pub async fn list_page(
        &self,
        filter: &TaskFilter,
        after: Option<TaskId>,
        limit: Option<usize>,
    ) -> Page<TaskView> {
        let tasks = self.inner.tasks.lock().await;
        let kept = tasks.values().filter(|e| filter.matches(&e.task));
        let page = paging::page(kept, |e| e.task.id, after, limit);
        Page {
            items: page.items.into_iter().map(Entry::view).collect(),
            next: page.next,
        }
    }

    /// Deletes the tasks that ended at least `age_ms` ago, from the database first and then
    /// from memory (their runs and logged events stay); returns their ids. A refused commit
    /// deletes nothing.
    pub async fn prune(&self, age_ms: u64) -> Result<Vec<TaskId>, TaskCommandError> {
        let before = now_ms().saturating_sub(age_ms);
        let mut tasks = self.inner.tasks.lock().await;
        let ids: Vec<TaskId> = tasks
            .values()
            .filter(|e| listing::prunable(&e.task, before))
            .map(|e| e.task.id)
            .collect();
        if !ids.is_empty() {
            let stored = ids.clone();
            self.inner
                .persist
                .call(move |s| s.delete_tasks(&stored))
                .await?;
            for id in &ids {
                tasks.remove(id);
            }
        }
        Ok(ids)
    }

    /// Cancels a task that has not ended: its formation is aborted (robots stop and are
    /// freed) and its reservation released; stored before this returns.
    pub async fn cancel(&self, id: TaskId) -> Result<TaskView, TaskCommandError> {
        let mut tasks = self.inner.tasks.lock().await;
        let entry = tasks
            .get_mut(&id)
            .ok_or_else(|| FleetError::not_found("task", id))?;
        let mut task = entry.task.clone();
        task.apply(&TaskEvent::Cancel, now_ms())
            .map_err(|e| FleetError::conflict("invalid_state", e.to_string()))?;
        // Stored first, then done: a refused commit leaves the formation and its routes as
        // they were, so memory and database agree.
        let why = format!("task {id} was cancelled");
        let record = self.preview_stop(entry.formation, entry.task.id, &why);
        self.store_teardown(task.route_ids.clone(), record, task.clone())
            .await?;
        self.stop_formation(entry.formation, entry.task.id, &why);
        self.release_routes(&task.route_ids);
        self.park_later(&task.robots);
        entry.task = task;
        entry.formation = None;
        let view = entry.view();
        drop(tasks);
        self.changed(&view);
        self.inner.wake.notify_one();
        Ok(view)
    }

    /// Resumes a paused task: its formation drives on; a task paused by a restart is
    /// replanned from where its robots stand now (back to the queue if they are not free).
    pub async fn resume(&self, id: TaskId) -> Result<TaskView, TaskCommandError> {
        let mut tasks = self.inner.tasks.lock().await;
        let entry = tasks
            .get_mut(&id)
            .ok_or_else(|| FleetError::not_found("task", id))?;
        if entry.task.state != TaskState::Paused {
            return Err(FleetError::conflict(
                "invalid_state",
                format!("cannot resume a task that is {}", entry.task.state),
            )
            .into());
        }
        let fleet = &self.inner.fleet;
        let live = entry.formation.and_then(|f| fleet.formation(f).ok());
        // A formation already running again (resumed by `resume-all` or on its own card)
        // only needs the task to catch up with it.
        let replan = entry.task.pause_cause == Some(PauseCause::Restart)
            || !live.as_ref().is_some_and(|f| {
                matches!(f.state, FormationState::Paused | FormationState::Running)
            });
        if !replan {
            let view = match live {
                Some(f) if f.state == FormationState::Running => f,
                live => fleet.resume_formation(live.map(|f| f.id).unwrap_or_default())?,
            };
            let mut task = entry.task.clone();
            task.apply(&TaskEvent::Resume, now_ms())
                .map_err(|e| FleetError::conflict("invalid_state", e.to_string()))?;
            let record = formation_record(&view, Some(id));
            let stored = task.clone();
            self.inner
                .persist
                .call(move |s| {
                    s.write(|w| {
                        w.put_formation(&record)?;
                        w.put_task(&stored)
                    })
                })
                .await?;
            entry.task = task;
            let out = entry.view();
            drop(tasks);
            self.changed(&out);
            return Ok(out);
        }
        if fleet.health().estop {
            return Err(FleetError::conflict(
                "estop_engaged",
                "the emergency stop is engaged: POST /api/v1/estop/clear first",
            )
            .into());
        }
        // Replan: drop the old formation and routes, then plan from where the robots are.
        let why = format!(
            "task {} resumed: it replans from where its robots stand",
            entry.task.id
        );
        let formation = self.stop_formation(entry.formation, entry.task.id, &why);
        let released = self.release_routes(&entry.task.route_ids);
        let mut task = entry.task.clone();
        task.apply(&TaskEvent::Plan, now_ms())
            .map_err(|e| FleetError::conflict("invalid_state", e.to_string()))?;
        task.route_ids.clear();
        self.store_teardown(released, formation, task.clone())
            .await?;
        entry.task = task;
        entry.formation = None;
        let robots = entry.task.robots.clone();
        let view = self.fleet_view(&tasks);
        // The task's own robots count as free for it (they are held for it).
        let free_for_it = |r: &u32| match view.robots.get(r) {
            Some(RobotStatus::Free { .. }) => true,
            Some(RobotStatus::Busy { task: Some(t) }) => {
                *t == id && fleet.robot(*r).is_ok_and(|v| v.formation_id.is_none())
            }
            _ => false,
        };
        let all_free = robots.iter().all(free_for_it);
        let Some(entry) = tasks.get_mut(&id) else {
            return Err(FleetError::not_found("task", id).into());
        };
        if all_free && !robots.is_empty() {
            self.start(entry, robots).await;
        } else {
            self.wait(
                entry,
                WaitReason::RobotsBusy {
                    robots: robots.iter().copied().filter(|r| !free_for_it(r)).collect(),
                },
            )
            .await;
        }
        let out = entry.view();
        drop(tasks);
        self.changed(&out);
        self.inner.wake.notify_one();
        Ok(out)
    }

    fn changed(&self, view: &TaskView) {
        let message = view
            .failure
            .clone()
            .or_else(|| view.wait_message.clone())
            .or_else(|| view.pause_cause.map(|c| c.describe().to_string()));
        self.inner.fleet.emit_event(EventKind::TaskChanged {
            task_id: view.id,
            state: view.state,
            message,
        });
    }

    /// Aborts the formation if it has not ended, saying `why` ("task 3 is blocked: …");
    /// returns its record to store.
    fn stop_formation(
        &self,
        formation: Option<u64>,
        task: TaskId,
        why: &str,
    ) -> Option<crate::store::FormationRecord> {
        self.formation_end(formation, task, why, true)
    }

    /// The record `stop_formation` will leave, without stopping anything.
    fn preview_stop(
        &self,
        formation: Option<u64>,
        task: TaskId,
        why: &str,
    ) -> Option<crate::store::FormationRecord> {
        self.formation_end(formation, task, why, false)
    }

    /// The record of the formation once ended: aborted now (`abort`), or as an abort would
    /// leave it; as it is if it has already ended.
    fn formation_end(
        &self,
        formation: Option<u64>,
        task: TaskId,
        why: &str,
        abort: bool,
    ) -> Option<crate::store::FormationRecord> {
        let fid = formation?;
        let fleet = &self.inner.fleet;
        let view = match fleet.formation(fid) {
            Ok(f) if !f.state.is_terminal() => if abort {
                fleet.abort_formation_for(fid, why)
            } else {
                fleet.preview_action_for(fid, crate::fleet::lifecycle::FormationAction::Abort, why)
            }
            .ok()?,
            Ok(f) => f,
            Err(_) => return None,
        };
        Some(formation_record(&view, Some(task)))
    }

    /// Releases the routes in the fleet; returns those to delete from the store.
    fn release_routes(&self, routes: &[u64]) -> Vec<u64> {
        for r in routes {
            // Already gone (map replaced) is fine: the reservation is released either way.
            let _ = self.inner.fleet.delete_route(*r);
        }
        routes.to_vec()
    }

    fn fleet_view(&self, tasks: &BTreeMap<TaskId, Entry>) -> FleetView {
        let task_of: BTreeMap<u64, TaskId> = tasks
            .values()
            .filter_map(|e| e.formation.map(|f| (f, e.task.id)))
            .collect();
        let held = held_robots(tasks);
        let all = self.inner.fleet.robots();
        let positions = all
            .iter()
            .filter_map(|r| r.pose.as_ref().map(|p| (r.id, Point::new(p.x, p.y))))
            .collect();
        let robots = all
            .iter()
            .map(|r| match held.get(&r.id) {
                Some(task) => (r.id, RobotStatus::Busy { task: Some(*task) }),
                None => (r.id, robot_status(r, &task_of)),
            })
            .collect();
        let reserved = self
            .inner
            .fleet
            .routes()
            .iter()
            .map(|r| {
                (
                    r.id,
                    r.cells.iter().map(|c| Cell::new(c[0], c[1])).collect(),
                )
            })
            .collect();
        FleetView {
            robots,
            reserved,
            ways: self.started_ways(tasks),
            positions,
        }
    }

    /// The way every started task (planning, running, paused or blocked) has still to drive:
    /// from its member nearest its next stop through the stops of its remaining phases
    /// ([`crate::task::ways`]).
    fn started_ways(&self, tasks: &BTreeMap<TaskId, Entry>) -> BTreeMap<TaskId, BTreeSet<Cell>> {
        let fleet = &self.inner.fleet;
        let grid = fleet.grid();
        let ids = fleet.drivable_robots();
        let mut ways = BTreeMap::new();
        for e in tasks.values() {
            // A task waiting for other formations to pass (traffic) is left out: queued
            // tasks behind it would wait for that traffic too.
            if e.task.state.is_terminal()
                || e.task.state == TaskState::Queued
                || e.traffic.is_some()
            {
                continue;
            }
            let Ok(spec) = e.task.spec.validate(&grid, &ids) else {
                continue;
            };
            let stops = crate::task::ways::stops(&spec, e.task.progress.remaining());
            let standing: Vec<Cell> = e
                .task
                .robots
                .iter()
                .filter_map(|r| fleet.robot_cell(*r))
                .collect();
            let Some(start) = stops
                .first()
                .and_then(|&first| crate::task::ways::nearest_to(&grid, &standing, first))
            else {
                continue;
            };
            ways.insert(
                e.task.id,
                crate::task::ways::way_cells(&grid, start, &stops, &standing),
            );
        }
        ways
    }

    /// Stores the end of a task's formation in one transaction: the released routes are
    /// deleted, the formation's final record (if any) and the task are written.
    async fn store_teardown(
        &self,
        released: Vec<u64>,
        formation: Option<crate::store::FormationRecord>,
        task: Task,
    ) -> Result<(), PersistError> {
        self.inner
            .persist
            .call(move |s| {
                s.write(|w| {
                    for r in &released {
                        w.delete_route(*r)?;
                    }
                    if let Some(f) = &formation {
                        w.put_formation(f)?;
                    }
                    w.put_task(&task)
                })
            })
            .await
    }

    async fn store_task(&self, task: &Task) {
        let t = task.clone();
        if let Err(e) = self.inner.persist.call(move |s| s.put_task(&t)).await {
            tracing::warn!(task = task.id, error = %e, "task state could not be stored");
        }
    }

    async fn fail(&self, entry: &mut Entry, reason: String) {
        let why = format!("task {} failed: {reason}", entry.task.id);
        let formation = self.stop_formation(entry.formation, entry.task.id, &why);
        let released = self.release_routes(&entry.task.route_ids);
        if entry
            .task
            .apply(&TaskEvent::Fail { reason }, now_ms())
            .is_err()
        {
            return;
        }
        entry.formation = None;
        let _ = self
            .store_teardown(released, formation, entry.task.clone())
            .await;
        self.park_later(&entry.task.robots);
        self.changed(&entry.view());
    }

    /// Moves a started task to `blocked` (keeping its robots, in `robots` order) with the
    /// reason; the pass retries it until it recovers or the recovery limit passes.
    async fn block(&self, entry: &mut Entry, reason: String, robots: Vec<u32>) {
        let now = self.inner.fleet.now();
        let same = entry.task.wait_reason.as_ref()
            == Some(&WaitReason::Blocked {
                reason: reason.clone(),
            });
        entry.task.robots = robots;
        if entry
            .task
            .apply(&TaskEvent::Block { reason }, now_ms())
            .is_err()
        {
            return;
        }
        entry.blocked_since.get_or_insert(now);
        entry.retry_at = Some(now + BLOCKED_RETRY);
        if !same {
            self.store_task(&entry.task).await;
            self.changed(&entry.view());
        }
    }

    /// Queues the robots of a task that is over for parking (`tasks.idle = "park"`).
    fn park_later(&self, robots: &[u32]) {
        if self.inner.fleet.config().tasks.idle != IdlePolicy::Park {
            return;
        }
        let mut moves = self.lock_moves();
        for r in robots {
            moves.to_park.entry(*r).or_insert(0);
        }
    }

    /// Records which robots the tasks keep, for this pass's moves.
    fn hold(&self, tasks: &BTreeMap<TaskId, Entry>) {
        let mut moves = self.lock_moves();
        moves.held = held_robots(tasks);
        moves.standing = standing_robots(tasks);
        let fleet = &self.inner.fleet;
        let grid = fleet.grid();
        moves.gaps = tasks
            .values()
            .filter(|e| e.formation.is_none() && !e.task.state.is_terminal())
            .flat_map(|e| {
                let cells: Vec<Cell> = e
                    .task
                    .robots
                    .iter()
                    .filter_map(|r| fleet.robot_cell(*r))
                    .collect();
                let gaps: Vec<Cell> = cells
                    .windows(2)
                    .flat_map(|w| assembly::cells_between(&grid, w[0], w[1], GAP_STEPS))
                    .collect();
                gaps
            })
            .collect();
    }

    fn lock_moves(&self) -> std::sync::MutexGuard<'_, Moves> {
        self.inner.moves.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Starts a single-robot move of `robot` from where it stands to `target`, planned
    /// around every other robot and reservation.
    fn start_move(&self, robot: u32, target: Cell, kind: MoveKind) -> Result<(), FleetError> {
        let fleet = &self.inner.fleet;
        let from = fleet.robot_cell(robot).ok_or_else(|| {
            FleetError::invalid("not_on_map", format!("robot {robot} is not on the map"))
        })?;
        let leg = RouteRequest::between(from, target);
        let route = fleet
            .create_route_chain(&[leg], &[robot])?
            .pop()
            .ok_or_else(|| FleetError::invalid("no_route", "no route planned"))?;
        let started = fleet
            .create_formation(&move_request(robot, route.id))
            .and_then(|f| match fleet.start_formation(f.id) {
                Ok(v) => Ok(v),
                Err(e) => {
                    let _ = fleet.abort_formation(f.id);
                    Err(e)
                }
            });
        match started {
            Ok(f) => {
                self.lock_moves().active.insert(
                    robot,
                    Move {
                        kind,
                        formation: f.id,
                        route: route.id,
                        target,
                    },
                );
                Ok(())
            }
            Err(e) => {
                let _ = fleet.delete_route(route.id);
                Err(e)
            }
        }
    }

    /// Moves the idle robots among `blockers` out of the way of a task whose route (ignoring
    /// robots) is `path` and whose members are `members`: each to the nearest free cell off
    /// that route it can reach. A robot whose way out is itself blocked by idle robots
    /// pushes them on first (down to [`PUSH_DEPTH`] robots deep: in a one-cell corridor the
    /// robots ahead must move further along before it can). Returns the robots now moving
    /// away (started now or before).
    fn request_yields(
        &self,
        requester: TaskId,
        blockers: &[(u32, [u32; 2])],
        path: &[[u32; 2]],
        members: &[u32],
    ) -> Vec<u32> {
        let fleet = &self.inner.fleet;
        let mut avoid: Vec<Cell> = path.iter().map(|c| Cell::new(c[0], c[1])).collect();
        avoid.extend(members.iter().filter_map(|m| fleet.robot_cell(*m)));
        avoid.extend(self.lock_moves().gaps.iter().copied());
        let mut moving = Vec::new();
        let robots: Vec<u32> = blockers.iter().map(|(r, _)| *r).collect();
        self.push_aside(requester, &robots, &mut avoid, members, 0, &mut moving);
        moving
    }

    /// Robots task `requester` may move out of its way: standing still, in no move of the
    /// runner, and in no task — or in a younger task that is blocked and stands (the older
    /// task goes first, so two tasks never push each other's robots back and forth).
    fn idle_robots(&self, requester: TaskId) -> Vec<u32> {
        let moves = self.lock_moves();
        self.inner
            .fleet
            .robots()
            .iter()
            .filter(|r| {
                let free = match moves.held.get(&r.id) {
                    None => true,
                    Some(owner) => *owner > requester && moves.standing.contains(&r.id),
                };
                r.formation_id.is_none() && free && !moves.active.contains_key(&r.id)
            })
            .map(|r| r.id)
            .collect()
    }

    /// [`Self::request_yields`]' recursion: moves each idle robot of `robots` to the
    /// nearest cell off `avoid`, driving through other idle robots' cells where it must and
    /// pushing those robots on (one level deeper) when its move finds them in the way.
    fn push_aside(
        &self,
        requester: TaskId,
        robots: &[u32],
        avoid: &mut Vec<Cell>,
        keep: &[u32],
        depth: usize,
        moving: &mut Vec<u32>,
    ) {
        let fleet = &self.inner.fleet;
        for &robot in robots {
            if self.lock_moves().active.contains_key(&robot) {
                moving.push(robot);
                continue;
            }
            let idle = self.idle_robots(requester);
            if !idle.contains(&robot) || keep.contains(&robot) {
                continue;
            }
            if self.yield_cooling(robot) {
                continue;
            }
            let taken: Vec<Cell> = self
                .lock_moves()
                .active
                .values()
                .map(|m| m.target)
                .collect();
            avoid.extend(taken);
            let movable: Vec<u32> = if depth + 1 < PUSH_DEPTH {
                idle.iter().copied().filter(|r| !keep.contains(r)).collect()
            } else {
                Vec::new()
            };
            // First the nearest cell no robot covers; if its way cannot be cleared, the
            // nearest one a movable robot covers, that robot being pushed on beyond it (in a
            // corridor: the robot ahead moves one cell further, this one into its place).
            let free = fleet.yield_target(robot, avoid, &movable, false);
            let near = fleet.yield_target(robot, avoid, &movable, true);
            let mut targets: Vec<Cell> = free.into_iter().collect();
            targets.extend(near.filter(|n| Some(*n) != free));
            for target in targets {
                if self.try_yield(requester, robot, target, avoid, keep, depth, moving) {
                    break;
                }
            }
        }
    }

    /// One yield of `robot` to `target` for [`Self::push_aside`]: started, or (when idle
    /// robots stand on its way) those pushed on first, one level deeper. Whether the robot
    /// now moves or will once they have.
    #[allow(clippy::too_many_arguments)]
    fn try_yield(
        &self,
        requester: TaskId,
        robot: u32,
        target: Cell,
        avoid: &mut Vec<Cell>,
        keep: &[u32],
        depth: usize,
        moving: &mut Vec<u32>,
    ) -> bool {
        match self.start_move(robot, target, MoveKind::Yield) {
            Ok(()) => {
                self.lock_moves().to_park.remove(&robot);
                avoid.push(target);
                moving.push(robot);
                true
            }
            Err(FleetError::RobotsInTheWay {
                robots: ahead,
                path: way,
                ..
            }) if depth + 1 < PUSH_DEPTH => {
                // Its way out is blocked by idle robots: push them on first, off its way and
                // its target too; it follows on a later pass. A push that moves nobody leaves
                // `avoid` as it was, for the next target to try.
                let kept = avoid.len();
                avoid.extend(way.iter().map(|c| Cell::new(c[0], c[1])));
                avoid.push(target);
                let ahead: Vec<u32> = ahead.iter().map(|(r, _)| *r).collect();
                let mut keep_more = keep.to_vec();
                keep_more.push(robot);
                let before = moving.len();
                self.push_aside(requester, &ahead, avoid, &keep_more, depth + 1, moving);
                if moving.len() > before {
                    moving.push(robot);
                    true
                } else {
                    avoid.truncate(kept);
                    false
                }
            }
            Err(_) => false,
        }
    }

    /// Follows the runner's own moves: ended ones release their route; one the progress
    /// watchdog blocked is aborted (its robot stays where it is).
    fn follow_moves(&self) {
        let fleet = &self.inner.fleet;
        let active: Vec<(u32, Move)> = self
            .lock_moves()
            .active
            .iter()
            .map(|(r, m)| (*r, *m))
            .collect();
        for (robot, m) in active {
            let done = match fleet.formation(m.formation) {
                Ok(f) if f.state.is_terminal() => {
                    if f.state == FormationState::Completed {
                        let now = fleet.now();
                        self.lock_moves()
                            .yields
                            .entry(robot)
                            .or_default()
                            .record_completed(now, m.kind == MoveKind::Yield);
                    }
                    true
                }
                Ok(f) if f.blocked.is_some() => {
                    let _ = fleet.abort_formation(m.formation);
                    if m.kind == MoveKind::Yield {
                        let now = fleet.now();
                        self.lock_moves()
                            .yields
                            .entry(robot)
                            .or_default()
                            .record_blocked(now);
                    }
                    true
                }
                Ok(_) => false,
                Err(_) => true,
            };
            if done {
                let _ = fleet.delete_route(m.route);
                let mut moves = self.lock_moves();
                moves.active.remove(&robot);
                if m.kind == MoveKind::Park
                    && let Some(n) = moves.to_park.get_mut(&robot)
                {
                    *n += 1;
                }
            }
        }
    }

    /// Opens the gap between robots left standing too close (within `D_s` +
    /// [`SEPARATION_MARGIN_M`], as a failed formation or a push can leave them, often in one
    /// cell): an idle robot steps to the neighbouring cell away from the other
    /// ([`routing::separation_target`]). Left so, neither could drive towards the other (the
    /// safety filter holds them) nor be planned round (both cover the same cell), and every
    /// task that needs one of them fails.
    fn separate_close(&self) {
        let fleet = &self.inner.fleet;
        let gap = fleet.config().safety.safety_distance_m + SEPARATION_MARGIN_M;
        let grid = fleet.grid();
        let robots = fleet.robots();
        let at = |r: &RobotView| r.pose.as_ref().map(|p| Point::new(p.x, p.y));
        let mut moved: BTreeSet<u32> = BTreeSet::new();
        for r in robots
            .iter()
            .filter(|r| r.status == crate::fleet::telemetry::RobotStatus::Idle)
        {
            let Some(me) = at(r) else { continue };
            let Some((other_id, other)) = robots
                .iter()
                .filter(|o| o.id != r.id)
                .filter_map(|o| at(o).map(|p| (o.id, p)))
                .filter(|(_, p)| p.distance(me) < gap)
                .min_by(|a, b| a.1.distance(me).total_cmp(&b.1.distance(me)))
            else {
                continue;
            };
            if moved.contains(&other_id) || self.yield_cooling(r.id) {
                continue;
            }
            let (blocked, taken) = {
                let moves = self.lock_moves();
                if moves.held.contains_key(&r.id) || moves.active.contains_key(&r.id) {
                    continue;
                }
                let taken: Vec<Cell> = moves.active.values().map(|m| m.target).collect();
                (fleet.obstacles_for(r.id), taken)
            };
            let free = |c: Cell| blocked.contains(&c) || taken.contains(&c);
            if let Some(target) = routing::separation_target(&grid, me, other, &free, gap)
                && self.start_move(r.id, target, MoveKind::Yield).is_ok()
            {
                moved.insert(r.id);
            }
        }
    }

    /// The robots of `robots` the runner is moving now (out of a task's way, or to park).
    fn moving_aside(&self, robots: &[u32]) -> Vec<u32> {
        let moves = self.lock_moves();
        robots
            .iter()
            .copied()
            .filter(|r| moves.active.contains_key(r))
            .collect()
    }

    /// Whether robot `id` is left where it stands for now ([`YieldHistory::cooling`]).
    fn yield_cooling(&self, id: u32) -> bool {
        let now = self.inner.fleet.now();
        self.lock_moves()
            .yields
            .get(&id)
            .is_some_and(|h| h.cooling(now))
    }

    /// Sends each robot waiting to park, once idle, to the nearest free parking station; a
    /// robot already on one, or after [`PARK_ATTEMPTS`] failed moves, stays.
    fn park_idle(&self) {
        let fleet = &self.inner.fleet;
        let held = self.lock_moves().held.clone();
        let parking = fleet.grid().parking_cells();
        let waiting: Vec<(u32, u32)> = self
            .lock_moves()
            .to_park
            .iter()
            .map(|(r, n)| (*r, *n))
            .collect();
        for (robot, attempts) in waiting {
            if held.contains_key(&robot) || self.lock_moves().active.contains_key(&robot) {
                continue;
            }
            let here = fleet.robot_cell(robot);
            if attempts >= PARK_ATTEMPTS
                || parking.is_empty()
                || here.is_some_and(|c| parking.contains(&c))
            {
                self.lock_moves().to_park.remove(&robot);
                continue;
            }
            if fleet.robot(robot).is_ok_and(|r| r.formation_id.is_some()) {
                continue;
            }
            let taken: Vec<Cell> = self
                .lock_moves()
                .active
                .values()
                .map(|m| m.target)
                .collect();
            match fleet.parking_target(robot, &taken) {
                Some(target) => {
                    if self.start_move(robot, target, MoveKind::Park).is_err()
                        && let Some(n) = self.lock_moves().to_park.get_mut(&robot)
                    {
                        *n += 1;
                    }
                }
                None => {
                    self.lock_moves().to_park.remove(&robot);
                }
            }
        }
    }

    async fn wait(&self, entry: &mut Entry, reason: WaitReason) {
        if entry.task.state == TaskState::Planning {
            let _ = entry.task.apply(&TaskEvent::Wait, now_ms());
        }
        let changed = entry.task.wait_reason.as_ref() != Some(&reason);
        entry.task.wait_reason = Some(reason);
        entry.task.times.updated_ms = now_ms();
        self.store_task(&entry.task).await;
        if changed {
            self.changed(&entry.view());
        }
    }

    /// Starts a task in `planning` with these robots at its current phase: plans the phase's
    /// leg from where the robots stand (phases whose target the leader already stands on are
    /// done), reserves it and starts the formation. Robots in the way are moved aside and the
    /// task is blocked meanwhile; a route taken by other reservations sends a task that has
    /// not started back to the queue (a started one is blocked: it keeps its robots).
    async fn start(&self, entry: &mut Entry, robots: Vec<u32>) {
        let fleet = self.inner.fleet.clone();
        let grid = fleet.grid();
        let resolved = match entry.task.spec.validate(&grid, &fleet.drivable_robots()) {
            Ok(r) => r,
            Err(e) => return self.fail(entry, e.to_string()).await,
        };
        let mut cells = Vec::with_capacity(robots.len());
        for id in &robots {
            match fleet.robot_cell(*id) {
                Some(c) => cells.push((*id, c)),
                None => {
                    return self
                        .fail(entry, format!("robot {id} is not on the map"))
                        .await;
                }
            }
        }
        // A member an earlier task moves out of its way (a standing member may be moved so)
        // is waited for: its move holds it in a formation of its own until it is done.
        let aside: Vec<String> = self
            .moving_aside(&robots)
            .iter()
            .map(u32::to_string)
            .collect();
        if !aside.is_empty() {
            let reason = format!(
                "robot {} moving out of another task's way",
                aside.join(", ")
            );
            if entry.task.times.started_ms.is_none() {
                entry.retry_at = Some(fleet.now() + BLOCKED_RETRY);
                return self.wait(entry, WaitReason::Blocked { reason }).await;
            }
            return self.block(entry, reason, robots).await;
        }
        let mut task = entry.task.clone();
        let gather = match task.progress.phase() {
            Some(Phase::ToPickup) if entry.assembly_moves < MAX_ASSEMBLY_MOVES * cells.len() => {
                self.next_assembly_move(resolved.from, &cells, &grid)
            }
            _ => None,
        };
        let (ordered, (lead, target)) = if let Some((robot, from, to)) = gather {
            (vec![robot], (from, to))
        } else {
            loop {
                let Some(phase) = task.progress.phase() else {
                    // Every phase's target was where the leader stood.
                    entry.task = task;
                    return self.complete(entry, None).await;
                };
                match plan_leg(phase, resolved.from, resolved.to, &cells, &grid) {
                    Ok((ordered, Some(leg))) => break (ordered, leg),
                    Ok((_, None)) => {
                        if let Err(e) = task.progress.finish_phase() {
                            return self.fail(entry, e.to_string()).await;
                        }
                    }
                    Err(m) => return self.fail(entry, m).await,
                }
            }
        };
        let leg = RouteRequest::between(lead, target);
        // A blocked task keeps all its robots, in leg order (an assembly move's too).
        let keep = if gather.is_some() {
            robots.clone()
        } else {
            ordered.clone()
        };
        let routes = match fleet.create_route_chain(std::slice::from_ref(&leg), &ordered) {
            Ok(r) => r,
            Err(FleetError::RobotsInTheWay {
                robots: blockers,
                path,
                message,
            }) => {
                let moving = self.request_yields(entry.task.id, &blockers, &path, &ordered);
                let reason = if moving.is_empty() {
                    message
                } else {
                    let list: Vec<String> = moving.iter().map(|r| r.to_string()).collect();
                    format!("{message}: moving robot {} out of the way", list.join(", "))
                };
                if entry.task.times.started_ms.is_none() {
                    // Not started: it waits in the queue (its robots stay free for others)
                    // while the robots in its way move aside.
                    entry.retry_at = Some(fleet.now() + BLOCKED_RETRY);
                    return self.wait(entry, WaitReason::Blocked { reason }).await;
                }
                entry.task.progress = task.progress;
                entry.end_traffic();
                return self.block(entry, reason, keep).await;
            }
            Err(FleetError::NoPath { .. }) | Err(FleetError::Conflict { .. }) => {
                if crate::plan::steps_between(&grid, lead, target).is_none() {
                    return self
                        .fail(
                            entry,
                            format!(
                                "unroutable: no path on the map from ({},{}) to ({},{})",
                                lead.x, lead.y, target.x, target.y
                            ),
                        )
                        .await;
                }
                if entry.task.times.started_ms.is_none() {
                    entry.retry_at = Some(fleet.now() + BLOCKED_RETRY);
                    return self.wait(entry, WaitReason::NoFreeRoute).await;
                }
                entry.task.progress = task.progress;
                let routes = fleet.routes_in_the_way(lead, target);
                let reason = format!(
                    "the way from ({},{}) to ({},{}) is reserved by {}",
                    lead.x,
                    lead.y,
                    target.x,
                    target.y,
                    self.route_holders(&routes)
                );
                let moving_at = match &entry.traffic {
                    Some(t) if t.routes == routes => t.moving_at,
                    _ => fleet.now(),
                };
                if routes.is_empty() {
                    entry.end_traffic();
                } else {
                    entry.traffic = Some(TrafficWait { routes, moving_at });
                }
                return self.block(entry, reason, keep).await;
            }
            Err(e) => return self.fail(entry, e.to_string()).await,
        };
        task.route_ids = routes.iter().map(|r| r.id).collect();
        let started = match gather {
            // One member drives alone; the task keeps all its robots.
            Some((robot, ..)) => self.start_alone(robot, task.route_ids[0], task.id),
            None => {
                task.robots = ordered;
                self.start_leg(&task)
            }
        };
        let formation = match started {
            Ok(f) => f,
            Err(e) => {
                self.release_routes(&task.route_ids);
                entry.task.robots = task.robots;
                return self.fail(entry, e.to_string()).await;
            }
        };
        match gather {
            Some((robot, ..)) => {
                task.robots = keep;
                entry.assembling = Some(robot);
                entry.assembly_moves += 1;
            }
            None => task.robots = formation.members.iter().map(|m| m.robot_id).collect(),
        }
        if task.apply(&TaskEvent::Start, now_ms()).is_err() {
            return;
        }
        let records: Vec<_> = routes
            .iter()
            .map(|r| route_record(r, Some(task.id)))
            .collect();
        let frec = formation_record(&formation, Some(task.id));
        let stored = task.clone();
        let result = self
            .inner
            .persist
            .call(move |s| {
                s.write(|w| {
                    for r in &records {
                        w.put_route(r)?;
                    }
                    w.put_formation(&frec)?;
                    w.put_task(&stored)
                })
            })
            .await;
        if let Err(e) = result {
            tracing::warn!(task = task.id, error = %e, "task start could not be stored");
        }
        entry.task = task;
        entry.formation = Some(formation.id);
        entry.retry_at = None;
        entry.traffic = None;
        self.changed(&entry.view());
    }

    /// Who holds the reserved routes `routes`, for a blocked task's reason: each route's
    /// formation and its robots (or "other formations" when none is known).
    fn route_holders(&self, routes: &[u64]) -> String {
        let formations = self.inner.fleet.formations();
        let named: Vec<String> = routes
            .iter()
            .filter_map(|id| {
                let f = formations.iter().find(|f| f.route_id == *id)?;
                let robots: Vec<String> =
                    f.members.iter().map(|m| m.robot_id.to_string()).collect();
                let word = if robots.len() == 1 { "robot" } else { "robots" };
                Some(format!("formation {} ({word} {})", f.id, robots.join(", ")))
            })
            .collect();
        if named.is_empty() {
            "other formations".into()
        } else {
            named.join(" and ")
        }
    }

    /// Whether a formation on one of `routes` drives (running, not blocked): the way it
    /// holds will be released when its leg ends.
    fn traffic_moves(&self, routes: &[u64]) -> bool {
        self.inner.fleet.formations().iter().any(|f| {
            routes.contains(&f.route_id)
                && f.state == FormationState::Running
                && f.blocked.is_none()
        })
    }

    /// Creates and starts the formation of the task's current leg (its route).
    fn start_leg(&self, task: &Task) -> Result<FormationView, FleetError> {
        let route = *task
            .route_ids
            .first()
            .ok_or_else(|| FleetError::invalid("no_route", "the task has no route"))?;
        let fleet = &self.inner.fleet;
        let created = match fleet.create_formation(&leg_request(task, route)) {
            // The route goes round an obstacle past a follower: order the members along the
            // route actually planned instead (the robot furthest along it leads).
            Err(FleetError::Invalid {
                code: "member_order",
                ..
            }) => {
                let way: Vec<Point> = fleet
                    .route(route)?
                    .waypoints_m
                    .iter()
                    .map(|w| Point::new(w[0], w[1]))
                    .collect();
                let placed: Vec<(u32, Point)> = task
                    .robots
                    .iter()
                    .filter_map(|id| {
                        let p = fleet.robot(*id).ok()?.pose?;
                        Some((*id, Point::new(p.x, p.y)))
                    })
                    .collect();
                let mut reordered = task.clone();
                reordered.robots = crate::task::order_along_route(&placed, &way);
                fleet.create_formation(&leg_request(&reordered, route))?
            }
            other => other?,
        };
        self.inner.registry.register(created.id, task.id);
        match fleet.start_formation(created.id) {
            Ok(v) => Ok(v),
            Err(e) => {
                let _ = fleet.abort_formation(created.id);
                Err(e)
            }
        }
    }

    /// Creates and starts a single-robot formation of task `task`'s member `robot` on
    /// `route` (an assembly move).
    fn start_alone(
        &self,
        robot: u32,
        route: u64,
        task: TaskId,
    ) -> Result<FormationView, FleetError> {
        let fleet = &self.inner.fleet;
        let created = fleet.create_formation(&move_request(robot, route))?;
        self.inner.registry.register(created.id, task);
        fleet.start_formation(created.id).inspect_err(|_| {
            let _ = fleet.abort_formation(created.id);
        })
    }

    /// The next assembly move of a pickup leg whose members do not stand in a chain: the
    /// member, its cell and where it gathers (see [`crate::task::assembly`]). `None` when
    /// they are assembled, or none can get closer.
    fn next_assembly_move(
        &self,
        pickup: Cell,
        cells: &[(u32, Cell)],
        grid: &Grid,
    ) -> Option<(u32, Cell, Cell)> {
        if cells.len() < 2 {
            return None;
        }
        let (order, _) = plan_leg(Phase::ToPickup, pickup, pickup, cells, grid).ok()?;
        let placed: Vec<(u32, Cell)> = order
            .iter()
            .filter_map(|id| cells.iter().find(|(r, _)| r == id).copied())
            .collect();
        let chain: Vec<Cell> = placed.iter().map(|(_, c)| *c).collect();
        if assembly::is_assembled(grid, &chain) {
            return None;
        }
        let mut towards = pickup;
        for (robot, cell) in placed {
            let obstacles = self.inner.fleet.obstacles_for(robot);
            let target = assembly::gather_target(grid, cell, towards, &obstacles)?;
            if target != cell {
                return Some((robot, cell, target));
            }
            towards = cell;
        }
        None
    }

    /// One pass: follow running tasks and the runner's own moves, retry blocked tasks, start
    /// what the queue allows, send idle robots to parking. Returns when the next pass is due
    /// at the latest: the earliest retry of a blocked task (`None`: on the next event or
    /// [`PASS_PERIOD`]).
    pub async fn pass(&self) -> Option<Instant> {
        self.pass_once().await;
        // Only retries still ahead: one that stays past (a queued task's, or any under the
        // e-stop) waits for the next event or clock pass, not for an immediate one.
        let now = self.inner.fleet.now();
        self.inner
            .tasks
            .lock()
            .await
            .values()
            .filter(|e| !e.task.state.is_terminal())
            .filter_map(|e| e.retry_at)
            .filter(|t| *t > now)
            .min()
    }

    async fn pass_once(&self) {
        let mut tasks = self.inner.tasks.lock().await;
        let fleet = self.inner.fleet.clone();
        let estop = fleet.health().estop;
        self.hold(&tasks);
        self.follow_moves();
        let ids: Vec<TaskId> = tasks.keys().copied().collect();
        for id in ids {
            let Some(entry) = tasks.get_mut(&id) else {
                continue;
            };
            if entry.task.state == TaskState::Blocked && entry.formation.is_none() {
                if !estop {
                    self.retry_blocked(entry).await;
                }
                continue;
            }
            if !matches!(
                entry.task.state,
                TaskState::Running | TaskState::Paused | TaskState::Blocked
            ) {
                continue;
            }
            let Some(fid) = entry.formation else {
                if entry.task.state == TaskState::Running {
                    self.fail(entry, "the task lost its formation".into()).await;
                }
                continue;
            };
            let f = match fleet.formation(fid) {
                Ok(f) => f,
                Err(_) => {
                    if entry.task.state == TaskState::Running {
                        self.fail(entry, format!("formation {fid} is gone")).await;
                    }
                    continue;
                }
            };
            self.follow(entry, &f, estop).await;
        }
        if estop {
            return;
        }
        self.hold(&tasks);
        self.start_queued(&mut tasks).await;
        self.hold(&tasks);
        self.separate_close();
        self.park_idle();
    }

    /// A blocked task without a formation: fails once the recovery limit has passed since
    /// it was first blocked, else (at most every [`BLOCKED_RETRY`]) is planned again.
    async fn retry_blocked(&self, entry: &mut Entry) {
        let now = self.inner.fleet.now();
        let config = &self.inner.fleet.config().tasks;
        let limit = Duration::from_secs_f64(config.recovery_limit_s);
        let traffic_limit = Duration::from_secs_f64(config.traffic_limit_s);
        let since = *entry.blocked_since.get_or_insert(now);
        let waited = now.saturating_duration_since(since);
        // Waiting for formations that drive is traffic, not a fault: the recovery limit runs
        // from when the last of them stopped driving, within the traffic limit in all.
        let stalled_since = match &mut entry.traffic {
            Some(t) if waited < traffic_limit => {
                if self.traffic_moves(&t.routes) {
                    t.moving_at = now;
                }
                t.moving_at.max(since)
            }
            _ => entry.recovery_from(since),
        };
        if now.saturating_duration_since(stalled_since) >= limit
            || waited >= traffic_limit.max(limit)
        {
            let reason = match &entry.task.wait_reason {
                Some(WaitReason::Blocked { reason }) => reason.clone(),
                _ => "blocked".into(),
            };
            return self
                .fail(
                    entry,
                    format!("blocked for {:.0} s: {reason}", waited.as_secs_f64()),
                )
                .await;
        }
        if entry.retry_at.is_some_and(|t| now < t) {
            return;
        }
        // An older task is moving one of its robots out of its way: plan once it stands.
        if !self.moving_aside(&entry.task.robots).is_empty() {
            return;
        }
        let robots = entry.task.robots.clone();
        let reason = entry_block_reason(entry);
        if entry.task.apply(&TaskEvent::Plan, now_ms()).is_err() {
            return;
        }
        // Planning again keeps the blocked reason until a new one replaces it, so that an
        // unchanged reason is not stored and announced again.
        if let Some(reason) = reason {
            entry.task.wait_reason = Some(WaitReason::Blocked { reason });
        }
        self.start(entry, robots).await;
    }

    /// Runs the queue policy over the queued tasks and starts those that may start.
    async fn start_queued(&self, tasks: &mut BTreeMap<TaskId, Entry>) {
        let fleet = self.inner.fleet.clone();
        let grid = fleet.grid();
        let fleet_ids = fleet.drivable_robots();
        let mut entries = Vec::new();
        let queued: Vec<TaskId> = tasks
            .values()
            .filter(|e| e.task.state == TaskState::Queued)
            .map(|e| e.task.id)
            .collect();
        for id in queued {
            let Some(entry) = tasks.get_mut(&id) else {
                continue;
            };
            match QueueEntry::from_task(&entry.task, &grid, &fleet_ids) {
                // A task whose last start found its way blocked retries after
                // [`BLOCKED_RETRY`]; until then it claims no robots or cells in the queue
                // policy, so tasks behind it are not held by a start that will not happen.
                Ok(_) if entry.retry_at.is_some_and(|t| fleet.now() < t) => {}
                Ok(q) => entries.push(q),
                Err(e) => self.fail(entry, e.to_string()).await,
            }
        }
        if entries.is_empty() {
            return;
        }
        let now = fleet.now();
        let limit = Duration::from_secs_f64(fleet.config().tasks.recovery_limit_s);
        // Nothing drives and no blocked task may still recover: a task that waits now waits
        // for something that cannot happen by itself (nothing will move the robots or free
        // the reservations).
        let quiet = !fleet
            .formations()
            .iter()
            .any(|f| f.state == FormationState::Running)
            && !tasks.values().any(|e| e.task.state == TaskState::Blocked);
        for entry in tasks.values_mut() {
            if entry.task.state != TaskState::Queued {
                continue;
            }
            // Offline robots wait for a person, not for the fleet.
            let reason = match &entry.task.wait_reason {
                Some(WaitReason::RobotsOffline { .. }) | None => {
                    entry.quiet_since = None;
                    continue;
                }
                Some(reason) => reason.to_string(),
            };
            if !quiet {
                entry.quiet_since = None;
                continue;
            }
            let since = *entry.quiet_since.get_or_insert(now);
            let waited = now.saturating_duration_since(since);
            if waited >= limit {
                self.fail(
                    entry,
                    format!(
                        "could not start: nothing moved for {:.0} s while it waited ({reason})",
                        waited.as_secs_f64()
                    ),
                )
                .await;
            }
        }
        let view = self.fleet_view(tasks);
        for decision in plan_starts(&entries, &view, corridor_distance_on(&grid)) {
            match decision {
                Decision::Start { task, robots } => {
                    let Some(entry) = tasks.get_mut(&task) else {
                        continue;
                    };
                    if entry.task.state != TaskState::Queued
                        || entry.retry_at.is_some_and(|t| now < t)
                    {
                        continue;
                    }
                    if entry.task.apply(&TaskEvent::Plan, now_ms()).is_err() {
                        continue;
                    }
                    self.start(entry, robots).await;
                }
                Decision::Wait { task, reason } => {
                    let Some(entry) = tasks.get_mut(&task) else {
                        continue;
                    };
                    if entry.task.wait_reason.as_ref() != Some(&reason) {
                        self.wait(entry, reason).await;
                    }
                }
            }
        }
    }

    /// Follows one running, paused or blocked task's formation.
    async fn follow(&self, entry: &mut Entry, f: &FormationView, estop: bool) {
        let now = now_ms();
        match (entry.task.state, f.state) {
            (TaskState::Running, FormationState::Running | FormationState::Paused)
                if f.blocked.is_some() =>
            {
                // The progress watchdog fired: stop this formation and recover from where
                // the robots stand (the pass retries the task).
                let reason = f.blocked.clone().unwrap_or_default();
                let why = format!("task {} is blocked: {reason}", entry.task.id);
                let formation = self.stop_formation(entry.formation, entry.task.id, &why);
                let released = self.release_routes(&entry.task.route_ids);
                let robots = entry.task.robots.clone();
                let mut task = entry.task.clone();
                task.route_ids.clear();
                if task.apply(&TaskEvent::Block { reason }, now).is_err() {
                    return;
                }
                if let Err(e) = self.store_teardown(released, formation, task.clone()).await {
                    tracing::warn!(task = task.id, error = %e, "blocked task could not be stored");
                }
                entry.task = task;
                entry.task.robots = robots;
                entry.formation = None;
                entry.assembling = None;
                let at = self.inner.fleet.now();
                entry.blocked_since.get_or_insert(at);
                entry.retry_at = Some(at + BLOCKED_RETRY);
                self.changed(&entry.view());
            }
            (TaskState::Running, FormationState::Running) => {
                let count = f.waypoint_count;
                let reached = ((f.progress * count as f64).round() as usize).min(count);
                if entry.task.progress.waypoints() != (reached, count)
                    && entry.task.progress.set_waypoints(reached, count).is_ok()
                {
                    entry.task.times.updated_ms = now;
                    entry.clear_block();
                    self.store_task(&entry.task).await;
                }
            }
            (TaskState::Running, FormationState::Paused) => {
                let cause = if estop {
                    PauseCause::Estop
                } else if f.paused_for.is_some() {
                    PauseCause::MemberLost
                } else {
                    PauseCause::Operator
                };
                if entry.task.apply(&TaskEvent::Pause { cause }, now).is_ok() {
                    let rec = formation_record(f, Some(entry.task.id));
                    let stored = entry.task.clone();
                    let _ = self
                        .inner
                        .persist
                        .call(move |s| {
                            s.write(|w| {
                                w.put_formation(&rec)?;
                                w.put_task(&stored)
                            })
                        })
                        .await;
                    self.changed(&entry.view());
                }
            }
            (TaskState::Paused, FormationState::Running) => {
                let resumed = entry.task.apply(&TaskEvent::Resume, now);
                if resumed.is_ok() {
                    self.store_task(&entry.task).await;
                    self.changed(&entry.view());
                }
            }
            (TaskState::Running, FormationState::Completed) => self.advance(entry, f).await,
            (_, FormationState::Aborted) => {
                let reason = f
                    .reason
                    .clone()
                    .unwrap_or_else(|| format!("formation {} was aborted", f.id));
                self.fail(entry, format!("formation {}: {reason}", f.id))
                    .await;
            }
            _ => {}
        }
    }

    /// A leg ended: plan the next one from where the robots stand, or complete the task.
    async fn advance(&self, entry: &mut Entry, done: &FormationView) {
        let mut task = entry.task.clone();
        let done_record = formation_record(done, Some(task.id));
        // An assembly move ends no phase: the pickup leg goes on with the next member.
        let next = if entry.assembling.take().is_some() {
            task.progress.phase()
        } else {
            entry.assembly_moves = 0;
            match task.progress.finish_phase() {
                Ok(n) => n,
                Err(e) => return self.fail(entry, e.to_string()).await,
            }
        };
        entry.clear_block();
        if next.is_none() {
            entry.task = task;
            return self.complete(entry, Some(done_record)).await;
        }
        let released = self.release_routes(&task.route_ids);
        task.route_ids.clear();
        if task.apply(&TaskEvent::Plan, now_ms()).is_err() {
            return;
        }
        if let Err(e) = self
            .store_teardown(released, Some(done_record), task.clone())
            .await
        {
            tracing::warn!(task = task.id, error = %e, "finished leg could not be stored");
        }
        let robots = task.robots.clone();
        entry.task = task;
        entry.formation = None;
        self.start(entry, robots).await;
    }

    /// Completes a task whose phases are all done: releases its routes, stores it, sends its
    /// robots to parking.
    async fn complete(&self, entry: &mut Entry, done: Option<crate::store::FormationRecord>) {
        let mut task = entry.task.clone();
        let released = self.release_routes(&task.route_ids);
        if task.apply(&TaskEvent::Complete, now_ms()).is_err() {
            // Completion is only legal from running: a task whose every phase was already
            // done when it was planned starts and completes at once.
            if task.apply(&TaskEvent::Start, now_ms()).is_err()
                || task.apply(&TaskEvent::Complete, now_ms()).is_err()
            {
                return;
            }
        }
        let _ = self.store_teardown(released, done, task.clone()).await;
        self.park_later(&task.robots);
        entry.task = task;
        entry.formation = None;
        self.changed(&entry.view());
    }

    /// What the runner does with robots, for their status: its own moves, the robots its
    /// started tasks hold, and the tasks that wait (queued or blocked), with why.
    pub async fn duties(&self) -> crate::fleet::status::Duties {
        use crate::fleet::status::{Duties, MovePurpose, RunnerMove, TaskBlock};
        let tasks = self.inner.tasks.lock().await;
        let moves = self.lock_moves();
        let active = moves.active.iter().map(|(r, m)| {
            let purpose = match m.kind {
                MoveKind::Yield => MovePurpose::Yield,
                MoveKind::Park => MovePurpose::Park,
            };
            (
                *r,
                RunnerMove::new(purpose, m.formation, [m.target.x, m.target.y]),
            )
        });
        let waiting = (tasks.values())
            .filter(|e| matches!(e.task.state, TaskState::Queued | TaskState::Blocked));
        let blocked = waiting.filter_map(|e| {
            let started = e.task.state == TaskState::Blocked;
            let why = e.task.wait_reason.as_ref()?.to_string();
            Some((e.task.id, TaskBlock::new(started, why)))
        });
        let held = held_robots(&tasks);
        Duties::new(active.collect(), held, blocked.collect())
    }
}

/// The reason a blocked task gave, if it is blocked.
fn entry_block_reason(entry: &Entry) -> Option<String> {
    match &entry.task.wait_reason {
        Some(WaitReason::Blocked { reason }) => Some(reason.clone()),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::Place;

    fn env1() -> Grid {
        crate::fleet::maps::embedded_map("env1.map").expect("env1")
    }

    #[test]
    fn a_robot_moved_aside_too_often_or_blocked_twice_is_left_standing_for_a_while() {
        let t0 = Instant::now();
        let at = |s: u64| t0 + Duration::from_secs(s);
        // Two waiting tasks sending the same robot back and forth: four moves in 40 s.
        let mut h = YieldHistory::default();
        for s in [0, 10, 20, 30] {
            assert!(!h.cooling(at(s)), "before the move at {s} s");
            h.record_completed(at(s), true);
        }
        assert!(h.cooling(at(31)));
        // The first move leaves the window at 60 s, and the robot may move again.
        assert!(h.cooling(at(59)));
        assert!(!h.cooling(at(60)));
        // Moves to parking do not count; a completed move forgets blocked ones.
        let mut p = YieldHistory::default();
        for s in 0..6 {
            p.record_completed(at(s), false);
        }
        assert!(!p.cooling(at(6)));
        let mut b = YieldHistory::default();
        b.record_blocked(at(0));
        assert!(!b.cooling(at(1)));
        b.record_blocked(at(2));
        assert!(b.cooling(at(3)));
        assert!(!b.cooling(at(62)));
        b.record_completed(at(3), false);
        assert!(!b.cooling(at(4)));
    }

    #[test]
    fn the_recovery_limit_runs_from_when_the_traffic_waited_for_last_drove() {
        let spec = TaskSpec {
            from: Place::Cell([0, 2]),
            to: Place::Cell([0, 4]),
            robots: RobotChoice::Count(1),
            topology: Default::default(),
            offset_m: 0.25,
            return_trip: false,
            priority: 0,
        };
        let mut e = Entry::new(Task::new(1, spec, 0), None);
        let blocked = Instant::now();
        assert_eq!(
            e.recovery_from(blocked),
            blocked,
            "no traffic: from the block"
        );
        // It waited 60 s for a formation that drove until then; then a robot stood in its
        // way: the 30 s it gets for that count from the end of the traffic.
        let drove_until = blocked + Duration::from_secs(60);
        e.traffic = Some(TrafficWait {
            routes: vec![7],
            moving_at: drove_until,
        });
        e.end_traffic();
        assert!(e.traffic.is_none());
        assert_eq!(e.recovery_from(blocked), drove_until);
        // Ending it again (nothing to end) keeps that time.
        e.end_traffic();
        assert_eq!(e.recovery_from(blocked), drove_until);
        // A later block counts from itself.
        let later = drove_until + Duration::from_secs(5);
        assert_eq!(e.recovery_from(later), later);
    }

    #[test]
    fn the_robot_nearest_the_pickup_along_the_corridor_leads_to_it() {
        let grid = env1();
        let robots = [
            (2, Cell::new(0, 2)),
            (1, Cell::new(0, 3)),
            (3, Cell::new(0, 1)),
        ];
        let (order, leg) = plan_leg(
            Phase::ToPickup,
            Cell::new(0, 4),
            Cell::new(2, 2),
            &robots,
            &grid,
        )
        .expect("leg");
        assert_eq!(order, vec![1, 2, 3], "nearest the pickup leads");
        let leg = leg.expect("a leg to drive");
        assert_eq!(leg, (Cell::new(0, 3), Cell::new(0, 4)));
    }

    #[test]
    fn corridor_distance_not_straight_line_distance_orders_the_members() {
        // (2,2) is 2 cells from (0,2) in a straight line but 6 along the corridor
        // (0,2)→(0,4)→(2,4)→(2,2); (2,0) is 2 cells away along column 2.
        let grid = env1();
        let robots = [(1, Cell::new(0, 2)), (2, Cell::new(2, 0))];
        let (order, _) = plan_leg(
            Phase::ToDropoff,
            Cell::new(0, 4),
            Cell::new(2, 2),
            &robots,
            &grid,
        )
        .expect("leg");
        assert_eq!(order, vec![2, 1]);
    }

    #[test]
    fn a_leader_on_the_target_has_no_leg_to_drive() {
        let grid = env1();
        let robots = [(1, Cell::new(0, 4))];
        let (_, leg) = plan_leg(
            Phase::ToPickup,
            Cell::new(0, 4),
            Cell::new(2, 2),
            &robots,
            &grid,
        )
        .expect("leg");
        assert_eq!(leg, None);
    }

    #[test]
    fn the_return_leg_is_led_by_the_robot_nearest_the_pickup() {
        let grid = env1();
        let robots = [(1, Cell::new(2, 0)), (2, Cell::new(2, 1))];
        let (order, leg) = plan_leg(
            Phase::Return,
            Cell::new(0, 4),
            Cell::new(2, 0),
            &robots,
            &grid,
        )
        .expect("leg");
        assert_eq!(
            order,
            vec![2, 1],
            "robot 2 is nearer the pickup: it leads back"
        );
        let leg = leg.expect("a leg to drive");
        assert_eq!(leg, (Cell::new(2, 1), Cell::new(0, 4)));
    }

    #[test]
    fn a_leg_request_puts_each_member_an_offset_behind_the_one_ahead() {
        let spec = TaskSpec {
            from: Place::Cell([0, 4]),
            to: Place::Cell([2, 2]),
            robots: RobotChoice::Count(3),
            topology: crate::task::Topology::Bidirectional,
            offset_m: 0.3,
            return_trip: true,
            priority: 0,
        };
        let mut task = Task::new(1, spec, 0);
        task.robots = vec![3, 1, 2];
        let req = leg_request(&task, 5);
        let ids: Vec<u32> = req.members.iter().map(|m| m.robot_id).collect();
        let offsets: Vec<f64> = req.members.iter().map(|m| m.offset_m).collect();
        assert_eq!(ids, vec![3, 1, 2]);
        assert_eq!(offsets, vec![0.0, -0.3, -0.6]);
        assert_eq!(req.topology, Some(crate::task::Topology::Bidirectional));
        assert_eq!(req.direction, Some(Direction::Forward));
    }

    #[test]
    fn a_task_without_robots_is_refused() {
        let err = plan_leg(
            Phase::ToDropoff,
            Cell::new(0, 4),
            Cell::new(2, 2),
            &[],
            &env1(),
        );
        assert!(err.is_err());
    }
}
