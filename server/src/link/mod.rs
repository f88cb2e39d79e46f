//! The robot link: the serial wire protocol (pure) and its tokio-serial transport.
//!
//! [`protocol`] defines the frames (specified in `api-spec/serial-protocol.md`) and has no I/O;
//! [`serial`] runs one task per robot that owns the port, writes the latest command, reads the
//! robot's status frames and reconnects when the port disappears and returns.

pub mod protocol;
pub mod serial;

pub use protocol::{Frame, Message, RobotStatus, WatchdogState, WireWheelSpeeds};
pub use serial::{LinkConfig, LinkHandle, LinkState, LinkStatus, WriteRecord, spawn_link};
