//! Scenario tests for the safety layer: filtered robots simulated with Euler unicycle
//! integration at the control loop's 20 ms tick.

use super::*;
use crate::pose::{Pose, wrap_angle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DT: f64 = 0.02;

fn step(pose: &Pose, (v, w): (f64, f64)) -> Pose {
    Pose::new(
        pose.x + v * pose.theta.cos() * DT,
        pose.y + v * pose.theta.sin() * DT,
        pose.theta + w * DT,
    )
}

fn min_pair_distance(poses: &[(u32, Pose)]) -> f64 {
    let mut best = f64::INFINITY;
    for a in 0..poses.len() {
        for b in a + 1..poses.len() {
            best = best.min(poses[a].1.point().distance(poses[b].1.point()));
        }
    }
    best
}

/// The thesis's regulation law (3.11)/(3.12) toward a fixed point, with the heading
/// reference pointing at the goal: v = k_x e_x, ω = (sin e_θ / e_θ) k_y e_y + k_θ e_θ,
/// clamped to a unicycle's speed limits.
fn go_to(pose: &Pose, goal: (f64, f64)) -> (f64, f64) {
    let (dx, dy) = (goal.0 - pose.x, goal.1 - pose.y);
    let (s, c) = pose.theta.sin_cos();
    let e_x = c * dx + s * dy;
    let e_y = -s * dx + c * dy;
    let e_theta = wrap_angle(dy.atan2(dx) - pose.theta);
    let sinc = if e_theta.abs() < 1e-9 {
        1.0
    } else {
        e_theta.sin() / e_theta
    };
    let v = (1.0 * e_x).clamp(-0.2, 0.2);
    let w = (sinc * 0.5 * e_y + 2.0 * e_theta).clamp(-3.0, 3.0);
    (v, w)
}

/// Outcome of [`simulate`].
struct Run {
    /// Smallest centre distance over all pairs and ticks, in metres.
    min_distance: f64,
    /// Guard trips summed over the ticks.
    trips: usize,
    /// Final poses.
    end: Vec<(u32, Pose)>,
    /// Filter interventions summed over the ticks.
    interventions: usize,
    /// Ticks where the filter's solver ran out of budget (robots stopped instead).
    unconverged_ticks: usize,
}

/// Runs `ticks` ticks with per-robot commands from `command`, filtering if `filter` is
/// given, then the guard (which stops tripped pairs), then Euler integration.
fn simulate(
    mut poses: Vec<(u32, Pose)>,
    filter: Option<&SafetyFilter>,
    ticks: usize,
    mut command: impl FnMut(usize, usize, &Pose) -> (f64, f64),
) -> Run {
    let guard = Guard::new(SafetyConfig::default().robot_diameter_m).unwrap();
    let mut run = Run {
        min_distance: min_pair_distance(&poses),
        trips: 0,
        end: Vec::new(),
        interventions: 0,
        unconverged_ticks: 0,
    };
    for t in 0..ticks {
        let mut commands: Vec<(f64, f64)> = poses
            .iter()
            .enumerate()
            .map(|(k, (_, p))| command(t, k, p))
            .collect();
        if let Some(f) = filter {
            let report = f.apply(&poses, &mut commands).unwrap();
            assert!(
                report.max_violation_mps <= f.config().tolerance,
                "{report:?}"
            );
            run.interventions += report.interventions.len();
            run.unconverged_ticks += usize::from(!report.converged);
        }
        run.trips += guard.enforce(&poses, &mut commands).unwrap().len();
        for (k, (_, p)) in poses.iter_mut().enumerate() {
            *p = step(p, commands[k]);
        }
        run.min_distance = run.min_distance.min(min_pair_distance(&poses));
    }
    run.end = poses;
    run
}

fn filter() -> SafetyFilter {
    SafetyFilter::new(SafetyConfig::default()).unwrap()
}

#[test]
fn head_on_robots_with_filter_stay_beyond_guard_distance() {
    let cfg = SafetyConfig::default();
    let start = vec![(1, Pose::new(0.0, 0.0, 0.0)), (2, Pose::new(1.0, 0.0, PI_))];
    let drive = |_: usize, _: usize, _: &Pose| (0.2, 0.0);
    let f = filter();
    let Run {
        min_distance: min_d,
        trips,
        unconverged_ticks,
        end,
        interventions,
        ..
    } = simulate(start.clone(), Some(&f), 500, drive);
    assert_eq!(trips, 0);
    assert_eq!(unconverged_ticks, 0);
    assert!(min_d >= cfg.guard_distance_m(), "min distance {min_d}");
    assert!(
        min_d >= cfg.safety_distance_m - 1e-3,
        "min distance {min_d}"
    );
    assert!(interventions > 0);
    // They did close in: they stop near the safety distance, not far away.
    let final_d = end[0].1.point().distance(end[1].1.point());
    assert!(final_d < cfg.safety_distance_m + 2.0 * cfg.projection_distance_m + 0.01);
    // Without the filter the same commands collide (the test can fail).
    let Run {
        min_distance: unfiltered_min,
        trips: unfiltered_trips,
        ..
    } = simulate(start, None, 500, drive);
    assert!(unfiltered_min < cfg.guard_distance_m() && unfiltered_trips > 0);
}

const PI_: f64 = std::f64::consts::PI;

#[test]
fn four_robots_swapping_through_the_centre_never_trip_the_guard() {
    // Compass points 0.8 m from the centre, each regulating to the opposite point: the
    // filter must steer/brake them around each other (headings differ by 90°/180°, the
    // case where projected points and centres disagree by up to 2l).
    let r = 0.8;
    let start: Vec<(u32, Pose)> = (0..4)
        .map(|k| {
            let a = k as f64 * PI_ / 2.0 + 0.01 * k as f64;
            (k as u32, Pose::new(r * a.cos(), r * a.sin(), a + PI_))
        })
        .collect();
    let goals: Vec<(f64, f64)> = start.iter().map(|(_, p)| (-p.x, -p.y)).collect();
    let f = filter();
    let Run {
        min_distance: min_d,
        trips,
        unconverged_ticks,
        interventions,
        ..
    } = simulate(start.clone(), Some(&f), 2000, |_, k, p| go_to(p, goals[k]));
    assert_eq!(trips, 0, "min distance {min_d}");
    assert_eq!(unconverged_ticks, 0);
    assert!(min_d >= SafetyConfig::default().guard_distance_m());
    assert!(interventions > 0);
    let Run {
        trips: unfiltered_trips,
        ..
    } = simulate(start, None, 2000, |_, k, p| go_to(p, goals[k]));
    assert!(unfiltered_trips > 0);
}

#[test]
fn follower_slows_when_the_leader_brakes() {
    let cfg = SafetyConfig::default();
    // Convoy along +x at the thesis's 0.25 m spacing, both at 0.15 m/s; at t = 2 s the
    // leader brakes to a stop while the follower's controller keeps asking for 0.15 m/s.
    let mut poses = vec![
        (1, Pose::new(0.25, 0.0, 0.0)),
        (2, Pose::new(0.0, 0.0, 0.0)),
    ];
    let f = filter();
    let mut follower_v = Vec::new();
    for t in 0..400 {
        let leader_v = if t < 100 { 0.15 } else { 0.0 };
        let mut commands = vec![(leader_v, 0.0), (0.15, 0.0)];
        let report = f.apply(&poses, &mut commands).unwrap();
        assert!(
            report.converged && report.uncertified_stops == 0,
            "{report:?}"
        );
        if t < 100 {
            assert!(report.interventions.is_empty(), "cruising, tick {t}");
            assert_eq!(commands, vec![(0.15, 0.0), (0.15, 0.0)]);
        }
        follower_v.push(commands[1].0);
        for (k, (_, p)) in poses.iter_mut().enumerate() {
            *p = step(p, commands[k]);
        }
        let d = poses[0].1.point().distance(poses[1].1.point());
        assert!(d >= cfg.safety_distance_m - 1e-3, "tick {t}: {d}");
    }
    // Slowing is gradual, then the follower stops behind the leader.
    let after = &follower_v[100..];
    assert!(
        after.iter().any(|v| *v > 0.01 && *v < 0.14),
        "no gradual slowing"
    );
    assert!(
        after.windows(2).all(|w| w[1] <= w[0] + 1e-9),
        "speed not decreasing"
    );
    assert!(after[after.len() - 1].abs() < 0.01);
}

#[test]
fn robots_far_apart_or_separating_are_untouched_exactly() {
    let f = filter();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    // A 10 × 10 lattice at 1 m spacing (beyond the 0.6 m sensing radius).
    let poses: Vec<(u32, Pose)> = (0..100)
        .map(|k| {
            let theta = rng.random_range(-3.0..3.0);
            (k, Pose::new((k % 10) as f64, (k / 10) as f64, theta))
        })
        .collect();
    let original: Vec<(f64, f64)> = (0..100)
        .map(|_| (rng.random_range(-0.3..0.3), rng.random_range(-2.0..2.0)))
        .collect();
    let mut commands = original.clone();
    let report = f.apply(&poses, &mut commands).unwrap();
    assert_eq!(commands, original);
    assert!(report.interventions.is_empty());
    assert_eq!(report.pairs_considered, 0);

    // Within sensing range but driving apart: constraints exist, none is active.
    let poses = vec![(1, Pose::new(0.0, 0.0, PI_)), (2, Pose::new(0.3, 0.0, 0.0))];
    let original = vec![(0.2, 0.3), (0.1, -0.4)];
    let mut commands = original.clone();
    let report = f.apply(&poses, &mut commands).unwrap();
    assert_eq!(report.pairs_considered, 1);
    assert_eq!(report.active_constraints, 0);
    assert_eq!(commands, original);
}

#[test]
fn guard_trips_below_one_and_a_quarter_diameters_and_not_above() {
    let cfg = SafetyConfig::default();
    let guard = Guard::new(cfg.robot_diameter_m).unwrap();
    assert!((guard.trip_distance_m() - 0.1875).abs() < 1e-15);
    let at = |d: f64| {
        vec![
            (7, Pose::new(1.0, 1.0, 0.0)),
            (9, Pose::new(1.0 + d, 1.0, 2.0)),
            (3, Pose::new(3.0, 3.0, 0.0)),
        ]
    };
    let trips = guard.check(&at(0.1875 - 1e-6)).unwrap();
    assert_eq!(trips.len(), 1);
    assert_eq!((trips[0].a, trips[0].b), (7, 9));
    assert!((trips[0].distance_m - (0.1875 - 1e-6)).abs() < 1e-9);
    assert!(guard.check(&at(0.1875 + 1e-6)).unwrap().is_empty());

    let mut commands = vec![(0.2, 0.1), (0.2, 0.1), (0.2, 0.1)];
    let trips = guard.enforce(&at(0.1), &mut commands).unwrap();
    assert_eq!(trips.len(), 1);
    // Held: no speed, the turn kept (turning in place keeps the distance).
    assert_eq!(commands, vec![(0.0, 0.1), (0.0, 0.1), (0.2, 0.1)]);
}

#[test]
fn a_robot_too_close_may_turn_in_place_and_then_drive_away() {
    let guard = Guard::new(0.15).unwrap();
    // Robot 1 faces robot 2, 0.18 m away (below 1.25·D = 0.1875 m).
    let poses = [
        (1, Pose::new(0.0, 0.0, 0.0)),
        (2, Pose::new(0.18, 0.0, 0.0)),
    ];
    // Turning in place keeps its centre, so the distance: allowed; driving on is not.
    let mut commands = vec![(0.0, 1.0), (0.0, 0.0)];
    guard.enforce(&poses, &mut commands).unwrap();
    assert_eq!(commands[0], (0.0, 1.0));
    let mut commands = vec![(0.1, 0.0), (0.0, 0.0)];
    guard.enforce(&poses, &mut commands).unwrap();
    assert_eq!(commands[0], (0.0, 0.0));
    // Driving on while turning: the speed goes, the turn stays.
    let mut commands = vec![(0.1, 0.8), (0.0, 0.0)];
    guard.enforce(&poses, &mut commands).unwrap();
    assert_eq!(commands[0], (0.0, 0.8));
    // Turned away, it may drive off; sideways (no distance gained) it may not.
    let turned = [(1, Pose::new(0.0, 0.0, PI_)), poses[1]];
    let mut commands = vec![(0.1, 0.0), (0.0, 0.0)];
    guard.enforce(&turned, &mut commands).unwrap();
    assert_eq!(commands[0], (0.1, 0.0));
    let sideways = [(1, Pose::new(0.0, 0.0, PI_ / 2.0)), poses[1]];
    let mut commands = vec![(0.1, 0.0), (0.0, 0.0)];
    guard.enforce(&sideways, &mut commands).unwrap();
    assert_eq!(commands[0], (0.0, 0.0));
}

#[test]
fn guard_matches_all_pairs_scan_on_a_crowd() {
    let guard = Guard::new(0.15).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let poses: Vec<(u32, Pose)> = (0..1000)
        .map(|k| {
            let p = Pose::new(rng.random_range(0.0..6.0), rng.random_range(0.0..6.0), 0.0);
            (k, p)
        })
        .collect();
    let trips = guard.check(&poses).unwrap();
    let mut expected = Vec::new();
    for a in 0..poses.len() {
        for b in a + 1..poses.len() {
            if poses[a].1.point().distance(poses[b].1.point()) < 0.1875 {
                expected.push((poses[a].0, poses[b].0));
            }
        }
    }
    assert!(!expected.is_empty());
    let got: Vec<(u32, u32)> = trips.iter().map(|t| (t.a, t.b)).collect();
    assert_eq!(got, expected);
}

#[test]
fn bad_parameters_and_inputs_give_typed_errors() {
    let bad = |edit: fn(&mut SafetyConfig)| {
        let mut c = SafetyConfig::default();
        edit(&mut c);
        SafetyFilter::new(c).unwrap_err()
    };
    assert!(matches!(
        bad(|c| c.robot_diameter_m = -0.15),
        SafetyError::InvalidParameter {
            name: "robot_diameter_m",
            ..
        }
    ));
    assert!(matches!(
        bad(|c| c.gamma = f64::NAN),
        SafetyError::InvalidParameter { name: "gamma", .. }
    ));
    assert!(matches!(
        bad(|c| c.projection_distance_m = 0.0),
        SafetyError::InvalidParameter {
            name: "projection_distance_m",
            ..
        }
    ));
    assert!(matches!(
        bad(|c| c.max_sweeps = 0),
        SafetyError::InvalidParameter {
            name: "max_sweeps",
            ..
        }
    ));
    assert!(matches!(
        bad(|c| c.safety_distance_m = 0.18),
        SafetyError::SafetyDistanceBelowGuard { .. }
    ));
    assert!(matches!(
        bad(|c| c.sensing_radius_m = 0.2),
        SafetyError::SensingRadiusTooSmall { .. }
    ));
    assert!(matches!(
        Guard::new(0.0),
        Err(SafetyError::InvalidParameter { .. })
    ));
    assert!(SafetyConfig::for_diameter(0.3).validate().is_ok());

    let f = filter();
    let poses = vec![(1, Pose::new(0.0, 0.0, 0.0)), (2, Pose::new(0.3, 0.0, 0.0))];
    let mut one = vec![(0.1, 0.0)];
    assert_eq!(
        f.apply(&poses, &mut one),
        Err(SafetyError::LengthMismatch {
            poses: 2,
            commands: 1
        })
    );
    let mut commands = vec![(0.1, 0.0), (f64::INFINITY, 0.0)];
    assert_eq!(
        f.apply(&poses, &mut commands),
        Err(SafetyError::NonFiniteCommand { robot: 2 })
    );
    let nan_pose = vec![
        (1, Pose::new(0.0, 0.0, 0.0)),
        (5, Pose::new(f64::NAN, 0.0, 0.0)),
    ];
    let mut commands = vec![(0.1, 0.0), (0.1, 0.0)];
    assert_eq!(
        f.apply(&nan_pose, &mut commands),
        Err(SafetyError::NonFinitePose { robot: 5 })
    );
    assert_eq!(commands, vec![(0.1, 0.0), (0.1, 0.0)]);
    assert_eq!(
        Guard::new(0.15).unwrap().check(&nan_pose),
        Err(SafetyError::NonFinitePose { robot: 5 })
    );
    // The error message names the problem.
    let msg = bad(|c| c.safety_distance_m = 0.18).to_string();
    assert!(msg.contains("below the guard distance"), "{msg}");
}

#[test]
fn coincident_robots_give_no_nan_and_are_stopped() {
    let f = filter();
    for theta_b in [0.0, 1.0, PI_] {
        let poses = vec![
            (1, Pose::new(0.5, 0.5, 0.0)),
            (2, Pose::new(0.5, 0.5, theta_b)),
            (3, Pose::new(0.5, 0.8, 0.0)),
        ];
        let mut commands = vec![(0.2, 0.5), (-0.1, 1.0), (0.1, 0.0)];
        let report = f.apply(&poses, &mut commands).unwrap();
        assert!(
            commands.iter().all(|(v, w)| v.is_finite() && w.is_finite()),
            "{commands:?}"
        );
        assert_eq!(report.coincident_pairs, 1);
        assert_eq!(commands[0], (0.0, 0.0));
        assert_eq!(commands[1], (0.0, 0.0));
        assert!(report.max_violation_mps.is_finite());
        let trips = Guard::new(0.15).unwrap().check(&poses).unwrap();
        assert_eq!(trips.len(), 1);
        assert_eq!(trips[0].distance_m, 0.0);
    }
}

#[test]
fn crowd_of_fifty_robots_never_trips_the_guard() {
    // 50 robots on a 0.4 m lattice, each regulating to a random goal inside the crowd.
    // Some goals lie within D_s of each other, so the crowd jams for good; in the jam the
    // solver often exhausts its budget and the filter stops the uncertified robots.
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let start: Vec<(u32, Pose)> = (0..50)
        .map(|k| {
            let (x, y) = ((k % 10) as f64 * 0.4, (k / 10) as f64 * 0.4);
            (k, Pose::new(x, y, rng.random_range(-3.0..3.0)))
        })
        .collect();
    let goals: Vec<(f64, f64)> = (0..50)
        .map(|_| (rng.random_range(0.0..3.6), rng.random_range(0.0..1.6)))
        .collect();
    let f = filter();
    let Run {
        min_distance: min_d,
        trips,
        interventions,
        ..
    } = simulate(start.clone(), Some(&f), 1500, |_, k, p| go_to(p, goals[k]));
    assert_eq!(trips, 0, "min distance {min_d}");
    assert!(interventions > 0);
    let Run {
        trips: unfiltered_trips,
        ..
    } = simulate(start, None, 1500, |_, k, p| go_to(p, goals[k]));
    assert!(unfiltered_trips > 0, "scenario has no conflicts to filter");
}

#[test]
fn thousand_robot_tick_satisfies_every_constraint() {
    // Dense random crowd all driving towards the middle: the solution must hold every
    // barrier constraint (checked independently here) and stay finite.
    let cfg = SafetyConfig::default();
    let f = filter();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let poses: Vec<(u32, Pose)> = (0..1000)
        .map(|k| {
            let (x, y) = ((k % 40) as f64 * 0.3, (k / 40) as f64 * 0.3);
            let jitter = rng.random_range(-0.03..0.03);
            (k, Pose::new(x + jitter, y, rng.random_range(-3.0..3.0)))
        })
        .collect();
    let mut commands: Vec<(f64, f64)> = poses.iter().map(|(_, p)| go_to(p, (6.0, 3.6))).collect();
    let report = f.apply(&poses, &mut commands).unwrap();
    assert!(report.converged, "{report:?}");
    assert!(report.pairs_considered > 1000);
    assert!(!report.interventions.is_empty());
    let l = cfg.projection_distance_m;
    let ds2 = cfg.safety_distance_m.powi(2);
    let mut worst = 0.0_f64;
    for a in 0..poses.len() {
        for b in a + 1..poses.len() {
            let (pa, pb) = (poses[a].1, poses[b].1);
            if pa.point().distance(pb.point()) >= cfg.sensing_radius_m {
                continue;
            }
            let qa = projection::projected_point(&pa, l);
            let qb = projection::projected_point(&pb, l);
            let va =
                projection::point_velocity_from_unicycle(pa.theta, l, commands[a].0, commands[a].1);
            let vb =
                projection::point_velocity_from_unicycle(pb.theta, l, commands[b].0, commands[b].1);
            let d = [qa.x - qb.x, qa.y - qb.y];
            let h = d[0] * d[0] + d[1] * d[1] - ds2;
            let h_dot = 2.0 * (d[0] * (va[0] - vb[0]) + d[1] * (va[1] - vb[1]));
            worst = worst.max(-cfg.gamma * h.max(0.0) - h_dot);
            let e = [pa.x - pb.x, pa.y - pb.y];
            let g = e[0] * e[0] + e[1] * e[1] - ds2;
            let (ua, ub) = (pa.theta.sin_cos(), pb.theta.sin_cos());
            let ca = [commands[a].0 * ua.1, commands[a].0 * ua.0];
            let cb = [commands[b].0 * ub.1, commands[b].0 * ub.0];
            let g_dot = 2.0 * (e[0] * (ca[0] - cb[0]) + e[1] * (ca[1] - cb[1]));
            worst = worst.max(-cfg.gamma * g.max(0.0) - g_dot);
        }
    }
    assert!(worst < 1e-6, "worst violation {worst}");
}

#[test]
fn cubic_barrier_also_keeps_head_on_robots_apart() {
    let cfg = SafetyConfig {
        barrier_rate: BarrierRate::Cubic,
        gamma: 1e4,
        ..SafetyConfig::default()
    };
    let f = SafetyFilter::new(cfg).unwrap();
    let start = vec![(1, Pose::new(0.0, 0.0, 0.0)), (2, Pose::new(1.0, 0.0, PI_))];
    let Run {
        min_distance: min_d,
        trips,
        unconverged_ticks,
        ..
    } = simulate(start, Some(&f), 500, |_, _, _| (0.2, 0.0));
    assert_eq!(trips, 0);
    assert_eq!(unconverged_ticks, 0);
    assert!(min_d >= cfg.guard_distance_m(), "{min_d}");
}

#[test]
fn a_stopped_robot_is_never_set_in_motion() {
    // Robot 2 drives at stopped robot 1; only robot 2's command may change.
    let f = filter();
    let poses = vec![
        (1, Pose::new(0.21, 0.0, 0.0)),
        (2, Pose::new(0.0, 0.0, 0.0)),
    ];
    let mut commands = vec![(0.0, 0.0), (0.2, 0.0)];
    let report = f.apply(&poses, &mut commands).unwrap();
    assert_eq!(commands[0], (0.0, 0.0));
    assert!(commands[1].0 < 0.2);
    assert_eq!(report.intervened_ids(), vec![2]);
    assert!((report.interventions[0].delta_v() - (commands[1].0 - 0.2)).abs() < 1e-15);
}

#[test]
fn robots_reversing_back_to_back_stay_beyond_guard_distance() {
    // Facing away from each other and reversing together: the projected points are 2l
    // farther apart than the centres, so a barrier on the points alone would let the
    // centres reach D_s − 2l = 0.135 m, below the guard; the centre barrier stops them.
    let cfg = SafetyConfig::default();
    let start = vec![(1, Pose::new(0.0, 0.0, PI_)), (2, Pose::new(0.6, 0.0, 0.0))];
    let f = filter();
    let Run {
        min_distance: min_d,
        trips,
        unconverged_ticks,
        end,
        ..
    } = simulate(start, Some(&f), 500, |_, _, _| (-0.2, 0.0));
    assert_eq!(trips, 0);
    assert_eq!(unconverged_ticks, 0);
    assert!(
        min_d >= cfg.safety_distance_m - 1e-3,
        "min distance {min_d}"
    );
    let final_d = end[0].1.point().distance(end[1].1.point());
    assert!(
        final_d < cfg.safety_distance_m + 0.01,
        "did not close in: {final_d}"
    );
}

#[test]
fn crossing_robots_steer_past_each_other_and_reach_their_goals() {
    // Perpendicular crossing, slightly offset: the filter should let both through.
    let start = vec![
        (1, Pose::new(-1.0, 0.0, 0.0)),
        (2, Pose::new(0.05, -1.0, PI_ / 2.0)),
    ];
    let goals = [(1.0, 0.0), (0.05, 1.0)];
    let f = filter();
    let Run {
        min_distance: min_d,
        trips,
        unconverged_ticks,
        end,
        interventions,
        ..
    } = simulate(start, Some(&f), 3000, |_, k, p| go_to(p, goals[k]));
    assert_eq!(trips, 0, "{min_d}");
    assert_eq!(unconverged_ticks, 0);
    assert!(interventions > 0);
    for (k, (_, p)) in end.iter().enumerate() {
        let miss = (p.x - goals[k].0).hypot(p.y - goals[k].1);
        assert!(miss < 0.02, "robot {k} ended {miss} m from its goal");
    }
}

#[test]
fn exhausted_solver_budget_still_returns_certified_commands() {
    // A ring of 8 robots (0.23 m apart) closing on its centre with a budget of one sweep:
    // the solver cannot converge, and the robots it could not certify are stopped instead.
    let cfg = SafetyConfig {
        max_sweeps: 1,
        ..SafetyConfig::default()
    };
    let f = SafetyFilter::new(cfg).unwrap();
    let poses: Vec<(u32, Pose)> = (0..8)
        .map(|k| {
            let a = k as f64 * PI_ / 4.0;
            (k, Pose::new(0.3 * a.cos(), 0.3 * a.sin(), a + PI_))
        })
        .collect();
    let mut commands = vec![(0.2, 0.1); 8];
    let report = f.apply(&poses, &mut commands).unwrap();
    assert!(!report.converged);
    assert!(report.uncertified_stops > 0);
    assert!(report.max_violation_mps <= cfg.tolerance, "{report:?}");
    let stopped = commands.iter().filter(|c| **c == (0.0, 0.0)).count();
    assert!(stopped >= report.uncertified_stops);
    // With the default budget the same tick converges and nobody needs stopping.
    let mut commands = vec![(0.2, 0.1); 8];
    let report = filter().apply(&poses, &mut commands).unwrap();
    assert!(report.converged, "{report:?}");
    assert_eq!(report.uncertified_stops, 0);
}

#[test]
fn extreme_but_finite_inputs_give_finite_commands() {
    let f = filter();
    let poses = vec![
        (1, Pose::new(0.0, 0.0, 0.0)),
        (2, Pose::new(0.25, 0.0, PI_)),
        (3, Pose::new(1e300, -1e300, 1.0)),
        (4, Pose::new(1e300, -1e300, 1.0)),
    ];
    let mut commands = vec![(1e300, -1e300), (1e300, 1e300), (1.0, 0.0), (1.0, 0.0)];
    let report = f.apply(&poses, &mut commands).unwrap();
    assert!(
        commands.iter().all(|(v, w)| v.is_finite() && w.is_finite()),
        "{commands:?}"
    );
    // The head-on pair closing at absurd speed must not keep closing.
    assert!(commands[0].0 <= 0.0 || commands[1].0 <= 0.0, "{commands:?}");
    assert!(report.max_violation_mps.is_finite());
    // The two coincident far-away robots are stopped; the guard sees them.
    assert_eq!(commands[2], (0.0, 0.0));
    let trips = Guard::new(0.15).unwrap().check(&poses).unwrap();
    assert_eq!(
        trips.iter().map(|t| (t.a, t.b)).collect::<Vec<_>>(),
        vec![(3, 4)]
    );
}

/// Environment 1's dead end (column 10, rows 3 to 5), as a 200-task soak left it: robot 1
/// faces the corner of blocked cell (9,4) and its controller asks for forward speed and a
/// turn toward the corridor; robot 3 backs toward the column's east side. The filter brakes
/// both almost to a stop and leaves them their turn rates, which move no centre.
#[test]
fn robots_a_wall_brakes_keep_their_commanded_turn_rate() {
    let map = crate::fleet::maps::embedded_map("env1.map").expect("env1");
    let walls = Walls::of(&map);
    let filter = SafetyFilter::new(SafetyConfig::default()).expect("filter");
    let poses = vec![
        (1, Pose::new(3.644, 0.796, (-126f64).to_radians())),
        (3, Pose::new(3.799, 0.620, (-176f64).to_radians())),
        (4, Pose::new(3.614, 0.319, 17f64.to_radians())),
    ];
    let commanded = [(0.174, -0.606), (-0.175, -0.575), (0.006, 0.76)];
    let mut commands = commanded.to_vec();
    let report = filter
        .apply_with_walls(&poses, &mut commands, &walls)
        .expect("filter");
    for k in 0..2 {
        let (v, w) = commands[k];
        assert!(v.abs() <= 0.05 * commanded[k].0.abs(), "{k}: {commands:?}");
        assert_eq!(w, commanded[k].1, "{k}: {commands:?}");
    }
    assert_eq!(report.interventions.len(), 3, "{report:?}");
    // Robot 4 is braked by robot 3, not by a wall: the least change, its turn rate too.
    assert!((commands[2].1 - 0.76).abs() > 1e-3, "{commands:?}");
    // Turning moves no centre: one step of the filtered commands keeps every body off the
    // walls and the pairs no closer than before.
    let next: Vec<(u32, Pose)> = poses
        .iter()
        .zip(&commands)
        .map(|((id, p), c)| (*id, step(p, *c)))
        .collect();
    assert!(min_pair_distance(&next) >= min_pair_distance(&poses) - 1e-4);
    let radius = SafetyConfig::default().robot_diameter_m / 2.0;
    for (id, p) in &next {
        let near = walls.nearest_points(p.point(), radius);
        assert!(near.is_empty(), "robot {id} touches a wall at {near:?}");
    }
}

/// The same robots far from any wall (open floor): a neighbour brakes them, and the filter
/// changes their turn rates as the least change asks (they wait for it to move on).
#[test]
fn robots_a_neighbour_brakes_get_the_least_change_turn_rate() {
    let filter = SafetyFilter::new(SafetyConfig::default()).expect("filter");
    let poses = vec![
        (1, Pose::new(0.0, 0.0, 0.0)),
        (2, Pose::new(0.215, 0.0, std::f64::consts::PI)),
    ];
    let commanded = [(0.2, 0.5), (0.2, -0.5)];
    let mut commands = commanded.to_vec();
    filter.apply(&poses, &mut commands).expect("filter");
    for k in 0..2 {
        assert!(commands[k].0.abs() <= 0.05 * 0.2, "{commands:?}");
        assert_ne!(commands[k].1, commanded[k].1, "{commands:?}");
    }
}
