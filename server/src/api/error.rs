//! API errors: every failure is a JSON `{"error": code, "message": text}` with a 4xx status
//! chosen by what went wrong — never a 500 for anything a client sent.

use crate::app::{EventQueryError, ServiceError};
use crate::fleet::FleetError;
use crate::fleet::persist::PersistError;
use crate::fleet::tasks::TaskCommandError;
use axum::Json;
use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The body of every error response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    /// Machine-readable code, e.g. `not_found`, `no_path`, `route_in_use`, `invalid_json`.
    pub error: String,
    /// Human-readable explanation.
    pub message: String,
}

/// An error response: status + [`ErrorBody`].
#[derive(Debug, Clone, PartialEq)]
pub struct ApiError {
    /// HTTP status.
    pub status: StatusCode,
    /// Machine-readable code.
    pub code: String,
    /// Human-readable explanation.
    pub message: String,
}

impl ApiError {
    /// An error with the given status, code and message.
    pub fn new(status: StatusCode, code: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            status,
            code: code.into(),
            message: message.into(),
        }
    }

    /// 404 for a path outside the API.
    pub fn no_route(path: &str) -> Self {
        Self::new(
            StatusCode::NOT_FOUND,
            "not_found",
            format!("no endpoint at {path}"),
        )
    }
}

/// Longest piece of client input (a quoted value, or a run without spaces such as a path)
/// an error message repeats, in characters; longer ones are cut and marked with `…`.
pub const MAX_ECHO_CHARS: usize = 64;
/// Longest error message sent, in characters.
pub const MAX_MESSAGE_CHARS: usize = 1024;

/// `message` with every quoted value (`` `…` `` or `"…"`) and every run of characters
/// without whitespace cut to [`MAX_ECHO_CHARS`], the whole to [`MAX_MESSAGE_CHARS`]: a
/// rejected 10 KB string is not sent back in full.
pub fn clip_echo(message: &str) -> String {
    // A run may hold a value cut already, with its quotes and punctuation around it.
    const SLACK: usize = 8;
    fn cut_to(piece: &str, max: usize, out: &mut String) {
        if piece.chars().count() > max {
            out.extend(piece.chars().take(max));
            out.push('…');
        } else {
            out.push_str(piece);
        }
    }
    let cut = |piece: &str, out: &mut String| cut_to(piece, MAX_ECHO_CHARS, out);
    let cut_run = |piece: &str, out: &mut String| cut_to(piece, MAX_ECHO_CHARS + SLACK, out);
    // Quoted values first (they may contain spaces).
    let mut quoted = String::with_capacity(message.len().min(4 * MAX_MESSAGE_CHARS));
    let mut rest = message;
    while let Some(open) = rest.find(['`', '"']) {
        let quote = rest[open..].chars().next().unwrap_or('"');
        quoted.push_str(&rest[..=open]);
        let after = &rest[open + 1..];
        match after.find(quote) {
            Some(close) => {
                cut(&after[..close], &mut quoted);
                quoted.push(quote);
                rest = &after[close + 1..];
            }
            None => {
                cut(after, &mut quoted);
                rest = "";
            }
        }
    }
    quoted.push_str(rest);
    // Then long unbroken runs (paths, numbers, unquoted values).
    let mut out = String::with_capacity(quoted.len());
    let mut word = String::new();
    for c in quoted.chars() {
        if c.is_whitespace() {
            cut_run(&word, &mut out);
            word.clear();
            out.push(c);
        } else {
            word.push(c);
        }
    }
    cut_run(&word, &mut out);
    if out.chars().count() > MAX_MESSAGE_CHARS {
        out = out.chars().take(MAX_MESSAGE_CHARS).collect();
        out.push('…');
    }
    out
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (
            self.status,
            Json(ErrorBody {
                error: self.code,
                message: clip_echo(&self.message),
            }),
        )
            .into_response()
    }
}

impl From<FleetError> for ApiError {
    fn from(e: FleetError) -> Self {
        let status = match &e {
            FleetError::NotFound { .. } => StatusCode::NOT_FOUND,
            FleetError::Conflict { .. } | FleetError::RobotsInTheWay { .. } => StatusCode::CONFLICT,
            FleetError::NoPath { .. } | FleetError::Invalid { .. } => {
                StatusCode::UNPROCESSABLE_ENTITY
            }
        };
        Self::new(status, e.code(), e.to_string())
    }
}

