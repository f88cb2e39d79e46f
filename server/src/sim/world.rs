//! The simulated physical world: robots integrating the unicycle model from wheel speeds.
//!
//! Each robot receives wheel-speed commands (what a real robot's serial link receives). The
//! wheels follow the command through an optional first-order lag standing for the robots'
//! PID loop (thesis: 50 ms), limited to the robot's `a`; the pose integrates the unicycle
//! model (3.1) with Euler steps of `physics_step_s` (default 10 ms). Observed poses
//! ([`World::observe`]) may carry Gaussian noise, like a camera; the true poses never do.
//! Everything random comes from one ChaCha stream seeded by [`WorldConfig::seed`], so a run
//! is reproducible. Robots are discs of `robot_diameter_m`; overlapping pairs are contacts.

use crate::control::wheels::{WheelParams, WheelSpeeds, unicycle_from_wheels};
use crate::pose::Pose;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Simulator settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorldConfig {
    /// Euler step of the kinematics, seconds (default 0.01).
    pub physics_step_s: f64,
    /// Time constant of the wheel-speed lag, seconds; `None` = wheels follow instantly.
    pub wheel_lag_s: Option<f64>,
    /// Standard deviation of observed position noise, metres (0 = none).
    pub pose_noise_m: f64,
    /// Standard deviation of observed heading noise, radians (0 = none).
    pub heading_noise_rad: f64,
    /// Seed of the random stream.
    pub seed: u64,
    /// Robot diameter, metres (default 0.15): closer centres are a contact.
    pub robot_diameter_m: f64,
}

impl Default for WorldConfig {
    /// 10 ms steps, 50 ms wheel lag, no noise, seed 0, 15 cm robots.
    fn default() -> Self {
        Self {
            physics_step_s: 0.01,
            wheel_lag_s: Some(0.05),
            pose_noise_m: 0.0,
            heading_noise_rad: 0.0,
            seed: 0,
            robot_diameter_m: 0.15,
        }
    }
}

/// Errors from the simulator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// A setting is out of range.
    #[error("world setting {name} = {value} is invalid")]
    InvalidConfig {
        /// Which setting.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A robot id used twice.
    #[error("robot {0} already exists")]
    DuplicateRobot(u32),
    /// An unknown robot id.
    #[error("no robot {0}")]
    UnknownRobot(u32),
    /// Wheel parameters or a pose are invalid.
    #[error("robot {id}: {reason}")]
    InvalidRobot {
        /// The robot.
        id: u32,
        /// What is wrong.
        reason: String,
    },
    /// A non-finite command, push or time step.
    #[error("{0} is not finite or is negative")]
    NonFinite(&'static str),
}

/// Two robots closer than one diameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// The robot with the smaller id.
    pub a: u32,
    /// The other robot.
    pub b: u32,
    /// Centre-to-centre distance, metres.
    pub distance_m: f64,
}

#[derive(Debug, Clone)]
struct SimRobot {
    id: u32,
    pose: Pose,
    wheel: WheelParams,
    command: WheelSpeeds,
    actual: WheelSpeeds,
}

/// The simulated world.
#[derive(Debug, Clone)]
pub struct World {
    cfg: WorldConfig,
    robots: Vec<SimRobot>,
    rng: ChaCha8Rng,
    time_s: f64,
    contacts: Vec<Contact>,
    contact_events: u64,
    min_distance_m: f64,
}

