//! The barrier-certificate safety filter on commanded unicycle velocities.
//!
//! For every pair `(i, j)` of robots whose centres are within the sensing radius, two
//! barrier functions must stay non-negative:
//!
//! * projected points (Robotarium style): `h_ij = ‖p_i − p_j‖² − D_s²`, with
//!   `p = c + l·u(θ)` from [`projection`](super::projection). Its derivative
//!   `ḣ_ij = 2 (p_i − p_j)·(ṗ_i − ṗ_j)` is linear in the point velocities, and since the
//!   points are fully actuated the filter can both brake and steer.
//! * centres: `g_ij = ‖c_i − c_j‖² − D_s²`. The centres move along their headings,
//!   `ċ = v·u = u uᵀ ṗ`, so `ġ_ij = 2 (c_i − c_j)·(u_i u_iᵀ ṗ_i − u_j u_jᵀ ṗ_j)` is also linear
//!   in `ṗ`. The projected points can be up to `2l` farther apart than the centres (robots
//!   facing away from each other); the Robotarium inflates the point radius by `2l` to cover
//!   that, which with the thesis's 0.20 m formation spacing would leave no room. The centre
//!   constraint covers it instead, at the cost of braking only.
//!
//! Each barrier `h` gets the constraint `ḣ ≥ −γ·α(max(h, 0))` ([`BarrierRate`]): outside the
//! safety distance a pair may close at a rate that vanishes at `D_s`; a pair already inside
//! it (noise, a push, a robot that appeared) may not close further but is not forced apart,
//! so zero velocity satisfies every constraint and the programme is always feasible. The
//! command is the least change to the point velocities that satisfies all of them:
//! `min Σ ‖ṗ_k − ṗ̂_k‖²`, solved by [`hildreth`](super::hildreth). Robots in no active
//! constraint keep their command bit for bit. A robot a wall all but stops keeps its
//! commanded turn rate, so that it turns in place instead of freezing against the wall
//! (the centre rows hold whatever the turn rate; see `turning_in_place`). A robot
//! commanded `(0, 0)` (stopped by the
//! controller, a watchdog or the e-stop) is held: the filter never sets it in motion, and
//! the robots approaching it take the whole correction.

#[cfg(doc)]
use super::config::BarrierRate;
use super::config::{SafetyConfig, SafetyError};
use super::guard::finite_points;
use super::hildreth::{self, PairRow};
use super::neighbours::pairs_within;
use super::projection::{
    point_velocity_from_unicycle, projected_point, unicycle_from_point_velocity,
};
use super::walls::{WALL_MARGIN_M, Walls};
use crate::pose::Pose;
use serde::{Deserialize, Serialize};

/// Centres closer than this (metres) give no direction to separate along: both robots stop.
const COINCIDENT_M: f64 = 1e-9;

/// A robot whose command the filter changed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intervention {
    /// Robot id.
    pub robot: u32,
    /// The command `(v, ω)` the controller asked for (m/s, rad/s).
    pub commanded: (f64, f64),
    /// The command `(v, ω)` after the filter.
    pub filtered: (f64, f64),
}

impl Intervention {
    /// Change of linear velocity `v_filtered − v_commanded`, in m/s.
    pub fn delta_v(&self) -> f64 {
        self.filtered.0 - self.commanded.0
    }

    /// Change of angular velocity `ω_filtered − ω_commanded`, in rad/s.
    pub fn delta_omega(&self) -> f64 {
        self.filtered.1 - self.commanded.1
    }
}

/// What the filter did in one tick.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FilterReport {
    /// Robots whose command was modified, in input order.
    pub interventions: Vec<Intervention>,
    /// Pairs within the sensing radius (each makes two constraints).
    pub pairs_considered: usize,
    /// Constraints active at the solution (multiplier > 0).
    pub active_constraints: usize,
    /// Pairs with coincident centres; both robots were stopped.
    pub coincident_pairs: usize,
    /// Robots stopped because the solver's budget ran out before their constraints were
    /// met (0 unless the QP did not converge).
    pub uncertified_stops: usize,
    /// Full Hildreth sweeps performed.
    pub sweeps: usize,
    /// Whether the QP solver converged within its budget; if not, robots whose constraints
    /// were still violated were stopped (`uncertified_stops`).
    pub converged: bool,
    /// Largest remaining constraint violation of the solver's point velocities, as a point
    /// speed in m/s (0 if all hold; at most the solver tolerance). A robot turning in place
    /// at a wall may exceed it on its projected-point rows only.
    pub max_violation_mps: f64,
}

