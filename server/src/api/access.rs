//! Access and limits: bearer-token authentication, the CORS allow-list and the
//! cap on WebSocket clients, as layers around the whole application.
//!
//! * With a token configured, every mutating request (any method but GET, HEAD and OPTIONS)
//!   needs `Authorization: Bearer <token>`; with `protect_reads`, so do reads (the API's
//!   GETs, the telemetry WebSocket and the dashboard), except `GET /api/v1/health` (liveness
//!   probes). Browsers cannot set headers on a WebSocket, so the telemetry upgrade also
//!   accepts `?token=<token>`. Failures are 401 with the JSON error body and
//!   `WWW-Authenticate: Bearer`.
//! * CORS: origins in the allow-list (or `*`) may call the API from a browser; preflight
//!   requests are answered before authentication.
//! * WebSocket clients: at most `max_clients` at once; beyond that the upgrade is refused
//!   with 503 `too_many_clients`. The slot ([`WsSlot`]) travels with the request to the
//!   telemetry handler, which keeps it for the connection's lifetime.
//!
//! Request bodies are limited by the router (`DefaultBodyLimit`); WebSocket messages from
//! clients by the telemetry handler (`max_message_bytes`).

use crate::api::error::ApiError;
use crate::config::{AuthConfig, TelemetryConfig};
use axum::Router;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tower_http::cors::{AllowOrigin, CorsLayer};

/// Path of the telemetry WebSocket.
pub const TELEMETRY_PATH: &str = "/api/v1/telemetry";
/// Path of the health check, always open.
pub const HEALTH_PATH: &str = "/api/v1/health";

/// Errors building the access layers from the configuration.
#[derive(Debug, thiserror::Error)]
pub enum AccessError {
    /// A CORS origin is not a valid header value.
    #[error("auth.cors_origins: {origin:?} is not a valid origin")]
    InvalidOrigin {
        /// The rejected entry.
        origin: String,
    },
}

/// The access policy the middleware enforces.
#[derive(Debug, Clone)]
pub struct AccessPolicy {
    token: Option<Arc<str>>,
    protect_reads: bool,
    ws_slots: Arc<Semaphore>,
    max_clients: usize,
}

/// A WebSocket client slot, held by the telemetry connection until it closes.
#[derive(Debug, Clone)]
pub struct WsSlot(
    /// The permit; the slot frees when the last clone drops.
    pub Arc<OwnedSemaphorePermit>,
);

impl AccessPolicy {
    /// The policy of `auth` (token, read protection) and `telemetry` (client cap).
    pub fn new(auth: &AuthConfig, telemetry: &TelemetryConfig) -> Self {
        Self {
            token: auth
                .token
                .as_deref()
                .filter(|t| !t.is_empty())
                .map(Arc::from),
            protect_reads: auth.protect_reads,
            ws_slots: Arc::new(Semaphore::new(telemetry.max_clients)),
            max_clients: telemetry.max_clients,
        }
    }

    /// WebSocket clients connected now.
    pub fn ws_clients(&self) -> usize {
        self.max_clients - self.ws_slots.available_permits()
    }

    fn needs_token(&self, method: &Method, path: &str) -> bool {
        if self.token.is_none() || method == Method::OPTIONS {
            return false;
        }
        let read = method == Method::GET || method == Method::HEAD;
        if !read {
            return true;
        }
        self.protect_reads && path != HEALTH_PATH
    }

    fn authorized(&self, req: &Request) -> bool {
        let Some(token) = &self.token else {
            return true;
        };
        let header_ok = req
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .is_some_and(|given| same(given.trim().as_bytes(), token.as_bytes()));
        if header_ok {
            return true;
        }
        // The WebSocket upgrade may carry the token in the query (browsers cannot set headers).
        req.uri().path() == TELEMETRY_PATH
            && req.uri().query().is_some_and(|q| {
                q.split('&')
                    .filter_map(|kv| kv.strip_prefix("token="))
                    .any(|given| same(given.as_bytes(), token.as_bytes()))
            })
    }
}

