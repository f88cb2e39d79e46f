//! The thesis's experiments reproduced in simulation (`convoy experiment`).
//!
//! Each run loads its environment (`maps/env1.*`, `maps/env2.*`, embedded in the binary),
//! plans the route(s) with reservations (Algorithm 2) and A*, trims the corners
//! (Algorithm 3), checks the start order, then closes the loop at the camera rate: the
//! simulated world's poses go to each [`Formation`], the saturated wheel speeds back to the
//! world (10 ms physics, 50 ms wheel lag). Signals go into a [`Recording`]; the result
//! carries the figures the thesis reports.

pub mod single;
pub mod thesis;

use crate::control::formation::{CouplingLaw, FollowerFeedforward, FollowerReference};
use crate::control::trajectory::{
    ControlMode, TrajectoryError, TrajectoryFormation, TrajectoryParams,
};
use crate::control::{
    Formation, FormationError, MemberCommand, StartOrderError, check_start_order, order_along_route,
};
use crate::map::{Grid, MapError, MapMetadata};
use crate::plan::{DEFAULT_TRIM_M, PlanError, PlanOptions, Reservations, waypoints_m};
use crate::pose::{Point, Pose};
use crate::recording::{Recording, RecordingError, RobotSample};
use crate::sim::world::{World, WorldConfig, WorldError};
use serde::Serialize;
pub use thesis::{Environment, FormationSetup, ThesisExperiment};

/// Errors setting up or running an experiment.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Not 1..=6, `regulation` or `single`.
    #[error("unknown experiment {0:?} (expected 1..6, all, regulation or single)")]
    Unknown(String),
    /// The embedded map did not load.
    #[error(transparent)]
    Map(#[from] MapError),
    /// Planning failed.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// No route between a formation's start and goal.
    #[error("no route for formation {formation} from {start:?} to {goal:?}")]
    NoRoute {
        /// Formation index.
        formation: usize,
        /// Start cell.
        start: crate::map::Cell,
        /// Goal cell.
        goal: crate::map::Cell,
    },
    /// The start-order check refused the start.
    #[error("formation {formation}: {reason}")]
    StartOrder {
        /// Formation index.
        formation: usize,
        /// What is wrong.
        reason: StartOrderError,
    },
    /// The trajectory could not be built.
    #[error("formation {formation}: {reason}")]
    Trajectory {
        /// Formation index.
        formation: usize,
        /// What is wrong.
        reason: TrajectoryError,
    },
    /// The formation spec is invalid.
    #[error("formation {formation}: {reason}")]
    Formation {
        /// Formation index.
        formation: usize,
        /// What is wrong.
        reason: FormationError,
    },
    /// The simulator refused an input.
    #[error(transparent)]
    World(#[from] WorldError),
    /// Recording failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
}

/// What to do when a formation's robots do not stand in offset order along the route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StartOrderPolicy {
    /// Refuse to start with a clear message (default).
    #[default]
    Refuse,
    /// Reassign the members' roles to the robots by their position along the route.
    Reorder,
    /// Start anyway (to reproduce the thesis's failed start).
    Ignore,
}

/// Run settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Control period (camera frame period), seconds.
    pub control_period_s: f64,
    /// Give up after this long, seconds.
    pub time_limit_s: f64,
    /// The simulator's settings.
    pub world: WorldConfig,
    /// The start-order policy.
    pub start_order: StartOrderPolicy,
    /// Corner trimming distance `des`, metres.
    pub trim_m: f64,
    /// The coupling law every formation uses (default [`CouplingLaw::default`]).
    pub law: CouplingLaw,
    /// The followers' feedforward (default [`FollowerFeedforward::ParentVelocity`]: the
    /// followers arrive; [`FollowerFeedforward::None`] reruns the law as written).
    pub feedforward: FollowerFeedforward,
    /// What followers steer to in regulation mode (default [`FollowerReference::Parent`]).
    pub follower_reference: FollowerReference,
    /// Point regulation (the thesis) or trajectory tracking.
    pub mode: ControlMode,
    /// Trajectory mode's settings.
    pub trajectory: TrajectoryParams,
}

impl Default for RunOptions {
    /// 30 Hz control (the C920's frame rate), 600 s limit, default world, refuse bad starts,
    /// `des` = [`DEFAULT_TRIM_M`], the default coupling law.
    fn default() -> Self {
        Self {
            control_period_s: 1.0 / 30.0,
            time_limit_s: 600.0,
            world: WorldConfig::default(),
            start_order: StartOrderPolicy::Refuse,
            trim_m: DEFAULT_TRIM_M,
            law: CouplingLaw::default(),
            feedforward: FollowerFeedforward::ParentVelocity,
            follower_reference: FollowerReference::Parent,
            mode: ControlMode::Regulation,
            trajectory: TrajectoryParams::default(),
        }
    }
}

