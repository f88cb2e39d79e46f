//! Warehouse maps: the grid model, MovingAI `.map` files with their metadata sidecar, and
//! generated warehouse layouts.

pub mod grid;

pub use grid::{Cell, Grid, GridError};
