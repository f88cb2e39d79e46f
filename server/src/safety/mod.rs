//! Safety: the per-tick collision guard and the barrier-certificate velocity filter.
//!
//! Two layers, both pure functions of the robots' poses and commanded unicycle velocities,
//! called by the control loop every tick before wheel mapping:
//!
//! 1. [`SafetyFilter`] (soft, first): a barrier-certificate filter in the style of the
//!    Robotarium. Each command `(v, ω)` is mapped to the velocity of a point a projection
//!    distance `l` ahead of the robot ([`projection`]), pairwise barrier constraints
//!    `h_ij = ‖p_i − p_j‖² − D_s² ≥ 0`, `ḣ_ij ≥ −γ α(h_ij)` are imposed on nearby pairs, the
//!    least-change quadratic programme is solved by Hildreth's dual coordinate ascent
//!    ([`hildreth`]) and the result is mapped back. Robots that close in slow down (and
//!    steer), so a formation slows before the guard trips.
//! 2. [`Guard`] (hard, last): any two robots whose centres are closer than `1.25·D` are
//!    reported as a [`GuardTrip`]; the loop stops both and raises a fault.
//!
//! Neighbour search ([`neighbours`]) buckets robots on a uniform grid, so both layers cost
//! O(n + pairs) rather than O(n²).

pub mod config;
pub mod filter;
pub mod guard;
pub mod hildreth;
pub mod neighbours;
pub mod projection;
pub mod walls;

#[cfg(test)]
mod oracle_tests;
#[cfg(test)]
mod tests;

pub use config::{BarrierRate, SafetyConfig, SafetyError};
pub use filter::{FilterReport, Intervention, SafetyFilter};
pub use guard::{Guard, GuardTrip};
pub use walls::Walls;
