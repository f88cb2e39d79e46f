//! Warehouse maps: the grid model, MovingAI `.map` files with their metadata sidecar, and
//! generated warehouse layouts.

pub mod error;
pub mod generate;
pub mod grid;
pub mod movingai;
pub mod sidecar;

pub use error::MapError;
pub use grid::{Cell, Grid, GridError, StationKind};
pub use sidecar::{MapMetadata, load, save};
