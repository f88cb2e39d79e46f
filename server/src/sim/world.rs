//! The simulated physical world: robots integrating the unicycle model from wheel speeds.