impl FilterReport {
    /// Ids of the robots whose command was modified.
    pub fn intervened_ids(&self) -> Vec<u32> {
        self.interventions.iter().map(|i| i.robot).collect()
    }
}

/// The barrier-certificate filter; holds validated parameters only, no state between ticks.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyFilter {
    config: SafetyConfig,
}

impl SafetyFilter {
    /// A filter with validated parameters.
    pub fn new(config: SafetyConfig) -> Result<Self, SafetyError> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The parameters in use.
    pub fn config(&self) -> &SafetyConfig {
        &self.config
    }

    /// Replaces every command `(v, ω)` (m/s, rad/s; `commands[k]` belongs to `poses[k]`) by
    /// the closest one that keeps all nearby pairs' barriers certified, and reports the
    /// changes. Non-finite poses or commands and mismatched lengths are errors (no command
    /// is changed then).
    pub fn apply(
        &self,
        poses: &[(u32, Pose)],
        commands: &mut [(f64, f64)],
    ) -> Result<FilterReport, SafetyError> {
        self.apply_with_walls(poses, commands, &Walls::none())
    }

    /// As [`SafetyFilter::apply`], with the map's walls and edge as static obstacles too
    /// ([`super::walls`]): rows per robot and nearby wall square keep the robot's centre at
    /// least its radius plus [`super::walls::WALL_MARGIN_M`] from it.
    pub fn apply_with_walls(
        &self,
        poses: &[(u32, Pose)],
        commands: &mut [(f64, f64)],
        walls: &Walls,
    ) -> Result<FilterReport, SafetyError> {
        if poses.len() != commands.len() {
            return Err(SafetyError::LengthMismatch {
                poses: poses.len(),
                commands: commands.len(),
            });
        }
        let centres = finite_points(poses)?;
        if let Some(k) = commands
            .iter()
            .position(|(v, w)| !(v.is_finite() && w.is_finite()))
        {
            return Err(SafetyError::NonFiniteCommand { robot: poses[k].0 });
        }
        let cfg = &self.config;
        let pairs = pairs_within(&centres, cfg.sensing_radius_m);
        let mut report = FilterReport {
            pairs_considered: pairs.len(),
            converged: true,
            ..FilterReport::default()
        };
        let wall_radius = cfg.robot_diameter_m / 2.0 + WALL_MARGIN_M;
        let wall_reach = wall_radius + cfg.safety_distance_m;
        let near_walls: Vec<Vec<crate::pose::Point>> = centres
            .iter()
            .map(|c| walls.nearest_points(*c, wall_reach))
            .collect();
        if pairs.is_empty() && near_walls.iter().all(Vec::is_empty) {
            return Ok(report);
        }

        let l = cfg.projection_distance_m;
        let ds2 = cfg.safety_distance_m * cfg.safety_distance_m;
        // A pair already inside D_s (h < 0) is held, not pushed apart: b = γ α(max(h, 0)) ≥ 0,
        // so standing still satisfies every row and the QP is always feasible.
        let barrier = |h: f64| cfg.gamma * cfg.barrier_rate.alpha(h.max(0.0));
        let heading: Vec<[f64; 2]> = poses
            .iter()
            .map(|(_, p)| {
                let (s, c) = p.theta.sin_cos();
                [c, s]
            })
            .collect();
        let points: Vec<[f64; 2]> = poses
            .iter()
            .map(|(_, p)| {
                let q = projected_point(p, l);
                [q.x, q.y]
            })
            .collect();
        let desired: Vec<[f64; 2]> = poses
            .iter()
            .zip(commands.iter())
            .map(|((_, p), &(v, w))| point_velocity_from_unicycle(p.theta, l, v, w))
            .collect();

        // A robot commanded to stand still is never set in motion: its side of every
        // constraint is dropped, so its moving neighbours take the whole correction.
        let held: Vec<bool> = commands.iter().map(|c| *c == (0.0, 0.0)).collect();
        let free = |k: usize, a: [f64; 2]| if held[k] { [0.0, 0.0] } else { a };
        let mut rows = Vec::with_capacity(2 * pairs.len());
        // One slot past the robots: the fixed, zero "velocity" of the walls, so that a wall
        // row is a pair row whose second coefficient vector is zero.
        let wall = poses.len();
        let mut stop = vec![false; poses.len() + 1];
        for pair in &pairs {
            let (i, j) = (pair.i, pair.j);
            if pair.distance_m < COINCIDENT_M {
                stop[i] = true;
                stop[j] = true;
                report.coincident_pairs += 1;
                continue;
            }
            // Projected points: −ḣ = a_i·ṗ_i + a_j·ṗ_j ≤ γ α(h).
            let d = [points[i][0] - points[j][0], points[i][1] - points[j][1]];
            let h = d[0] * d[0] + d[1] * d[1] - ds2;
            rows.push(PairRow {
                i,
                j,
                a_i: free(i, [-2.0 * d[0], -2.0 * d[1]]),
                a_j: free(j, [2.0 * d[0], 2.0 * d[1]]),
                b: barrier(h),
            });
            // Centres: only the along-heading part of each point velocity moves a centre.
            let e = [centres[i].x - centres[j].x, centres[i].y - centres[j].y];
            let g = e[0] * e[0] + e[1] * e[1] - ds2;
            let (ui, uj) = (heading[i], heading[j]);
            let (ei, ej) = (e[0] * ui[0] + e[1] * ui[1], e[0] * uj[0] + e[1] * uj[1]);
            rows.push(PairRow {
                i,
                j,
                a_i: free(i, [-2.0 * ei * ui[0], -2.0 * ei * ui[1]]),
                a_j: free(j, [2.0 * ej * uj[0], 2.0 * ej * uj[1]]),
                b: barrier(g),
            });
        }

        // Walls, two rows per robot and nearby wall square, as for pairs with the wall
        // standing still: the projected point keeps `r_w + l` from the wall (a row the filter
        // can meet by steering, so a robot cutting a corner slides along the wall instead of
        // stopping against it), and the centre keeps `r_w` (braking only, the hard bound).
        let point_radius = wall_radius + l;
        for (i, q) in points.iter().enumerate() {
            let p = crate::pose::Point::new(q[0], q[1]);
            for o in walls.nearest_points(p, point_radius + cfg.safety_distance_m) {
                let e = [p.x - o.x, p.y - o.y];
                let h = e[0] * e[0] + e[1] * e[1] - point_radius * point_radius;
                rows.push(PairRow {
                    i,
                    j: wall,
                    a_i: free(i, [-2.0 * e[0], -2.0 * e[1]]),
                    a_j: [0.0, 0.0],
                    b: barrier(h),
                });
            }
        }
        for (i, points) in near_walls.iter().enumerate() {
            let c = centres[i];
            let u = heading[i];
            for o in points {
                let e = [c.x - o.x, c.y - o.y];
                let g = e[0] * e[0] + e[1] * e[1] - wall_radius * wall_radius;
                let along = e[0] * u[0] + e[1] * u[1];
                rows.push(PairRow {
                    i,
                    j: wall,
                    a_i: free(i, [-2.0 * along * u[0], -2.0 * along * u[1]]),
                    a_j: [0.0, 0.0],
                    b: barrier(g),
                });
            }
        }
        let mut velocity = desired;
        velocity.push([0.0, 0.0]);
        let solution = hildreth::solve(&mut velocity, &rows, cfg.max_sweeps, cfg.tolerance);
        report.sweeps = solution.sweeps;
        report.converged = solution.converged;
        report.max_violation_mps = solution.max_violation;
        // Certify the result: wherever a row is still violated (the solver ran out of budget
        // in a jam), stop the moving robots of that row. Standing still satisfies every row,
        // so this ends, at worst with every robot of the jam stopped, and what leaves the
        // filter always satisfies every barrier constraint.
        for (v, _) in velocity.iter_mut().zip(&stop).filter(|(_, s)| **s) {
            *v = [0.0, 0.0];
        }
        report.uncertified_stops = stop_uncertified(&rows, &mut velocity, &mut stop, cfg.tolerance);
        if report.uncertified_stops > 0 {
            report.max_violation_mps = max_violation(&rows, &velocity);
        }
        let mut touched = stop.clone();
        let mut at_wall = vec![false; poses.len() + 1];
        for (row, &lambda) in rows.iter().zip(&solution.multipliers) {
            if lambda > 0.0 {
                report.active_constraints += 1;
                if row.j == wall {
                    at_wall[row.i] = true;
                }
                touched[row.i] |= row.a_i != [0.0, 0.0];
                touched[row.j] |= row.a_j != [0.0, 0.0];
            }
        }
        for (k, (id, pose)) in poses.iter().enumerate() {
            if !touched[k] {
                continue;
            }
            let commanded = commands[k];
            let filtered = if stop[k] {
                (0.0, 0.0)
            } else {
                match unicycle_from_point_velocity(pose.theta, l, velocity[k]) {
                    (v, w) if v.is_finite() && w.is_finite() => (v, w),
                    // Overflow from absurd (finite) inputs: stopping is always safe.
                    _ => (0.0, 0.0),
                }
            };
            let filtered = if at_wall[k] {
                turning_in_place(commanded, filtered)
            } else {
                filtered
            };
            if filtered != commanded {
                commands[k] = filtered;
                report.interventions.push(Intervention {
                    robot: *id,
                    commanded,
                    filtered,
                });
            }
        }
        Ok(report)
    }
}

