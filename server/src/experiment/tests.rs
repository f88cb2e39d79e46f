//! Outcome tests of the simulated experiments: completion, no collision, the CB-vs-CU
//! comparison as measured, the start-order check, regulation and the single-robot route.

use super::*;
use crate::control::formation::{CouplingLaw, FollowerFeedforward};
use crate::control::trajectory::ControlMode;

/// The law as written (no feedforward): what the tests below were written for.
fn written() -> RunOptions {
    RunOptions {
        feedforward: FollowerFeedforward::None,
        ..RunOptions::default()
    }
}

fn result(which: &str) -> ExperimentResult {
    match run_named(which, &written()) {
        Ok(r) => r.result,
        Err(e) => panic!("experiment {which}: {e}"),
    }
}

fn result_with(which: &str, law: CouplingLaw) -> ExperimentResult {
    let opts = RunOptions { law, ..written() };
    match run_named(which, &opts) {
        Ok(r) => r.result,
        Err(e) => panic!("experiment {which} ({law:?}): {e}"),
    }
}

fn leader(r: &ExperimentResult) -> &RobotResult {
    &r.robots[0]
}

#[test]
fn unidirectional_experiments_complete_without_collision() {
    for n in ["1", "3", "5"] {
        let r = result(n);
        assert!(r.completed, "{n}: {r:?}");
        assert_eq!(r.collisions, 0, "{n}");
        assert!(r.min_pair_distance_m.unwrap() > 0.15, "{n}: {r:?}");
        assert!(
            r.robots
                .iter()
                .filter(|x| x.role == "leader")
                .all(|x| x.reached_goal),
            "{n}: {r:?}"
        );
    }
}

#[test]
fn bidirectional_experiments_complete_without_collision() {
    for n in ["2", "4", "6"] {
        let r = result(n);
        assert!(r.completed, "{n}: {r:?}");
        assert_eq!(r.collisions, 0, "{n}");
        assert!(r.min_pair_distance_m.unwrap() > 0.15, "{n}: {r:?}");
    }
}

/// The thesis: CB tracks the route better than CU. Measured here on the leader's RMS
/// lateral and heading errors and its RMS distance to the route, experiments 1 vs 2,
/// 3 vs 4, 5 vs 6; under the relative law CB also holds the spacing tighter (under the
/// literal default it does not: see the next test and `docs/arch/control.md`).
#[test]
fn bidirectional_links_track_the_route_better_than_unidirectional_ones() {
    let result = |n| result_with(n, CouplingLaw::RelativePosition);
    for (cu, cb) in [("1", "2"), ("3", "4"), ("5", "6")] {
        let (u, b) = (result(cu), result(cb));
        let (lu, lb) = (leader(&u), leader(&b));
        assert!(lb.rms_e_y_m < lu.rms_e_y_m, "{cu} vs {cb}: {lu:?} {lb:?}");
        assert!(lb.rms_e_theta_rad < lu.rms_e_theta_rad, "{cu} vs {cb}");
        assert!(
            lb.rms_route_deviation_m < lu.rms_route_deviation_m,
            "{cu} vs {cb}"
        );
        assert!(
            b.formation_spacing_rms_m.unwrap() < u.formation_spacing_rms_m.unwrap(),
            "{cu} vs {cb}"
        );
    }
}

/// The default (literal (4.1)) law as written (no feedforward), thesis gains untouched: every CB leader tracks the
/// route better than its CU counterpart (RMS e_y, e_θ, distance to the route), and every
/// CB run finishes nearer the thesis's time than under the relative law.
#[test]
fn literal_law_tracks_better_with_cb_and_finishes_near_the_thesis_times() {
    assert_eq!(RunOptions::default().law, CouplingLaw::ErrorDifference);
    for (cu, cb) in [("1", "2"), ("3", "4"), ("5", "6")] {
        let (u, b) = (result(cu), result(cb));
        assert_eq!(b.coupling_law, Some(CouplingLaw::ErrorDifference));
        let (lu, lb) = (leader(&u), leader(&b));
        assert!(lb.rms_e_y_m < lu.rms_e_y_m, "{cu} vs {cb}: {lu:?} {lb:?}");
        assert!(lb.rms_e_theta_rad < lu.rms_e_theta_rad, "{cu} vs {cb}");
        assert!(
            lb.rms_route_deviation_m < lu.rms_route_deviation_m,
            "{cu} vs {cb}"
        );
        let rel = result_with(cb, CouplingLaw::RelativePosition);
        let thesis = b.thesis_time_s.unwrap();
        let off = |r: &ExperimentResult| (r.completion_time_s.unwrap() - thesis).abs();
        assert!(off(&b) < off(&rel), "{cb}: {b:?} vs relative {rel:?}");
    }
}

/// In CU both laws command the same: experiments 1, 3, 5 give identical results.
#[test]
fn unidirectional_experiments_are_identical_under_both_laws() {
    for n in ["1", "3", "5"] {
        let lit = result_with(n, CouplingLaw::ErrorDifference);
        let rel = result_with(n, CouplingLaw::RelativePosition);
        assert_eq!(lit.robots, rel.robots, "{n}");
        assert_eq!(lit.completion_time_s, rel.completion_time_s, "{n}");
    }
}

