//! Access and limits: bearer-token authentication, the cross-site check, the CORS
//! allow-list, the caps on WebSocket clients and the request charset, as layers around the
//! whole application.
//!
//! * Cross-site requests: a request a browser could send from another site's page — any
//!   method but GET, HEAD and OPTIONS, and every WebSocket upgrade — is refused with 403
//!   `cross_origin` when its `Origin` is neither this server's own origin (the `Host` it was
//!   sent to) nor in `[auth] cors_origins` (or that list is `["*"]`). Without `Origin`, a
//!   `Sec-Fetch-Site: cross-site` or `same-site` is refused too. Clients that send neither
//!   (curl, scripts, the test clients) are not browsers and pass.
//! * With a token configured, every mutating request (any method but GET, HEAD and OPTIONS)
//!   needs `Authorization: Bearer <token>` (the scheme in any case, RFC 7235); with
//!   `protect_reads`, so do reads under `/api` (the API's GETs and both WebSockets), except
//!   `GET /api/v1/health` (liveness probes); the dashboard's files stay open (they hold no
//!   fleet data, and the dashboard signs in with the token). Browsers cannot set headers on a WebSocket, so
//!   the telemetry and camera upgrades also accept `?token=<token>` (percent-encoded).
//!   Failures are 401 with the JSON error body and `WWW-Authenticate: Bearer`.
//! * CORS: origins in the allow-list (or `*`) may call the API from a browser; preflight
//!   requests are answered before authentication.
//! * WebSocket clients: at most `[telemetry] max_clients` telemetry clients and
//!   `[limits] max_camera_clients` camera clients at once; beyond that the upgrade is
//!   refused with 503 `too_many_clients`. The slot ([`WsSlot`]) travels with the request to
//!   the handler, which keeps it for the connection's lifetime.
//! * A request body declared in a charset other than UTF-8 (`charset=` parameter of
//!   `Content-Type`) is refused with 415 `unsupported_charset`: JSON is read as UTF-8 only.
//!
//! Request bodies are limited by the router (`DefaultBodyLimit`); WebSocket messages from
//! clients by the handlers (`[telemetry] max_message_bytes`); connections, header and body
//! read times by the HTTP server (`api::serve`).

use crate::api::error::ApiError;
use crate::config::{AuthConfig, LimitsConfig, TelemetryConfig};
use axum::Router;
use axum::extract::{Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tower_http::cors::{AllowOrigin, CorsLayer};

/// Path of the telemetry WebSocket.
pub const TELEMETRY_PATH: &str = "/api/v1/telemetry";
/// Path of the camera WebSocket.
pub const CAMERA_PATH: &str = "/api/v1/camera";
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

/// A cap on the clients of one WebSocket endpoint.
#[derive(Debug, Clone)]
struct Slots {
    free: Arc<Semaphore>,
    max: usize,
    what: &'static str,
}

impl Slots {
    fn new(max: usize, what: &'static str) -> Self {
        Self {
            free: Arc::new(Semaphore::new(max)),
            max,
            what,
        }
    }

    fn in_use(&self) -> usize {
        self.max - self.free.available_permits()
    }

    fn take(&self) -> Result<WsSlot, ApiError> {
        match self.free.clone().try_acquire_owned() {
            Ok(permit) => Ok(WsSlot(Arc::new(permit))),
            Err(_) => Err(ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "too_many_clients",
                format!(
                    "at most {} {} clients may be connected at once",
                    self.max, self.what
                ),
            )),
        }
    }
}

/// The access policy the middleware enforces.
#[derive(Debug, Clone)]
pub struct AccessPolicy {
    token: Option<Arc<str>>,
    protect_reads: bool,
    telemetry_slots: Slots,
    camera_slots: Slots,
    /// `None` = any origin (`["*"]`); else the allowed origins besides the server's own.
    origins: Option<Arc<[String]>>,
}