/// Share of its commanded forward speed at or below which a robot a wall brakes turns at its
/// commanded rate ([`turning_in_place`]).
const TURN_IN_PLACE_SHARE: f64 = 0.05;

/// A robot with an active wall row that the filter (or the solver's budget) all but stopped
/// keeps its commanded turn rate: `(v_f, ω_c)` when `|v_f| ≤ TURN_IN_PLACE_SHARE · |v_c|`,
/// else `(v_f, ω_f)`.
///
/// The least change of the point velocity removes a command aimed into a wall almost whole,
/// its turn rate with it (a turn moves the projected point only `l·ω`), and the robot
/// freezes facing the wall while its controller keeps asking for the same: in a dead end
/// nothing ever changes that (six 200-task soaks on environment 1 lost about 40 of 1127
/// tasks so, "safety filter holding robots …"; the fleet test
/// `a_formation_leaves_a_dead_end_three_deep_without_contact` is one of them). A neighbour
/// moves on, a wall does not, so only wall rows turn a robot: braked behind a neighbour it
/// keeps its heading and waits. Turning cannot close a gap: a centre moves at `v·u`
/// whatever `ω` is, so every centre row (the hard bound, on pairs and walls) holds as it
/// did for `(v_f, ω_f)`. Only a projected point may come nearer than its radius, which the
/// next tick's rows then hold where it is (`h < 0` gives `b = 0`).
fn turning_in_place(commanded: (f64, f64), filtered: (f64, f64)) -> (f64, f64) {
    if commanded.0 != 0.0 && filtered.0.abs() <= TURN_IN_PLACE_SHARE * commanded.0.abs() {
        (filtered.0, commanded.1)
    } else {
        filtered
    }
}

