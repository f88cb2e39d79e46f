//! `POST /api/v1/sim/faults`: fault injection into the embedded simulated warehouse
//!. Outside simulated mode the endpoint answers 404 with the JSON error body.
//!
//! The injector reaches the handler as an `Extension<Arc<FaultInjector>>` layer that the
//! server adds only when it runs the simulator.

use crate::api::body::JsonBody;
use crate::api::error::{ApiError, ApiResult, ErrorBody};
use crate::app::faults::{FaultAck, FaultCommandError, FaultRequest, inject_fault as inject};
use crate::sim::faults::{FaultError, FaultInjector};
use axum::http::StatusCode;
use axum::{Extension, Json};
use std::sync::Arc;

impl From<FaultCommandError> for ApiError {
    fn from(e: FaultCommandError) -> Self {
        let message = e.to_string();
        match e {
            FaultCommandError::Invalid(_) => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_fault", message)
            }
            // As on `/formations` and `/tasks`: a robot the fleet does not have is a bad
            // value in the body, not a missing resource.
            FaultCommandError::UnknownRobot(_)
            | FaultCommandError::Sim(FaultError::UnknownRobot(_)) => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "unknown_robot", message)
            }
            // The simulator could not apply it (e.g. the pty could not be recreated).
            FaultCommandError::Sim(_) => {
                ApiError::new(StatusCode::CONFLICT, "fault_not_applied", message)
            }
        }
    }
}

/// Injects a fault into the simulated warehouse.
#[utoipa::path(post, path = "/sim/faults", tag = "sim", request_body = FaultRequest,
    responses((status = 200, description = "Fault applied", body = FaultAck),
              (status = 400, description = "Malformed JSON", body = ErrorBody),
              (status = 401, description = "Missing or wrong bearer token", body = ErrorBody),
              (status = 404, description = "Not in simulated mode (`not_simulated`)", body = ErrorBody),
              (status = 409, description = "The simulator could not apply it", body = ErrorBody),
              (status = 413, description = "Body too large", body = ErrorBody),
              (status = 415, description = "Not JSON", body = ErrorBody),
              (status = 422, description = "Invalid fault parameters (`invalid_fault`), or a robot the simulator does not have (`unknown_robot`)", body = ErrorBody)))]
pub async fn inject_fault(
    injector: Option<Extension<Arc<FaultInjector>>>,
    JsonBody(body): JsonBody<FaultRequest>,
) -> ApiResult<Json<FaultAck>> {
    let Some(Extension(injector)) = injector else {
        return Err(ApiError::new(
            StatusCode::NOT_FOUND,
            "not_simulated",
            "fault injection is only available in simulated mode",
        ));
    };
    let req = body;
    Ok(Json(inject(&injector, req).await?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn outside_simulated_mode_faults_are_404_not_simulated() {
        let e = inject_fault(
            None,
            JsonBody(FaultRequest::FreezeCamera { duration_s: 1.0 }),
        )
        .await
        .expect_err("no simulator");
        assert_eq!(e.status, StatusCode::NOT_FOUND);
        assert_eq!(e.code, "not_simulated");
    }

    #[test]
    fn out_of_bounds_parameters_are_422_invalid_fault() {
        let e = ApiError::from(FaultCommandError::Invalid("duration_s = 0".into()));
        assert_eq!(e.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(e.code, "invalid_fault");
    }
}