/// A WebSocket client slot, held by the connection until it closes.
#[derive(Debug, Clone)]
pub struct WsSlot(
    /// The permit; the slot frees when the last clone drops.
    pub Arc<OwnedSemaphorePermit>,
);

impl AccessPolicy {
    /// The policy of `auth` (token, read protection, origins), `telemetry` (its client cap)
    /// and `limits` (the camera's client cap).
    pub fn new(auth: &AuthConfig, telemetry: &TelemetryConfig, limits: &LimitsConfig) -> Self {
        let origins = if auth.cors_origins.iter().any(|o| o == "*") {
            None
        } else {
            Some(
                auth.cors_origins
                    .iter()
                    .map(|o| o.trim_end_matches('/').to_ascii_lowercase())
                    .collect(),
            )
        };
        Self {
            token: auth
                .token
                .as_deref()
                .filter(|t| !t.is_empty())
                .map(Arc::from),
            protect_reads: auth.protect_reads,
            telemetry_slots: Slots::new(telemetry.max_clients, "telemetry"),
            camera_slots: Slots::new(limits.max_camera_clients, "camera"),
            origins,
        }
    }

    /// Telemetry WebSocket clients connected now.
    pub fn ws_clients(&self) -> usize {
        self.telemetry_slots.in_use()
    }

    /// Camera WebSocket clients connected now.
    pub fn camera_clients(&self) -> usize {
        self.camera_slots.in_use()
    }

    fn needs_token(&self, method: &Method, path: &str) -> bool {
        if self.token.is_none() || method == Method::OPTIONS {
            return false;
        }
        let read = method == Method::GET || method == Method::HEAD;
        if !read {
            return true;
        }
        // The dashboard's files hold no fleet data and carry the sign-in: they stay open.
        self.protect_reads && path != HEALTH_PATH && (path == "/api" || path.starts_with("/api/"))
    }

    fn authorized(&self, req: &Request) -> bool {
        let Some(token) = &self.token else {
            return true;
        };
        let header_ok = req
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(bearer)
            .is_some_and(|given| same(given.as_bytes(), token.as_bytes()));
        if header_ok {
            return true;
        }
        // The WebSocket upgrades may carry the token in the query (browsers cannot set
        // headers there).
        let path = req.uri().path();
        (path == TELEMETRY_PATH || path == CAMERA_PATH)
            && req.uri().query().is_some_and(|q| {
                q.split('&')
                    .filter_map(|kv| kv.strip_prefix("token="))
                    .filter_map(percent_decode)
                    .any(|given| same(&given, token.as_bytes()))
            })
    }

    /// Whether a request a browser may have sent from another site is allowed: its origin is
    /// this server's own (`Host`) or in the allow-list. Requests without `Origin` and
    /// without a cross-site `Sec-Fetch-Site` come from non-browser clients and pass.
    fn origin_allowed(&self, headers: &HeaderMap) -> bool {
        let Some(origin) = headers.get(header::ORIGIN) else {
            return !headers
                .get("sec-fetch-site")
                .and_then(|v| v.to_str().ok())
                .is_some_and(|v| {
                    v.eq_ignore_ascii_case("cross-site") || v.eq_ignore_ascii_case("same-site")
                });
        };
        let Some(origins) = &self.origins else {
            return true;
        };
        let Ok(origin) = origin.to_str() else {
            return false;
        };
        let origin = origin.trim_end_matches('/').to_ascii_lowercase();
        if origins.contains(&origin) {
            return true;
        }
        let host = headers
            .get(header::HOST)
            .and_then(|h| h.to_str().ok())
            .map(str::to_ascii_lowercase);
        match (origin_authority(&origin), host) {
            (Some((scheme, authority)), Some(host)) => {
                without_default_port(scheme, authority) == without_default_port(scheme, &host)
            }
            _ => false,
        }
    }
}

/// The token of an `Authorization` value with the `Bearer` scheme, in any case (RFC 7235).
fn bearer(value: &str) -> Option<&str> {
    let (scheme, token) = value.trim().split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then(|| token.trim())
        .filter(|t| !t.is_empty())
}

