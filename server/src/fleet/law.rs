//! The fleet's formation controller: `control::formation::Formation` (thesis 4.1–4.4) behind
//! the runtime's [`FormationLaw`] port, built from an API formation request.

use crate::config::RobotConfig;
use crate::control::formation::{FollowerReference, Formation, FormationSpec, MemberSpec};
use crate::control::regulation;
use crate::control::sequencer;
use crate::control::wheels::{Saturation, WheelParams};
use crate::fleet::error::FleetError;
use crate::fleet::model::{Coupling, Gains, MemberView, Tolerances};
use crate::fleet::ports::{FormationLaw, MemberStep};
use crate::fleet::telemetry::{ErrorView, WheelsView};
use crate::pose::{Point, Pose};

/// Default regulation gains: the thesis's experiment 1 (k_x = 1, k_y = 0.0001, k_θ = 1).
pub const DEFAULT_GAINS: Gains = Gains {
    k_x: 1.0,
    k_y: 0.0001,
    k_theta: 1.0,
};

/// Default coupling: the thesis's experiment 1 (C_x = 1.2 k_x, C_y = 0.1 k_y).
pub const DEFAULT_COUPLING: Coupling = Coupling {
    c_x: 1.2,
    c_y: 0.00001,
};

/// Default tolerances: 10 cm each, as in every thesis experiment.
pub const DEFAULT_TOLERANCES: Tolerances = Tolerances {
    xy_m: 0.10,
    theta_m: 0.10,
};

/// Everything needed to build a formation's controller.
pub struct LawInput<'a> {
    /// Members, leader first (offsets and gains).
    pub members: &'a [MemberView],
    /// The members' robot configurations, same order (wheel geometry and limits).
    pub robots: &'a [RobotConfig],
    /// Directed links between member indices `(from, to)`.
    pub links: &'a [(usize, usize)],
    /// Coupling gains.
    pub coupling: Coupling,
    /// Waypoint tolerances.
    pub tolerances: Tolerances,
    /// Route points in driving order, metres.
    pub waypoints: Vec<Point>,
}

/// Builds the consensus controller; a bad graph, gain, offset or route is a 422
/// `invalid_formation` with the control module's explanation.
pub fn build(input: &LawInput<'_>) -> Result<Box<dyn FormationLaw>, FleetError> {
    let members = input
        .members
        .iter()
        .zip(input.robots)
        .map(|(m, r)| MemberSpec {
            gains: regulation::Gains {
                k_x: m.gains.k_x,
                k_y: m.gains.k_y,
                k_theta: m.gains.k_theta,
            },
            offset_m: m.offset_m,
            wheel: WheelParams {
                radius_m: r.wheel_radius_m,
                track_m: r.wheel_base_m,
                max_wheel_rad_s: r.max_wheel_speed_rad_s,
                saturation: Saturation::Scale,
            },
        })
        .collect();
    let spec = FormationSpec {
        members,
        links: input.links.to_vec(),
        coupling: crate::control::formation::Coupling {
            c_x: input.coupling.c_x,
            c_y: input.coupling.c_y,
        },
        tolerances: sequencer::Tolerances {
            xy_m: input.tolerances.xy_m,
            theta_m: input.tolerances.theta_m,
        },
    };
    // Followers keep to the route round corners (the walls are the safety stage's too).
    let formation = Formation::new(spec, input.waypoints.clone())
        .map_err(|e| FleetError::invalid("invalid_formation", e.to_string()))?
        .with_follower_reference(FollowerReference::Trail);
    Ok(Box::new(ConsensusLaw { formation }))
}

/// [`Formation`] as a [`FormationLaw`].
struct ConsensusLaw {
    formation: Formation,
}

impl FormationLaw for ConsensusLaw {
    fn step(&mut self, poses: &[Pose], _dt: f64) -> Vec<MemberStep> {
        match self.formation.step(poses) {
            Ok(commands) => commands
                .into_iter()
                .map(|c| MemberStep {
                    v: c.v,
                    omega: c.omega,
                    error: ErrorView {
                        x: c.error.x,
                        y: c.error.y,
                        theta: c.error.theta,
                    },
                    wheels: WheelsView {
                        left: c.wheels.left,
                        right: c.wheels.right,
                    },
                    saturated: c.saturated,
                })
                .collect(),
            // The runtime always passes one pose per member; should it not, stop them.
            Err(_) => vec![MemberStep::default(); poses.len()],
        }
    }

    fn waypoint_index(&self) -> usize {
        self.formation.progress().waypoint
    }

    fn waypoint_count(&self) -> usize {
        self.formation.progress().waypoints
    }

    fn is_complete(&self) -> bool {
        self.formation.is_complete()
    }
}

/// A member as requested, before the law has run: the default gains where none were given,
/// zero errors.
pub fn requested_member(m: &crate::fleet::model::MemberRequest) -> MemberView {
    MemberView {
        robot_id: m.robot_id,
        offset_m: m.offset_m,
        gains: m.gains.unwrap_or(DEFAULT_GAINS),
        error: ErrorView::default(),
    }
}
