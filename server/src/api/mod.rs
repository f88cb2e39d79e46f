//! The REST/JSON and WebSocket API (the only axum code).
//!
//! Every endpoint lives under `/api/v1`; errors are JSON ([`error::ApiError`]); request
//! bodies are limited to `body_limit_bytes`; the built dashboard (`web/dist`) is served at
//! `/` with an `index.html` fallback when the directory exists.

pub mod access;
pub mod camera;
pub mod error;
pub mod faults;
pub mod formations;
pub mod map;
pub mod openapi;
pub mod robots;
pub mod routes;
pub mod runs;
pub mod system;
pub mod tasks;
pub mod telemetry;
pub mod upgrade;

use crate::fleet::Fleet;
use axum::Router;
use axum::extract::{DefaultBodyLimit, OriginalUri};
use axum::routing::{get, post};
use std::path::Path;
use std::sync::Arc;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tower_http::services::{ServeDir, ServeFile};

/// What every handler can reach.
#[derive(Clone)]
pub struct ApiState {
    /// The fleet runtime.
    pub fleet: Arc<Fleet>,
    /// Serialized telemetry frames from the hub ([`telemetry::spawn_hub`]).
    pub telemetry: watch::Receiver<Arc<telemetry::TelemetryText>>,
    /// Cancelled on shutdown: WebSocket tasks close.
    pub cancel: CancellationToken,
    /// Tracks WebSocket tasks so shutdown can wait for them.
    pub tracker: TaskTracker,
    /// Overlaid camera frames for `GET /camera`.
    pub camera: camera::CameraFeed,
    /// The store thread: every accepted command is committed before the response.
    pub persist: crate::fleet::persist::Persist,
    /// The task runner (`/tasks`).
    pub tasks: crate::fleet::tasks::TaskRunner,
    /// Every command that changes the fleet: decide, commit to the store, apply.
    pub service: crate::app::FleetService,
}

/// The `/api/v1` routes.
pub fn api_routes() -> Router<ApiState> {
    Router::new()
        .route("/health", get(system::health))
        .route("/estop", post(system::estop))
        .route("/estop/clear", post(system::estop_clear))
        .route("/resume-all", post(system::resume_all))
        .route("/map", get(map::get_map).put(map::put_map))
        .route("/maps", get(map::list_maps))
        .route(
            "/routes",
            get(routes::list_routes).post(routes::create_route),
        )
        .route(
            "/routes/{id}",
            get(routes::get_route).delete(routes::delete_route),
        )
        .route("/robots", get(robots::list_robots))
        .route("/robots/{id}", get(robots::get_robot))
        .route(
            "/formations",
            get(formations::list_formations).post(formations::create_formation),
        )
        .route("/formations/{id}", get(formations::get_formation))
        .route("/formations/{id}/start", post(formations::start_formation))
        .route("/formations/{id}/pause", post(formations::pause_formation))
        .route(
            "/formations/{id}/resume",
            post(formations::resume_formation),
        )
        .route("/formations/{id}/abort", post(formations::abort_formation))
        .route("/telemetry", get(telemetry::telemetry))
        .route("/sim/faults", post(faults::inject_fault))
        .route("/camera", get(camera::camera))
        .route("/tasks", get(tasks::list_tasks).post(tasks::submit_task))
        .route("/tasks/{id}", get(tasks::get_task))
        .route("/tasks/{id}/cancel", post(tasks::cancel_task))
        .route("/tasks/{id}/resume", post(tasks::resume_task))
        .route("/runs", get(runs::list_runs))
        .route("/runs/{id}", get(runs::get_run))
        .route("/runs/{id}/telemetry.csv", get(runs::run_csv))
        .route("/runs/{id}/plots/{file}", get(runs::run_plot))
}

async fn api_not_found(OriginalUri(uri): OriginalUri) -> error::ApiError {
    error::ApiError::no_route(uri.path())
}

async fn method_not_allowed(OriginalUri(uri): OriginalUri) -> error::ApiError {
    error::ApiError::new(
        axum::http::StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        format!("method not allowed on {}", uri.path()),
    )
}

/// The whole application: `/api/v1/...`, JSON 404s under `/api`, the dashboard at `/`.
pub fn router(state: ApiState, web_dir: &Path, body_limit_bytes: usize) -> Router {
    let api = api_routes()
        .fallback(api_not_found)
        .method_not_allowed_fallback(method_not_allowed);
    let mut app = Router::new()
        .nest("/api/v1", api)
        .route("/api", get(api_not_found))
        .route("/api/{*rest}", get(api_not_found));
    if web_dir.is_dir() {
        let index = web_dir.join("index.html");
        app = app.fallback_service(ServeDir::new(web_dir).fallback(ServeFile::new(index)));
    } else {
        app = app.fallback(api_not_found);
    }
    app.layer(DefaultBodyLimit::max(body_limit_bytes))
        .with_state(state)
}

/// Serves `app` on `listener` until `shutdown` resolves (then stops accepting and lets
/// in-flight requests finish; WebSocket tasks are cancelled separately through
/// [`ApiState::cancel`]).
pub async fn serve(
    listener: TcpListener,
    app: Router,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await
}
