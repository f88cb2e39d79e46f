//! `POST /tasks`, `GET /tasks`, `GET /tasks/{id}`, `POST /tasks/{id}/cancel|resume`.

use crate::api::ApiState;
use crate::api::body::JsonBody;
use crate::api::error::{ApiResult, ErrorBody};
use crate::fleet::tasks::TaskView;
use crate::task::TaskSpec;
use axum::Json;
use axum::extract::rejection::PathRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;

/// Submits a delivery task: `{from, to, robots: [ids] | count, topology?, offset_m?,
/// return_trip, priority?}` (places are `[column, row]` or station names). Stored before the
/// answer; starts when robots and cells allow (priority, then submission order).
#[utoipa::path(post, path = "/tasks", tag = "tasks", request_body = TaskSpec,
    responses((status = 201, description = "Accepted (state `queued`)", body = TaskView),
              (status = 400, description = "Malformed JSON", body = ErrorBody),
              (status = 413, description = "Body too large", body = ErrorBody),
              (status = 415, description = "Not JSON", body = ErrorBody),
              (status = 422, description = "Unknown station or robot, blocked or outside cell, same pickup and drop-off, bad count or offset, or no room for the robots outside the task to stand aside (`no_room_aside`)", body = ErrorBody),
              (status = 503, description = "The database did not take the task", body = ErrorBody)))]
pub async fn submit_task(
    State(s): State<ApiState>,
    JsonBody(body): JsonBody<TaskSpec>,
) -> ApiResult<(StatusCode, Json<TaskView>)> {
    let spec = body;
    Ok((StatusCode::CREATED, Json(s.tasks.submit(spec).await?)))
}

/// Every task, by id (submission order).
#[utoipa::path(get, path = "/tasks", tag = "tasks",
    responses((status = 200, description = "Tasks", body = Vec<TaskView>)))]
pub async fn list_tasks(State(s): State<ApiState>) -> Json<Vec<TaskView>> {
    Json(s.tasks.list().await)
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