/// One robot's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotResult {
    /// Robot label (`r1`, `r2_R1`, …).
    pub id: String,
    /// `leader` or `follower`.
    pub role: &'static str,
    /// RMS of e_x over the run, metres (followers: spacing error to the robot ahead).
    pub rms_e_x_m: f64,
    /// RMS of e_y, metres.
    pub rms_e_y_m: f64,
    /// RMS of e_θ, radians.
    pub rms_e_theta_rad: f64,
    /// RMS distance to the (trimmed) route polyline, metres: how well it tracks the route.
    pub rms_route_deviation_m: f64,
    /// Largest distance to the (trimmed) route polyline, metres.
    pub max_route_deviation_m: f64,
    /// Largest commanded wheel speed, rad/s.
    pub max_wheel_rad_s: f64,
    /// Largest |v|, m/s.
    pub max_abs_v_m_s: f64,
    /// Time its wheel command was saturated (some wheel at the limit `a`), seconds.
    pub time_saturated_s: f64,
    /// Distance from its goal slot at the end, metres (leader: the goal; follower: the goal
    /// moved back along the last route segment by its offset from the leader).
    pub goal_distance_m: f64,
    /// Whether it ended within `(depth + 1) · tolerance_xy` of its slot, depth = links from
    /// the leader: the leader parks within `tolerance_xy` of the goal and each follower
    /// within `tolerance_xy` of its spacing to the robot ahead, so the bounds add up.
    pub reached_goal: bool,
}

/// The result of one experiment (the `--json` object).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExperimentResult {
    /// `1`..`6`, `4-original`, `regulation` or `single`.
    pub experiment: String,
    /// Human description.
    pub description: String,
    /// Every formation completed within the time limit.
    pub completed: bool,
    /// Time until the last formation completed, seconds (`null` if not completed).
    pub completion_time_s: Option<f64>,
    /// The thesis's time, seconds (`null` where it gives none).
    pub thesis_time_s: Option<f64>,
    /// Smallest centre-to-centre distance between any two robots, metres.
    pub min_pair_distance_m: Option<f64>,
    /// Number of contacts (centres closer than one robot diameter) that began.
    pub collisions: u64,
    /// RMS over followers and time of (distance to the robot ahead − its offset), metres.
    pub formation_spacing_rms_m: Option<f64>,
    /// Route lengths (trimmed waypoints), metres.
    pub route_lengths_m: Vec<f64>,
    /// The drive-time bound: the longest route at the top speed the wheel limit allows
    /// (`a · R`), seconds.
    pub drive_time_bound_s: Option<f64>,
    /// The followers' feedforward in regulation mode (`none` or `parent_velocity`); `null`
    /// for the single-robot runs and in trajectory mode.
    pub feedforward: Option<FollowerFeedforward>,
    /// `regulation` or `trajectory`; `null` for the single-robot runs.
    pub mode: Option<ControlMode>,
    /// Start-order check outcome: `ok`, `reordered: ...`, `ignored: ...`.
    pub start_order: String,
    /// The formations' coupling law (`relative_position` or `error_difference`); `null`
    /// for the single-robot runs.
    pub coupling_law: Option<CouplingLaw>,
    /// Per robot.
    pub robots: Vec<RobotResult>,
}

/// A finished run: the result, the signals, and what is needed to plot them.
#[derive(Debug, Clone)]
pub struct ExperimentRun {
    /// The figures.
    pub result: ExperimentResult,
    /// The signals.
    pub recording: Recording,
    /// The map.
    pub grid: Grid,
    /// The routes' waypoints.
    pub routes: Vec<Vec<Point>>,
    /// Trajectory mode: each formation's smoothed path (the reference trajectory).
    pub reference_paths: Vec<Vec<Point>>,
}

/// A formation under either control mode.
enum Driver {
    Regulation(Box<Formation>),
    Trajectory(Box<TrajectoryFormation>),
}

impl Driver {
    fn graph(&self) -> &Formation {
        match self {
            Self::Regulation(f) => f,
            Self::Trajectory(t) => t.graph(),
        }
    }

