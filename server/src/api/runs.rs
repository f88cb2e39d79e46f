//! `GET /runs` (filtered, paged), `GET /runs/{id}`, `GET /runs/{id}/telemetry.csv`,
//! `GET /runs/{id}/plots/{name}.png`.

use crate::api::ApiState;
use crate::api::error::{ApiError, ApiResult, ErrorBody};
use crate::api::listing;
use crate::app::RunQueryError;
use crate::fleet::runs::{RUN_STATES, RunError, RunFilter, RunSummary};
use crate::paging;
use crate::task::TaskId;
use axum::Json;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa::IntoParams;

/// A run's signals as a `text/csv` attachment named for the run (`convoy-run-12.csv`).
pub struct CsvView {
    /// The run's id (names the file).
    pub run_id: u64,
    /// The CSV text.
    pub csv: String,
}

impl IntoResponse for CsvView {
    fn into_response(self) -> Response {
        let disposition = format!("attachment; filename=\"convoy-run-{}.csv\"", self.run_id);
        (
            [
                (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
                (header::CONTENT_DISPOSITION, disposition),
            ],
            self.csv,
        )
            .into_response()
    }
}

/// A plot as an `image/png` response.
pub struct PngView(pub Vec<u8>);

impl From<Vec<u8>> for PngView {
    fn from(png: Vec<u8>) -> Self {
        Self(png)
    }
}

impl IntoResponse for PngView {
    fn into_response(self) -> Response {
        ([(header::CONTENT_TYPE, "image/png")], self.0).into_response()
    }
}

impl From<RunQueryError> for ApiError {
    fn from(e: RunQueryError) -> Self {
        let message = e.to_string();
        match e {
            RunQueryError::NotFound(_) => {
                ApiError::new(StatusCode::NOT_FOUND, "not_found", message)
            }
            RunQueryError::UnknownPlot { .. }
            | RunQueryError::Plot(RunError::UnknownPlot { .. }) => {
                ApiError::new(StatusCode::NOT_FOUND, "unknown_plot", message)
            }
            RunQueryError::BadSummary(_) | RunQueryError::BadMap { .. } => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "bad_run_record", message)
            }
            RunQueryError::Persist(p) => p.into(),
            RunQueryError::Plot(RunError::Empty) => {
                ApiError::new(StatusCode::CONFLICT, "no_samples", message)
            }
            RunQueryError::Plot(_) => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "plot_failed", message)
            }
            RunQueryError::PlotTask(_) => {
                ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "plot_failed", message)
            }
        }
    }
}

/// The query of `GET /runs`.
#[derive(Debug, Clone, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct RunParams {
    /// Only runs in these states, comma-separated: `recording`, `completed`, `aborted`,
    /// `interrupted`.
    #[param(
        pattern = r"^\s*(recording|completed|aborted|interrupted)?\s*(,\s*(recording|completed|aborted|interrupted)?\s*)*$"
    )]
    pub state: Option<String>,
    /// Only runs this robot drove in.
    #[param(value_type = Option<u64>, maximum = 4294967295_u64)]
    pub robot: Option<u32>,
    /// Only the runs of this task (an id, at most 2^63 − 1).
    pub task: Option<TaskId>,
    /// At most this many runs (default: all that match); more are behind `Link` /
    /// `Next-Cursor`, as for `GET /tasks`.
    #[param(minimum = 1, maximum = 1000)]
    pub limit: Option<u64>,
    /// The runs after this one: the `Next-Cursor` of the page before (a run id, at most
    /// 2^63 − 1).
    pub cursor: Option<u64>,
}

