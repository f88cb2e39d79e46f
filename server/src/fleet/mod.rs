//! The fleet runtime: robots, routes, formations, the control loop task and telemetry.