#[test]
fn experiment4_original_order_is_refused_by_the_start_order_check() {
    let e = thesis::experiment4_original_order().unwrap();
    let err = run(&e, "4-original", &RunOptions::default()).unwrap_err();
    assert!(
        matches!(err, ExperimentError::StartOrder { formation: 0, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("order the robots along the route"));
}

#[test]
fn experiment4_original_order_collides_when_started_anyway() {
    let opts = RunOptions {
        start_order: StartOrderPolicy::Ignore,
        ..RunOptions::default()
    };
    let r = run_named("4-original", &opts).unwrap().result;
    assert!(r.collisions > 0, "{r:?}");
    assert!(r.min_pair_distance_m.unwrap() < 0.15);
}

#[test]
fn reordering_the_original_start_avoids_the_collision() {
    let e = thesis::experiment4_original_order().unwrap();
    let opts = RunOptions {
        start_order: StartOrderPolicy::Reorder,
        ..RunOptions::default()
    };
    let r = run(&e, "4-reordered", &opts).unwrap().result;
    assert!(r.start_order.starts_with("reordered"), "{}", r.start_order);
    assert_eq!(r.collisions, 0, "{r:?}");
    assert!(r.completed);
    // The robot standing in the middle (robot 3) now takes the middle slot.
    assert_eq!(r.robots[1].id, "r3");
}

#[test]
fn runs_are_deterministic_for_a_seed_even_with_noise() {
    let opts = RunOptions {
        world: WorldConfig {
            pose_noise_m: 0.005,
            heading_noise_rad: 0.01,
            seed: 3,
            ..WorldConfig::default()
        },
        ..RunOptions::default()
    };
    let a = run_named("1", &opts).unwrap();
    let b = run_named("1", &opts).unwrap();
    assert_eq!(a.result, b.result);
    assert_eq!(a.recording, b.recording);
    assert!(a.result.completed, "{:?}", a.result);
}

#[test]
fn point_regulation_converges() {
    let r = result("regulation");
    assert!(r.completed, "{r:?}");
    assert!(r.robots[0].goal_distance_m < 0.05);
}

#[test]
fn single_robot_completes_the_trimmed_route() {
    let r = result("single");
    assert!(r.completed, "{r:?}");
    assert!(r.robots[0].reached_goal);
}

#[test]
fn unknown_experiments_are_an_error() {
    assert!(matches!(
        run_named("7", &RunOptions::default()),
        Err(ExperimentError::Unknown(_))
    ));
}

fn result_in(which: &str, mode: ControlMode) -> ExperimentResult {
    let opts = RunOptions {
        mode,
        ..RunOptions::default()
    };
    match run_named(which, &opts) {
        Ok(r) => r.result,
        Err(e) => panic!("experiment {which} ({mode:?}): {e}"),
    }
}

/// Regulation with the parent as a moving reference (the default): every unidirectional
/// follower arrives in its slot and holds its spacing within 5 cm RMS, against 12–14 cm
/// with the law as written.
#[test]
fn regulation_followers_with_feedforward_arrive_and_hold_their_spacing_in_cu() {
    assert_eq!(
        RunOptions::default().feedforward,
        FollowerFeedforward::ParentVelocity
    );
    let written = written();
    for n in ["1", "3", "5"] {
        let r = run_named(n, &RunOptions::default()).unwrap().result;
        assert!(r.completed && r.collisions == 0, "{n}: {r:?}");
        assert!(r.robots.iter().all(|x| x.reached_goal), "{n}: {r:?}");
        let spacing = r.formation_spacing_rms_m.unwrap();
        assert!(spacing <= 0.05, "{n}: spacing RMS {spacing}");
        let before = run_named(n, &written).unwrap().result;
        assert!(
            spacing < before.formation_spacing_rms_m.unwrap() / 2.0,
            "{n}"
        );
        let thesis = r.thesis_time_s.unwrap();
        let t = r.completion_time_s.unwrap();
        assert!((t / thesis - 1.0).abs() <= 0.10, "{n}: {t} s vs {thesis} s");
    }
}

/// Trajectory mode on all six experiments: every robot arrives, no contact, the spacing
/// within 1 cm RMS in environment 1 (2.5 cm in environment 2, where followers start 90°
/// off their leaders and join the path), the leader within 3 cm of the trimmed route, and
/// every run finishes sooner than in regulation and within 1.25 × the drive-time bound.
#[test]
fn trajectory_mode_arrives_holds_spacing_and_beats_regulation_on_every_experiment() {
    for n in ["1", "2", "3", "4", "5", "6"] {
        let r = result_in(n, ControlMode::Trajectory);
        assert_eq!(r.mode, Some(ControlMode::Trajectory));
        assert!(r.completed, "{n}: {r:?}");
        assert_eq!(r.collisions, 0, "{n}");
        assert!(r.min_pair_distance_m.unwrap() > 0.15, "{n}: {r:?}");
        assert!(r.robots.iter().all(|x| x.reached_goal), "{n}: {r:?}");
        let spacing = r.formation_spacing_rms_m.unwrap();
        let bound = if ["5", "6"].contains(&n) { 0.025 } else { 0.01 };
        assert!(spacing < bound, "{n}: spacing RMS {spacing}");
        assert!(leader(&r).max_route_deviation_m < 0.03, "{n}: {r:?}");
        let t = r.completion_time_s.unwrap();
        let reg = result_in(n, ControlMode::Regulation);
        assert!(t < reg.completion_time_s.unwrap(), "{n}: {t} s vs {reg:?}");
        let drive = r.drive_time_bound_s.unwrap();
        assert!(t < 1.25 * drive, "{n}: {t} s vs bound {drive} s");
    }
}
