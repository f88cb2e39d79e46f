//! Store wiring: the [`Store`] lives on its own thread (an actor), so neither the control loop
//! nor an async worker ever blocks on SQLite; handlers `await` the commit of each accepted
//! command before answering. Also the conversions between the fleet's views and the store's
//! records (rebuilding the fleet from them at start-up is `app::recover`).

use crate::fleet::model::{FormationRequest, FormationView, MemberRequest, RouteView};
use crate::fleet::telemetry::FormationState;
use crate::map::{Cell, Grid, MapMetadata};
use crate::pose::Point;
use crate::store::{
    FormationRecord, MapRecord, RouteRecord, Store, StoreError, StoreOptions, now_ms,
};
use crate::task::TaskId;
use std::path::PathBuf;
use std::sync::mpsc;
use tokio::sync::oneshot;

type Job = Box<dyn FnOnce(&mut Store) + Send>;

/// Errors of the persistence layer.
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    /// The database refused or failed the operation.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The store thread has stopped (the server is shutting down).
    #[error("the database thread has stopped")]
    Stopped,
    /// A stored record could not be turned back into fleet state.
    #[error("restoring {what}: {message}")]
    Restore {
        /// What was being restored.
        what: String,
        /// Why it failed.
        message: String,
    },
}

/// A handle to the store thread; cheap to clone.
#[derive(Clone)]
pub struct Persist {
    jobs: mpsc::Sender<Job>,
    path: PathBuf,
}

impl std::fmt::Debug for Persist {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Persist").field("path", &self.path).finish()
    }
}

impl Persist {
    /// Opens the database (refusing corrupt, foreign or future-version files, untouched) and
    /// starts its thread. The thread ends when every handle is dropped.
    pub fn open(options: &StoreOptions) -> Result<Self, PersistError> {
        let store = Store::open_with(options)?;
        let path = store.path().to_path_buf();
        let (jobs, rx) = mpsc::channel::<Job>();
        std::thread::Builder::new()
            .name("convoy-store".into())
            .spawn(move || {
                let mut store = store;
                while let Ok(job) = rx.recv() {
                    job(&mut store);
                }
            })
            .map_err(|e| PersistError::Restore {
                what: "the database thread".into(),
                message: e.to_string(),
            })?;
        Ok(Self { jobs, path })
    }

    /// The database file.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    /// Runs `f` on the store thread and waits (asynchronously) for its result.
    pub async fn call<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Store) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, PersistError> {
        let (tx, rx) = oneshot::channel();
        self.jobs
            .send(Box::new(move |store| {
                let _ = tx.send(f(store));
            }))
            .map_err(|_| PersistError::Stopped)?;
        Ok(rx.await.map_err(|_| PersistError::Stopped)??)
    }

    /// Switches the store's writes off (every commit fails with
    /// [`StoreError::Refused`], nothing is written) or back on. For tests of what a refused
    /// commit leaves behind.
    #[doc(hidden)]
    pub async fn refuse_writes(&self, refuse: bool) -> Result<(), PersistError> {
        self.call(move |s| {
            s.set_refuse_writes(refuse);
            Ok(())
        })
        .await
    }

    /// Runs `f` on the store thread and blocks this (non-async) thread until it is done.
    pub fn call_blocking<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Store) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, PersistError> {
        let (tx, rx) = mpsc::sync_channel(1);
        self.jobs
            .send(Box::new(move |store| {
                let _ = tx.send(f(store));
            }))
            .map_err(|_| PersistError::Stopped)?;
        Ok(rx.recv().map_err(|_| PersistError::Stopped)??)
    }
}

/// The store's record of a route the fleet reserved (`task_id` if a task planned it).
pub fn route_record(view: &RouteView, task_id: Option<TaskId>) -> RouteRecord {
    RouteRecord {
        id: view.id,
        cells: view.cells.iter().map(|c| Cell::new(c[0], c[1])).collect(),
        waypoints_m: view
            .waypoints_m
            .iter()
            .map(|p| Point::new(p[0], p[1]))
            .collect(),
        cost: view.cost,
        reserved: true,
        task_id,
        created_ms: now_ms(),
    }
}

/// The request that rebuilds `view` (members, links, gains, direction).
pub fn formation_request(view: &FormationView) -> FormationRequest {
    FormationRequest {
        route_id: view.route_id,
        members: view
            .members
            .iter()
            .map(|m| MemberRequest {
                robot_id: m.robot_id,
                offset_m: m.offset_m,
                gains: Some(m.gains),
            })
            .collect(),
        topology: None,
        links: Some(view.links.clone()),
        coupling: Some(view.coupling),
        tolerances: Some(view.tolerances),
        direction: Some(view.direction),
    }
}

/// The state's name as stored (`"created"`, `"running"`, …).
pub fn state_name(state: FormationState) -> String {
    serde_json::to_value(state)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| "created".into())
}

/// The state a stored name denotes (`None` for a name no state has).
pub fn state_from_name(name: &str) -> Option<FormationState> {
    serde_json::from_value(serde_json::Value::String(name.to_string())).ok()
}

/// The store's record of a formation (its definition as a [`FormationRequest`] JSON).
pub fn formation_record(view: &FormationView, task_id: Option<TaskId>) -> FormationRecord {
    FormationRecord {
        id: view.id,
        route_id: Some(view.route_id),
        task_id,
        state: state_name(view.state),
        spec: serde_json::to_value(formation_request(view)).unwrap_or_default(),
        updated_ms: now_ms(),
    }
}

/// The store's record of the map in use (MovingAI text and metadata sidecar).
pub fn map_record(grid: &Grid) -> MapRecord {
    MapRecord {
        name: grid.name().to_string(),
        movingai: crate::map::movingai::write_map(grid),
        sidecar: MapMetadata::of(grid).to_toml(),
        updated_ms: now_ms(),
    }
}

/// The grid a stored map record describes.
pub fn grid_of(record: &MapRecord) -> Result<Grid, PersistError> {
    let fail = |e: &dyn std::fmt::Display| PersistError::Restore {
        what: format!("map {:?}", record.name),
        message: e.to_string(),
    };
    let mut grid =
        crate::map::movingai::parse_map(&record.movingai, &record.name).map_err(|e| fail(&e))?;
    MapMetadata::from_toml(&record.sidecar)
        .map_err(|e| fail(&e))?
        .apply(&mut grid)
        .map_err(|e| fail(&e))?;
    Ok(grid)
}
