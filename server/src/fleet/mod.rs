//! The fleet runtime: robots, routes, formations, the control loop task and telemetry.
//!
//! [`runtime::Fleet`] owns the state; [`control_loop`] ticks it at the control rate on its own
//! thread; [`ports`] are the traits behind which poses, serial links and the formation law
//! sit. Start-up (the composition root) is [`crate::server`], above `api`.

pub mod control_loop;
pub mod error;
pub mod guard;
pub mod hardware;
pub mod law;
pub mod lifecycle;
pub mod maps;
pub mod metrics;
pub mod model;
pub mod persist;
pub mod ports;
pub mod routing;
pub mod runs;
pub mod runtime;
pub mod state;
pub mod status;
pub mod tasks;
pub mod telemetry;
pub mod tick;
pub mod watchdog;

#[cfg(test)]
mod tests;

pub use error::FleetError;
pub use runtime::Fleet;
pub use tick::WheelCommand;
