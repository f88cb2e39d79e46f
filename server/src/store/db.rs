//! The SQLite database: opening (with the checks that refuse a corrupt, foreign or newer
//! file untouched), transactions, and reads and writes per entity.

use super::error::StoreError;
use super::records::{
    EventQuery, EventRecord, FORMATION_PAUSED, FORMATION_RUNNING, FormationRecord, MapRecord,
    Recovered, RouteRecord, RunRecord,
};
use super::schema::{APPLICATION_ID, latest_version, migrate_to, user_version};
use crate::pose::Pose;
use crate::task::{
    PauseCause, Progress, Task, TaskEvent, TaskId, TaskSpec, TaskState, TaskTimes, WaitReason,
};
use rusqlite::{Connection, ErrorCode, OpenFlags, OptionalExtension, Row, TransactionBehavior};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Where the database lives when no path is configured.
pub const DEFAULT_PATH: &str = "./data/convoy.db";

/// How hard a commit waits for the disk (`PRAGMA synchronous`, in WAL mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Durability {
    /// `FULL`: every commit fsyncs the WAL before returning. A command acknowledged after its
    /// commit survives a process kill *and* an OS crash or power cut. The default: the server
    /// commits on client commands and task events, a few per second at most.
    #[default]
    Full,
    /// `NORMAL`: commits reach the OS but the WAL is fsynced only at checkpoints. Survives a
    /// process kill (`kill -9`); an OS crash or power cut may lose the last commits.
    Normal,
}

/// How to open the store.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoreOptions {
    /// The database file; its parent directory is created if missing.
    pub path: PathBuf,
    /// Commit durability.
    pub durability: Durability,
}

impl Default for StoreOptions {
    fn default() -> Self {
        Self {
            path: PathBuf::from(DEFAULT_PATH),
            durability: Durability::default(),
        }
    }
}

/// The Convoy database. One connection; not `Sync` — the fleet runtime owns it (behind a
/// mutex or on its own task) and commits every accepted command before acknowledging it.
#[derive(Debug)]
pub struct Store {
    conn: Connection,
    path: PathBuf,
    /// Test switch: while set, every write transaction is refused ([`StoreError::Refused`]).
    refuse_writes: bool,
}

fn classify(path: &Path, e: rusqlite::Error) -> StoreError {
    let detail = e.to_string();
    match e.sqlite_error_code() {
        Some(ErrorCode::NotADatabase) => StoreError::NotADatabase {
            path: path.to_path_buf(),
            detail,
        },
        Some(ErrorCode::DatabaseCorrupt) => StoreError::Corrupt {
            path: path.to_path_buf(),
            detail,
        },
        _ => StoreError::Sqlite(e),
    }
}

/// How long opening waits for another process's lock on the database.
const LOCK_WAIT: Duration = Duration::from_millis(500);

/// Turns "database is locked/busy" into [`StoreError::InUse`].
fn in_use(path: &Path, e: StoreError) -> StoreError {
    let busy = |err: &rusqlite::Error| {
        matches!(
            err.sqlite_error_code(),
            Some(ErrorCode::DatabaseBusy | ErrorCode::DatabaseLocked)
        )
    };
    match &e {
        StoreError::Sqlite(err) | StoreError::Migration { source: err, .. } if busy(err) => {
            StoreError::InUse {
                path: path.to_path_buf(),
            }
        }
        _ => e,
    }
}

/// Read-only checks before anything is written: the file must be SQLite, intact, Convoy's
/// (or empty) and not newer than this build.
fn check_existing(conn: &Connection, path: &Path) -> Result<(), StoreError> {
    let version = user_version(conn).map_err(|e| classify(path, e))?;
    let problems: Vec<String> = (|| {
        let mut stmt = conn.prepare("PRAGMA quick_check")?;
        let rows = stmt.query_map([], |r| r.get::<_, String>(0))?;
        rows.collect::<rusqlite::Result<Vec<String>>>()
    })()
    .map_err(|e| classify(path, e))?;
    if problems != ["ok"] {
        return Err(StoreError::Corrupt {
            path: path.to_path_buf(),
            detail: problems.join("; "),
        });
    }
    let app_id: i32 = conn
        .pragma_query_value(None, "application_id", |r| r.get(0))
        .map_err(|e| classify(path, e))?;
    let objects: i64 = conn
        .query_row("SELECT count(*) FROM sqlite_schema", [], |r| r.get(0))
        .map_err(|e| classify(path, e))?;
    let empty = version == 0 && app_id == 0 && objects == 0;
    if !empty && app_id != APPLICATION_ID {
        return Err(StoreError::Foreign {
            path: path.to_path_buf(),
            detail: format!(
                "application_id {app_id:#x}, schema version {version}, {objects} schema objects"
            ),
        });
    }
    if version > latest_version() {
        return Err(StoreError::FutureSchema {
            path: path.to_path_buf(),
            found: version,
            supported: latest_version(),
        });
    }
    Ok(())
}

fn int(what: &'static str, value: u64) -> Result<i64, StoreError> {
    i64::try_from(value).map_err(|_| StoreError::OutOfRange { what, value })
}

fn opt_int(what: &'static str, value: Option<u64>) -> Result<Option<i64>, StoreError> {
    value.map(|v| int(what, v)).transpose()
}

fn uint(what: &str, value: i64) -> Result<u64, StoreError> {
    u64::try_from(value).map_err(|_| StoreError::Decode {
        what: what.to_string(),
        detail: format!("negative value {value}"),
    })
}

