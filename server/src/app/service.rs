//! [`FleetService`]: decide → commit → apply for every API command that changes the fleet.

use crate::fleet::error::FleetError;
use crate::fleet::lifecycle::FormationAction;
use crate::fleet::model::{FormationRequest, FormationView, MapView, RouteRequest, RouteView};
use crate::fleet::persist::{Persist, PersistError, formation_record, map_record, route_record};
use crate::fleet::runtime::Fleet;
use crate::fleet::tasks::{TaskCommandError, TaskRunner, TaskView};
use crate::map::Grid;
use crate::store::{FormationRecord, MapRecord, RouteRecord, Store, StoreError};
use crate::task::TaskState;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use tokio::sync::{Mutex, watch};
use utoipa::ToSchema;

/// How often the robots' statuses take in what the task runner does with them (five
/// telemetry frames at 50 Hz).
pub const DUTIES_PERIOD: std::time::Duration = std::time::Duration::from_millis(100);
/// Why a command was refused.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The fleet refused it (not found, conflict, invalid); nothing was stored or changed.
    #[error(transparent)]
    Fleet(#[from] FleetError),
    /// The store did not take the change; memory was left as it was.
    #[error(transparent)]
    Persist(#[from] PersistError),
    /// A task on a formation could not be resumed.
    #[error(transparent)]
    Task(#[from] TaskCommandError),
}

/// The e-stop as read after a command (`POST /estop`, `POST /estop/clear`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EstopStatus {
    /// Whether the emergency stop is engaged.
    pub engaged: bool,
    /// Formations the e-stop paused that are still paused, by id. Clearing the e-stop starts
    /// nothing: they wait for `POST /api/v1/resume-all` (or a resume each).
    pub paused_formations: Vec<u64>,
}

/// What `POST /api/v1/resume-all` resumed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ResumeAll {
    /// The formations resumed (state `running`), by id.
    pub formations: Vec<FormationView>,
    /// The tasks on them, resumed with them.
    pub tasks: Vec<TaskView>,
}

struct Inner {
    fleet: Arc<Fleet>,
    persist: Persist,
    tasks: TaskRunner,
    map: watch::Sender<Grid>,
    gate: Mutex<()>,
    /// Formations that had ended before the last restart (the fleet holds only its own).
    history: std::sync::RwLock<Vec<FormationView>>,
}

/// The application service; cheap to clone (shared state).
#[derive(Clone)]
pub struct FleetService {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for FleetService {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FleetService").finish_non_exhaustive()
    }
}

impl FleetService {
    /// The service over `fleet`, committing to `persist`; `tasks` resumes the tasks of
    /// formations "resume all" resumes. `map` is told every map put in use, starting with
    /// the fleet's current one (the camera overlay and the WebSocket clients follow it).
    pub fn new(
        fleet: Arc<Fleet>,
        persist: Persist,
        tasks: TaskRunner,
        map: watch::Sender<Grid>,
    ) -> Self {
        map.send_replace(fleet.grid());
        Self {
            inner: Arc::new(Inner {
                fleet,
                persist,
                tasks,
                map,
                gate: Mutex::new(()),
                history: std::sync::RwLock::new(Vec::new()),
            }),
        }
    }

    /// Lists `ended` (formations that had ended before the restart, from
    /// [`crate::app::RecoveryReport::ended_formations`]) with the fleet's own formations.
    pub fn with_history(self, ended: Vec<FormationView>) -> Self {
        *self
            .inner
            .history
            .write()
            .unwrap_or_else(|p| p.into_inner()) = ended;
        self
    }

    /// `GET /formations`: every formation by id, those of this run and those that had ended
    /// before the last restart.
    pub fn formations(&self) -> Vec<FormationView> {
        let mut all = self.inner.fleet.formations();
        let history = self.inner.history.read().unwrap_or_else(|p| p.into_inner());
        let known: std::collections::BTreeSet<u64> = all.iter().map(|f| f.id).collect();
        all.extend(history.iter().filter(|f| !known.contains(&f.id)).cloned());
        all.sort_by_key(|f| f.id);
        all
    }

    /// `GET /formations/{id}`: one formation, of this run or ended before the restart.
    pub fn formation(&self, id: u64) -> Result<FormationView, FleetError> {
        self.inner.fleet.formation(id).or_else(|e| {
            let history = self.inner.history.read().unwrap_or_else(|p| p.into_inner());
            history.iter().find(|f| f.id == id).cloned().ok_or(e)
        })
    }

