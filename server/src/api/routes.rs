//! `POST /routes`, `POST /routes/preview`, `GET /routes`, `GET /routes/{id}`,
//! `DELETE /routes/{id}`.

use crate::api::ApiState;
use crate::api::body::JsonBody;
use crate::api::error::{ApiResult, ErrorBody};
use crate::fleet::model::{RouteRequest, RouteView};
use axum::Json;
use axum::extract::rejection::PathRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A route as it would be planned now, not reserved (`POST /routes/preview`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RoutePreview {
    /// Start cell.
    pub start: [u32; 2],
    /// Goal cell.
    pub goal: [u32; 2],
    /// The A* cells from start to goal (none of them reserved by the preview).
    pub cells: Vec<[u32; 2]>,
    /// Corner-trimmed route points in metres `[x, y]` (thesis Algorithm 3).
    pub waypoints_m: Vec<[f64; 2]>,
    /// Path cost (cells moved; diagonals √2).
    pub cost: f64,
}

impl From<RouteView> for RoutePreview {
    fn from(r: RouteView) -> Self {
        Self {
            start: r.start,
            goal: r.goal,
            cells: r.cells,
            waypoints_m: r.waypoints_m,
            cost: r.cost,
        }
    }
}

/// Plans and reserves a route (reserved cells of other routes are obstacles).
#[utoipa::path(post, path = "/routes", tag = "routes", request_body = RouteRequest,
    responses((status = 201, description = "The reserved route", body = RouteView),
              (status = 400, description = "Malformed JSON", body = ErrorBody),
              (status = 409, description = "Start or goal already reserved", body = ErrorBody),
              (status = 413, description = "Body too large", body = ErrorBody),
              (status = 415, description = "Not JSON", body = ErrorBody),
              (status = 422, description = "No path (`no_path`), a cell outside the map (`cell_outside_map`) or blocked (`cell_blocked`)", body = ErrorBody),
              (status = 503, description = "The database did not take the route (nothing reserved)", body = ErrorBody)))]
pub async fn create_route(
    State(s): State<ApiState>,
    JsonBody(body): JsonBody<RouteRequest>,
) -> ApiResult<(StatusCode, Json<RouteView>)> {
    let req = body;
    Ok((
        StatusCode::CREATED,
        Json(s.service.create_route(&req).await?),
    ))
}

/// Plans a route as `POST /routes` would now (reserved cells of other routes are obstacles)
/// and reserves nothing: a dry run, e.g. to show the route before submitting a task.
#[utoipa::path(post, path = "/routes/preview", tag = "routes", request_body = RouteRequest,
    responses((status = 200, description = "The route as it would be planned (not reserved)", body = RoutePreview),
              (status = 400, description = "Malformed JSON", body = ErrorBody),
              (status = 409, description = "Start or goal reserved by another route", body = ErrorBody),
              (status = 413, description = "Body too large", body = ErrorBody),
              (status = 415, description = "Not JSON", body = ErrorBody),
              (status = 422, description = "No path (`no_path`), a cell outside the map (`cell_outside_map`) or blocked (`cell_blocked`)", body = ErrorBody)))]
pub async fn preview_route(
    State(s): State<ApiState>,
    JsonBody(body): JsonBody<RouteRequest>,
) -> ApiResult<Json<RoutePreview>> {
    let req = body;
    Ok(Json(s.fleet.preview_route(&req)?.into()))
}

/// Every reserved route.
#[utoipa::path(get, path = "/routes", tag = "routes",
    responses((status = 200, description = "Reserved routes", body = Vec<RouteView>)))]
pub async fn list_routes(State(s): State<ApiState>) -> Json<Vec<RouteView>> {
    Json(s.fleet.routes())
}

/// One route.
#[utoipa::path(get, path = "/routes/{id}", tag = "routes",
    params(("id" = u64, Path, description = "Route id")),
    responses((status = 200, description = "The route", body = RouteView),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such route", body = ErrorBody)))]
pub async fn get_route(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<Json<RouteView>> {
    let Path(id) = id?;
    Ok(Json(s.fleet.route(id)?))
}

/// Releases a route's reservation; 409 while a formation uses it.
#[utoipa::path(delete, path = "/routes/{id}", tag = "routes",
    params(("id" = u64, Path, description = "Route id")),
    responses((status = 204, description = "Released"),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such route", body = ErrorBody),
              (status = 409, description = "In use by a formation", body = ErrorBody),
              (status = 503, description = "The database did not take the release (still reserved)", body = ErrorBody)))]
pub async fn delete_route(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<StatusCode> {
    let Path(id) = id?;
    s.service.delete_route(id).await?;
    Ok(StatusCode::NO_CONTENT)
}