impl From<ServiceError> for ApiError {
    fn from(e: ServiceError) -> Self {
        match e {
            ServiceError::Fleet(f) => f.into(),
            ServiceError::Persist(p) => p.into(),
            ServiceError::Task(t) => t.into(),
        }
    }
}

/// 503 `store_unavailable`: the database did not take an accepted command, so it is not
/// acknowledged (or could not be read).
impl From<PersistError> for ApiError {
    fn from(e: PersistError) -> Self {
        ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "store_unavailable",
            format!("the change could not be stored: {e}"),
        )
    }
}

impl From<TaskCommandError> for ApiError {
    fn from(e: TaskCommandError) -> Self {
        match e {
            TaskCommandError::Invalid(t) => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, t.code(), t.to_string())
            }
            TaskCommandError::Fleet(f) => f.into(),
            TaskCommandError::Persist(p) => p.into(),
        }
    }
}

/// Whether a body rejection came from the body read timeout (`api::serve`).
fn timed_out(r: &JsonRejection) -> bool {
    let mut e: Option<&(dyn std::error::Error + 'static)> = Some(r);
    while let Some(err) = e {
        if err.is::<tower_http::timeout::TimeoutError>() {
            return true;
        }
        e = err.source();
    }
    false
}

impl From<JsonRejection> for ApiError {
    fn from(r: JsonRejection) -> Self {
        if timed_out(&r) {
            return Self::new(
                StatusCode::REQUEST_TIMEOUT,
                "request_timeout",
                "the request body stalled: send it without pauses",
            );
        }
        let (status, code) = match &r {
            JsonRejection::JsonDataError(_) => (StatusCode::UNPROCESSABLE_ENTITY, "invalid_body"),
            JsonRejection::JsonSyntaxError(_) => (StatusCode::BAD_REQUEST, "invalid_json"),
            JsonRejection::MissingJsonContentType(_) => {
                (StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type")
            }
            other if other.status() == StatusCode::PAYLOAD_TOO_LARGE => {
                (StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large")
            }
            other => (other.status(), "invalid_body"),
        };
        Self::new(status, code, r.body_text())
    }
}

impl From<axum::extract::ws::rejection::WebSocketUpgradeRejection> for ApiError {
    fn from(rejection: axum::extract::ws::rejection::WebSocketUpgradeRejection) -> Self {
        ApiError::new(
            rejection.status(),
            "not_websocket",
            format!("this endpoint is a WebSocket: {}", rejection.body_text()),
        )
    }
}

/// What serde and axum call a Rust type, in the user's words: `u32` is "a whole number of 0
/// or more", `i32` "a whole number", `f64` "a number", a sequence "a list", a map or struct
/// "an object".
fn type_in_words(rust: &str) -> Option<&'static str> {
    Some(match rust {
        "u8" | "u16" | "u32" | "u64" | "u128" | "usize" => "a whole number of 0 or more",
        "i8" | "i16" | "i32" | "i64" | "i128" | "isize" => "a whole number",
        "f32" | "f64" | "floating point" => "a number",
        "a sequence" => "a list",
        "a map" => "an object",
        "bool" => "true or false",
        _ if rust.starts_with("struct ") || rust.starts_with("a struct ") => "an object",
        _ if rust.starts_with("tuple struct ") => "a list",
        _ => return None,
    })
}

/// A serde or axum message in the user's words: the Rust type after "expected"
/// (`expected u32`) becomes what a JSON or URL author would call it (see [`type_in_words`]),
/// and the kind of value after "invalid type:" too (`sequence` → `list`, `map` → `object`,
/// `floating point` → `number`); the rest is kept.
pub fn in_user_words(message: &str) -> String {
    let mut text = message.to_string();
    for (rust, words) in [
        ("invalid type: sequence", "invalid type: list"),
        ("invalid type: map", "invalid type: object"),
        ("invalid type: floating point", "invalid type: number"),
    ] {
        text = text.replace(rust, words);
    }
    let mut out = String::with_capacity(text.len());
    let mut rest = text.as_str();
    while let Some(i) = rest.find("expected ") {
        let after = i + "expected ".len();
        out.push_str(&rest[..after]);
        rest = &rest[after..];
        // The type runs to the next ',' or the end (`expected u32`, `expected u32, found …`).
        let word = &rest[..rest.find(',').unwrap_or(rest.len())];
        if let Some(words) = type_in_words(word.trim_end()) {
            out.push_str(words);
            rest = &rest[word.trim_end().len()..];
        }
    }
    out.push_str(rest);
    out
}

/// 400 `invalid_path`: a path segment that is not what the endpoint takes ("`abc` in the path
/// is not a whole number of 0 or more", where axum says "Cannot parse `abc` to a `u64`").
impl From<PathRejection> for ApiError {
    fn from(r: PathRejection) -> Self {
        let text = r.body_text();
        let message = match text
            .split_once("Cannot parse `")
            .and_then(|(_, tail)| tail.split_once("` to a `"))
            .and_then(|(value, tail)| Some((value, tail.strip_suffix('`')?)))
        {
            Some((value, rust)) => match type_in_words(rust) {
                Some(words) => format!("`{value}` in the path is not {words}"),
                None => in_user_words(&text),
            },
            None => in_user_words(&text),
        };
        Self::new(StatusCode::BAD_REQUEST, "invalid_path", message)
    }
}

/// 400 `invalid_query`: a parameter that is not a number where one is expected, or one the
/// endpoint does not take.
impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> Self {
        let detail = r.body_text();
        let detail = detail
            .strip_prefix("Failed to deserialize query string: ")
            .unwrap_or(&detail);
        Self::new(
            StatusCode::BAD_REQUEST,
            "invalid_query",
            format!("bad query: {}", in_user_words(detail)),
        )
    }
}

impl From<EventQueryError> for ApiError {
    fn from(e: EventQueryError) -> Self {
        let message = e.to_string();
        match e {
            EventQueryError::UnknownKind { .. } => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "unknown_kind", message)
            }
            EventQueryError::BadLimit { .. } => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_limit", message)
            }
            EventQueryError::BadId { .. } => {
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_id", message)
            }
            EventQueryError::Persist(p) => p.into(),
        }
    }
}

