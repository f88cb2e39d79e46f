//! The event log: every fleet event, as the telemetry WebSocket sends it, kept in the store
//! (bounded: the newest [`EVENT_LOG_ROWS`]), so clients can read what happened before they
//! connected or before the server restarted (`GET /api/v1/events`).
//!
//! A writer task ([`EventLog::run_writer`]) subscribes to the fleet's event broadcast and
//! commits what arrives within 100 ms of an event in one transaction; the control loop never
//! waits for it. At shutdown it writes what is still queued before it ends.

use crate::fleet::persist::{Persist, PersistError};
use crate::fleet::telemetry::{Event, EventKind};
use crate::store::{EventQuery, EventRecord, now_ms};
use serde::{Deserialize, Serialize};
use tokio::sync::broadcast;
use tokio::sync::broadcast::error::{RecvError, TryRecvError};
use tokio_util::sync::CancellationToken;
use utoipa::ToSchema;

/// Entries the log keeps; older ones are dropped as new ones arrive.
pub const EVENT_LOG_ROWS: u64 = 10_000;

/// Most events committed in one transaction.
const BATCH: usize = 512;

/// How long the writer gathers events after the first one before it commits them: at most
/// one commit (one fsync) per period however fast events come, so the log does not crowd
/// the store thread that every command and run recording also commits on.
const GATHER: std::time::Duration = std::time::Duration::from_millis(100);

/// Entries one read returns when the request names no limit.
pub const DEFAULT_EVENT_LIMIT: usize = 100;

/// Most entries one read returns.
pub const MAX_EVENT_LIMIT: usize = 1000;

/// The wire name of every event kind (`EventKind`'s `kind` tag), in declaration order.
pub const EVENT_KINDS: &[&str] = &[
    "started",
    "paused",
    "resumed",
    "waypoint_reached",
    "completed",
    "aborted",
    "fault",
    "recovered",
    "task_changed",
    "estop_engaged",
    "estop_cleared",
];

/// One entry of the event log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LoggedEvent {
    /// Position in the log: increasing, never reused, kept across restarts. Pass the last one
    /// read as `since` to read what came after it.
    pub id: u64,
    /// When it was logged, ms since the Unix epoch.
    pub at_ms: u64,
    /// The event's sequence number in the server run that emitted it (`seq` on the
    /// WebSocket; starts again from 1 after a restart).
    pub seq: u64,
    /// Seconds since that server run started (`t_s` on the WebSocket).
    pub t_s: f64,
    /// The task concerned: named by the event, or the task of the event's formation.
    pub task_id: Option<u64>,
    /// What happened.
    pub event: EventKind,
}

/// A read of the log that cannot be answered.
#[derive(Debug, thiserror::Error)]
pub enum EventQueryError {
    /// A `kind` no event has.
    #[error("unknown event kind `{kind}`: the kinds are {}", EVENT_KINDS.join(", "))]
    UnknownKind {
        /// The kind asked for.
        kind: String,
    },
    /// A limit outside 1..=[`MAX_EVENT_LIMIT`].
    #[error("limit must be between 1 and {MAX_EVENT_LIMIT}, got {limit}")]
    BadLimit {
        /// The limit asked for.
        limit: u64,
    },
    /// A `task` or `since` id beyond the largest id the store holds (2^63 − 1).
    #[error("{name} must be at most {}, got {value}", i64::MAX)]
    BadId {
        /// The parameter (`task` or `since`).
        name: &'static str,
        /// The value asked for.
        value: u64,
    },
    /// The database could not be read.
    #[error(transparent)]
    Persist(#[from] PersistError),
}

/// The fleet's event log in the store: the writer that fills it and the reads of it.
#[derive(Clone, Debug)]
pub struct EventLog {
    persist: Persist,
    keep: u64,
}

impl EventLog {
    /// The log in `persist`'s database, keeping the newest [`EVENT_LOG_ROWS`] entries.
    pub fn new(persist: Persist) -> Self {
        Self {
            persist,
            keep: EVENT_LOG_ROWS,
        }
    }

    /// The same log keeping the newest `keep` entries.
    pub fn keeping(mut self, keep: u64) -> Self {
        self.keep = keep;
        self
    }

