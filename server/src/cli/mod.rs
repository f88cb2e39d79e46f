//! Command-line front ends, one module per subcommand. These are the binary's I/O edge:
//! they parse arguments, call the library and print; `anyhow` is allowed here only.

pub mod bench;
pub mod calibrate;
pub mod camera;
pub mod experiment;
pub mod markers;
pub mod plan;
pub mod serve;
pub mod soak;