fn opt_uint(what: &str, value: Option<i64>) -> Result<Option<u64>, StoreError> {
    value.map(|v| uint(what, v)).transpose()
}

fn to_json<T: Serialize + ?Sized>(what: &str, value: &T) -> Result<String, StoreError> {
    serde_json::to_string(value).map_err(|source| StoreError::Json {
        what: what.to_string(),
        source,
    })
}

fn from_json<T: DeserializeOwned>(what: &str, text: &str) -> Result<T, StoreError> {
    serde_json::from_str(text).map_err(|source| StoreError::Json {
        what: what.to_string(),
        source,
    })
}

// ---- rows -----------------------------------------------------------------------------

const TASK_COLUMNS: &str = "id, spec, state, progress, robots, route_ids, submitted_ms, \
     updated_ms, started_ms, finished_ms, failure, pause_cause, wait_reason, idempotency_key";

/// A task row as raw column values (decoded outside the rusqlite closure so JSON and enum
/// errors stay typed).
struct TaskRow {
    id: i64,
    spec: String,
    state: String,
    progress: String,
    robots: String,
    route_ids: String,
    submitted_ms: i64,
    updated_ms: i64,
    started_ms: Option<i64>,
    finished_ms: Option<i64>,
    failure: Option<String>,
    pause_cause: Option<String>,
    wait_reason: Option<String>,
    idempotency_key: Option<String>,
}

impl TaskRow {
    fn read(r: &Row<'_>) -> rusqlite::Result<Self> {
        Ok(Self {
            id: r.get(0)?,
            spec: r.get(1)?,
            state: r.get(2)?,
            progress: r.get(3)?,
            robots: r.get(4)?,
            route_ids: r.get(5)?,
            submitted_ms: r.get(6)?,
            updated_ms: r.get(7)?,
            started_ms: r.get(8)?,
            finished_ms: r.get(9)?,
            failure: r.get(10)?,
            pause_cause: r.get(11)?,
            wait_reason: r.get(12)?,
            idempotency_key: r.get(13)?,
        })
    }

    fn decode(self) -> Result<Task, StoreError> {
        let id = uint("task id", self.id)?;
        let w = |col: &str| format!("task {id} column {col}");
        let state = TaskState::from_name(&self.state).ok_or_else(|| StoreError::Decode {
            what: w("state"),
            detail: format!("unknown state {:?}", self.state),
        })?;
        Ok(Task {
            id,
            spec: from_json::<TaskSpec>(&w("spec"), &self.spec)?,
            state,
            progress: from_json::<Progress>(&w("progress"), &self.progress)?,
            robots: from_json(&w("robots"), &self.robots)?,
            route_ids: from_json(&w("route_ids"), &self.route_ids)?,
            times: TaskTimes {
                submitted_ms: uint(&w("submitted_ms"), self.submitted_ms)?,
                updated_ms: uint(&w("updated_ms"), self.updated_ms)?,
                started_ms: opt_uint(&w("started_ms"), self.started_ms)?,
                finished_ms: opt_uint(&w("finished_ms"), self.finished_ms)?,
            },
            failure: self.failure,
            pause_cause: self
                .pause_cause
                .map(|p| from_json::<PauseCause>(&w("pause_cause"), &p))
                .transpose()?,
            wait_reason: self
                .wait_reason
                .map(|p| from_json::<WaitReason>(&w("wait_reason"), &p))
                .transpose()?,
            idempotency_key: self.idempotency_key,
        })
    }
}

fn read_tasks(
    conn: &Connection,
    filter: &str,
    params: &[&dyn rusqlite::ToSql],
) -> Result<Vec<Task>, StoreError> {
    let sql = format!("SELECT {TASK_COLUMNS} FROM tasks {filter} ORDER BY id");
    let mut stmt = conn.prepare(&sql)?;
    let rows = stmt
        .query_map(params, TaskRow::read)?
        .collect::<rusqlite::Result<Vec<_>>>()?;
    rows.into_iter().map(TaskRow::decode).collect()
}

fn read_task(conn: &Connection, id: TaskId) -> Result<Option<Task>, StoreError> {
    Ok(read_tasks(conn, "WHERE id = ?1", &[&int("task id", id)?])?
        .into_iter()
        .next())
}

fn read_map(conn: &Connection) -> Result<Option<MapRecord>, StoreError> {
    let row = conn
        .query_row(
            "SELECT name, movingai, sidecar, updated_ms FROM map_in_use WHERE id = 1",
            [],
            |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, i64>(3)?,
                ))
            },
        )
        .optional()?;
    row.map(|(name, movingai, sidecar, updated)| {
        Ok(MapRecord {
            name,
            movingai,
            sidecar,
            updated_ms: uint("map updated_ms", updated)?,
        })
    })
    .transpose()
}

/// Runs `sql` and reads every row as the tuple `R` (columns in `SELECT` order).
fn select_rows<R>(
    conn: &Connection,
    sql: &str,
    params: &[&dyn rusqlite::ToSql],
) -> Result<Vec<R>, StoreError>
where
    R: for<'a> TryFrom<&'a rusqlite::Row<'a>, Error = rusqlite::Error>,
{
    let mut stmt = conn.prepare(sql)?;
    let rows = stmt
        .query_map(params, |r| R::try_from(r))?
        .collect::<rusqlite::Result<Vec<R>>>()?;
    Ok(rows)
}

