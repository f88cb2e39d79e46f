//! `GET /events`: the event log (what the telemetry WebSocket sent, kept across restarts).

use crate::api::ApiState;
use crate::api::error::{ApiResult, ErrorBody};
use crate::app::LoggedEvent;
use axum::Json;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Query, State};
use serde::Deserialize;
use utoipa::IntoParams;

/// The query of `GET /events`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct EventParams {
    /// Only entries after this log id (the `id` of the last entry read), oldest first.
    /// Without it: the newest entries.
    pub since: Option<u64>,
    /// Only these kinds, comma-separated (`fault,aborted`): `started`, `paused`, `resumed`,
    /// `waypoint_reached`, `completed`, `aborted`, `fault`, `recovered`, `task_changed`,
    /// `estop_engaged`, `estop_cleared`.
    #[param(
        pattern = r"^\s*(started|paused|resumed|waypoint_reached|completed|aborted|fault|recovered|task_changed|estop_engaged|estop_cleared)?\s*(,\s*(started|paused|resumed|waypoint_reached|completed|aborted|fault|recovered|task_changed|estop_engaged|estop_cleared)?\s*)*$"
    )]
    pub kind: Option<String>,
    /// Only entries concerning this task (its state changes and its formations' events).
    pub task: Option<u64>,
    /// At most this many entries (default 100).
    #[param(minimum = 1, maximum = 1000)]
    pub limit: Option<u64>,
}

impl EventParams {
    /// The kinds asked for (none: every kind).
    fn kinds(&self) -> Vec<String> {
        self.kind
            .iter()
            .flat_map(|k| k.split(','))
            .map(str::trim)
            .filter(|k| !k.is_empty())
            .map(str::to_string)
            .collect()
    }
}

/// The event log, oldest first: the newest `limit` entries, or with `since` the first `limit`
/// after that id; filtered by `kind` and `task`. Bounded (the newest 10 000 entries are
/// kept) and kept across restarts.
#[utoipa::path(get, path = "/events", tag = "telemetry", params(EventParams),
    responses((status = 200, description = "Logged events, oldest first", body = Vec<LoggedEvent>),
              (status = 400, description = "Malformed query (`invalid_query`)", body = ErrorBody),
              (status = 422, description = "Unknown event kind (`unknown_kind`) limit outside 1–1000 (`invalid_limit`), or a `task`/`since` id above 2^63 − 1 (`invalid_id`)", body = ErrorBody),
              (status = 503, description = "The database could not be read", body = ErrorBody)))]
pub async fn list_events(
    State(s): State<ApiState>,
    query: Result<Query<EventParams>, QueryRejection>,
) -> ApiResult<Json<Vec<LoggedEvent>>> {
    let Query(q) = query?;
    Ok(Json(
        s.events.read(q.since, q.kinds(), q.task, q.limit).await?,
    ))
}
