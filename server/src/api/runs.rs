//! `GET /runs`, `GET /runs/{id}`, `GET /runs/{id}/telemetry.csv`,
//! `GET /runs/{id}/plots/{name}.png`.

use crate::api::ApiState;
use crate::api::error::{ApiError, ApiResult, ErrorBody};
use crate::api::tasks::persisted;
use crate::fleet::persist::grid_of;
use crate::fleet::runs::{PLOT_NAMES, RunError, RunSummary, render_plot};
use axum::Json;
use axum::extract::rejection::PathRejection;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

fn not_found(id: u64) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        "not_found",
        format!("run {id} not found"),
    )
}

/// Ids beyond SQLite's signed 64-bit range cannot name a stored run: 404, not a store error.
fn storable(id: u64) -> ApiResult<u64> {
    if i64::try_from(id).is_ok() {
        Ok(id)
    } else {
        Err(not_found(id))
    }
}

async fn summary(s: &ApiState, id: u64) -> ApiResult<RunSummary> {
    let id = storable(id)?;
    let record = persisted(s.persist.call(move |st| st.run(id)).await)?.ok_or(not_found(id))?;
    RunSummary::from_record(&record).ok_or_else(|| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "bad_run_record",
            format!("run {id}'s stored summary does not decode"),
        )
    })
}

/// Every recorded formation run, by id.
#[utoipa::path(get, path = "/api/v1/runs", tag = "runs",
    responses((status = 200, description = "Run summaries", body = Vec<RunSummary>),
              (status = 503, description = "The database is unavailable", body = ErrorBody)))]
pub async fn list_runs(State(s): State<ApiState>) -> ApiResult<Json<Vec<RunSummary>>> {
    let records = persisted(s.persist.call(|st| st.runs()).await)?;
    Ok(Json(
        records.iter().filter_map(RunSummary::from_record).collect(),
    ))
}

/// One run's summary: completion time, RMS errors, minimum pair distance, faults, plot names.
#[utoipa::path(get, path = "/api/v1/runs/{id}", tag = "runs",
    params(("id" = u64, Path, description = "Run id")),
    responses((status = 200, description = "The run summary", body = RunSummary),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such run", body = ErrorBody)))]
pub async fn get_run(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<Json<RunSummary>> {
    let Path(id) = id?;
    Ok(Json(summary(&s, id).await?))
}

/// The run's signals as CSV: `t`, then per robot `rN_x, rN_y, rN_theta, rN_v, rN_omega,
/// rN_e_x, rN_e_y, rN_e_theta, rN_w_l, rN_w_r` (what was flushed so far while recording).
#[utoipa::path(get, path = "/api/v1/runs/{id}/telemetry.csv", tag = "runs",
    params(("id" = u64, Path, description = "Run id")),
    responses((status = 200, description = "CSV", content_type = "text/csv", body = String),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such run", body = ErrorBody)))]
pub async fn run_csv(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<Response> {
    let Path(id) = id?;
    let id = storable(id)?;
    let csv = persisted(s.persist.call(move |st| st.recording(id)).await)?.ok_or(not_found(id))?;
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
}

/// A plot of the run as PNG, drawn like `convoy experiment --out`: `paths`, `velocities`,
/// `errors` or `wheels` (the names are listed in the run summary's `plots`).
#[utoipa::path(get, path = "/api/v1/runs/{id}/plots/{name}.png", tag = "runs",
    params(("id" = u64, Path, description = "Run id"),
           ("name" = String, Path, description = "paths, velocities, errors or wheels")),
    responses((status = 200, description = "PNG image", content_type = "image/png", body = Vec<u8>),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such run or plot name", body = ErrorBody),
              (status = 409, description = "No samples recorded yet", body = ErrorBody)))]
pub async fn run_plot(
    State(s): State<ApiState>,
    path: Result<Path<(u64, String)>, PathRejection>,
) -> ApiResult<Response> {
    let Path((id, file)) = path?;
    let name = file.strip_suffix(".png").unwrap_or("").to_string();
    if !PLOT_NAMES.contains(&name.as_str()) {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "unknown_plot",
            format!(
                "no plot {file:?}; this run has: {}",
                PLOT_NAMES.map(|n| format!("{n}.png")).join(", ")
            ),
        ));
    }
    let summary = summary(&s, id).await?;
    let csv = persisted(s.persist.call(move |st| st.recording(id)).await)?.unwrap_or_default();
    // The map the run was driven on; runs recorded before maps were kept use the current one.
    let grid = match persisted(s.persist.call(move |st| st.run_map(id)).await)? {
        Some(record) => grid_of(&record).map_err(|e| {
            ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "bad_run_record",
                format!("run {id}'s stored map does not load: {e}"),
            )
        })?,
        None => s.fleet.grid(),
    };
    let png = tokio::task::spawn_blocking(move || render_plot(&name, &summary, &csv, &grid))
        .await
        .map_err(|e| {
            ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "plot_failed",
                e.to_string(),
            )
        })?
        .map_err(|e| match e {
            RunError::UnknownPlot { .. } => {
                ApiError::new(StatusCode::NOT_FOUND, "unknown_plot", e.to_string())
            }
            RunError::Empty => ApiError::new(StatusCode::CONFLICT, "no_samples", e.to_string()),
            other => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "plot_failed",
                other.to_string(),
            ),
        })?;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}