type RouteRow = (i64, String, String, f64, bool, Option<i64>, i64);

fn read_routes(
    conn: &Connection,
    filter: &str,
    params: &[&dyn rusqlite::ToSql],
) -> Result<Vec<RouteRecord>, StoreError> {
    let sql = format!(
        "SELECT id, cells, waypoints_m, cost, reserved, task_id, created_ms FROM routes {filter} \
         ORDER BY id"
    );
    select_rows::<RouteRow>(conn, &sql, params)?
        .into_iter()
        .map(|(id, cells, waypoints, cost, reserved, task_id, created)| {
            let id = uint("route id", id)?;
            let w = |col: &str| format!("route {id} column {col}");
            Ok(RouteRecord {
                id,
                cells: from_json(&w("cells"), &cells)?,
                waypoints_m: from_json(&w("waypoints_m"), &waypoints)?,
                cost,
                reserved,
                task_id: opt_uint(&w("task_id"), task_id)?,
                created_ms: uint(&w("created_ms"), created)?,
            })
        })
        .collect()
}

type FormationRow = (i64, Option<i64>, Option<i64>, String, String, i64);

fn read_formations(
    conn: &Connection,
    filter: &str,
    params: &[&dyn rusqlite::ToSql],
) -> Result<Vec<FormationRecord>, StoreError> {
    let sql = format!(
        "SELECT id, route_id, task_id, state, spec, updated_ms FROM formations {filter} ORDER BY id"
    );
    select_rows::<FormationRow>(conn, &sql, params)?
        .into_iter()
        .map(|(id, route_id, task_id, state, spec, updated)| {
            let id = uint("formation id", id)?;
            let w = |col: &str| format!("formation {id} column {col}");
            Ok(FormationRecord {
                id,
                route_id: opt_uint(&w("route_id"), route_id)?,
                task_id: opt_uint(&w("task_id"), task_id)?,
                state,
                spec: from_json(&w("spec"), &spec)?,
                updated_ms: uint(&w("updated_ms"), updated)?,
            })
        })
        .collect()
}

type RunRow = (i64, Option<i64>, Option<i64>, i64, Option<i64>, String);

fn read_runs(
    conn: &Connection,
    filter: &str,
    params: &[&dyn rusqlite::ToSql],
) -> Result<Vec<RunRecord>, StoreError> {
    let sql = format!(
        "SELECT id, formation_id, task_id, started_ms, finished_ms, summary FROM runs {filter} \
         ORDER BY id"
    );
    select_rows::<RunRow>(conn, &sql, params)?
        .into_iter()
        .map(|(id, formation_id, task_id, started, finished, summary)| {
            let id = uint("run id", id)?;
            let w = |col: &str| format!("run {id} column {col}");
            Ok(RunRecord {
                id,
                formation_id: opt_uint(&w("formation_id"), formation_id)?,
                task_id: opt_uint(&w("task_id"), task_id)?,
                started_ms: uint(&w("started_ms"), started)?,
                finished_ms: opt_uint(&w("finished_ms"), finished)?,
                summary: from_json(&w("summary"), &summary)?,
            })
        })
        .collect()
}

fn read_run_map(conn: &Connection, run_id: u64) -> Result<Option<MapRecord>, StoreError> {
    let id = int("run id", run_id)?;
    conn.query_row(
        "SELECT name, movingai, sidecar, updated_ms FROM run_maps WHERE run_id = ?1",
        [id],
        |r| {
            Ok((
                r.get::<_, String>(0)?,
                r.get::<_, String>(1)?,
                r.get::<_, String>(2)?,
                r.get::<_, i64>(3)?,
            ))
        },
    )
    .optional()?
    .map(|(name, movingai, sidecar, updated)| {
        Ok(MapRecord {
            updated_ms: uint(&format!("run {run_id} map updated_ms"), updated)?,
            name,
            movingai,
            sidecar,
        })
    })
    .transpose()
}

fn read_recording(conn: &Connection, run_id: u64) -> Result<Option<String>, StoreError> {
    let id = int("run id", run_id)?;
    let exists: bool = conn.query_row(
        "SELECT EXISTS (SELECT 1 FROM runs WHERE id = ?1)",
        [id],
        |r| r.get(0),
    )?;
    if !exists {
        return Ok(None);
    }
    let mut stmt = conn.prepare("SELECT csv FROM run_recordings WHERE run_id = ?1 ORDER BY seq")?;
    let chunks = stmt
        .query_map([id], |r| r.get::<_, String>(0))?
        .collect::<rusqlite::Result<Vec<_>>>()?;
    Ok(Some(chunks.concat()))
}

type EventRow = (
    i64,
    i64,
    i64,
    f64,
    String,
    Option<i64>,
    Option<i64>,
    Option<i64>,
    String,
);

