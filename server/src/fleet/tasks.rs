//! The task runner: turns accepted [`TaskSpec`]s into formations driving reserved routes.
//!
//! One async worker runs a pass every [`PASS_PERIOD`] (and at once when a task is submitted,
//! cancelled or resumed). A pass
//! 1. follows every running task's formation: progress, phase ends (the next leg starts:
//!    to the pickup, to the drop-off, back along the same reserved route), pauses and
//!    resumes done on the formation (e-stop, operator), aborts (the task fails);
//! 2. runs the queue policy ([`plan_starts`]) over the queued tasks and starts those that may
//!    start: robots ordered along the way (the robot nearest the leg's target leads), the
//!    legs planned and reserved in one step ([`Fleet::create_route_chain`]), the formation
//!    built and started. A task whose route is blocked goes back to the queue with the reason.
//!
//! Every change is committed to the store (through [`Persist`]) before an API command
//! answers; state changes go out as `task_changed` events. A task the store paused at a
//! restart (robots may have moved) is replanned from where its robots stand when resumed.

use crate::fleet::error::FleetError;
use crate::fleet::model::{
    Direction, FormationRequest, FormationView, MemberRequest, RobotView, RouteRequest,
};
use crate::fleet::persist::{Persist, PersistError, formation_record, route_record};
use crate::fleet::runs::RunRegistry;
use crate::fleet::runtime::Fleet;
use crate::fleet::telemetry::{EventKind, FormationState, LinkStateView};
use crate::map::{Cell, Grid};
use crate::pose::Point;
use crate::store::{StoreError, now_ms};
use crate::task::{
    Decision, FleetView, PauseCause, Phase, QueueEntry, RobotStatus, Task, TaskError, TaskEvent,
    TaskId, TaskSpec, TaskState, TaskTimes, WaitReason, euclidean_on, plan_starts,
};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{Mutex, Notify};
use tokio_util::sync::CancellationToken;
use utoipa::ToSchema;

/// How often the runner looks at tasks and formations when nothing wakes it.
pub const PASS_PERIOD: Duration = Duration::from_millis(100);
/// A pose older than this makes a robot unavailable for new tasks, ms.
pub const FRESH_POSE_MS: f64 = 1000.0;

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
        }
    }
}

struct Inner {
    fleet: Arc<Fleet>,
    persist: Persist,
    registry: RunRegistry,
    tasks: Mutex<BTreeMap<TaskId, Entry>>,
    wake: Notify,
}

/// The task runner; cheap to clone (shared state).
#[derive(Clone)]
pub struct TaskRunner {
    inner: Arc<Inner>,
}

/// The route and direction a phase drives, given the task's routes (see [`plan_legs`]):
/// with two routes the first goes to the pickup; the last goes to the drop-off and, driven
/// in reverse, back.
pub fn leg_of(phase: Phase, route_ids: &[u64]) -> Option<(u64, Direction)> {
    match phase {
        Phase::ToPickup if route_ids.len() >= 2 => {
            route_ids.first().map(|r| (*r, Direction::Forward))
        }
        Phase::ToPickup => None,
        Phase::ToDropoff => route_ids.last().map(|r| (*r, Direction::Forward)),
        Phase::Return => route_ids.last().map(|r| (*r, Direction::Reverse)),
    }
}

/// The legs to plan for a task about to drive `phase`, with its robots' cells:
/// returns the robots in task order (the leader of forward legs first; for the return leg
/// the robot nearest the pickup last, since that leg is driven with the order reversed),
/// the route requests, and whether the to-pickup phase is skipped (the leader stands on the
/// pickup). Robots without a cell on the map are refused.
pub fn plan_legs(
    phase: Phase,
    from: Cell,
    to: Cell,
    robots: &[(u32, Cell)],
    grid: &Grid,
) -> Result<(Vec<u32>, Vec<RouteRequest>, bool), String> {
    let target = match phase {
        Phase::ToPickup | Phase::Return => from,
        Phase::ToDropoff => to,
    };
    let goal_m = grid.cell_center_m(target);
    let mut ordered: Vec<(u32, Cell)> = robots.to_vec();
    ordered.sort_by(|a, b| {
        let da = grid.cell_center_m(a.1).distance(goal_m);
        let db = grid.cell_center_m(b.1).distance(goal_m);
        da.total_cmp(&db).then(a.0.cmp(&b.0))
    });
    let Some(&(_, lead)) = ordered.first() else {
        return Err("the task has no robots".into());
    };
    let req = |a: Cell, b: Cell| RouteRequest {
        start: [a.x, a.y],
        goal: [b.x, b.y],
        connectivity: None,
        heuristic: None,
    };
    let (legs, skip) = match phase {
        Phase::ToPickup if lead == from => (vec![req(from, to)], true),
        Phase::ToPickup => (vec![req(lead, from), req(from, to)], false),
        Phase::ToDropoff => (vec![req(lead, to)], false),
        Phase::Return => {
            ordered.reverse();
            (vec![req(from, lead)], false)
        }
    };
    Ok((ordered.into_iter().map(|(id, _)| id).collect(), legs, skip))
}

