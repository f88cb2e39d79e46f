//! The simulated camera: renders ArUco frames of the floor from the true poses.