fn read_events(conn: &Connection, q: &EventQuery) -> Result<Vec<EventRecord>, StoreError> {
    let mut filter = Vec::new();
    let mut params: Vec<Box<dyn rusqlite::ToSql>> = Vec::new();
    if let Some(since) = q.since {
        params.push(Box::new(int("event id", since)?));
        filter.push(format!("id > ?{}", params.len()));
    }
    if let Some(task) = q.task_id {
        params.push(Box::new(int("task id", task)?));
        filter.push(format!("task_id = ?{}", params.len()));
    }
    if !q.kinds.is_empty() {
        let mut marks = Vec::new();
        for kind in &q.kinds {
            params.push(Box::new(kind.clone()));
            marks.push(format!("?{}", params.len()));
        }
        filter.push(format!("kind IN ({})", marks.join(", ")));
    }
    let filter = if filter.is_empty() {
        String::new()
    } else {
        format!("WHERE {}", filter.join(" AND "))
    };
    // After a cursor the oldest entries past it; without one the newest.
    let order = if q.since.is_some() { "ASC" } else { "DESC" };
    params.push(Box::new(i64::try_from(q.limit).unwrap_or(i64::MAX)));
    let sql = format!(
        "SELECT id, at_ms, seq, t_s, kind, task_id, formation_id, robot_id, body FROM events \
         {filter} ORDER BY id {order} LIMIT ?{}",
        params.len()
    );
    let refs: Vec<&dyn rusqlite::ToSql> = params.iter().map(|p| p.as_ref()).collect();
    let mut rows = select_rows::<EventRow>(conn, &sql, &refs)?
        .into_iter()
        .map(
            |(id, at, seq, t_s, kind, task_id, formation_id, robot_id, body)| {
                let id = uint("event id", id)?;
                let w = |col: &str| format!("event {id} column {col}");
                Ok(EventRecord {
                    id,
                    at_ms: uint(&w("at_ms"), at)?,
                    seq: uint(&w("seq"), seq)?,
                    t_s,
                    kind,
                    task_id: opt_uint(&w("task_id"), task_id)?,
                    formation_id: opt_uint(&w("formation_id"), formation_id)?,
                    robot_id: robot_id
                        .map(|r| {
                            u32::try_from(r).map_err(|_| StoreError::Decode {
                                what: w("robot_id"),
                                detail: format!("{r} is not a robot id"),
                            })
                        })
                        .transpose()?,
                    event: from_json(&w("body"), &body)?,
                })
            },
        )
        .collect::<Result<Vec<_>, StoreError>>()?;
    if q.since.is_none() {
        rows.reverse();
    }
    Ok(rows)
}

// ---- store ----------------------------------------------------------------------------

impl Store {
    /// Opens (creating if needed) the database at `path` with [`Durability::Full`].
    pub fn open(path: impl AsRef<Path>) -> Result<Store, StoreError> {
        Store::open_with(&StoreOptions {
            path: path.as_ref().to_path_buf(),
            durability: Durability::default(),
        })
    }

