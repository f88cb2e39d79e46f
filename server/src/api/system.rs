//! `GET /health`, `GET /openapi.json`, `POST /estop`, `POST /estop/clear`,
//! `POST /resume-all`.

use crate::api::ApiState;
use crate::api::error::{ApiResult, ErrorBody};
use crate::app::{EstopStatus, ResumeAll};
use crate::fleet::model::{Health, MetricsView};
use axum::Json;
use axum::extract::State;
use std::sync::LazyLock;

/// Liveness and a few counters.
#[utoipa::path(get, path = "/health", tag = "system",
    responses((status = 200, description = "The server is running", body = Health)))]
pub async fn health(State(s): State<ApiState>) -> Json<Health> {
    Json(s.fleet.health())
}

/// Timing of the control loop (tick period, pose age at use, tick to serial write) and of
/// the camera (ArUco detection per frame): count, p50, p99 and maximum over the newest
/// samples.
#[utoipa::path(get, path = "/metrics", tag = "system",
    responses((status = 200, description = "Loop and camera timing", body = MetricsView)))]
pub async fn metrics(State(s): State<ApiState>) -> Json<MetricsView> {
    let m = s.fleet.metrics();
    Json(MetricsView {
        tick_period: m.tick_period_ms.summary().into(),
        pose_age_at_use: m.pose_age_at_use_ms.summary().into(),
        tick_to_write: m.tick_to_write_ms.summary().into(),
        detect: detect_timing(s.detect_times.summary()),
    })
}

fn detect_timing(d: crate::vision::DetectSummary) -> crate::fleet::model::TimingView {
    crate::fleet::model::TimingView {
        count: d.frames,
        p50_ms: d.p50_ms,
        p99_ms: d.p99_ms,
        max_ms: d.max_ms,
    }
}

/// This API's OpenAPI document (as committed in `api-spec/openapi.yaml`), e.g. for clients
/// that take their input limits from it.
#[utoipa::path(get, path = "/openapi.json", tag = "system",
    responses((status = 200, description = "The OpenAPI 3.1 document", body = Object)))]
pub async fn openapi_document() -> Json<serde_json::Value> {
    static DOC: LazyLock<serde_json::Value> = LazyLock::new(crate::api::openapi::openapi_json);
    Json(DOC.clone())
}

/// Emergency stop: every robot commanded to zero now; running formations paused. They stay
/// paused after the e-stop is cleared, until `POST /resume-all` (or a resume each).
#[utoipa::path(post, path = "/estop", tag = "system",
    responses((status = 200, description = "E-stop engaged (as read after the command)", body = EstopStatus),
              (status = 400, description = "Malformed request", body = ErrorBody)))]
pub async fn estop(State(s): State<ApiState>) -> Json<EstopStatus> {
    Json(s.service.estop().await)
}

/// Clears the emergency stop. Nothing starts moving: formations the e-stop paused stay paused
/// (listed in `paused_formations`) until `POST /resume-all` or a resume each.
#[utoipa::path(post, path = "/estop/clear", tag = "system",
    responses((status = 200, description = "E-stop cleared (as read after the command)", body = EstopStatus),
              (status = 400, description = "Malformed request", body = ErrorBody)))]
pub async fn estop_clear(State(s): State<ApiState>) -> Json<EstopStatus> {
    Json(s.service.estop_clear().await)
}

/// Resumes every formation the e-stop paused (those still paused) and the tasks on them.
/// Formations an operator paused stay paused. Refused while the e-stop is engaged.
#[utoipa::path(post, path = "/resume-all", tag = "system",
    responses((status = 200, description = "What was resumed (empty lists if nothing waited)", body = ResumeAll),
              (status = 400, description = "Malformed request", body = ErrorBody),
              (status = 409, description = "The e-stop is engaged (`estop_engaged`)", body = ErrorBody),
              (status = 503, description = "The database did not take a resume (that formation and the rest stay paused)", body = ErrorBody)))]
pub async fn resume_all(State(s): State<ApiState>) -> ApiResult<Json<ResumeAll>> {
    Ok(Json(s.service.resume_all().await?))
}