    /// Tells the fleet what the task runner does with robots (for each robot's status), every
    /// [`DUTIES_PERIOD`] until `cancel`.
    pub async fn publish_duties(self, cancel: tokio_util::sync::CancellationToken) {
        let mut interval = tokio::time::interval(DUTIES_PERIOD);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tokio::select! {
                _ = cancel.cancelled() => break,
                _ = interval.tick() => {}
            }
            let duties = tokio::select! {
                _ = cancel.cancelled() => break,
                d = self.inner.tasks.duties() => d,
            };
            self.inner.fleet.set_duties(duties);
        }
    }

    /// The fleet the service changes.
    pub fn fleet(&self) -> &Arc<Fleet> {
        &self.inner.fleet
    }

    /// The map in use, updated whenever a map is put in use.
    pub fn subscribe_map(&self) -> watch::Receiver<Grid> {
        self.inner.map.subscribe()
    }

    async fn commit<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Store) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, PersistError> {
        self.inner.persist.call(f).await
    }

    /// Undoes a commit whose change memory did not take. If even that fails, memory and
    /// database differ until the next restart: said loudly.
    async fn undo(
        &self,
        what: &str,
        f: impl FnOnce(&mut Store) -> Result<(), StoreError> + Send + 'static,
    ) {
        if let Err(e) = self.commit(f).await {
            tracing::error!(error = %e, "could not undo the stored {what}: the database differs from memory until restart");
        }
    }

    /// `POST /routes`: plans, stores, then reserves a route.
    pub async fn create_route(&self, req: &RouteRequest) -> Result<RouteView, ServiceError> {
        let _gate = self.inner.gate.lock().await;
        let prepared = self.inner.fleet.prepare_route(req)?;
        let record = route_record(prepared.view(), None);
        let id = record.id;
        self.commit(move |s| s.put_route(&record)).await?;
        match self.inner.fleet.reserve_prepared(prepared) {
            Ok(view) => Ok(view),
            Err(e) => {
                self.undo("route", move |s| s.delete_route(id).map(|_| ()))
                    .await;
                Err(e.into())
            }
        }
    }

    /// `DELETE /routes/{id}`: releases a route in the store, then in memory.
    pub async fn delete_route(&self, id: u64) -> Result<(), ServiceError> {
        let _gate = self.inner.gate.lock().await;
        self.inner.fleet.check_delete_route(id)?;
        let old = self
            .commit(move |s| {
                let old = s.route(id)?;
                s.delete_route(id)?;
                Ok(old)
            })
            .await?;
        match self.inner.fleet.delete_route(id) {
            Ok(()) => Ok(()),
            Err(e) => {
                if let Some(old) = old {
                    self.undo("route release", move |s| s.put_route(&old)).await;
                }
                Err(e.into())
            }
        }
    }

    /// `POST /formations`: validates and builds, stores, then creates a formation.
    pub async fn create_formation(
        &self,
        req: &FormationRequest,
    ) -> Result<FormationView, ServiceError> {
        let _gate = self.inner.gate.lock().await;
        let prepared = self.inner.fleet.prepare_formation(req)?;
        let record = formation_record(prepared.view(), None);
        let id = record.id;
        self.commit(move |s| s.put_formation(&record)).await?;
        match self.inner.fleet.insert_prepared(prepared) {
            Ok(view) => Ok(view),
            Err(e) => {
                self.undo("formation", move |s| s.delete_formation(id).map(|_| ()))
                    .await;
                Err(e.into())
            }
        }
    }

    /// `POST /formations/{id}/start|pause|resume|abort`: checks, stores the new state (an
    /// abort also releases the formation's route), then does it.
    pub async fn formation_action(
        &self,
        id: u64,
        action: FormationAction,
    ) -> Result<FormationView, ServiceError> {
        let _gate = self.inner.gate.lock().await;
        self.formation_action_ungated(id, action).await
    }

    async fn formation_action_ungated(
        &self,
        id: u64,
        action: FormationAction,
    ) -> Result<FormationView, ServiceError> {
        let fleet = &self.inner.fleet;
        let next = fleet.preview_action(id, action)?;
        let record = formation_record(&next, None);
        let release = (action == FormationAction::Abort).then_some(next.route_id);
        let (old_formation, old_route) = self
            .commit(move |s| store_formation(s, record, release))
            .await?;
        match fleet.apply_action(id, action) {
            Ok(view) => Ok(view),
            Err(e) => {
                // Memory moved on meanwhile (e.g. the formation completed): store what it
                // holds now, and give back a route that is still reserved.
                let actual = fleet.formation(id).ok().map(|v| {
                    let mut r = formation_record(&v, None);
                    r.task_id = old_formation.as_ref().and_then(|o| o.task_id);
                    r
                });
                let route = old_route.filter(|r| fleet.route(r.id).is_ok());
                self.undo("formation change", move |s| {
                    s.write(|w| {
                        match (&actual, &old_formation) {
                            (Some(a), _) => w.put_formation(a)?,
                            (None, Some(o)) => w.put_formation(o)?,
                            (None, None) => {
                                w.delete_formation(id)?;
                            }
                        }
                        if let Some(r) = &route {
                            w.put_route(r)?;
                        }
                        Ok(())
                    })
                })
                .await;
                Err(e.into())
            }
        }
    }

    /// `PUT /map`: checks, stores the new map (and the release of every route), then puts
    /// it in use; the map watch gets exactly the map stored.
    pub async fn replace_map(&self, view: &MapView) -> Result<MapView, ServiceError> {
        let _gate = self.inner.gate.lock().await;
        let fleet = &self.inner.fleet;
        let grid = fleet.prepare_map(view)?;
        let record = map_record(&grid);
        let (old_map, old_routes) = self.commit(move |s| store_map(s, record)).await?;
        match fleet.install_map(grid.clone()) {
            Ok(view) => {
                self.inner.map.send_replace(grid);
                Ok(view)
            }
            Err(e) => {
                self.undo("map", move |s| {
                    s.write(|w| {
                        if let Some(m) = &old_map {
                            w.put_map(m)?;
                        }
                        for r in &old_routes {
                            w.put_route(r)?;
                        }
                        Ok(())
                    })
                })
                .await;
                Err(e.into())
            }
        }
    }

    /// `POST /estop`: stops every robot now (memory first, without waiting for anything),
    /// then stores the formations it paused. Answers the state read afterwards.
    pub async fn estop(&self) -> EstopStatus {
        let fleet = &self.inner.fleet;
        let engaged = fleet.estop();
        let paused: Vec<FormationView> = fleet
            .estop_paused()
            .into_iter()
            .filter_map(|id| fleet.formation(id).ok())
            .collect();
        let records: Vec<FormationRecord> =
            paused.iter().map(|v| formation_record(v, None)).collect();
        if let Err(e) = self
            .commit(move |s| {
                let mut records = records;
                for r in records.iter_mut() {
                    // Keep the task the formation serves.
                    r.task_id = s.formation(r.id)?.and_then(|o| o.task_id);
                }
                s.write(|w| {
                    for r in &records {
                        w.put_formation(r)?;
                    }
                    Ok(())
                })
            })
            .await
        {
            // The robots are stopped either way; after a restart running formations come
            // back paused, so the database cannot restart them.
            tracing::warn!(error = %e, "formations paused by the e-stop could not be stored");
        }
        EstopStatus {
            engaged,
            paused_formations: fleet.estop_paused(),
        }
    }

    /// `POST /estop/clear`: clears the e-stop; every formation stays as it is (paused ones
    /// wait for an operator). Answers the state read afterwards.
    pub async fn estop_clear(&self) -> EstopStatus {
        let fleet = &self.inner.fleet;
        let engaged = fleet.estop_clear();
        EstopStatus {
            engaged,
            paused_formations: fleet.estop_paused(),
        }
    }

    /// `POST /resume-all`: resumes every formation the e-stop paused (still paused) and the
    /// task on each; refused while the e-stop is engaged. Stops at the first refusal (the
    /// rest stay paused; calling again resumes them).
    pub async fn resume_all(&self) -> Result<ResumeAll, ServiceError> {
        let _gate = self.inner.gate.lock().await;
        let fleet = &self.inner.fleet;
        if fleet.estop_engaged() {
            return Err(FleetError::conflict(
                "estop_engaged",
                "the emergency stop is engaged: POST /api/v1/estop/clear first",
            )
            .into());
        }
        let tasks = self.inner.tasks.list().await;
        let mut out = ResumeAll {
            formations: Vec::new(),
            tasks: Vec::new(),
        };
        for id in fleet.estop_paused() {
            let task = tasks
                .iter()
                .find(|t| t.formation_id == Some(id) && t.state == TaskState::Paused);
            match task {
                // The task runner resumes the task's formation and stores both together.
                Some(t) => {
                    out.tasks.push(self.inner.tasks.resume(t.id).await?);
                    out.formations.extend(fleet.formation(id).ok());
                }
                None => out.formations.push(
                    self.formation_action_ungated(id, FormationAction::Resume)
                        .await?,
                ),
            }
        }
        Ok(out)
    }
}

/// Stores a formation's new record, keeping the task it serves, and deletes the route it
/// releases (if any), in one transaction; returns the records they replace.
fn store_formation(
    s: &mut Store,
    mut record: FormationRecord,
    release: Option<u64>,
) -> Result<(Option<FormationRecord>, Option<RouteRecord>), StoreError> {
    let old = s.formation(record.id)?;
    record.task_id = old.as_ref().and_then(|o| o.task_id);
    let route = match release {
        Some(r) => s.route(r)?,
        None => None,
    };
    s.write(|w| {
        w.put_formation(&record)?;
        if let Some(r) = release {
            w.delete_route(r)?;
        }
        Ok(())
    })?;
    Ok((old, route))
}

/// Stores a new map in use and deletes every route (their cells refer to the old map), in
/// one transaction; returns the map and routes it replaces.
fn store_map(
    s: &mut Store,
    record: MapRecord,
) -> Result<(Option<MapRecord>, Vec<RouteRecord>), StoreError> {
    let old_map = s.map()?;
    let old_routes = s.routes()?;
    s.write(|w| {
        for r in &old_routes {
            w.delete_route(r.id)?;
        }
        w.put_map(&record)
    })?;
    Ok((old_map, old_routes))
}
