//! `convoy soak` end to end: the real binary runs the whole fleet — task runner, planner,
//! reservations, safety stage, watchdogs — on random tasks in lockstep simulated time.
//! Random places and robot counts from the seed, robots left where each task put them.

use std::process::{Command, Output};

fn convoy(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_convoy"))
        .arg("soak")
        .args(args)
        .output()
        .expect("run convoy")
}

fn soak(args: &[&str]) -> serde_json::Value {
    let out = convoy(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON report")
}

/// Runs a soak and asserts what every soak must show: every task accounted for (completed,
/// failed with a reason, or counted stuck and listed), none stuck, no contact, no robot's
/// centre or body off the free cells. Completion is reported, not asserted (see
/// docs/soak.md for the figures against the 95 % the product aims at).
fn assert_every_task_ends(args: &[&str], tasks: u64) -> serde_json::Value {
    let r = soak(args);
    let n = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("{k} missing: {r}"));
    assert_eq!(n("tasks_submitted") + n("rejected"), tasks, "{r}");
    assert_eq!(
        n("completed") + n("failed") + n("stuck"),
        n("tasks_submitted"),
        "every task is completed, failed or stuck: {r}"
    );
    assert_eq!(
        r["stuck_tasks"].as_array().map(Vec::len),
        Some(n("stuck") as usize),
        "{r}"
    );
    assert_eq!(n("stuck"), 0, "every task ends: {r}");
    assert_eq!(n("robots_outside_free_cells"), 0, "{r}");
    assert_eq!(n("wall_overlaps"), 0, "{r}");
    eprintln!(
        "soak {args:?}: {} completed, {} failed of {}",
        n("completed"),
        n("failed"),
        n("tasks_submitted")
    );
    assert!(n("completed") > 0, "{r}");
    assert_eq!(n("collisions"), 0, "{r}");
    for (reason, count) in r["failure_reasons"].as_object().expect("reasons") {
        assert!(!reason.is_empty() && count.as_u64() > Some(0), "{r}");
    }
    assert!(r["min_pair_distance_m"].as_f64() > Some(0.15), "{r}");
    assert!(r["speedup"].as_f64() > Some(1.0), "{r}");
    r
}

#[test]
fn forty_random_tasks_on_environment_1_are_accounted_for_without_contact() {
    assert_every_task_ends(&["--tasks", "40", "--seed", "7", "--json"], 40);
}

#[test]
fn forty_random_tasks_on_the_warehouse_with_eight_robots_all_end_without_contact() {
    let r = assert_every_task_ends(
        &[
            "--map",
            concat!(env!("CARGO_MANIFEST_DIR"), "/../maps/warehouse-36x13.map"),
            "--robots",
            "8",
            "--tasks",
            "40",
            "--seed",
            "7",
            "--json",
        ],
        40,
    );
    assert_eq!(r["robots"], 8, "{r}");
}

/// Runs a soak with `--faults` and asserts what it must show: every task accounted for and
/// none stuck, no contact, every kind of fault injected.
fn assert_fault_soak_ends(args: &[&str], tasks: u64) {
    let r = soak(args);
    let n = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("{k} missing: {r}"));
    assert_eq!(n("tasks_submitted") + n("rejected"), tasks, "{r}");
    // Hidden markers, frozen camera, cut links and pushes: every task still ends, completed
    // or failed with a reason.
    assert_eq!(
        n("completed") + n("failed") + n("stuck"),
        n("tasks_submitted"),
        "every task is completed, failed or stuck: {r}"
    );
    assert_eq!(
        r["stuck_tasks"].as_array().map(Vec::len),
        Some(n("stuck") as usize),
        "{r}"
    );
    assert_eq!(n("stuck"), 0, "every task ends, faults or not: {r}");
    assert_eq!(n("collisions"), 0, "{r}");
    assert!(r["min_pair_distance_m"].as_f64() > Some(0.15), "{r}");
    for (reason, count) in r["failure_reasons"].as_object().expect("reasons") {
        assert!(!reason.is_empty() && count.as_u64() > Some(0), "{r}");
    }
    let faults = &r["faults_injected"];
    for kind in ["marker_hidden", "camera_frozen", "link_cut", "pushed"] {
        assert!(
            faults[kind].as_u64() > Some(0),
            "no {kind} fault injected: {r}"
        );
    }
    eprintln!(
        "faults soak {args:?}: {} completed, {} failed, {} stuck of {}; faults {faults}",
        n("completed"),
        n("failed"),
        n("stuck"),
        n("tasks_submitted")
    );
}

#[test]
fn a_soak_with_random_faults_on_environment_1_accounts_for_every_task_without_contact() {
    assert_fault_soak_ends(&["--tasks", "30", "--seed", "7", "--faults", "--json"], 30);
}

/// Seed 1's 41st task waited in the queue for ever: after a push two robots stood in one
/// cell, and the yield move of one was blocked by the other every 10 s, so the fleet was
/// never quiet long enough for the waiting task to fail (fixed by `YIELD_COOLDOWN`).
#[test]
fn a_fault_soak_where_yield_moves_kept_being_blocked_still_ends_every_task() {
    assert_fault_soak_ends(&["--tasks", "60", "--seed", "1", "--faults", "--json"], 60);
}

#[test]
fn without_faults_none_are_injected() {
    let r = soak(&["--tasks", "2", "--seed", "3", "--json"]);
    for kind in ["marker_hidden", "camera_frozen", "link_cut", "pushed"] {
        assert_eq!(r["faults_injected"][kind], 0, "{r}");
    }
}

#[test]
fn the_same_seed_gives_the_same_soak() {
    let strip = |mut v: serde_json::Value| {
        for k in ["wall_seconds", "speedup"] {
            v.as_object_mut().expect("object").remove(k);
        }
        v
    };
    let a = strip(soak(&["--tasks", "6", "--seed", "3", "--json"]));
    let b = strip(soak(&["--tasks", "6", "--seed", "3", "--json"]));
    assert_eq!(a, b);
    // With faults: the same faults at the same simulated times, so the same soak.
    let with_faults = ["--tasks", "6", "--seed", "3", "--faults", "--json"];
    let a = strip(soak(&with_faults));
    let b = strip(soak(&with_faults));
    assert_eq!(a, b);
    let faults = a["faults_injected"].as_object().expect("fault counts");
    assert!(
        faults
            .values()
            .filter_map(serde_json::Value::as_u64)
            .sum::<u64>()
            > 0,
        "{a}"
    );
}

#[test]
fn bad_input_is_refused_with_a_message() {
    let out = convoy(&["--robots", "0"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("at least one robot"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = convoy(&["--map", "/nonexistent.map"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot load the map"));
}