    /// Writes every event `events` delivers into the log until `cancel`, then what is still
    /// queued. Subscribe before the fleet starts so no event is missed. Events the
    /// broadcast dropped for a slow writer, and batches the store refused, are reported as
    /// warnings and skipped: the log never holds the fleet back.
    pub async fn run_writer(
        self,
        mut events: broadcast::Receiver<Event>,
        cancel: CancellationToken,
    ) {
        loop {
            let first = tokio::select! {
                biased;
                _ = cancel.cancelled() => break,
                r = events.recv() => r,
            };
            let mut batch = Vec::new();
            match first {
                Ok(e) => {
                    trace(&e.event);
                    batch.push(record(&e, now_ms()));
                }
                Err(RecvError::Lagged(n)) => {
                    tracing::warn!(skipped = n, "event log fell behind: events not logged");
                }
                Err(RecvError::Closed) => break,
            }
            tokio::select! {
                _ = tokio::time::sleep(GATHER) => {}
                _ = cancel.cancelled() => {}
            }
            let open = drain(&mut events, &mut batch);
            self.write(batch).await;
            if !open {
                return;
            }
        }
        let mut batch = Vec::new();
        drain(&mut events, &mut batch);
        self.write(batch).await;
    }

    async fn write(&self, batch: Vec<EventRecord>) {
        if batch.is_empty() {
            return;
        }
        let keep = self.keep;
        let n = batch.len();
        if let Err(e) = self
            .persist
            .call(move |s| s.append_events(&batch, keep))
            .await
        {
            tracing::warn!(error = %e, events = n, "events not logged");
        }
    }

