//! The simulated world: unicycle kinematics, simulated robots on serial ports and the
//! simulated camera. The simulator replaces only the physical world: everything it feeds
//! (serial bytes, camera frames) goes through the same code paths as real hardware.

pub mod camera;
pub mod faults;
pub mod poses;
pub mod robot;
pub mod warehouse;
pub mod world;
