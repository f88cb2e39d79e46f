//! The REST/JSON and WebSocket API (the only axum code).
//!
//! Every endpoint lives under `/api/v1`; errors are JSON ([`error::ApiError`]); request
//! bodies are limited to `body_limit_bytes`; the built dashboard (`web/dist`) is served at
//! `/` with an `index.html` fallback when the directory exists.

pub mod access;
pub mod body;
pub mod camera;
pub mod error;
pub mod events;
pub mod faults;
pub mod formations;
pub mod listing;
pub mod map;
pub mod openapi;
pub mod registry;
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
use axum::routing::get;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use registry::Registry;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio::sync::watch;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use tower::ServiceExt;
use tower_http::services::{ServeDir, ServeFile};
use tower_http::timeout::RequestBodyTimeoutLayer;
use utoipa_axum::routes;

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
    /// The recorded runs (`/runs`).
    pub runs: crate::app::RunArchive,
    /// The task runner (`/tasks`).
    pub tasks: crate::fleet::tasks::TaskRunner,
    /// Every command that changes the fleet: decide, commit to the store, apply.
    pub service: crate::app::FleetService,
    /// The persisted event log (`/events`).
    pub events: crate::app::EventLog,
    /// The capture thread's per-frame detect times (`/metrics`).
    pub detect_times: crate::vision::DetectTimes,
}

/// The prefix of every endpoint; the registry's paths are relative to it.
pub const API_PREFIX: &str = "/api/v1";

/// Every endpoint under [`API_PREFIX`], once: the router ([`api_routes`]) and the OpenAPI
/// document ([`openapi::openapi`]) are both built from this table.
pub fn endpoints() -> Registry<ApiState> {
    Registry::new()
        .routes(routes!(system::health))
        .routes(routes!(system::metrics))
        .routes(routes!(system::openapi_document))
        .routes(routes!(system::estop))
        .routes(routes!(system::estop_clear))
        .routes(routes!(system::resume_all))
        .routes(routes!(map::get_map, map::put_map))
        .routes(routes!(map::list_maps))
        .routes(routes!(routes::list_routes, routes::create_route))
        .routes(routes!(routes::preview_route))
        .routes(routes!(routes::get_route, routes::delete_route))
        .routes(routes!(robots::list_robots))
        .routes(routes!(robots::get_robot))
        .routes(routes!(
            formations::list_formations,
            formations::create_formation
        ))
        .routes(routes!(formations::get_formation))
        .routes(routes!(formations::start_formation))
        .routes(routes!(formations::pause_formation))
        .routes(routes!(formations::resume_formation))
        .routes(routes!(formations::abort_formation))
        .routes(routes!(telemetry::telemetry))
        .routes(routes!(events::list_events))
        .routes(routes!(faults::inject_fault))
        .routes(routes!(camera::camera))
        .routes(routes!(
            tasks::list_tasks,
            tasks::submit_task,
            tasks::prune_tasks
        ))
        .routes(routes!(tasks::get_task))
        .routes(routes!(tasks::cancel_task))
        .routes(routes!(tasks::resume_task))
        .routes(routes!(runs::list_runs))
        .routes(routes!(runs::get_run))
        .routes(routes!(runs::run_csv))
        .routes(routes!(runs::run_plot))
}

/// The routes under [`API_PREFIX`] (relative paths, no fallbacks).
pub fn api_routes() -> Router<ApiState> {
    endpoints().into_router()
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
        .nest(API_PREFIX, api)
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

/// The HTTP server's limits (from `[limits]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServeLimits {
    /// Most HTTP connections open at once; one beyond is closed when accepted. An upgraded
    /// WebSocket leaves this count (its endpoint has its own cap, `api::access`).
    pub max_connections: usize,
    /// Time a client has to send a request's headers.
    pub header_read_timeout: Duration,
    /// Longest wait for the next piece of a request body (then 408).
    pub body_read_timeout: Duration,
}

impl ServeLimits {
    /// The limits `[limits]` configures.
    pub fn of(limits: &crate::config::LimitsConfig) -> Self {
        Self {
            max_connections: limits.max_connections,
            header_read_timeout: Duration::from_millis(limits.header_read_timeout_ms),
            body_read_timeout: Duration::from_millis(limits.body_read_timeout_ms),
        }
    }
}

/// Serves `app` on `listener` (HTTP/1.1 with upgrades) until `shutdown` resolves, then stops
/// accepting and lets in-flight requests finish; WebSocket tasks are cancelled separately
/// through [`ApiState::cancel`].
///
/// A connection that has not sent its request headers within `header_read_timeout` is
/// closed (hyper's header timer, also between requests on a kept-alive connection); a
/// request body that stalls for `body_read_timeout` is answered 408 (tower-http's
/// `RequestBodyTimeoutLayer`); at most `max_connections` are served at once, so slow
/// clients cannot take every socket and file descriptor.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: ServeLimits,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let app = app.layer(RequestBodyTimeoutLayer::new(limits.body_read_timeout));
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let closing = CancellationToken::new();
    let connections = TaskTracker::new();
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let stream = tokio::select! {
            _ = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok((stream, _peer)) => stream,
                Err(e) => {
                    // Out of file descriptors or a connection reset before accept: wait a
                    // little instead of spinning.
                    tracing::debug!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(20)).await;
                    continue;
                }
            },
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            tracing::debug!("connection limit reached: closing a new connection");
            drop(stream);
            continue;
        };
        let _ = stream.set_nodelay(true);
        let service = TowerToHyperService::new(app.clone().map_request(
            |req: axum::http::Request<hyper::body::Incoming>| req.map(axum::body::Body::new),
        ));
        let closing = closing.clone();
        connections.spawn(async move {
            let _slot = slot;
            let mut builder = hyper::server::conn::http1::Builder::new();
            builder
                .timer(TokioTimer::new())
                .header_read_timeout(limits.header_read_timeout);
            let mut conn = std::pin::pin!(
                builder
                    .serve_connection(TokioIo::new(stream), service)
                    .with_upgrades()
            );
            tokio::select! {
                result = conn.as_mut() => {
                    if let Err(e) = result {
                        tracing::trace!(error = %e, "connection ended");
                    }
                    return;
                }
                _ = closing.cancelled() => conn.as_mut().graceful_shutdown(),
            }
            let _ = conn.await;
        });
    }
    drop(listener);
    closing.cancel();
    connections.close();
    connections.wait().await;
    Ok(())
}
