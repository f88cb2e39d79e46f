//! The thesis's single-robot simulations (§3.2): point regulation, and one robot over a
//! trimmed A* route on the 8 × 15 grid. Both use the thesis's set-up: ideal unicycle
//! kinematics, Euler with dt = 0.1 s, no wheel saturation.

use super::{ExperimentError, ExperimentResult, ExperimentRun, RobotResult, RunOptions, rms};
use crate::control::{Gains, Sequencer, Tolerances, Velocity, regulate, robot_frame_error};
use crate::map::{Cell, Grid};
use crate::plan::{PlanOptions, astar, waypoints_m};
use crate::pose::{Point, Pose};
use crate::recording::{Recording, RobotSample};

const DT: f64 = 0.1;

fn euler(p: Pose, u: Velocity) -> Pose {
    Pose::new(
        p.x + u.v * p.theta.cos() * DT,
        p.y + u.v * p.theta.sin() * DT,
        p.theta + u.omega * DT,
    )
}

fn sample(p: Pose, u: Velocity, e: crate::control::RobotError) -> RobotSample {
    RobotSample {
        x: p.x,
        y: p.y,
        theta: p.theta,
        v: u.v,
        omega: u.omega,
        v_safe: u.v,
        omega_safe: u.omega,
        e_x: e.x,
        e_y: e.y,
        e_theta: e.theta,
        ..RobotSample::default()
    }
}

fn robot_result(
    id: &str,
    sums: [f64; 3],
    n: usize,
    max_v: f64,
    goal_distance_m: f64,
    reached: bool,
) -> RobotResult {
    RobotResult {
        id: id.into(),
        role: "leader",
        rms_e_x_m: rms(sums[0], n),
        rms_e_y_m: rms(sums[1], n),
        rms_e_theta_rad: rms(sums[2], n),
        rms_route_deviation_m: 0.0,
        max_route_deviation_m: 0.0,
        max_wheel_rad_s: 0.0,
        max_abs_v_m_s: max_v,
        time_saturated_s: 0.0,
        goal_distance_m,
        reached_goal: reached,
    }
}

/// Point regulation: 60 s from (1, 0, 0) to (4, 2), `θ_r = atan2(2, 3)`, gains
/// 0.1 / 0.5 / 0.5. Completed when the position error is under 5 cm and the heading error
/// under 0.05 rad at 60 s.
pub fn regulation() -> Result<ExperimentRun, ExperimentError> {
    let gains = Gains::new(0.1, 0.5, 0.5).map_err(|e| ExperimentError::Unknown(e.to_string()))?;
    let reference = Pose::new(4.0, 2.0, 2.0f64.atan2(3.0));
    let mut pose = Pose::new(1.0, 0.0, 0.0);
    let mut rec = Recording::new(vec!["r1".into()]);
    let mut sums = [0.0; 3];
    let mut max_v = 0.0f64;
    let steps = 600;
    let mut e = robot_frame_error(&pose, &reference);
    for k in 0..=steps {
        e = robot_frame_error(&pose, &reference);
        let u = regulate(&e, &gains);
        rec.push(k as f64 * DT, &[sample(pose, u, e)])?;
        sums[0] += e.x * e.x;
        sums[1] += e.y * e.y;
        sums[2] += e.theta * e.theta;
        max_v = max_v.max(u.v.abs());
        if k < steps {
            pose = euler(pose, u);
        }
    }
    let dist = pose.point().distance(reference.point());
    let converged = dist < 0.05 && e.theta.abs() < 0.05;
    let mut grid = Grid::new("regulation", 6, 4).map_err(crate::map::MapError::from)?;
    grid.set_cell_size_m(1.0)
        .map_err(crate::map::MapError::from)?;
    grid.set_origin_m(Point::new(0.0, -1.0));
    Ok(ExperimentRun {
        result: ExperimentResult {
            experiment: "regulation".into(),
            description: "point regulation (1,0,0) -> (4,2), k = 0.1/0.5/0.5, 60 s".into(),
            completed: converged,
            completion_time_s: converged.then_some(steps as f64 * DT),
            thesis_time_s: None,
            min_pair_distance_m: None,
            collisions: 0,
            formation_spacing_rms_m: None,
            route_lengths_m: vec![],
            start_order: "ok".into(),
            coupling_law: None,
            drive_time_bound_s: None,
            feedforward: None,
            mode: None,
            robots: vec![robot_result("r1", sums, steps + 1, max_v, dist, converged)],
        },
        recording: rec,
        grid,
        routes: vec![vec![reference.point()]],
        reference_paths: vec![],
    })
}

