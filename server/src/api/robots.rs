//! `GET /robots`, `GET /robots/{id}`.

use crate::api::ApiState;
use crate::api::error::{ApiResult, ErrorBody};
use crate::fleet::model::RobotView;
use axum::Json;
use axum::extract::rejection::PathRejection;
use axum::extract::{Path, State};

/// Every robot: link state, pose, pose age, v, ω, wheel speeds, formation, and its status
/// (`estopped` > `offline` > `lost` > `blocked` > `yielding` / `parking` > `driving` >
/// `assigned` > `idle`: the first that holds) with the reason.
#[utoipa::path(get, path = "/robots", tag = "robots",
    responses((status = 200, description = "Robots", body = Vec<RobotView>)))]
pub async fn list_robots(State(s): State<ApiState>) -> Json<Vec<RobotView>> {
    Json(s.fleet.robots())
}

/// One robot, with its status and the reason.
#[utoipa::path(get, path = "/robots/{id}", tag = "robots",
    params(("id" = u32, Path, description = "Robot id")),
    responses((status = 200, description = "The robot", body = RobotView),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such robot", body = ErrorBody)))]
pub async fn get_robot(
    State(s): State<ApiState>,
    id: Result<Path<u32>, PathRejection>,
) -> ApiResult<Json<RobotView>> {
    let Path(id) = id?;
    Ok(Json(s.fleet.robot(id)?))
}