    /// Opens (creating if needed) the database, then migrates it to the latest schema.
    ///
    /// Before writing anything it checks, read-only, that an existing file is an SQLite
    /// database ([`StoreError::NotADatabase`]), passes `PRAGMA quick_check`
    /// ([`StoreError::Corrupt`]), is a Convoy database or empty ([`StoreError::Foreign`]) and
    /// is not from a newer schema ([`StoreError::FutureSchema`]); a refused file is left
    /// byte-for-byte untouched. Then: WAL journal, the chosen `synchronous`, foreign keys on.
    pub fn open_with(options: &StoreOptions) -> Result<Store, StoreError> {
        let path = options.path.clone();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| StoreError::CreateDir {
                path: dir.to_path_buf(),
                source,
            })?;
        }
        let mut conn = Connection::open_with_flags(
            &path,
            OpenFlags::SQLITE_OPEN_READ_WRITE
                | OpenFlags::SQLITE_OPEN_CREATE
                | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| classify(&path, e))?;
        // One server per database: the exclusive lock taken below is held until the store is
        // dropped (released by the OS if the process dies), and in exclusive mode WAL needs no
        // shared-memory file. A second opener gives up after LOCK_WAIT.
        conn.pragma_update(None, "locking_mode", "EXCLUSIVE")?;
        conn.busy_timeout(LOCK_WAIT)?;
        check_existing(&conn, &path).map_err(|e| in_use(&path, e))?;
        let mode: String = conn
            .pragma_update_and_check(None, "journal_mode", "WAL", |r| r.get(0))
            .map_err(|e| in_use(&path, classify(&path, e)))?;
        if !mode.eq_ignore_ascii_case("wal") {
            return Err(StoreError::Decode {
                what: "journal_mode".into(),
                detail: format!("SQLite kept journal mode {mode:?} instead of WAL"),
            });
        }
        let sync = match options.durability {
            Durability::Full => "FULL",
            Durability::Normal => "NORMAL",
        };
        conn.pragma_update(None, "synchronous", sync)?;
        conn.pragma_update(None, "foreign_keys", "ON")?;
        migrate_to(&mut conn, latest_version()).map_err(|e| in_use(&path, e))?;
        // Take the write lock now (a no-op transaction), not at the first command.
        conn.execute_batch("BEGIN IMMEDIATE; COMMIT;")
            .map_err(|e| in_use(&path, StoreError::Sqlite(e)))?;
        Ok(Store {
            conn,
            path,
            refuse_writes: false,
        })
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The schema version of the open database (always the latest after [`Store::open`]).
    pub fn schema_version(&self) -> Result<u32, StoreError> {
        Ok(user_version(&self.conn)?)
    }

    /// Runs `f` in one `BEGIN IMMEDIATE` transaction: committed if `f` returns `Ok`, rolled
    /// back (nothing written) if it returns `Err`. Use it to make several changes atomic, e.g.
    /// reserve a task's routes, store its formation and move it to `running` together.
    pub fn write<T>(
        &mut self,
        f: impl FnOnce(&mut Writer<'_>) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        if self.refuse_writes {
            return Err(StoreError::Refused);
        }
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)?;
        let mut writer = Writer { tx };
        let out = f(&mut writer)?;
        writer.tx.commit()?;
        Ok(out)
    }

    /// Makes every later write transaction fail with [`StoreError::Refused`] (or work again),
    /// leaving the file untouched: tests use it to check that a refused commit changes
    /// nothing in memory either. Reads keep working.
    #[doc(hidden)]
    pub fn set_refuse_writes(&mut self, refuse: bool) {
        self.refuse_writes = refuse;
    }

    // -- reads

    /// The map in use, if one was stored.
    pub fn map(&self) -> Result<Option<MapRecord>, StoreError> {
        read_map(&self.conn)
    }

    /// One route.
    pub fn route(&self, id: u64) -> Result<Option<RouteRecord>, StoreError> {
        Ok(
            read_routes(&self.conn, "WHERE id = ?1", &[&int("route id", id)?])?
                .into_iter()
                .next(),
        )
    }

    /// Every route, by id.
    pub fn routes(&self) -> Result<Vec<RouteRecord>, StoreError> {
        read_routes(&self.conn, "", &[])
    }

    /// One formation.
    pub fn formation(&self, id: u64) -> Result<Option<FormationRecord>, StoreError> {
        Ok(
            read_formations(&self.conn, "WHERE id = ?1", &[&int("formation id", id)?])?
                .into_iter()
                .next(),
        )
    }

    /// Every formation, by id.
    pub fn formations(&self) -> Result<Vec<FormationRecord>, StoreError> {
        read_formations(&self.conn, "", &[])
    }

    /// One task.
    pub fn task(&self, id: TaskId) -> Result<Option<Task>, StoreError> {
        read_task(&self.conn, id)
    }

    /// Every task, by id (= submission order).
    pub fn tasks(&self) -> Result<Vec<Task>, StoreError> {
        read_tasks(&self.conn, "", &[])
    }

    /// The tasks in `state`, by id.
    pub fn tasks_in(&self, state: TaskState) -> Result<Vec<Task>, StoreError> {
        read_tasks(&self.conn, "WHERE state = ?1", &[&state.as_str()])
    }

    /// One run's summary record.
    pub fn run(&self, id: u64) -> Result<Option<RunRecord>, StoreError> {
        Ok(
            read_runs(&self.conn, "WHERE id = ?1", &[&int("run id", id)?])?
                .into_iter()
                .next(),
        )
    }

    /// Every run, by id.
    pub fn runs(&self) -> Result<Vec<RunRecord>, StoreError> {
        read_runs(&self.conn, "", &[])
    }

    /// The map a run was driven on (`None` for runs recorded before maps were kept with runs).
    pub fn run_map(&self, run_id: u64) -> Result<Option<MapRecord>, StoreError> {
        read_run_map(&self.conn, run_id)
    }

    /// A run's recording: its CSV chunks concatenated in order (`""` if none yet), or `None`
    /// when there is no such run.
    pub fn recording(&self, run_id: u64) -> Result<Option<String>, StoreError> {
        read_recording(&self.conn, run_id)
    }

    /// Entries of the event log, oldest first: after `q.since` the first `q.limit` past it,
    /// without it the newest `q.limit`; filtered by kind and task.
    pub fn events(&self, q: &EventQuery) -> Result<Vec<EventRecord>, StoreError> {
        read_events(&self.conn, q)
    }

    /// Where the embedded simulator's robots stood when last saved (robot id, pose), by id.
    pub fn sim_poses(&self) -> Result<Vec<(u32, Pose)>, StoreError> {
        let mut stmt = self.conn.prepare(
            "SELECT robot_id, x_m, y_m, theta_rad FROM sim_robot_poses ORDER BY robot_id",
        )?;
        let rows = stmt.query_map([], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, f64>(1)?,
                r.get::<_, f64>(2)?,
                r.get::<_, f64>(3)?,
            ))
        })?;
        let mut out = Vec::new();
        for row in rows {
            let (id, x, y, theta) = row?;
            let id = u32::try_from(id).map_err(|_| StoreError::Decode {
                what: "simulated robot id".into(),
                detail: format!("{id} is not a robot id"),
            })?;
            out.push((id, Pose::new(x, y, theta)));
        }
        Ok(out)
    }

    // -- single writes (each its own transaction)

    /// Saves where the embedded simulator's robots stand (replacing each robot's previous
    /// pose), in one transaction. Non-finite poses are refused.
    pub fn put_sim_poses(&mut self, poses: &[(u32, Pose)], at_ms: u64) -> Result<(), StoreError> {
        self.write(|w| {
            for (id, p) in poses {
                if !(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()) {
                    return Err(StoreError::Decode {
                        what: format!("pose of simulated robot {id}"),
                        detail: "not finite".into(),
                    });
                }
                w.tx.execute(
                    "INSERT INTO sim_robot_poses (robot_id, x_m, y_m, theta_rad, updated_ms)
                     VALUES (?1, ?2, ?3, ?4, ?5)
                     ON CONFLICT (robot_id) DO UPDATE SET x_m = ?2, y_m = ?3, theta_rad = ?4,
                     updated_ms = ?5",
                    rusqlite::params![id, p.x, p.y, p.theta, int("updated_ms", at_ms)?],
                )?;
            }
            Ok(())
        })
    }

    /// Stores the map in use (replacing the previous one).
    pub fn put_map(&mut self, map: &MapRecord) -> Result<(), StoreError> {
        self.write(|w| w.put_map(map))
    }

    /// Appends events to the log in one transaction, then drops the oldest entries beyond
    /// the newest `keep`; returns the id of the last one appended (0 for none). An event
    /// without a task takes the task of its stored formation (or of that formation's run).
    pub fn append_events(&mut self, events: &[EventRecord], keep: u64) -> Result<u64, StoreError> {
        self.write(|w| {
            let mut last = 0;
            for e in events {
                last = w.append_event(e)?;
            }
            w.trim_events(keep)?;
            Ok(last)
        })
    }

    /// Inserts or replaces a route.
    pub fn put_route(&mut self, route: &RouteRecord) -> Result<(), StoreError> {
        self.write(|w| w.put_route(route))
    }

    /// Deletes a route (releasing its reservation); `false` if there was none.
    pub fn delete_route(&mut self, id: u64) -> Result<bool, StoreError> {
        self.write(|w| w.delete_route(id))
    }

    /// Inserts or replaces a formation.
    pub fn put_formation(&mut self, formation: &FormationRecord) -> Result<(), StoreError> {
        self.write(|w| w.put_formation(formation))
    }

    /// Deletes a formation; `false` if there was none.
    pub fn delete_formation(&mut self, id: u64) -> Result<bool, StoreError> {
        self.write(|w| w.delete_formation(id))
    }

    /// Accepts a new task: assigns the next id and stores it queued.
    pub fn insert_task(&mut self, spec: &TaskSpec, at_ms: u64) -> Result<Task, StoreError> {
        self.write(|w| w.insert_task(spec, at_ms))
    }

    /// Accepts a new task submitted with an idempotency key (see
    /// [`Writer::insert_keyed_task`]).
    pub fn insert_keyed_task(
        &mut self,
        spec: &TaskSpec,
        key: Option<&str>,
        at_ms: u64,
    ) -> Result<Task, StoreError> {
        self.write(|w| w.insert_keyed_task(spec, key, at_ms))
    }

    /// Deletes the tasks `ids` (finished ones being pruned); returns how many there were.
    pub fn delete_tasks(&mut self, ids: &[TaskId]) -> Result<u64, StoreError> {
        self.write(|w| w.delete_tasks(ids))
    }

    /// Inserts or replaces a task as given.
    pub fn put_task(&mut self, task: &Task) -> Result<(), StoreError> {
        self.write(|w| w.put_task(task))
    }

    /// Applies a life-cycle event to a stored task in one transaction; an illegal event is
    /// [`StoreError::Transition`] and writes nothing.
    pub fn update_task(
        &mut self,
        id: TaskId,
        event: &TaskEvent,
        at_ms: u64,
    ) -> Result<Task, StoreError> {
        self.write(|w| w.update_task(id, event, at_ms))
    }

    /// Inserts or replaces a run record.
    pub fn put_run(&mut self, run: &RunRecord) -> Result<(), StoreError> {
        self.write(|w| w.put_run(run))
    }

    /// Appends a CSV chunk to a run's recording; returns the chunk's sequence number.
    pub fn append_recording(&mut self, run_id: u64, csv: &str) -> Result<u64, StoreError> {
        self.write(|w| w.append_recording(run_id, csv))
    }

    /// After a restart: in one transaction, pauses every running task (cause `restart`:
    /// robots may have moved) and formation, puts planning tasks back in the queue, then
    /// returns everything needed to rebuild the runtime.
    pub fn recover(&mut self, at_ms: u64) -> Result<Recovered, StoreError> {
        self.write(|w| {
            let mut paused_tasks = Vec::new();
            let mut requeued_tasks = Vec::new();
            for mut task in read_tasks(
                &w.tx,
                "WHERE state IN ('running', 'blocked', 'planning')",
                &[],
            )? {
                if matches!(task.state, TaskState::Running | TaskState::Blocked) {
                    task.apply(
                        &TaskEvent::Pause {
                            cause: PauseCause::Restart,
                        },
                        at_ms,
                    )?;
                    paused_tasks.push(task.id);
                } else {
                    task.apply(&TaskEvent::Wait, at_ms)?;
                    requeued_tasks.push(task.id);
                }
                w.put_task(&task)?;
            }
            let mut paused_formations = Vec::new();
            for mut f in read_formations(&w.tx, "WHERE state = ?1", &[&FORMATION_RUNNING])? {
                f.state = FORMATION_PAUSED.to_string();
                f.updated_ms = at_ms;
                w.put_formation(&f)?;
                paused_formations.push(f.id);
            }
            Ok(Recovered {
                map: read_map(&w.tx)?,
                routes: read_routes(&w.tx, "", &[])?,
                formations: read_formations(&w.tx, "", &[])?,
                tasks: read_tasks(&w.tx, "", &[])?,
                runs: read_runs(&w.tx, "", &[])?,
                paused_tasks,
                requeued_tasks,
                paused_formations,
            })
        })
    }
}