    fn is_complete(&self) -> bool {
        match self {
            Self::Regulation(f) => f.is_complete(),
            Self::Trajectory(t) => t.is_complete(),
        }
    }

    fn step_into(
        &mut self,
        poses: &[Pose],
        dt: f64,
        out: &mut [MemberCommand],
    ) -> Result<(), FormationError> {
        match self {
            Self::Regulation(f) => f.step_into(poses, out),
            Self::Trajectory(t) => t.step_into(poses, dt, out),
        }
    }
}

/// The embedded environment map with its sidecar applied.
pub fn environment_grid(env: Environment) -> Result<Grid, ExperimentError> {
    let (name, map, meta) = match env {
        Environment::One => (
            "env1",
            include_str!("../../../maps/env1.map"),
            include_str!("../../../maps/env1.toml"),
        ),
        Environment::Two => (
            "env2",
            include_str!("../../../maps/env2.map"),
            include_str!("../../../maps/env2.toml"),
        ),
    };
    let mut grid = crate::map::movingai::parse_map(map, name)?;
    MapMetadata::from_toml(meta)?.apply(&mut grid)?;
    Ok(grid)
}

fn rms(sum_sq: f64, n: usize) -> f64 {
    if n == 0 {
        0.0
    } else {
        (sum_sq / n as f64).sqrt()
    }
}

/// Number of links from the leader to member `k` along the parents.
fn depth_in_tree(parents: &[Option<usize>], k: usize) -> usize {
    let mut depth = 0;
    let mut j = k;
    while let Some(Some(p)) = parents.get(j) {
        depth += 1;
        j = *p;
        if depth > parents.len() {
            break;
        }
    }
    depth
}

/// Distance from `p` to the polyline `route`.
fn distance_to_route(route: &[Point], p: Point) -> f64 {
    if route.len() == 1 {
        return p.distance(route[0]);
    }
    route
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (dx, dy) = (b.x - a.x, b.y - a.y);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 {
                (((p.x - a.x) * dx + (p.y - a.y) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            p.distance(Point::new(a.x + t * dx, a.y + t * dy))
        })
        .fold(f64::INFINITY, f64::min)
}

/// The longest route at the top speed the slowest member's wheel limit allows
/// (`a · R`), seconds.
fn drive_time_bound<'a>(
    route_lengths: &[f64],
    formations: impl Iterator<Item = &'a Formation>,
) -> Option<f64> {
    let top = formations
        .flat_map(|f| f.members())
        .map(|m| m.wheel.max_wheel_rad_s * m.wheel.radius_m)
        .fold(f64::INFINITY, f64::min);
    let longest = route_lengths.iter().copied().fold(0.0, f64::max);
    (top.is_finite() && top > 0.0).then(|| longest / top)
}

