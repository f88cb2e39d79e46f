//! Shared helpers for Convoy's integration tests (server start-up on port 0, HTTP and
//! WebSocket clients). The tests themselves live in `tests/tests/`.
