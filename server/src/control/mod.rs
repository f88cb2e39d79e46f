//! Robot control (pure): unicycle errors, regulation law, waypoint sequencer, consensus
//! formation law, consensus trajectory tracking, wheel mapping and saturation.
//!
//! Nothing here does I/O, spawns tasks or knows about cameras or serial ports: the server's
//! control loop and the simulator call these plain functions and types.

pub mod error;
pub mod formation;
pub mod regulation;
pub mod sequencer;
pub mod start_order;
pub mod trajectory;
pub mod wheels;

pub use error::{RobotError, robot_frame_error};
pub use formation::{
    Coupling, CouplingLaw, Formation, FormationError, FormationSpec, MemberCommand, MemberSpec,
    Progress,
};
pub use regulation::{Gains, GainsError, Velocity, regulate, sinc};
pub use sequencer::{Sequencer, SequencerError, Tolerances};
pub use start_order::{StartOrderError, check_start_order, order_along_route, route_arc_length};
pub use trajectory::{
    ControlMode, SmoothPath, SpeedProfile, TrackingGains, TrajectoryError, TrajectoryFormation,
    TrajectoryParams,
};
pub use wheels::{Saturation, WheelError, WheelParams, WheelSpeeds, unicycle_from_wheels};