/// The formation request of one leg: members leader first, each `offset_m` behind the one
/// ahead (Δ = 0, −d, −2d, … along the route); the return leg reverses the order.
pub fn leg_request(task: &Task, route_id: u64, direction: Direction) -> FormationRequest {
    let mut robots = task.robots.clone();
    if direction == Direction::Reverse {
        robots.reverse();
    }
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
        direction: Some(direction),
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
            map.insert(task.id, Entry { task, formation });
        }
    }

    /// Runs passes until `cancel`.
    pub async fn run(self, cancel: CancellationToken) {
        let mut interval = tokio::time::interval(PASS_PERIOD);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tokio::select! {
                _ = cancel.cancelled() => break,
                _ = interval.tick() => {}
                _ = self.inner.wake.notified() => {}
            }
            self.pass().await;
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
        let fleet_ids: BTreeSet<u32> = self.inner.fleet.robots().iter().map(|r| r.id).collect();
        spec.validate(&self.inner.fleet.grid(), &fleet_ids)?;
        let mut tasks = self.inner.tasks.lock().await;
        let task = self
            .inner
            .persist
            .call(move |s| s.insert_task(&spec, now_ms()))
            .await?;
        let entry = Entry {
            task,
            formation: None,
        };
        let view = entry.view();
        tasks.insert(view.id, entry);
        drop(tasks);
        self.changed(&view);
        self.inner.wake.notify_one();
        Ok(view)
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
        let formation = self.stop_formation(entry.formation, entry.task.id);
        let released = self.release_routes(&task.route_ids);
        self.store_teardown(released, formation, task.clone())
            .await?;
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
        // Clearing the e-stop already resumes the formations it paused (issue 8): then
        // resuming the task only catches up with its formation.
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
        let formation = self.stop_formation(entry.formation, entry.task.id);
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
        let all_free = robots
            .iter()
            .all(|r| matches!(view.robots.get(r), Some(RobotStatus::Free { .. })));
        let Some(entry) = tasks.get_mut(&id) else {
            return Err(FleetError::not_found("task", id).into());
        };
        if all_free && !robots.is_empty() {
            self.start(entry, robots).await;
        } else {
            self.wait(
                entry,
                WaitReason::RobotsBusy {
                    robots: robots
                        .iter()
                        .copied()
                        .filter(|r| !matches!(view.robots.get(r), Some(RobotStatus::Free { .. })))
                        .collect(),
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
            .or_else(|| {
                view.pause_cause
                    .map(|c| format!("paused: {}", serde_json::to_string(&c).unwrap_or_default()))
            });
        self.inner.fleet.emit_event(EventKind::TaskChanged {
            task_id: view.id,
            state: view.state,
            message,
        });
    }

    /// Aborts the formation if it has not ended; returns its record to store.
    fn stop_formation(
        &self,
        formation: Option<u64>,
        task: TaskId,
    ) -> Option<crate::store::FormationRecord> {
        let fid = formation?;
        let fleet = &self.inner.fleet;
        let view = match fleet.formation(fid) {
            Ok(f) if !f.state.is_terminal() => fleet.abort_formation(fid).ok()?,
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
        let robots = self
            .inner
            .fleet
            .robots()
            .iter()
            .map(|r| (r.id, robot_status(r, &task_of)))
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
        FleetView { robots, reserved }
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
        let formation = self.stop_formation(entry.formation, entry.task.id);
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
        self.changed(&entry.view());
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

    /// Starts a task in `planning` with these robots at its current phase.
    async fn start(&self, entry: &mut Entry, robots: Vec<u32>) {
        let fleet = self.inner.fleet.clone();
        let grid = fleet.grid();
        let resolved = match entry
            .task
            .spec
            .validate(&grid, &fleet.robots().iter().map(|r| r.id).collect())
        {
            Ok(r) => r,
            Err(e) => return self.fail(entry, e.to_string()).await,
        };
        let views = fleet.robots();
        let mut cells = Vec::with_capacity(robots.len());
        for id in &robots {
            let cell = views
                .iter()
                .find(|r| r.id == *id)
                .and_then(|r| r.pose)
                .and_then(|p| grid.cell_at_m(Point::new(p.x, p.y)));
            match cell {
                Some(c) => cells.push((*id, c)),
                None => {
                    return self
                        .fail(entry, format!("robot {id} is not on the map"))
                        .await;
                }
            }
        }
        let Some(phase) = entry.task.progress.phase() else {
            return self.fail(entry, "the task has no phase left".into()).await;
        };
        let (ordered, legs, skip) =
            match plan_legs(phase, resolved.from, resolved.to, &cells, &grid) {
                Ok(x) => x,
                Err(m) => return self.fail(entry, m).await,
            };
        let routes = match fleet.create_route_chain(&legs) {
            Ok(r) => r,
            Err(FleetError::NoPath { .. }) | Err(FleetError::Conflict { .. }) => {
                return self.wait(entry, WaitReason::NoFreeRoute).await;
            }
            Err(e) => return self.fail(entry, e.to_string()).await,
        };
        let mut task = entry.task.clone();
        task.robots = ordered;
        task.route_ids = routes.iter().map(|r| r.id).collect();
        if skip {
            let _ = task.progress.finish_phase();
        }
        let formation = match self.start_leg(&task) {
            Ok(f) => f,
            Err(e) => {
                self.release_routes(&task.route_ids);
                entry.task.robots = task.robots;
                return self.fail(entry, e.to_string()).await;
            }
        };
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
        self.changed(&entry.view());
    }

    /// Creates and starts the formation of the task's current phase.
    fn start_leg(&self, task: &Task) -> Result<FormationView, FleetError> {
        let phase = task
            .progress
            .phase()
            .ok_or_else(|| FleetError::invalid("task_done", "every phase is done"))?;
        let (route, direction) = leg_of(phase, &task.route_ids).ok_or_else(|| {
            FleetError::invalid("no_route", format!("no route for phase {phase:?}"))
        })?;
        let fleet = &self.inner.fleet;
        let created = fleet.create_formation(&leg_request(task, route, direction))?;
        self.inner.registry.register(created.id, task.id);
        match fleet.start_formation(created.id) {
            Ok(v) => Ok(v),
            Err(e) => {
                let _ = fleet.abort_formation(created.id);
                Err(e)
            }
        }
    }

    /// One pass: follow running tasks, then start what the queue allows.
    pub async fn pass(&self) {
        let mut tasks = self.inner.tasks.lock().await;
        let fleet = self.inner.fleet.clone();
        let estop = fleet.health().estop;
        let ids: Vec<TaskId> = tasks.keys().copied().collect();
        for id in ids {
            let Some(entry) = tasks.get_mut(&id) else {
                continue;
            };
            if !matches!(entry.task.state, TaskState::Running | TaskState::Paused) {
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
        let grid = fleet.grid();
        let fleet_ids: BTreeSet<u32> = fleet.robots().iter().map(|r| r.id).collect();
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
                Ok(q) => entries.push(q),
                Err(e) => self.fail(entry, e.to_string()).await,
            }
        }
        if entries.is_empty() {
            return;
        }
        let view = self.fleet_view(&tasks);
        for decision in plan_starts(&entries, &view, euclidean_on(&grid)) {
            match decision {
                Decision::Start { task, robots } => {
                    let Some(entry) = tasks.get_mut(&task) else {
                        continue;
                    };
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

    /// Follows one running or paused task's formation.
    async fn follow(&self, entry: &mut Entry, f: &FormationView, estop: bool) {
        let now = now_ms();
        match (entry.task.state, f.state) {
            (TaskState::Running, FormationState::Running) => {
                let count = f.waypoint_count;
                let reached = ((f.progress * count as f64).round() as usize).min(count);
                if entry.task.progress.waypoints() != (reached, count)
                    && entry.task.progress.set_waypoints(reached, count).is_ok()
                {
                    entry.task.times.updated_ms = now;
                    self.store_task(&entry.task).await;
                }
            }
            (TaskState::Running, FormationState::Paused) => {
                let cause = if estop {
                    PauseCause::Estop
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

    /// A leg ended: start the next one, or complete the task and release its reservation.
    async fn advance(&self, entry: &mut Entry, done: &FormationView) {
        let now = now_ms();
        let mut task = entry.task.clone();
        let done_record = formation_record(done, Some(task.id));
        let next = match task.progress.finish_phase() {
            Ok(n) => n,
            Err(e) => return self.fail(entry, e.to_string()).await,
        };
        task.times.updated_ms = now;
        match next {
            Some(_) => match self.start_leg(&task) {
                Ok(formation) => {
                    let rec = formation_record(&formation, Some(task.id));
                    let stored = task.clone();
                    let _ = self
                        .inner
                        .persist
                        .call(move |s| {
                            s.write(|w| {
                                w.put_formation(&done_record)?;
                                w.put_formation(&rec)?;
                                w.put_task(&stored)
                            })
                        })
                        .await;
                    entry.task = task;
                    entry.formation = Some(formation.id);
                    self.changed(&entry.view());
                }
                Err(e) => {
                    entry.task = task;
                    self.fail(entry, format!("next leg could not start: {e}"))
                        .await;
                }
            },
            None => {
                let released = self.release_routes(&task.route_ids);
                if task.apply(&TaskEvent::Complete, now).is_err() {
                    return;
                }
                let _ = self
                    .store_teardown(released, Some(done_record), task.clone())
                    .await;
                entry.task = task;
                entry.formation = None;
                self.changed(&entry.view());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{Place, RobotChoice};

    fn env1() -> Grid {
        crate::fleet::maps::embedded_map("env1.map").expect("env1")
    }

    #[test]
    fn first_leg_goes_from_the_nearest_robot_to_the_pickup_then_on() {
        let grid = env1();
        let robots = [
            (2, Cell::new(0, 2)),
            (1, Cell::new(0, 3)),
            (3, Cell::new(0, 1)),
        ];
        let (order, legs, skip) = plan_legs(
            Phase::ToPickup,
            Cell::new(0, 4),
            Cell::new(2, 2),
            &robots,
            &grid,
        )
        .expect("legs");
        assert_eq!(order, vec![1, 2, 3], "nearest the pickup leads");
        assert!(!skip);
        assert_eq!(legs.len(), 2);
        assert_eq!((legs[0].start, legs[0].goal), ([0, 3], [0, 4]));
        assert_eq!((legs[1].start, legs[1].goal), ([0, 4], [2, 2]));
    }

    #[test]
    fn a_leader_on_the_pickup_skips_the_first_leg() {
        let grid = env1();
        let robots = [(1, Cell::new(0, 4))];
        let (_, legs, skip) = plan_legs(
            Phase::ToPickup,
            Cell::new(0, 4),
            Cell::new(2, 2),
            &robots,
            &grid,
        )
        .expect("legs");
        assert!(skip);
        assert_eq!(legs.len(), 1);
        assert_eq!(leg_of(Phase::ToPickup, &[7]), None);
        assert_eq!(
            leg_of(Phase::ToDropoff, &[7]),
            Some((7, Direction::Forward))
        );
    }

    #[test]
    fn return_leg_drives_the_last_route_backwards_with_the_order_reversed() {
        assert_eq!(
            leg_of(Phase::ToPickup, &[4, 5]),
            Some((4, Direction::Forward))
        );
        assert_eq!(
            leg_of(Phase::Return, &[4, 5]),
            Some((5, Direction::Reverse))
        );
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
        task.robots = vec![1, 2, 3];
        let fwd = leg_request(&task, 5, Direction::Forward);
        let ids: Vec<u32> = fwd.members.iter().map(|m| m.robot_id).collect();
        let offsets: Vec<f64> = fwd.members.iter().map(|m| m.offset_m).collect();
        assert_eq!(ids, vec![1, 2, 3]);
        assert_eq!(offsets, vec![0.0, -0.3, -0.6]);
        assert_eq!(fwd.topology, Some(crate::task::Topology::Bidirectional));
        let back = leg_request(&task, 5, Direction::Reverse);
        let ids: Vec<u32> = back.members.iter().map(|m| m.robot_id).collect();
        assert_eq!(ids, vec![3, 2, 1], "the rear robot leads the way back");
        assert_eq!(back.direction, Some(Direction::Reverse));
    }

    #[test]
    fn replanned_return_puts_the_robot_nearest_the_pickup_last() {
        let grid = env1();
        let robots = [(1, Cell::new(2, 0)), (2, Cell::new(2, 1))];
        let (order, legs, _) = plan_legs(
            Phase::Return,
            Cell::new(0, 4),
            Cell::new(2, 0),
            &robots,
            &grid,
        )
        .expect("legs");
        assert_eq!(order, vec![1, 2], "reversed for the return: robot 2 leads");
        assert_eq!((legs[0].start, legs[0].goal), ([0, 4], [2, 1]));
    }

    #[test]
    fn a_task_without_robots_is_refused() {
        let err = plan_legs(
            Phase::ToDropoff,
            Cell::new(0, 4),
            Cell::new(2, 2),
            &[],
            &env1(),
        );
        assert!(err.is_err());
    }
}
