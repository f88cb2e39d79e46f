//! `GET /map`, `PUT /map`, `GET /maps`.

use crate::api::ApiState;
use crate::api::body::JsonBody;
use crate::api::error::{ApiError, ApiResult, ErrorBody};
use crate::config::LimitsConfig;
use crate::fleet::model::{MapView, ShippedMap};
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;

/// Refuses a map larger than `[limits]` allows (422 `map_too_large`), before it is parsed.
fn check_size(view: &MapView, limits: &LimitsConfig) -> Result<(), ApiError> {
    let cells = u64::from(view.width) * u64::from(view.height);
    let rows = view.rows.len() as u64;
    if view.width > limits.max_map_width
        || view.height > limits.max_map_height
        || cells > limits.max_map_cells
        || rows > u64::from(limits.max_map_height)
    {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "map_too_large",
            format!(
                "a {}x{} map is larger than this server accepts: at most {} columns, {} rows and {} cells",
                view.width,
                view.height,
                limits.max_map_width,
                limits.max_map_height,
                limits.max_map_cells
            ),
        ));
    }
    Ok(())
}

/// The map in use.
#[utoipa::path(get, path = "/map", tag = "map",
    responses((status = 200, description = "The map in use", body = MapView)))]
pub async fn get_map(State(s): State<ApiState>) -> Json<MapView> {
    Json(s.fleet.map())
}

/// Replaces the map (releases every route); 409 while a formation is active.
#[utoipa::path(put, path = "/map", tag = "map", request_body = MapView,
    responses((status = 200, description = "The new map", body = MapView),
              (status = 400, description = "Malformed JSON", body = ErrorBody),
              (status = 409, description = "A formation is active", body = ErrorBody),
              (status = 413, description = "Body too large", body = ErrorBody),
              (status = 415, description = "Not JSON", body = ErrorBody),
              (status = 422, description = "Invalid map, or larger than the server's `[limits]` (`map_too_large`)", body = ErrorBody),
              (status = 503, description = "The database did not take the map (the old one stays)", body = ErrorBody)))]
pub async fn put_map(
    State(s): State<ApiState>,
    JsonBody(body): JsonBody<MapView>,
) -> ApiResult<Json<MapView>> {
    let view = body;
    check_size(&view, &s.fleet.config().limits)?;
    Ok(Json(s.service.replace_map(&view).await?))
}

/// The maps shipped with the server.
#[utoipa::path(get, path = "/maps", tag = "map",
    responses((status = 200, description = "Shipped maps", body = Vec<ShippedMap>)))]
pub async fn list_maps(State(s): State<ApiState>) -> Json<Vec<ShippedMap>> {
    Json(s.fleet.shipped_maps())
}
