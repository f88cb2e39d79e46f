//! `POST /formations`, `GET /formations`, `GET /formations/{id}`,
//! `POST /formations/{id}/start|pause|resume|abort`.

use crate::api::ApiState;
use crate::api::body::JsonBody;
use crate::api::error::{ApiResult, ErrorBody};
use crate::fleet::lifecycle::FormationAction;
use crate::fleet::model::{FormationRequest, FormationView};
use axum::Json;
use axum::extract::rejection::PathRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;

/// Creates a formation on a reserved route (members leader first).
#[utoipa::path(post, path = "/formations", tag = "formations",
    request_body = FormationRequest,
    responses((status = 201, description = "The formation, state `created`", body = FormationView),
              (status = 400, description = "Malformed JSON", body = ErrorBody),
              (status = 404, description = "No such route", body = ErrorBody),
              (status = 409, description = "Route in use or robot busy", body = ErrorBody),
              (status = 413, description = "Body too large", body = ErrorBody),
              (status = 415, description = "Not JSON", body = ErrorBody),
              (status = 422, description = "A robot the fleet does not have (`unknown_robot`) or only observes (`robot_observed_only`); invalid members, links or gains", body = ErrorBody),
              (status = 503, description = "The database did not take the formation (nothing created)", body = ErrorBody)))]
pub async fn create_formation(
    State(s): State<ApiState>,
    JsonBody(body): JsonBody<FormationRequest>,
) -> ApiResult<(StatusCode, Json<FormationView>)> {
    let req = body;
    Ok((
        StatusCode::CREATED,
        Json(s.service.create_formation(&req).await?),
    ))
}

/// Every formation.
#[utoipa::path(get, path = "/formations", tag = "formations",
    responses((status = 200, description = "Formations", body = Vec<FormationView>)))]
pub async fn list_formations(State(s): State<ApiState>) -> Json<Vec<FormationView>> {
    Json(s.service.formations())
}

/// One formation: state, progress, errors.
#[utoipa::path(get, path = "/formations/{id}", tag = "formations",
    params(("id" = u64, Path, description = "Formation id")),
    responses((status = 200, description = "The formation", body = FormationView),
              (status = 400, description = "Malformed id", body = ErrorBody),
              (status = 404, description = "No such formation", body = ErrorBody)))]
pub async fn get_formation(
    State(s): State<ApiState>,
    id: Result<Path<u64>, PathRejection>,
) -> ApiResult<Json<FormationView>> {
    let Path(id) = id?;
    Ok(Json(s.service.formation(id)?))
}

macro_rules! action {
    ($name:ident, $path:literal, $action:ident, $doc:literal, $ok:literal) => {
        #[doc = $doc]
        #[utoipa::path(post, path = $path, tag = "formations",
            params(("id" = u64, Path, description = "Formation id")),
            responses((status = 200, description = $ok, body = FormationView),
                      (status = 400, description = "Malformed id", body = ErrorBody),
                      (status = 404, description = "No such formation", body = ErrorBody),
                      (status = 409, description = "Not allowed in the formation's state (or e-stop engaged)", body = ErrorBody),
                      (status = 503, description = "The database did not take the change (nothing changed)", body = ErrorBody)))]
        pub async fn $name(
            State(s): State<ApiState>,
            id: Result<Path<u64>, PathRejection>,
        ) -> ApiResult<Json<FormationView>> {
            let Path(id) = id?;
            Ok(Json(
                s.service
                    .formation_action(id, FormationAction::$action)
                    .await?,
            ))
        }
    };
}

action!(
    start_formation,
    "/formations/{id}/start",
    Start,
    "Starts a created formation.",
    "Started (state `running`)"
);
action!(
    pause_formation,
    "/formations/{id}/pause",
    Pause,
    "Pauses a running formation: its robots stop.",
    "Paused"
);
action!(
    resume_formation,
    "/formations/{id}/resume",
    Resume,
    "Resumes a paused formation.",
    "Resumed (state `running`)"
);
action!(
    abort_formation,
    "/formations/{id}/abort",
    Abort,
    "Aborts a formation for good; its robots are freed and its route released.",
    "Aborted"
);