/// Stops (zero point velocity) the moving robots of every row violated by more than
/// `tolerance` (m/s), repeating until none is; returns how many robots it stopped.
fn stop_uncertified(
    rows: &[PairRow],
    velocity: &mut [[f64; 2]],
    stop: &mut [bool],
    tolerance: f64,
) -> usize {
    let mut stopped = 0;
    loop {
        let mut changed = false;
        for row in rows {
            let ns = row.norm_squared();
            if ns <= 0.0 || row.residual(velocity) <= tolerance * ns.sqrt() {
                continue;
            }
            for (k, a) in [(row.i, row.a_i), (row.j, row.a_j)] {
                if a != [0.0, 0.0] && !stop[k] {
                    stop[k] = true;
                    velocity[k] = [0.0, 0.0];
                    stopped += 1;
                    changed = true;
                }
            }
        }
        if !changed {
            return stopped;
        }
    }
}

/// Largest violation `(a·x − b)/‖a‖` over the rows (0 if all hold), in m/s.
fn max_violation(rows: &[PairRow], velocity: &[[f64; 2]]) -> f64 {
    rows.iter()
        .filter(|r| r.norm_squared() > 0.0)
        .map(|r| r.residual(velocity) / r.norm_squared().sqrt())
        .fold(0.0, f64::max)
}