/// One robot over the trimmed A* route of the thesis's 8 × 15 map (`maps/nav-8x15.*`, 66
/// obstacle nodes, 1 m nodes) from its `start` station at (1, 6, −π/2) to its `goal` station,
/// gains 1 / 0.001 / 5, tolerances 10 cm, until the last point is reached (limit from
/// `options`).
pub fn single(options: &RunOptions) -> Result<ExperimentRun, ExperimentError> {
    let mut grid =
        crate::map::movingai::parse_map(include_str!("../../../maps/nav-8x15.map"), "nav-8x15")?;
    crate::map::MapMetadata::from_toml(include_str!("../../../maps/nav-8x15.toml"))?
        .apply(&mut grid)?;
    let (start, goal) = (
        grid.station("start").unwrap_or(Cell::new(1, 1)),
        grid.station("goal").unwrap_or(Cell::new(13, 1)),
    );
    let path =
        astar(&grid, start, goal, &PlanOptions::default())?.ok_or(ExperimentError::NoRoute {
            formation: 0,
            start,
            goal,
        })?;
    let route = waypoints_m(&grid, &path.cells, 0.3);
    let gains = Gains::new(1.0, 0.001, 5.0).map_err(|e| ExperimentError::Unknown(e.to_string()))?;
    let mut seq = Sequencer::new(route.clone(), Tolerances::default())
        .map_err(|e| ExperimentError::Unknown(e.to_string()))?;
    let start_p = grid.cell_center_m(start);
    let mut pose = Pose::new(start_p.x, start_p.y, -std::f64::consts::FRAC_PI_2);
    let mut rec = Recording::new(vec!["r1".into()]);
    let mut sums = [0.0; 3];
    let (mut max_v, mut n, mut t) = (0.0f64, 0usize, 0.0);
    let mut completion = None;
    let mut dev_sq = 0.0;
    while t <= options.time_limit_s {
        let Some(e) = seq.update(&pose) else {
            completion = Some(t);
            rec.push(t, &[sample(pose, Velocity::default(), Default::default())])?;
            break;
        };
        let u = regulate(&e, &gains);
        rec.push(t, &[sample(pose, u, e)])?;
        sums[0] += e.x * e.x;
        sums[1] += e.y * e.y;
        sums[2] += e.theta * e.theta;
        dev_sq += super::distance_to_route(&route, pose.point()).powi(2);
        max_v = max_v.max(u.v.abs());
        n += 1;
        pose = euler(pose, u);
        t += DT;
    }
    let goal_p = grid.cell_center_m(goal);
    let dist = pose.point().distance(goal_p);
    let mut robot = robot_result(
        "r1",
        sums,
        n,
        max_v,
        dist,
        dist < Tolerances::default().xy_m,
    );
    robot.rms_route_deviation_m = rms(dev_sq, n);
    let length = route.windows(2).map(|w| w[0].distance(w[1])).sum();
    Ok(ExperimentRun {
        result: ExperimentResult {
            experiment: "single".into(),
            description: "one robot over the trimmed A* route, 8x15 grid, k = 1/0.001/5".into(),
            completed: completion.is_some(),
            completion_time_s: completion,
            thesis_time_s: None,
            min_pair_distance_m: None,
            collisions: 0,
            formation_spacing_rms_m: None,
            route_lengths_m: vec![length],
            start_order: "ok".into(),
            coupling_law: None,
            drive_time_bound_s: None,
            feedforward: None,
            mode: None,
            robots: vec![robot],
        },
        recording: rec,
        grid,
        routes: vec![route],
        reference_paths: vec![],
    })
}