    /// Entries of the log, oldest first: after `since` the first `limit` past it, without it
    /// the newest `limit`; only of `kinds` (empty: all) and of `task_id` when given.
    pub async fn read(
        &self,
        since: Option<u64>,
        kinds: Vec<String>,
        task_id: Option<u64>,
        limit: Option<u64>,
    ) -> Result<Vec<LoggedEvent>, EventQueryError> {
        if let Some(kind) = kinds.iter().find(|k| !EVENT_KINDS.contains(&k.as_str())) {
            return Err(EventQueryError::UnknownKind { kind: kind.clone() });
        }
        let limit = match limit {
            None => DEFAULT_EVENT_LIMIT,
            Some(l) if (1..=MAX_EVENT_LIMIT as u64).contains(&l) => l as usize,
            Some(limit) => return Err(EventQueryError::BadLimit { limit }),
        };
        // Ids are stored as signed 64-bit integers.
        for (name, v) in [("task", task_id), ("since", since)] {
            if let Some(value) = v.filter(|v| i64::try_from(*v).is_err()) {
                return Err(EventQueryError::BadId { name, value });
            }
        }
        let q = EventQuery {
            since,
            kinds,
            task_id,
            limit,
        };
        let rows = self.persist.call(move |s| s.events(&q)).await?;
        Ok(rows.into_iter().filter_map(logged).collect())
    }
}

/// Moves what `events` holds now into `batch` (up to [`BATCH`]); `false` once the broadcast
/// has closed.
fn drain(events: &mut broadcast::Receiver<Event>, batch: &mut Vec<EventRecord>) -> bool {
    while batch.len() < BATCH {
        match events.try_recv() {
            Ok(e) => {
                trace(&e.event);
                batch.push(record(&e, now_ms()));
            }
            Err(TryRecvError::Lagged(n)) => {
                tracing::warn!(skipped = n, "event log fell behind: events not logged");
            }
            Err(TryRecvError::Empty) => return true,
            Err(TryRecvError::Closed) => return false,
        }
    }
    true
}

/// Logs a lifecycle event as a structured `tracing` event: task state changes, formations
/// started, paused, resumed, completed and aborted, and the e-stop at info; faults at warn;
/// recoveries at info. Waypoints are left to the event log (25 per leg).
fn trace(e: &EventKind) {
    match e {
        EventKind::TaskChanged {
            task_id,
            state,
            message,
        } => tracing::info!(
            task = task_id,
            state = state.as_str(),
            reason = message.as_deref(),
            "task changed"
        ),
        EventKind::Fault {
            code,
            message,
            robot_id,
            formation_id,
        } => tracing::warn!(
            code = code.as_str(),
            robot = robot_id,
            formation = formation_id,
            "{message}"
        ),
        EventKind::Recovered { code, robot_id } => {
            tracing::info!(code = code.as_str(), robot = robot_id, "recovered")
        }
        EventKind::Started { formation_id } => {
            tracing::info!(formation = formation_id, "formation started")
        }
        EventKind::Paused { formation_id } => {
            tracing::info!(formation = formation_id, "formation paused")
        }
        EventKind::Resumed { formation_id } => {
            tracing::info!(formation = formation_id, "formation resumed")
        }
        EventKind::Completed { formation_id, .. } => {
            tracing::info!(formation = formation_id, "formation completed")
        }
        EventKind::Aborted {
            formation_id,
            reason,
        } => {
            tracing::info!(
                formation = formation_id,
                reason = reason.as_str(),
                "formation aborted"
            )
        }
        EventKind::EstopEngaged => tracing::warn!("emergency stop engaged"),
        EventKind::EstopCleared => tracing::info!("emergency stop cleared"),
        EventKind::WaypointReached { .. } => {}
    }
}

/// The store's record of an event received at `at_ms`.
fn record(e: &Event, at_ms: u64) -> EventRecord {
    let (task_id, formation_id, robot_id) = match &e.event {
        EventKind::Started { formation_id }
        | EventKind::Paused { formation_id }
        | EventKind::Resumed { formation_id }
        | EventKind::WaypointReached { formation_id, .. }
        | EventKind::Completed { formation_id, .. }
        | EventKind::Aborted { formation_id, .. } => (None, Some(*formation_id), None),
        EventKind::Fault {
            robot_id,
            formation_id,
            ..
        } => (None, *formation_id, *robot_id),
        EventKind::Recovered { robot_id, .. } => (None, None, Some(*robot_id)),
        EventKind::TaskChanged { task_id, .. } => (Some(*task_id), None, None),
        EventKind::EstopEngaged | EventKind::EstopCleared => (None, None, None),
    };
    let event = serde_json::to_value(&e.event).unwrap_or_default();
    EventRecord {
        id: 0,
        at_ms,
        seq: e.seq,
        t_s: e.t_s,
        kind: kind_of(&event).to_string(),
        task_id,
        formation_id,
        robot_id,
        event,
    }
}

/// The `kind` tag of an event's JSON.
fn kind_of(event: &serde_json::Value) -> &str {
    event["kind"].as_str().unwrap_or_default()
}

/// The API's entry for a stored record; `None` (and a warning) for one this build cannot
/// read.
fn logged(r: EventRecord) -> Option<LoggedEvent> {
    match serde_json::from_value::<EventKind>(r.event) {
        Ok(event) => Some(LoggedEvent {
            id: r.id,
            at_ms: r.at_ms,
            seq: r.seq,
            t_s: r.t_s,
            task_id: r.task_id,
            event,
        }),
        Err(e) => {
            tracing::warn!(id = r.id, error = %e, "event log entry not readable: skipped");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::telemetry::FaultCode;
    use crate::task::TaskState;

    fn every_kind() -> Vec<EventKind> {
        vec![
            EventKind::Started { formation_id: 1 },
            EventKind::Paused { formation_id: 1 },
            EventKind::Resumed { formation_id: 1 },
            EventKind::WaypointReached {
                formation_id: 1,
                index: 2,
                count: 5,
            },
            EventKind::Completed {
                formation_id: 1,
                duration_s: 3.5,
            },
            EventKind::Aborted {
                formation_id: 1,
                reason: "operator".into(),
            },
            EventKind::Fault {
                code: FaultCode::PoseStale,
                message: "pose of robot 2 is 0.3 s old".into(),
                robot_id: Some(2),
                formation_id: Some(1),
            },
            EventKind::Recovered {
                code: FaultCode::PoseStale,
                robot_id: 2,
            },
            EventKind::TaskChanged {
                task_id: 4,
                state: TaskState::Running,
                message: None,
            },
            EventKind::EstopEngaged,
            EventKind::EstopCleared,
        ]
    }

    #[test]
    fn the_kind_list_names_every_event_kind_in_order() {
        let kinds: Vec<String> = every_kind()
            .iter()
            .map(|k| kind_of(&serde_json::to_value(k).unwrap()).to_string())
            .collect();
        assert_eq!(kinds, EVENT_KINDS);
    }

    #[test]
    fn records_name_their_task_formation_and_robot_and_read_back_as_sent() {
        for (i, kind) in every_kind().into_iter().enumerate() {
            let e = Event {
                seq: i as u64 + 1,
                t_s: 0.25 * i as f64,
                event: kind.clone(),
            };
            let r = record(&e, 1_000 + i as u64);
            assert_eq!(r.kind, EVENT_KINDS[i]);
            let back = logged(EventRecord { id: 9, ..r.clone() }).unwrap();
            assert_eq!(
                (back.id, back.at_ms, back.seq, back.t_s, back.event),
                (9, 1_000 + i as u64, e.seq, e.t_s, kind.clone())
            );
            match kind {
                EventKind::TaskChanged { .. } => assert_eq!(r.task_id, Some(4)),
                EventKind::Fault { .. } => {
                    assert_eq!((r.formation_id, r.robot_id), (Some(1), Some(2)))
                }
                EventKind::Recovered { .. } => assert_eq!(r.robot_id, Some(2)),
                EventKind::EstopEngaged | EventKind::EstopCleared => {
                    assert_eq!((r.task_id, r.formation_id, r.robot_id), (None, None, None))
                }
                _ => assert_eq!(r.formation_id, Some(1)),
            }
        }
    }
}
