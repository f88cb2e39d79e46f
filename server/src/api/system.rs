//! `GET /health`, `POST /estop`, `POST /estop/clear`.

use crate::api::ApiState;
use crate::api::error::ErrorBody;
use crate::fleet::model::{EstopView, Health};
use axum::Json;
use axum::extract::State;

/// Liveness and a few counters.
#[utoipa::path(get, path = "/api/v1/health", tag = "system",
    responses((status = 200, description = "The server is running", body = Health)))]
pub async fn health(State(s): State<ApiState>) -> Json<Health> {
    Json(s.fleet.health())
}

/// Emergency stop: every robot commanded to zero now; running formations paused.
#[utoipa::path(post, path = "/api/v1/estop", tag = "system",
    responses((status = 200, description = "E-stop engaged", body = EstopView),
              (status = 400, description = "Malformed request", body = ErrorBody)))]
pub async fn estop(State(s): State<ApiState>) -> Json<EstopView> {
    Json(EstopView {
        engaged: s.fleet.estop(),
    })
}

/// Clears the emergency stop; paused formations stay paused until resumed.
#[utoipa::path(post, path = "/api/v1/estop/clear", tag = "system",
    responses((status = 200, description = "E-stop cleared", body = EstopView),
              (status = 400, description = "Malformed request", body = ErrorBody)))]
pub async fn estop_clear(State(s): State<ApiState>) -> Json<EstopView> {
    Json(EstopView {
        engaged: s.fleet.estop_clear(),
    })
}