/// The result type of every handler.
pub type ApiResult<T> = Result<T, ApiError>;

#[cfg(test)]
mod tests {
    #[test]
    fn rust_type_names_read_as_the_user_would_say_them() {
        use super::in_user_words as words;
        assert_eq!(
            words("invalid type: string \"high\", expected i32"),
            "invalid type: string \"high\", expected a whole number"
        );
        assert_eq!(
            words("invalid value: integer `-1`, expected u64"),
            "invalid value: integer `-1`, expected a whole number of 0 or more"
        );
        assert_eq!(
            words("invalid type: sequence, expected u32"),
            "invalid type: list, expected a whole number of 0 or more"
        );
        assert_eq!(
            words("invalid type: floating point `1.5`, expected u32"),
            "invalid type: number `1.5`, expected a whole number of 0 or more"
        );
        assert_eq!(
            words("invalid type: string \"a\", expected f64"),
            "invalid type: string \"a\", expected a number"
        );
        assert_eq!(
            words("invalid type: map, expected a sequence"),
            "invalid type: object, expected a list"
        );
        assert_eq!(
            words("invalid type: integer `3`, expected struct FormationRequest"),
            "invalid type: integer `3`, expected an object"
        );
        assert_eq!(
            words("unknown variant `x`, expected one of `a`, `b`"),
            "unknown variant `x`, expected one of `a`, `b`"
        );
    }

    use super::*;

    #[test]
    fn long_echoes_are_cut() {
        let long = "A".repeat(10_000);
        let m = clip_echo(&format!(
            "unknown variant `{long}`, expected one of `a`, `b`"
        ));
        assert!(m.len() < 200, "{m}");
        assert!(m.starts_with("unknown variant `AAAA"), "{m}");
        assert!(m.ends_with("…`, expected one of `a`, `b`"), "{m}");
        let spaced = "word ".repeat(2000);
        let m = clip_echo(&format!("invalid value \"{spaced}\""));
        assert!(m.chars().count() < 100, "{m}");
        let m = clip_echo(&format!("no endpoint at /api/v1/{long}"));
        assert!(m.chars().count() < 100, "{m}");
        assert!(clip_echo(&"x y ".repeat(1000)).chars().count() <= MAX_MESSAGE_CHARS + 1);
        let short = "formation 3 is running: pause it first";
        assert_eq!(clip_echo(short), short);
    }
}
