//! `POST /tasks` (with `Idempotency-Key`), `GET /tasks` (filtered, paged), `DELETE /tasks`
//! (pruning finished tasks), `GET /tasks/{id}`, `POST /tasks/{id}/cancel|resume`.

use crate::api::ApiState;
use crate::api::body::JsonBody;
use crate::api::error::{ApiError, ApiResult, ErrorBody};
use crate::api::listing;
use crate::fleet::tasks::TaskView;
use crate::task::listing::TaskFilter;
use crate::task::{TaskId, TaskSpec, TaskState};
use axum::Json;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderName, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// The request header naming a submission, so that a retried request does not create a
/// second task (draft-ietf-httpapi-idempotency-key-header).
pub const IDEMPOTENCY_KEY: HeaderName = HeaderName::from_static("idempotency-key");

/// Longest accepted idempotency key, in bytes.
pub const MAX_IDEMPOTENCY_KEY: usize = 255;

/// The response header set when a submission was answered with the task an earlier request
/// under the same key created.
pub const IDEMPOTENT_REPLAYED: HeaderName = HeaderName::from_static("idempotent-replayed");

/// The `Idempotency-Key` of a request, if it sent one: 1–255 visible ASCII characters
/// (spaces inside allowed), else 400 `invalid_idempotency_key`.
fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, ApiError> {
    let Some(value) = headers.get(&IDEMPOTENCY_KEY) else {
        return Ok(None);
    };
    let bad = |why: &str| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            "invalid_idempotency_key",
            format!(
                "Idempotency-Key {why}: it must be 1 to {MAX_IDEMPOTENCY_KEY} visible ASCII characters, e.g. a UUID"
            ),
        )
    };
    let text = value.to_str().map_err(|_| bad("is not ASCII"))?.trim();
    if text.is_empty() {
        return Err(bad("is empty"));
    }
    if text.len() > MAX_IDEMPOTENCY_KEY {
        return Err(bad(&format!("is {} bytes long", text.len())));
    }
    if text.chars().any(|c| c.is_ascii_control()) {
        return Err(bad("holds a control character"));
    }
    Ok(Some(text.to_string()))
}

/// Submits a delivery task: `{from, to, robots: [ids] | count, topology?, offset_m?,
/// return_trip, priority?}` (places are `[column, row]` or station names). Stored before the
/// answer; starts when robots and cells allow (priority, then submission order). With an
/// `Idempotency-Key`, a retry of the same request gets the same task back (200,
/// `Idempotent-Replayed: true`) instead of creating a second one.
#[utoipa::path(post, path = "/tasks", tag = "tasks", request_body = TaskSpec,
    params(("Idempotency-Key" = Option<String>, Header,
            description = "Names this submission (1–255 visible ASCII characters, e.g. a UUID): a retried request with the same key and body gets the task the first one created; the same key with another body is refused (`idempotency_key_reused`). The key is kept with the task until it is pruned.")),
    responses((status = 201, description = "Accepted (state `queued`)", body = TaskView),
              (status = 200, description = "A retry: the task an earlier request with the same `Idempotency-Key` created, in its current state (header `Idempotent-Replayed: true`)", body = TaskView),
              (status = 400, description = "Malformed JSON, or a malformed `Idempotency-Key` (`invalid_idempotency_key`)", body = ErrorBody),
              (status = 413, description = "Body too large", body = ErrorBody),
              (status = 415, description = "Not JSON", body = ErrorBody),
              (status = 422, description = "Unknown station or robot, blocked or outside cell, same pickup and drop-off, bad count or offset, no room for the robots outside the task to stand aside (`no_room_aside`), or an `Idempotency-Key` used before with another body (`idempotency_key_reused`)", body = ErrorBody),
              (status = 503, description = "The database did not take the task", body = ErrorBody)))]
pub async fn submit_task(
    State(s): State<ApiState>,
    headers: HeaderMap,
    JsonBody(body): JsonBody<TaskSpec>,
) -> ApiResult<Response> {
    let key = idempotency_key(&headers)?;
    let submitted = s.tasks.submit_keyed(body, key).await?;
    Ok(if submitted.replayed {
        (
            StatusCode::OK,
            [(IDEMPOTENT_REPLAYED, HeaderValue::from_static("true"))],
            Json(submitted.view),
        )
            .into_response()
    } else {
        (StatusCode::CREATED, Json(submitted.view)).into_response()
    })
}

/// The query of `GET /tasks`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct TaskParams {
    /// Only tasks in these states, comma-separated (`queued,running`): `queued`,
    /// `planning`, `running`, `paused`, `blocked`, `completed`, `failed`, `aborted`.
    #[param(
        pattern = r"^\s*(queued|planning|running|paused|blocked|completed|failed|aborted)?\s*(,\s*(queued|planning|running|paused|blocked|completed|failed|aborted)?\s*)*$"
    )]
    pub state: Option<String>,
    /// Only tasks this robot drives (or was asked for by id).
    #[param(value_type = Option<u64>, maximum = 4294967295_u64)]
    pub robot: Option<u32>,
    /// At most this many tasks (default: all that match). When more follow, the `Link`
    /// header names the next page (`rel="next"`) and `Next-Cursor` gives its cursor.
    #[param(minimum = 1, maximum = 1000)]
    pub limit: Option<u64>,
    /// The tasks after this one: the `Next-Cursor` of the page before (a task id, at most
    /// 2^63 − 1).
    pub cursor: Option<TaskId>,
}