/// The recorded formation runs, by id, filtered by `state`, `robot` and `task`, paged with
/// `limit` and `cursor`.
#[utoipa::path(get, path = "/runs", tag = "runs", params(RunParams),
    responses((status = 200, description = "Run summaries, by id; with more to come, headers `Link: <…>; rel=\"next\"` and `Next-Cursor`", body = Vec<RunSummary>),
              (status = 400, description = "Malformed query (`invalid_query`)", body = ErrorBody),
              (status = 422, description = "Unknown state (`unknown_state`), a limit outside 1–1000 (`invalid_limit`), or a cursor or task id above 2^63 − 1 (`invalid_id`)", body = ErrorBody),
              (status = 503, description = "The database is unavailable", body = ErrorBody)))]
pub async fn list_runs(
    State(s): State<ApiState>,
    query: Result<Query<RunParams>, QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = query?;
    let filter = RunFilter {
        states: listing::states(q.state.as_deref(), "run", &RUN_STATES, |n| {
            RUN_STATES.contains(&n).then(|| n.to_string())
        })?,
        robot: q.robot,
        task: listing::id("task", q.task)?,
    };
    let limit = listing::limit(q.limit)?;
    let cursor = listing::id("cursor", q.cursor)?;
    let runs = s.runs.summaries().await?;
    let kept = runs.into_iter().filter(|r| filter.matches(r));
    let page = paging::page(kept, |r| r.id, cursor, limit);
    let next = listing::next_query(
        q.state.as_deref(),
        &[
            ("robot", q.robot.map(u64::from)),
            ("task", q.task),
            ("limit", q.limit),
        ],
    );
    Ok(listing::respond(page, "/api/v1/runs", &next))
}

/// One run's summary: completion time, RMS errors, minimum pair distance, faults, plot names.
#[utoipa::path(get, path = "/runs/{id}", tag = "runs",
    params(("id" = u64, Path, description = "Run id")),
    responses((status = 200, description = "The run summary", body = RunSummary),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such run", body = ErrorBody)))]
pub async fn get_run(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<Json<RunSummary>> {
    let Path(id) = id?;
    Ok(Json(s.runs.summary(id).await?))
}

/// The run's signals as CSV, each column's unit in its header: `t [s]` (seconds since the
/// run's first sample), then per robot `rN_x [m]`, `rN_y [m]`, `rN_theta [rad]`, the
/// controller's `rN_v [m/s]` and `rN_omega [rad/s]`, the command after the safety stage
/// `rN_v_safe [m/s]` and `rN_omega_safe [rad/s]`, `rN_e_x [m]`, `rN_e_y [m]`,
/// `rN_e_theta [rad]`, and the wheel speeds sent `rN_w_l [rad/s]`, `rN_w_r [rad/s]` (what was
/// flushed so far while recording). Sent as an attachment `convoy-run-ID.csv`.
#[utoipa::path(get, path = "/runs/{id}/telemetry.csv", tag = "runs",
    params(("id" = u64, Path, description = "Run id")),
    responses((status = 200, description = "CSV, with `Content-Disposition: attachment; filename=\"convoy-run-ID.csv\"`", content_type = "text/csv", body = String),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such run", body = ErrorBody)))]
pub async fn run_csv(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<CsvView> {
    let Path(id) = id?;
    Ok(CsvView {
        run_id: id,
        csv: s.runs.csv(id).await?,
    })
}

/// A plot of the run as PNG, drawn like `convoy experiment --out`: `paths`, `velocities`,
/// `errors` or `wheels` (the names are listed in the run summary's `plots`).
#[utoipa::path(get, path = "/runs/{id}/plots/{name}.png", tag = "runs",
    params(("id" = u64, Path, description = "Run id"),
           ("name" = String, Path, description = "paths, velocities, errors or wheels")),
    responses((status = 200, description = "PNG image", content_type = "image/png", body = Vec<u8>),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such run or plot name", body = ErrorBody),
              (status = 409, description = "No samples recorded yet", body = ErrorBody)))]
pub async fn run_plot(
    State(s): State<ApiState>,
    path: Result<Path<(u64, String)>, PathRejection>,
) -> ApiResult<PngView> {
    let Path((id, file)) = path?;
    Ok(PngView::from(s.runs.plot(id, &file).await?))
}
