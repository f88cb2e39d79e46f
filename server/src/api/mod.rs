//! The REST/JSON and WebSocket API (the only axum code).
