//! Convoy's integration tests, in one binary (one link step): the server in-process on a
//! free port with the simulated warehouse, real HTTP (reqwest) and WebSocket
//! (tokio-tungstenite) clients.

mod api_errors;
mod consistency;
mod drive;
mod durability;
mod events;
mod formations;
mod hardening;
mod metrics;
mod observed;
mod preview;
mod security;
mod shutdown;
mod specs;
mod status;
mod websocket;
