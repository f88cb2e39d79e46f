//! What the listings (`GET /tasks`, `GET /runs`) share: the page size, comma-separated
//! names, and the headers that lead to the next page.

use crate::api::error::ApiError;
use crate::paging::{MAX_PAGE, Page};
use axum::Json;
use axum::http::{HeaderName, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

/// The response header holding the cursor of the next page of a listing.
pub const NEXT_CURSOR: HeaderName = HeaderName::from_static("next-cursor");

/// The page size asked for; outside 1–[`MAX_PAGE`] is 422 `invalid_limit`.
pub fn limit(limit: Option<u64>) -> Result<Option<usize>, ApiError> {
    match limit {
        None => Ok(None),
        Some(n) if (1..=MAX_PAGE as u64).contains(&n) => Ok(Some(n as usize)),
        Some(n) => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_limit",
            format!("limit {n} must be 1 to {MAX_PAGE}"),
        )),
    }
}

/// An id given in a listing's query (`task`, `cursor`): ids are stored as SQLite integers,
/// so one above 2^63 − 1 is 422 `invalid_id` (as on `GET /events`).
pub fn id(what: &str, id: Option<u64>) -> Result<Option<u64>, ApiError> {
    match id {
        Some(v) if i64::try_from(v).is_err() => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_id",
            format!("{what} {v} is above the largest id, 2^63 - 1"),
        )),
        other => Ok(other),
    }
}

/// The names of a comma-separated list (`queued, running`), each one of `known` (parsed
/// by `parse`); an unknown name is 422 `unknown_state`, naming the states there are.
pub fn states<T>(
    list: Option<&str>,
    what: &str,
    known: &[&str],
    parse: impl Fn(&str) -> Option<T>,
) -> Result<Vec<T>, ApiError> {
    let mut out = Vec::new();
    for name in list.iter().flat_map(|s| s.split(',')).map(str::trim) {
        if name.is_empty() {
            continue;
        }
        out.push(parse(name).ok_or_else(|| {
            ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "unknown_state",
                format!(
                    "unknown {what} state {name:?}: the states are {}",
                    known.join(", ")
                ),
            )
        })?);
    }
    Ok(out)
}

/// A listing's filter and limit as the next page's query: `state` with its spaces dropped,
/// then each number given.
pub fn next_query(
    state: Option<&str>,
    numbers: &[(&'static str, Option<u64>)],
) -> Vec<(&'static str, String)> {
    let state = state.map(|s| ("state", s.replace(' ', "")));
    state
        .into_iter()
        .chain(
            numbers
                .iter()
                .filter_map(|(k, v)| v.map(|v| (*k, v.to_string()))),
        )
        .collect()
}

/// A page as the response: the items as a JSON array and, when more follow,
/// `Link: <path?query&cursor=N>; rel="next"` and `Next-Cursor: N`. `query` holds the
/// listing's filter and limit as `key=value` pairs (values URL-safe).
pub fn respond<T: Serialize>(page: Page<T>, path: &str, query: &[(&str, String)]) -> Response {
    let mut response = Json(page.items).into_response();
    if let Some(next) = page.next {
        let mut parts: Vec<String> = query.iter().map(|(k, v)| format!("{k}={v}")).collect();
        parts.push(format!("cursor={next}"));
        let link = format!("<{path}?{}>; rel=\"next\"", parts.join("&"));
        let headers = response.headers_mut();
        if let Ok(link) = HeaderValue::from_str(&link) {
            headers.insert(header::LINK, link);
        }
        headers.insert(NEXT_CURSOR, HeaderValue::from(next));
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_page_with_more_to_come_links_the_next_with_the_same_query() {
        let page = Page {
            items: vec![1, 2],
            next: Some(2),
        };
        let r = respond(page, "/api/v1/tasks", &[("state", "queued,running".into())]);
        assert_eq!(
            r.headers()[header::LINK],
            "</api/v1/tasks?state=queued,running&cursor=2>; rel=\"next\""
        );
        assert_eq!(r.headers()[NEXT_CURSOR], "2");
        let last = respond(
            Page {
                items: vec![3],
                next: None,
            },
            "/api/v1/tasks",
            &[],
        );
        assert!(last.headers().get(header::LINK).is_none());
    }

    #[test]
    fn unknown_names_and_limits_are_refused_in_words() {
        let parse = |n: &str| ["a", "b"].contains(&n).then(|| n.to_string());
        assert_eq!(
            states(Some(" a, ,b"), "run", &["a", "b"], parse).expect("known"),
            vec!["a", "b"]
        );
        let e = states(Some("a,c"), "run", &["a", "b"], parse).expect_err("c is unknown");
        assert_eq!(e.code, "unknown_state");
        assert_eq!(e.message, "unknown run state \"c\": the states are a, b");
        assert_eq!(limit(Some(0)).expect_err("0").code, "invalid_limit");
        assert_eq!(limit(Some(1001)).expect_err("1001").code, "invalid_limit");
        assert_eq!(limit(Some(1000)).expect("1000"), Some(1000));
        assert_eq!(
            id("task", Some(1 << 63)).expect_err("2^63").code,
            "invalid_id"
        );
        assert_eq!(
            id("task", Some((1 << 63) - 1)).expect("2^63 - 1"),
            Some((1 << 63) - 1)
        );
    }
}