/// Writes inside one transaction (see [`Store::write`]); also reads, seeing the
/// transaction's own uncommitted changes.
pub struct Writer<'c> {
    tx: rusqlite::Transaction<'c>,
}

impl Writer<'_> {
    /// Stores the map in use (replacing the previous one).
    pub fn put_map(&mut self, map: &MapRecord) -> Result<(), StoreError> {
        self.tx.execute(
            "INSERT OR REPLACE INTO map_in_use (id, name, movingai, sidecar, updated_ms) \
             VALUES (1, ?1, ?2, ?3, ?4)",
            rusqlite::params![
                map.name,
                map.movingai,
                map.sidecar,
                int("map updated_ms", map.updated_ms)?
            ],
        )?;
        Ok(())
    }

    /// Inserts or replaces a route.
    pub fn put_route(&mut self, r: &RouteRecord) -> Result<(), StoreError> {
        let w = format!("route {}", r.id);
        self.tx.execute(
            "INSERT OR REPLACE INTO routes (id, cells, waypoints_m, cost, reserved, task_id, \
             created_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            rusqlite::params![
                int("route id", r.id)?,
                to_json(&w, &r.cells)?,
                to_json(&w, &r.waypoints_m)?,
                r.cost,
                r.reserved,
                opt_int("task id", r.task_id)?,
                int("route created_ms", r.created_ms)?
            ],
        )?;
        Ok(())
    }

    /// Appends one event to the log (see [`Store::append_events`]); returns its id.
    pub fn append_event(&mut self, e: &EventRecord) -> Result<u64, StoreError> {
        let formation = opt_int("formation id", e.formation_id)?;
        self.tx.execute(
            "INSERT INTO events (at_ms, seq, t_s, kind, task_id, formation_id, robot_id, body) \
             VALUES (?1, ?2, ?3, ?4, COALESCE(?5, \
                 (SELECT task_id FROM formations WHERE id = ?6), \
                 (SELECT task_id FROM runs WHERE formation_id = ?6 AND task_id IS NOT NULL \
                  ORDER BY id DESC LIMIT 1)), \
             ?6, ?7, ?8)",
            rusqlite::params![
                int("event at_ms", e.at_ms)?,
                int("event seq", e.seq)?,
                e.t_s,
                e.kind,
                opt_int("task id", e.task_id)?,
                formation,
                e.robot_id,
                to_json(&format!("event {}", e.seq), &e.event)?
            ],
        )?;
        uint("event id", self.tx.last_insert_rowid())
    }

    /// Drops the oldest log entries beyond the newest `keep`; returns how many went.
    pub fn trim_events(&mut self, keep: u64) -> Result<u64, StoreError> {
        let removed = self.tx.execute(
            "DELETE FROM events WHERE id <= (SELECT MAX(id) FROM events) - ?1",
            [int("events kept", keep)?],
        )?;
        Ok(removed as u64)
    }

    /// Deletes a route; `false` if there was none.
    pub fn delete_route(&mut self, id: u64) -> Result<bool, StoreError> {
        Ok(self
            .tx
            .execute("DELETE FROM routes WHERE id = ?1", [int("route id", id)?])?
            > 0)
    }

    /// Inserts or replaces a formation.
    pub fn put_formation(&mut self, f: &FormationRecord) -> Result<(), StoreError> {
        self.tx.execute(
            "INSERT OR REPLACE INTO formations (id, route_id, task_id, state, spec, updated_ms) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            rusqlite::params![
                int("formation id", f.id)?,
                opt_int("route id", f.route_id)?,
                opt_int("task id", f.task_id)?,
                f.state,
                to_json(&format!("formation {}", f.id), &f.spec)?,
                int("formation updated_ms", f.updated_ms)?
            ],
        )?;
        Ok(())
    }

    /// Deletes a formation; `false` if there was none.
    pub fn delete_formation(&mut self, id: u64) -> Result<bool, StoreError> {
        Ok(self.tx.execute(
            "DELETE FROM formations WHERE id = ?1",
            [int("formation id", id)?],
        )? > 0)
    }

    /// Accepts a new task: assigns the next id (never reused) and stores it queued.
    pub fn insert_task(&mut self, spec: &TaskSpec, at_ms: u64) -> Result<Task, StoreError> {
        self.insert_keyed_task(spec, None, at_ms)
    }

    /// Accepts a new task submitted with the client's idempotency key `key` (unique among
    /// the stored tasks: a second task with the same key is refused by the database).
    pub fn insert_keyed_task(
        &mut self,
        spec: &TaskSpec,
        key: Option<&str>,
        at_ms: u64,
    ) -> Result<Task, StoreError> {
        let mut task = Task::new(0, spec.clone(), at_ms);
        task.idempotency_key = key.map(str::to_string);
        self.tx.execute(
            "INSERT INTO tasks (spec, state, progress, robots, route_ids, submitted_ms, \
             updated_ms, idempotency_key) VALUES (?1, ?2, ?3, '[]', '[]', ?4, ?4, ?5)",
            rusqlite::params![
                to_json("new task spec", &task.spec)?,
                task.state.as_str(),
                to_json("new task progress", &task.progress)?,
                int("task submitted_ms", at_ms)?,
                key
            ],
        )?;
        task.id = uint("task id", self.tx.last_insert_rowid())?;
        Ok(task)
    }

    /// Inserts or replaces a task as given.
    pub fn put_task(&mut self, t: &Task) -> Result<(), StoreError> {
        let w = format!("task {}", t.id);
        self.tx.execute(
            &format!(
                "INSERT OR REPLACE INTO tasks ({TASK_COLUMNS}) VALUES \
                 (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)"
            ),
            rusqlite::params![
                int("task id", t.id)?,
                to_json(&w, &t.spec)?,
                t.state.as_str(),
                to_json(&w, &t.progress)?,
                to_json(&w, &t.robots)?,
                to_json(&w, &t.route_ids)?,
                int("task submitted_ms", t.times.submitted_ms)?,
                int("task updated_ms", t.times.updated_ms)?,
                opt_int("task started_ms", t.times.started_ms)?,
                opt_int("task finished_ms", t.times.finished_ms)?,
                t.failure,
                t.pause_cause.map(|p| to_json(&w, &p)).transpose()?,
                t.wait_reason.as_ref().map(|r| to_json(&w, r)).transpose()?,
                t.idempotency_key
            ],
        )?;
        Ok(())
    }

    /// Deletes the tasks `ids`; returns how many there were.
    pub fn delete_tasks(&mut self, ids: &[TaskId]) -> Result<u64, StoreError> {
        let mut deleted = 0;
        for &id in ids {
            deleted += self
                .tx
                .execute("DELETE FROM tasks WHERE id = ?1", [int("task id", id)?])?
                as u64;
        }
        Ok(deleted)
    }

    /// Reads a task, seeing this transaction's changes.
    pub fn task(&self, id: TaskId) -> Result<Option<Task>, StoreError> {
        read_task(&self.tx, id)
    }

    /// Applies a life-cycle event to a stored task; returns the updated task.
    pub fn update_task(
        &mut self,
        id: TaskId,
        event: &TaskEvent,
        at_ms: u64,
    ) -> Result<Task, StoreError> {
        let mut task = self
            .task(id)?
            .ok_or(StoreError::NotFound { entity: "task", id })?;
        task.apply(event, at_ms)?;
        self.put_task(&task)?;
        Ok(task)
    }

    /// Reads a task, lets `f` change it (assign robots and routes, progress, wait reason),
    /// stores it with `updated_ms = at_ms`, and returns it.
    pub fn modify_task(
        &mut self,
        id: TaskId,
        at_ms: u64,
        f: impl FnOnce(&mut Task),
    ) -> Result<Task, StoreError> {
        let mut task = self
            .task(id)?
            .ok_or(StoreError::NotFound { entity: "task", id })?;
        f(&mut task);
        task.id = id;
        task.times.updated_ms = at_ms;
        self.put_task(&task)?;
        Ok(task)
    }

    /// Inserts or replaces a run record.
    pub fn put_run(&mut self, r: &RunRecord) -> Result<(), StoreError> {
        self.tx.execute(
            // An upsert, not INSERT OR REPLACE: REPLACE deletes the row first, and the delete
            // cascades to the run's recording chunks.
            "INSERT INTO runs (id, formation_id, task_id, started_ms, finished_ms, summary) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6) ON CONFLICT (id) DO UPDATE SET \
             formation_id = excluded.formation_id, task_id = excluded.task_id, \
             started_ms = excluded.started_ms, finished_ms = excluded.finished_ms, \
             summary = excluded.summary",
            rusqlite::params![
                int("run id", r.id)?,
                opt_int("formation id", r.formation_id)?,
                opt_int("task id", r.task_id)?,
                int("run started_ms", r.started_ms)?,
                opt_int("run finished_ms", r.finished_ms)?,
                to_json(&format!("run {}", r.id), &r.summary)?
            ],
        )?;
        Ok(())
    }

    /// Stores the map a run is driven on (replacing one stored before for it); the run must
    /// be stored first. Deleted with the run.
    pub fn put_run_map(&mut self, run_id: u64, map: &MapRecord) -> Result<(), StoreError> {
        self.tx.execute(
            "INSERT OR REPLACE INTO run_maps (run_id, name, movingai, sidecar, updated_ms) \
             VALUES (?1, ?2, ?3, ?4, ?5)",
            rusqlite::params![
                int("run id", run_id)?,
                map.name,
                map.movingai,
                map.sidecar,
                int("run map updated_ms", map.updated_ms)?
            ],
        )?;
        Ok(())
    }

    /// Appends a CSV chunk to a run's recording (the first chunk should start with the
    /// header line); returns the chunk's sequence number. [`StoreError::NotFound`] if the run
    /// is not stored.
    pub fn append_recording(&mut self, run_id: u64, csv: &str) -> Result<u64, StoreError> {
        let id = int("run id", run_id)?;
        let exists: bool = self.tx.query_row(
            "SELECT EXISTS (SELECT 1 FROM runs WHERE id = ?1)",
            [id],
            |r| r.get(0),
        )?;
        if !exists {
            return Err(StoreError::NotFound {
                entity: "run",
                id: run_id,
            });
        }
        let seq: i64 = self.tx.query_row(
            "SELECT COALESCE(MAX(seq) + 1, 0) FROM run_recordings WHERE run_id = ?1",
            [id],
            |r| r.get(0),
        )?;
        self.tx.execute(
            "INSERT INTO run_recordings (run_id, seq, csv) VALUES (?1, ?2, ?3)",
            rusqlite::params![id, seq, csv],
        )?;
        uint("recording seq", seq)
    }
}

#[cfg(test)]
impl Store {
    /// The raw connection, for tests that inspect pragmas.
    pub(crate) fn conn_for_tests(&self) -> &Connection {
        &self.conn
    }
}
