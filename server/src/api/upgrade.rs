//! The WebSocket upgrade extractor of Convoy's WebSocket endpoints (`/telemetry`,
//! `/camera`): a request that is not a WebSocket upgrade gets the JSON error body
//! (`not_websocket`) like every other bad request, not axum's plain-text rejection.

use crate::api::error::ApiError;
use axum::extract::FromRequestParts;
use axum::extract::ws::WebSocketUpgrade;
use axum::http::request::Parts;

/// A WebSocket upgrade whose rejection is an [`ApiError`].
pub struct Upgrade(pub WebSocketUpgrade);

impl<S: Send + Sync> FromRequestParts<S> for Upgrade {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        WebSocketUpgrade::from_request_parts(parts, state)
            .await
            .map(Self)
            .map_err(ApiError::from)
    }
}