impl World {
    /// An empty world.
    pub fn new(cfg: WorldConfig) -> Result<Self, WorldError> {
        let positive = |name, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(WorldError::InvalidConfig { name, value: v })
            }
        };
        let non_negative = |name, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(WorldError::InvalidConfig { name, value: v })
            }
        };
        positive("physics_step_s", cfg.physics_step_s)?;
        if let Some(lag) = cfg.wheel_lag_s {
            positive("wheel_lag_s", lag)?;
        }
        non_negative("pose_noise_m", cfg.pose_noise_m)?;
        non_negative("heading_noise_rad", cfg.heading_noise_rad)?;
        non_negative("robot_diameter_m", cfg.robot_diameter_m)?;
        Ok(Self {
            cfg,
            robots: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            time_s: 0.0,
            contacts: Vec::new(),
            contact_events: 0,
            min_distance_m: f64::INFINITY,
        })
    }

    /// The settings.
    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }

    /// Adds a robot at rest at `pose`.
    pub fn add_robot(&mut self, id: u32, pose: Pose, wheel: WheelParams) -> Result<(), WorldError> {
        if self.robots.iter().any(|r| r.id == id) {
            return Err(WorldError::DuplicateRobot(id));
        }
        wheel.validate().map_err(|e| WorldError::InvalidRobot {
            id,
            reason: e.to_string(),
        })?;
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.theta.is_finite()) {
            return Err(WorldError::InvalidRobot {
                id,
                reason: "pose is not finite".into(),
            });
        }
        self.robots.push(SimRobot {
            id,
            pose,
            wheel,
            command: WheelSpeeds::default(),
            actual: WheelSpeeds::default(),
        });
        self.update_contacts();
        Ok(())
    }

    /// Removes a robot; returns whether it existed.
    pub fn remove_robot(&mut self, id: u32) -> bool {
        let before = self.robots.len();
        self.robots.retain(|r| r.id != id);
        self.update_contacts();
        before != self.robots.len()
    }

    fn robot_mut(&mut self, id: u32) -> Result<&mut SimRobot, WorldError> {
        self.robots
            .iter_mut()
            .find(|r| r.id == id)
            .ok_or(WorldError::UnknownRobot(id))
    }

    /// Sets the wheel speeds robot `id` drives towards (held until the next command).
    pub fn set_wheel_command(&mut self, id: u32, wheels: WheelSpeeds) -> Result<(), WorldError> {
        if !(wheels.left.is_finite() && wheels.right.is_finite()) {
            return Err(WorldError::NonFinite("wheel command"));
        }
        self.robot_mut(id)?.command = wheels;
        Ok(())
    }

    /// Moves robot `id` by `(dx, dy)` metres (a shove), keeping its heading.
    pub fn push(&mut self, id: u32, dx: f64, dy: f64) -> Result<(), WorldError> {
        if !(dx.is_finite() && dy.is_finite()) {
            return Err(WorldError::NonFinite("push"));
        }
        let r = self.robot_mut(id)?;
        r.pose = Pose::new(r.pose.x + dx, r.pose.y + dy, r.pose.theta);
        self.update_contacts();
        Ok(())
    }

    /// Advances the world by `dt` seconds in physics steps of at most `physics_step_s`.
    pub fn step(&mut self, dt: f64) -> Result<(), WorldError> {
        if !(dt.is_finite() && dt >= 0.0) {
            return Err(WorldError::NonFinite("time step"));
        }
        let mut left = dt;
        while left > 1e-12 {
            let h = left.min(self.cfg.physics_step_s);
            self.physics_step(h);
            left -= h;
        }
        Ok(())
    }

    fn physics_step(&mut self, h: f64) {
        let blend = match self.cfg.wheel_lag_s {
            Some(tau) => 1.0 - (-h / tau).exp(),
            None => 1.0,
        };
        for r in &mut self.robots {
            let a = r.wheel.max_wheel_rad_s;
            let target = WheelSpeeds {
                left: r.command.left.clamp(-a, a),
                right: r.command.right.clamp(-a, a),
            };
            r.actual.left += (target.left - r.actual.left) * blend;
            r.actual.right += (target.right - r.actual.right) * blend;
            let u = unicycle_from_wheels(&r.wheel, r.actual);
            let (s, c) = r.pose.theta.sin_cos();
            r.pose = Pose::new(
                r.pose.x + u.v * c * h,
                r.pose.y + u.v * s * h,
                r.pose.theta + u.omega * h,
            );
        }
        self.time_s += h;
        self.update_contacts();
    }

    fn update_contacts(&mut self) {
        let previous = std::mem::take(&mut self.contacts);
        let d = self.cfg.robot_diameter_m;
        for (k, a) in self.robots.iter().enumerate() {
            for b in &self.robots[k + 1..] {
                let dist = a.pose.point().distance(b.pose.point());
                self.min_distance_m = self.min_distance_m.min(dist);
                if dist < d {
                    let (a, b) = (a.id.min(b.id), a.id.max(b.id));
                    if !previous.iter().any(|c| c.a == a && c.b == b) {
                        self.contact_events += 1;
                    }
                    self.contacts.push(Contact {
                        a,
                        b,
                        distance_m: dist,
                    });
                }
            }
        }
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// True poses, in the order robots were added.
    pub fn poses(&self) -> Vec<(u32, Pose)> {
        self.robots.iter().map(|r| (r.id, r.pose)).collect()
    }

    /// True pose of robot `id`.
    pub fn pose(&self, id: u32) -> Option<Pose> {
        self.robots.iter().find(|r| r.id == id).map(|r| r.pose)
    }

    /// Current wheel speeds (after the lag) of robot `id`.
    pub fn wheel_speeds(&self, id: u32) -> Option<WheelSpeeds> {
        self.robots.iter().find(|r| r.id == id).map(|r| r.actual)
    }

    /// Observed poses: true poses plus the configured noise (draws from the seeded stream).
    pub fn observe(&mut self) -> Vec<(u32, Pose)> {
        let pos = Normal::new(0.0, self.cfg.pose_noise_m).ok();
        let head = Normal::new(0.0, self.cfg.heading_noise_rad).ok();
        let rng = &mut self.rng;
        self.robots
            .iter()
            .map(|r| {
                let mut p = r.pose;
                if self.cfg.pose_noise_m > 0.0
                    && let Some(n) = pos
                {
                    p.x += n.sample(rng);
                    p.y += n.sample(rng);
                }
                if self.cfg.heading_noise_rad > 0.0
                    && let Some(n) = head
                {
                    p = Pose::new(p.x, p.y, p.theta + n.sample(rng));
                }
                (r.id, p)
            })
            .collect()
    }

    /// Pairs of robots currently in contact.
    pub fn contacts(&self) -> &[Contact] {
        &self.contacts
    }

    /// Number of contacts that began so far (a pair touching for many steps counts once).
    pub fn contact_events(&self) -> u64 {
        self.contact_events
    }

    /// Smallest centre-to-centre distance between any two robots seen so far, metres
    /// (infinite with fewer than two robots).
    pub fn min_distance_m(&self) -> f64 {
        self.min_distance_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn no_lag() -> WorldConfig {
        WorldConfig {
            wheel_lag_s: None,
            ..WorldConfig::default()
        }
    }

    #[test]
    fn equal_wheels_drive_straight_and_opposite_wheels_turn_in_place() {
        let mut w = World::new(no_lag()).unwrap();
        let p = WheelParams::default();
        w.add_robot(1, Pose::new(0.0, 0.0, 0.0), p).unwrap();
        w.add_robot(2, Pose::new(1.0, 1.0, 0.0), p).unwrap();
        w.set_wheel_command(
            1,
            WheelSpeeds {
                left: 4.0,
                right: 4.0,
            },
        )
        .unwrap();
        w.set_wheel_command(
            2,
            WheelSpeeds {
                left: -2.0,
                right: 2.0,
            },
        )
        .unwrap();
        w.step(1.0).unwrap();
        let a = w.pose(1).unwrap();
        assert!((a.x - 4.0 * p.radius_m).abs() < 1e-9 && a.y.abs() < 1e-12);
        let b = w.pose(2).unwrap();
        assert!((b.x - 1.0).abs() < 1e-12 && (b.y - 1.0).abs() < 1e-12);
        let expected = 2.0 * 2.0 * p.radius_m / p.track_m;
        assert!((b.theta - expected).abs() < 1e-9, "{}", b.theta);
    }

    #[test]
    fn a_circle_closes_and_commands_are_limited_to_a() {
        let mut w = World::new(WorldConfig {
            physics_step_s: 0.001,
            ..no_lag()
        })
        .unwrap();
        let p = WheelParams::default();
        w.add_robot(1, Pose::new(0.0, 0.0, 0.0), p).unwrap();
        w.set_wheel_command(
            1,
            WheelSpeeds {
                left: 2.0,
                right: 4.0,
            },
        )
        .unwrap();
        let omega = p.radius_m * 2.0 / p.track_m;
        w.step(2.0 * PI / omega).unwrap();
        let q = w.pose(1).unwrap();
        assert!(q.x.hypot(q.y) < 0.01, "circle did not close: {q:?}");
        w.set_wheel_command(
            1,
            WheelSpeeds {
                left: 50.0,
                right: 50.0,
            },
        )
        .unwrap();
        w.step(0.1).unwrap();
        assert_eq!(w.wheel_speeds(1).unwrap().left, 6.0);
    }

    #[test]
    fn wheel_lag_is_first_order() {
        let mut w = World::new(WorldConfig::default()).unwrap();
        w.add_robot(1, Pose::default(), WheelParams::default())
            .unwrap();
        w.set_wheel_command(
            1,
            WheelSpeeds {
                left: 4.0,
                right: 4.0,
            },
        )
        .unwrap();
        w.step(0.05).unwrap();
        let s = w.wheel_speeds(1).unwrap().left;
        // After one time constant: 1 - e^-1 of the step.
        assert!((s - 4.0 * (1.0 - (-1.0f64).exp())).abs() < 1e-9, "{s}");
    }

    #[test]
    fn contacts_are_reported_once_per_encounter() {
        let mut w = World::new(no_lag()).unwrap();
        w.add_robot(1, Pose::new(0.0, 0.0, 0.0), WheelParams::default())
            .unwrap();
        w.add_robot(2, Pose::new(0.5, 0.0, PI), WheelParams::default())
            .unwrap();
        assert!(w.contacts().is_empty());
        w.push(2, -0.4, 0.0).unwrap();
        assert_eq!(w.contacts().len(), 1);
        assert_eq!(w.contacts()[0].a, 1);
        w.step(0.1).unwrap();
        assert_eq!(w.contact_events(), 1);
        w.push(2, 1.0, 0.0).unwrap();
        assert!(w.contacts().is_empty());
        assert!((w.min_distance_m() - 0.1).abs() < 1e-9);
    }

    #[test]
    fn noise_is_deterministic_per_seed() {
        let cfg = WorldConfig {
            pose_noise_m: 0.01,
            heading_noise_rad: 0.01,
            seed: 7,
            ..WorldConfig::default()
        };
        let run = |cfg| {
            let mut w = World::new(cfg).unwrap();
            w.add_robot(1, Pose::default(), WheelParams::default())
                .unwrap();
            (0..5).map(|_| w.observe()[0].1).collect::<Vec<_>>()
        };
        assert_eq!(run(cfg), run(cfg));
        assert_ne!(run(cfg), run(WorldConfig { seed: 8, ..cfg }));
        assert!(run(cfg).iter().all(|p| p.x.abs() < 0.1 && p.x != 0.0));
    }

    #[test]
    fn bad_input_gets_typed_errors() {
        assert!(
            World::new(WorldConfig {
                physics_step_s: 0.0,
                ..WorldConfig::default()
            })
            .is_err()
        );
        let mut w = World::new(WorldConfig::default()).unwrap();
        w.add_robot(1, Pose::default(), WheelParams::default())
            .unwrap();
        assert_eq!(
            w.add_robot(1, Pose::default(), WheelParams::default()),
            Err(WorldError::DuplicateRobot(1))
        );
        assert_eq!(
            w.set_wheel_command(9, WheelSpeeds::default()),
            Err(WorldError::UnknownRobot(9))
        );
        assert!(
            w.set_wheel_command(
                1,
                WheelSpeeds {
                    left: f64::NAN,
                    right: 0.0
                }
            )
            .is_err()
        );
        assert!(w.step(f64::INFINITY).is_err());
    }
}