impl TaskParams {
    /// The filter asked for; an unknown state is 422 `unknown_state`, naming the states.
    fn filter(&self) -> Result<TaskFilter, ApiError> {
        let known: Vec<&str> = TaskState::ALL.iter().map(|s| s.as_str()).collect();
        Ok(TaskFilter {
            states: listing::states(self.state.as_deref(), "task", &known, TaskState::from_name)?,
            robot: self.robot,
        })
    }

    /// The filter and limit as the next page's query.
    fn query(&self) -> Vec<(&'static str, String)> {
        listing::next_query(
            self.state.as_deref(),
            &[("robot", self.robot.map(u64::from)), ("limit", self.limit)],
        )
    }
}

/// The tasks, by id (submission order), filtered by `state` and `robot`, paged with `limit`
/// and `cursor`.
#[utoipa::path(get, path = "/tasks", tag = "tasks", params(TaskParams),
    responses((status = 200, description = "Tasks, by id; with more to come, headers `Link: <…>; rel=\"next\"` and `Next-Cursor`", body = Vec<TaskView>),
              (status = 400, description = "Malformed query (`invalid_query`)", body = ErrorBody),
              (status = 422, description = "Unknown state (`unknown_state`), a limit outside 1–1000 (`invalid_limit`), or a cursor or task id above 2^63 − 1 (`invalid_id`)", body = ErrorBody)))]
pub async fn list_tasks(
    State(s): State<ApiState>,
    query: Result<Query<TaskParams>, QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = query?;
    let (filter, limit) = (q.filter()?, listing::limit(q.limit)?);
    let cursor = listing::id("cursor", q.cursor)?;
    let page = s.tasks.list_page(&filter, cursor, limit).await;
    Ok(listing::respond(page, "/api/v1/tasks", &q.query()))
}

/// The query of `DELETE /tasks`.
#[derive(Debug, Clone, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct PruneParams {
    /// Delete the tasks that ended (completed, failed or aborted) at least this many seconds
    /// ago; 0 deletes every ended task. Tasks that have not ended are never deleted.
    #[param(value_type = u64, maximum = 4294967295_u64)]
    pub ended_before_s: u32,
}

/// What `DELETE /tasks` deleted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Pruned {
    /// The ids of the deleted tasks (their runs and logged events are kept).
    pub pruned: Vec<TaskId>,
}

/// Prunes finished tasks: deletes those that ended at least `ended_before_s` seconds ago,
/// from the database and the listing (their recorded runs and events stay).
#[utoipa::path(delete, path = "/tasks", tag = "tasks", params(PruneParams),
    responses((status = 200, description = "The deleted tasks", body = Pruned),
              (status = 400, description = "Missing, malformed or too large (above 4294967295) `ended_before_s` (`invalid_query`)", body = ErrorBody),
              (status = 503, description = "The database did not take the change (nothing deleted)", body = ErrorBody)))]
pub async fn prune_tasks(
    State(s): State<ApiState>,
    query: Result<Query<PruneParams>, QueryRejection>,
) -> ApiResult<Json<Pruned>> {
    let Query(q) = query?;
    let age_ms = u64::from(q.ended_before_s) * 1000;
    Ok(Json(Pruned {
        pruned: s.tasks.prune(age_ms).await?,
    }))
}

/// One task: state, progress, timestamps, failure and wait reasons.
#[utoipa::path(get, path = "/tasks/{id}", tag = "tasks",
    params(("id" = u64, Path, description = "Task id")),
    responses((status = 200, description = "The task", body = TaskView),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such task", body = ErrorBody)))]
pub async fn get_task(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<Json<TaskView>> {
    let Path(id) = id?;
    Ok(Json(s.tasks.get(id).await?))
}

/// Cancels a task that has not ended: its robots stop, its reservation is released.
#[utoipa::path(post, path = "/tasks/{id}/cancel", tag = "tasks",
    params(("id" = u64, Path, description = "Task id")),
    responses((status = 200, description = "Cancelled (state `aborted`)", body = TaskView),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such task", body = ErrorBody),
              (status = 409, description = "The task has already ended", body = ErrorBody),
              (status = 503, description = "The database did not take the change", body = ErrorBody)))]
pub async fn cancel_task(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<Json<TaskView>> {
    let Path(id) = id?;
    Ok(Json(s.tasks.cancel(id).await?))
}

/// Resumes a paused task; one paused by a server restart is replanned from where its robots
/// stand.
#[utoipa::path(post, path = "/tasks/{id}/resume", tag = "tasks",
    params(("id" = u64, Path, description = "Task id")),
    responses((status = 200, description = "Resumed (state `running`, or `queued` with a wait reason)", body = TaskView),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such task", body = ErrorBody),
              (status = 409, description = "Not paused, or e-stop engaged", body = ErrorBody),
              (status = 503, description = "The database did not take the change", body = ErrorBody)))]
pub async fn resume_task(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<Json<TaskView>> {
    let Path(id) = id?;
    Ok(Json(s.tasks.resume(id).await?))
}