/// `http://host:port` → `("http", "host:port")`; `None` for other schemes (`null`, `file:`).
fn origin_authority(origin: &str) -> Option<(&str, &str)> {
    let (scheme, rest) = origin.split_once("://")?;
    if scheme != "http" && scheme != "https" {
        return None;
    }
    (!rest.is_empty() && !rest.contains('/')).then_some((scheme, rest))
}

fn without_default_port<'a>(scheme: &str, authority: &'a str) -> &'a str {
    let default = if scheme == "https" { ":443" } else { ":80" };
    authority.strip_suffix(default).unwrap_or(authority)
}

/// Decodes `%XX` escapes (and `+` as a space) of a query value; `None` if malformed.
fn percent_decode(value: &str) -> Option<Vec<u8>> {
    let bytes = value.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'%' => {
                let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
                out.push(u8::from_str_radix(hex, 16).ok()?);
                i += 3;
            }
            b'+' => {
                out.push(b' ');
                i += 1;
            }
            b => {
                out.push(b);
                i += 1;
            }
        }
    }
    Some(out)
}

/// Compares two byte strings in time independent of where they differ.
fn same(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

fn is_websocket_upgrade(headers: &HeaderMap) -> bool {
    headers
        .get(header::UPGRADE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| {
            v.split(',')
                .any(|p| p.trim().eq_ignore_ascii_case("websocket"))
        })
}

/// Whether the `Content-Type` names a charset other than UTF-8.
fn foreign_charset(headers: &HeaderMap) -> Option<String> {
    let value = headers.get(header::CONTENT_TYPE)?.to_str().ok()?;
    value.split(';').skip(1).find_map(|param| {
        let (name, v) = param.split_once('=')?;
        if !name.trim().eq_ignore_ascii_case("charset") {
            return None;
        }
        let v = v.trim().trim_matches('"');
        (!v.eq_ignore_ascii_case("utf-8") && !v.eq_ignore_ascii_case("utf8"))
            .then(|| v.chars().take(32).collect())
    })
}

async fn enforce(State(policy): State<AccessPolicy>, mut req: Request, next: Next) -> Response {
    let path = req.uri().path().to_owned();
    let method = req.method().clone();
    let upgrade = is_websocket_upgrade(req.headers());
    let state_changing =
        !(method == Method::GET || method == Method::HEAD || method == Method::OPTIONS);
    if (state_changing || upgrade) && !policy.origin_allowed(req.headers()) {
        return ApiError::new(
            StatusCode::FORBIDDEN,
            "cross_origin",
            "requests from another site's page are refused: the Origin is neither this server nor in [auth] cors_origins",
        )
        .into_response();
    }
    if policy.needs_token(&method, &path) && !policy.authorized(&req) {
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
    if let Some(charset) = foreign_charset(req.headers()) {
        return ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_charset",
            format!("request bodies must be UTF-8, not {charset:?}"),
        )
        .into_response();
    }
    if method == Method::GET {
        let slots = match path.as_str() {
            TELEMETRY_PATH => Some(&policy.telemetry_slots),
            CAMERA_PATH => Some(&policy.camera_slots),
            _ => None,
        };
        if let Some(slots) = slots {
            match slots.take() {
                Ok(slot) => {
                    req.extensions_mut().insert(slot);
                }
                Err(e) => return e.into_response(),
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
            .allow_headers([
                header::AUTHORIZATION,
                header::CONTENT_TYPE,
                crate::api::tasks::IDEMPOTENCY_KEY,
            ])
            .expose_headers([
                header::LINK,
                header::CONTENT_DISPOSITION,
                crate::api::listing::NEXT_CURSOR,
                crate::api::tasks::IDEMPOTENT_REPLAYED,
            ]),
    ))
}

/// Wraps `app` in the access layers: authentication and the WebSocket cap inside, CORS
/// outermost (so preflights and 401s carry CORS headers). Returns the policy as well, for
/// its counters.
pub fn apply(
    app: Router,
    auth: &AuthConfig,
    telemetry: &TelemetryConfig,
    limits: &LimitsConfig,
) -> Result<(Router, AccessPolicy), AccessError> {
    let policy = AccessPolicy::new(auth, telemetry, limits);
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
            &LimitsConfig::default(),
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
        assert!(p.needs_token(&Method::GET, "/api/v1/camera"));
        assert!(p.needs_token(&Method::GET, "/api/nowhere"));
        assert!(!p.needs_token(&Method::GET, HEALTH_PATH));
        // The dashboard's files (and its sign-in) load without the token.
        assert!(!p.needs_token(&Method::GET, "/"));
        assert!(!p.needs_token(&Method::GET, "/assets/index.js"));
    }

    #[test]
    fn token_comparison() {
        assert!(same(b"abc", b"abc"));
        assert!(!same(b"abc", b"abd"));
        assert!(!same(b"abc", b"abcd"));
    }

    #[test]
    fn bearer_scheme_in_any_case() {
        assert_eq!(bearer("Bearer abc"), Some("abc"));
        assert_eq!(bearer("bearer abc"), Some("abc"));
        assert_eq!(bearer("BEARER   abc "), Some("abc"));
        assert_eq!(bearer("Basic abc"), None);
        assert_eq!(bearer("Bearer"), None);
    }

    fn headers(pairs: &[(&'static str, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(*k, HeaderValue::from_str(v).unwrap());
        }
        h
    }

    #[test]
    fn own_and_listed_origins_pass_others_do_not() {
        let p = policy(None, false);
        let host = ("host", "127.0.0.1:8080");
        assert!(p.origin_allowed(&headers(&[host])));
        assert!(p.origin_allowed(&headers(&[host, ("origin", "http://127.0.0.1:8080")])));
        assert!(!p.origin_allowed(&headers(&[host, ("origin", "http://evil.example")])));
        assert!(!p.origin_allowed(&headers(&[host, ("origin", "null")])));
        assert!(!p.origin_allowed(&headers(&[host, ("sec-fetch-site", "cross-site")])));
        assert!(p.origin_allowed(&headers(&[host, ("sec-fetch-site", "same-origin")])));
        assert!(p.origin_allowed(&headers(&[
            ("host", "ops.example"),
            ("origin", "http://ops.example:80")
        ])));
        let listed = AccessPolicy::new(
            &AuthConfig {
                cors_origins: vec!["http://localhost:5173/".into()],
                ..AuthConfig::default()
            },
            &TelemetryConfig::default(),
            &LimitsConfig::default(),
        );
        assert!(listed.origin_allowed(&headers(&[host, ("origin", "http://localhost:5173")])));
        assert!(!listed.origin_allowed(&headers(&[host, ("origin", "http://localhost:5174")])));
    }

    #[test]
    fn charsets_other_than_utf8_are_found() {
        let ct = |v: &str| headers(&[("content-type", v)]);
        assert_eq!(foreign_charset(&ct("application/json")), None);
        assert_eq!(
            foreign_charset(&ct("application/json; charset=UTF-8")),
            None
        );
        assert_eq!(
            foreign_charset(&ct("application/json;charset=\"utf-8\"")),
            None
        );
        assert_eq!(
            foreign_charset(&ct("application/json; charset=utf-16")).as_deref(),
            Some("utf-16")
        );
    }

    #[test]
    fn query_tokens_are_percent_decoded() {
        assert_eq!(percent_decode("a%2Fb+c").as_deref(), Some(&b"a/b c"[..]));
        assert_eq!(percent_decode("bad%2"), None);
    }

    #[test]
    fn bad_origin_is_an_error() {
        assert!(cors_layer(&["http://ok.example".into()]).unwrap().is_some());
        assert!(cors_layer(&[]).unwrap().is_none());
        assert!(cors_layer(&["bad\norigin".into()]).is_err());
    }
}