/// Runs a thesis experiment. `name` labels the result (`"4"`, `"4-original"`).
pub fn run(
    experiment: &ThesisExperiment,
    name: &str,
    options: &RunOptions,
) -> Result<ExperimentRun, ExperimentError> {
    let grid = environment_grid(experiment.environment)?;
    let mut reservations = Reservations::new(&grid);
    let mut routes = Vec::new();
    for (k, f) in experiment.formations.iter().enumerate() {
        let route = reservations
            .reserve(&grid, f.start, f.goal, &PlanOptions::default())?
            .ok_or(ExperimentError::NoRoute {
                formation: k,
                start: f.start,
                goal: f.goal,
            })?;
        routes.push(waypoints_m(&grid, &route.cells, options.trim_m));
    }
    // Start-order check: members must stand along the route in offset order.
    let mut setups: Vec<FormationSetup> = experiment.formations.clone();
    let mut order_notes = Vec::new();
    for (k, (setup, route)) in setups.iter_mut().zip(&routes).enumerate() {
        let positions: Vec<Point> = setup.start_poses.iter().map(Pose::point).collect();
        let offsets: Vec<f64> = setup.spec.members.iter().map(|m| m.offset_m).collect();
        if let Err(source) = check_start_order(route, &positions, &offsets) {
            match options.start_order {
                StartOrderPolicy::Refuse => {
                    return Err(ExperimentError::StartOrder {
                        formation: k,
                        reason: source,
                    });
                }
                StartOrderPolicy::Ignore => order_notes.push(format!("ignored: {source}")),
                StartOrderPolicy::Reorder => {
                    // Member slots sorted front to back by offset get the robots sorted
                    // front to back by position; the robots keep their labels.
                    let robots = order_along_route(route, &positions);
                    let mut slots: Vec<usize> = (0..offsets.len()).collect();
                    slots.sort_by(|&a, &b| offsets[b].total_cmp(&offsets[a]).then(a.cmp(&b)));
                    let (poses, labels) = (setup.start_poses.clone(), setup.labels.clone());
                    for (slot, robot) in slots.iter().zip(&robots) {
                        setup.start_poses[*slot] = poses[*robot];
                        setup.labels[*slot] = labels[*robot].clone();
                    }
                    order_notes.push(format!(
                        "reordered: members front to back are {}",
                        slots
                            .iter()
                            .map(|s| setup.labels[*s].as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ));
                }
            }
        }
    }
    let mut world = World::new(options.world)?;
    let mut formations = Vec::new();
    let mut labels = Vec::new();
    let mut id = 0u32;
    for (k, (setup, route)) in setups.iter().zip(&routes).enumerate() {
        for (member, pose) in setup.spec.members.iter().zip(&setup.start_poses) {
            world.add_robot(id, *pose, member.wheel)?;
            id += 1;
        }
        labels.extend(setup.labels.iter().cloned());
        formations.push(match options.mode {
            ControlMode::Regulation => Driver::Regulation(Box::new(
                Formation::new(setup.spec.clone(), route.clone())
                    .map_err(|reason| ExperimentError::Formation {
                        formation: k,
                        reason,
                    })?
                    .with_law(options.law)
                    .with_feedforward(options.feedforward)
                    .with_follower_reference(options.follower_reference),
            )),
            ControlMode::Trajectory => Driver::Trajectory(Box::new(
                TrajectoryFormation::new(setup.spec.clone(), route.clone(), options.trajectory)
                    .map_err(|reason| ExperimentError::Trajectory {
                        formation: k,
                        reason,
                    })?,
            )),
        });
    }
    let total = id as usize;
    let mut recording = Recording::new(labels.clone());
    let mut commands = vec![MemberCommand::default(); total];
    let mut row = vec![RobotSample::default(); total];
    let mut sums = vec![[0.0f64; 4]; total];
    let mut max_wheel = vec![0.0f64; total];
    let mut max_v = vec![0.0f64; total];
    let mut saturated_s = vec![0.0f64; total];
    let mut max_dev = vec![0.0f64; total];
    let mut spacing_sq = 0.0;
    let mut spacing_n = 0usize;
    let mut samples = 0usize;
    let mut completion = None;
    let mut t = 0.0;
    let route_of: Vec<usize> = setups
        .iter()
        .enumerate()
        .flat_map(|(k, s)| std::iter::repeat_n(k, s.spec.members.len()))
        .collect();
    while t <= options.time_limit_s {
        let poses: Vec<Pose> = world.observe().into_iter().map(|(_, p)| p).collect();
        let mut base = 0;
        for (index, driver) in formations.iter_mut().enumerate() {
            let n = driver.graph().len();
            driver
                .step_into(
                    &poses[base..base + n],
                    options.control_period_s,
                    &mut commands[base..base + n],
                )
                .map_err(|reason| ExperimentError::Formation {
                    formation: index,
                    reason,
                })?;
            let f = driver.graph();
            for (k, f_parent) in f.parents().iter().enumerate() {
                if let Some(p) = f_parent {
                    let gap = poses[base + k].point().distance(poses[base + p].point());
                    let want = f.offset_between(*p, k).abs();
                    spacing_sq += (gap - want).powi(2);
                    spacing_n += 1;
                }
            }
            base += n;
        }
        for i in 0..total {
            let c = &commands[i];
            let p = poses[i];
            world.set_wheel_command(i as u32, c.wheels)?;
            row[i] = RobotSample {
                x: p.x,
                y: p.y,
                theta: p.theta,
                v: c.v,
                omega: c.omega,
                // No safety stage runs in the experiments: the command is the controller's.
                v_safe: c.v,
                omega_safe: c.omega,
                e_x: c.error.x,
                e_y: c.error.y,
                e_theta: c.error.theta,
                wheel_left: c.wheels.left,
                wheel_right: c.wheels.right,
            };
            let dev = distance_to_route(&routes[route_of[i]], p.point());
            let s = &mut sums[i];
            s[0] += c.error.x.powi(2);
            s[1] += c.error.y.powi(2);
            s[2] += c.error.theta.powi(2);
            s[3] += dev * dev;
            max_dev[i] = max_dev[i].max(dev);
            max_wheel[i] = max_wheel[i]
                .max(c.wheels.left.abs())
                .max(c.wheels.right.abs());
            max_v[i] = max_v[i].max(c.v.abs());
            if c.saturated {
                saturated_s[i] += options.control_period_s;
            }
        }
        samples += 1;
        recording.push(t, &row)?;
        if formations.iter().all(Driver::is_complete) {
            completion = Some(t);
            break;
        }
        world.step(options.control_period_s)?;
        t += options.control_period_s;
    }
    // Goal slots and per-robot figures.
    let finals: Vec<Pose> = world.poses().into_iter().map(|(_, p)| p).collect();
    let mut robots = Vec::with_capacity(total);
    let mut base = 0;
    for (driver, route) in formations.iter().zip(&routes) {
        let f = driver.graph();
        let goal = route.last().copied().unwrap_or_default();
        let before = if route.len() >= 2 {
            route[route.len() - 2]
        } else {
            goal
        };
        let len = before.distance(goal);
        let u = if len > 0.0 {
            Point::new((goal.x - before.x) / len, (goal.y - before.y) / len)
        } else {
            Point::default()
        };
        let tol = f.tolerances().xy_m;
        for k in 0..f.len() {
            let i = base + k;
            let back = f.offset_between(0, k);
            let slot = Point::new(goal.x - back * u.x, goal.y - back * u.y);
            let dist = finals[i].point().distance(slot);
            let leader = k == 0;
            robots.push(RobotResult {
                id: labels[i].clone(),
                role: if leader { "leader" } else { "follower" },
                rms_e_x_m: rms(sums[i][0], samples),
                rms_e_y_m: rms(sums[i][1], samples),
                rms_e_theta_rad: rms(sums[i][2], samples),
                rms_route_deviation_m: rms(sums[i][3], samples),
                max_route_deviation_m: max_dev[i],
                max_wheel_rad_s: max_wheel[i],
                max_abs_v_m_s: max_v[i],
                time_saturated_s: saturated_s[i],
                goal_distance_m: dist,
                reached_goal: dist < (depth_in_tree(f.parents(), k) + 1) as f64 * tol,
            });
        }
        base += f.len();
    }
    let min_d = world.min_distance_m();
    let route_lengths: Vec<f64> = routes
        .iter()
        .map(|r| r.windows(2).map(|w| w[0].distance(w[1])).sum())
        .collect();
    let result = ExperimentResult {
        experiment: name.to_string(),
        description: experiment.description.to_string(),
        completed: completion.is_some(),
        completion_time_s: completion,
        thesis_time_s: Some(experiment.thesis_time_s),
        min_pair_distance_m: min_d.is_finite().then_some(min_d),
        collisions: world.contact_events(),
        formation_spacing_rms_m: (spacing_n > 0).then(|| rms(spacing_sq, spacing_n)),
        route_lengths_m: route_lengths.clone(),
        drive_time_bound_s: drive_time_bound(&route_lengths, formations.iter().map(Driver::graph)),
        feedforward: (options.mode == ControlMode::Regulation).then_some(options.feedforward),
        mode: Some(options.mode),
        start_order: if order_notes.is_empty() {
            "ok".into()
        } else {
            order_notes.join("; ")
        },
        coupling_law: Some(options.law),
        robots,
    };
    let reference_paths = formations
        .iter()
        .filter_map(|d| match d {
            Driver::Trajectory(t) => Some(t.path().samples().iter().map(|p| p.point).collect()),
            Driver::Regulation(_) => None,
        })
        .collect();
    Ok(ExperimentRun {
        result,
        recording,
        grid,
        routes,
        reference_paths,
    })
}

/// Runs experiment `which`: `1`..`6`, `4-original` (experiment 4 with the thesis's original
/// start order: refused by the default start-order policy; run it with
/// [`StartOrderPolicy::Ignore`] to see the collision, [`StartOrderPolicy::Reorder`] to fix
/// it), `regulation` or `single`.
pub fn run_named(which: &str, options: &RunOptions) -> Result<ExperimentRun, ExperimentError> {
    match which {
        "regulation" => single::regulation(),
        "single" => single::single(options),
        "4-original" => {
            let e = thesis::experiment4_original_order()
                .ok_or_else(|| ExperimentError::Unknown(which.into()))?;
            run(&e, which, options)
        }
        n => {
            let e = n
                .parse::<u8>()
                .ok()
                .and_then(thesis::experiment)
                .ok_or_else(|| ExperimentError::Unknown(which.into()))?;
            run(&e, n, options)
        }
    }
}

#[cfg(test)]
mod tests;
