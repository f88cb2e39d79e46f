//! Convoy: fleet control for overhead-camera-tracked differential-drive warehouse robots.
//!
//! The map of the code is `docs/ARCHITECTURE.md`. Pure cores (`map`, `plan`, `control`,
//! `link::protocol`) carry no tokio, axum or OpenCV; I/O lives at the edges (`vision` is the
//! only OpenCV code, `api` the only axum code).

pub mod api;
pub mod app;
pub mod clock;
pub mod config;
pub mod control;
pub mod experiment;
pub mod fleet;
pub mod link;
pub mod map;
pub mod paging;
pub mod plan;
pub mod plot;
pub mod pose;
pub mod realtime;
pub mod recording;
pub mod safety;
pub mod server;
pub mod sim;
pub mod soak;
pub mod stats;
pub mod store;
pub mod task;
pub mod vision;