/// Compares two byte strings in time independent of where they differ.
fn same(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

async fn enforce(State(policy): State<AccessPolicy>, mut req: Request, next: Next) -> Response {
    let path = req.uri().path().to_owned();
    if policy.needs_token(req.method(), &path) && !policy.authorized(&req) {
        let mut response = ApiError::new(
            StatusCode::UNAUTHORIZED,
            "unauthorized",
            "this endpoint needs the header Authorization: Bearer <token>",
        )
        .into_response();
        response
            .headers_mut()
            .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        return response;
    }
    if path == TELEMETRY_PATH && req.method() == Method::GET {
        match policy.ws_slots.clone().try_acquire_owned() {
            Ok(permit) => {
                req.extensions_mut().insert(WsSlot(Arc::new(permit)));
            }
            Err(_) => {
                return ApiError::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    "too_many_clients",
                    format!(
                        "at most {} telemetry clients may be connected at once",
                        policy.max_clients
                    ),
                )
                .into_response();
            }
        }
    }
    next.run(req).await
}

/// The CORS layer of the allow-list, or `None` when it is empty (same origin only).
pub fn cors_layer(origins: &[String]) -> Result<Option<CorsLayer>, AccessError> {
    if origins.is_empty() {
        return Ok(None);
    }
    let allow = if origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        let values = origins
            .iter()
            .map(|o| {
                HeaderValue::from_str(o.trim_end_matches('/'))
                    .map_err(|_| AccessError::InvalidOrigin { origin: o.clone() })
            })
            .collect::<Result<Vec<_>, _>>()?;
        AllowOrigin::list(values)
    };
    Ok(Some(
        CorsLayer::new()
            .allow_origin(allow)
            .allow_methods([
                Method::GET,
                Method::POST,
                Method::PUT,
                Method::DELETE,
                Method::OPTIONS,
            ])
            .allow_headers([header::AUTHORIZATION, header::CONTENT_TYPE]),
    ))
}

/// Wraps `app` in the access layers: authentication and the WebSocket cap inside, CORS
/// outermost (so preflights and 401s carry CORS headers). Returns the policy as well, for
/// its counters.
pub fn apply(
    app: Router,
    auth: &AuthConfig,
    telemetry: &TelemetryConfig,
) -> Result<(Router, AccessPolicy), AccessError> {
    let policy = AccessPolicy::new(auth, telemetry);
    let mut app = app.layer(middleware::from_fn_with_state(policy.clone(), enforce));
    if let Some(cors) = cors_layer(&auth.cors_origins)? {
        app = app.layer(cors);
    }
    Ok((app, policy))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(token: Option<&str>, protect_reads: bool) -> AccessPolicy {
        AccessPolicy::new(
            &AuthConfig {
                token: token.map(Into::into),
                protect_reads,
                cors_origins: Vec::new(),
            },
            &TelemetryConfig::default(),
        )
    }

    #[test]
    fn open_without_a_token() {
        let p = policy(None, true);
        assert!(!p.needs_token(&Method::POST, "/api/v1/estop"));
    }

    #[test]
    fn mutations_need_the_token_reads_by_config() {
        let p = policy(Some("s3cret"), false);
        assert!(p.needs_token(&Method::POST, "/api/v1/estop"));
        assert!(p.needs_token(&Method::DELETE, "/api/v1/routes/1"));
        assert!(!p.needs_token(&Method::GET, "/api/v1/robots"));
        assert!(!p.needs_token(&Method::OPTIONS, "/api/v1/estop"));
        let p = policy(Some("s3cret"), true);
        assert!(p.needs_token(&Method::GET, "/api/v1/robots"));
        assert!(p.needs_token(&Method::GET, "/"));
        assert!(!p.needs_token(&Method::GET, HEALTH_PATH));
    }

    #[test]
    fn token_comparison() {
        assert!(same(b"abc", b"abc"));
        assert!(!same(b"abc", b"abd"));
        assert!(!same(b"abc", b"abcd"));
    }

    #[test]
    fn bad_origin_is_an_error() {
        assert!(cors_layer(&["http://ok.example".into()]).unwrap().is_some());
        assert!(cors_layer(&[]).unwrap().is_none());
        assert!(cors_layer(&["bad\norigin".into()]).is_err());
    }
}
