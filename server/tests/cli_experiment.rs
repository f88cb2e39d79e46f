//! `convoy experiment` end to end: the real binary, its JSON, CSV and PNG outputs.

use std::process::{Command, Output};

fn convoy(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_convoy"))
        .arg("experiment")
        .args(args)
        .output()
        .expect("run convoy")
}

#[test]
fn all_json_is_an_array_of_six_with_the_required_fields() {
    let out = convoy(&["all", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let runs = v.as_array().unwrap();
    assert_eq!(runs.len(), 6);
    for (k, r) in runs.iter().enumerate() {
        assert_eq!(r["experiment"], (k + 1).to_string());
        assert_eq!(r["completed"], true, "{r}");
        for key in [
            "completion_time_s",
            "thesis_time_s",
            "min_pair_distance_m",
            "collisions",
            "formation_spacing_rms_m",
        ] {
            assert!(r.get(key).is_some(), "missing {key}");
        }
        let robots = r["robots"].as_array().unwrap();
        assert_eq!(robots[0]["role"], "leader");
        for robot in robots {
            for key in [
                "id",
                "role",
                "rms_e_x_m",
                "rms_e_y_m",
                "rms_e_theta_rad",
                "max_wheel_rad_s",
                "reached_goal",
            ] {
                assert!(robot.get(key).is_some(), "missing {key}");
            }
        }
    }
}

#[test]
fn out_writes_csv_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = convoy(&["5", "--out", dir.path().to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("32.85"), "thesis time in the table: {table}");
    let exp = dir.path().join("experiment-5");
    let csv = std::fs::read_to_string(exp.join("signals.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.starts_with(
            "t [s],r1_R1_x [m],r1_R1_y [m],r1_R1_theta [rad],r1_R1_v [m/s],r1_R1_omega [rad/s],\
             r1_R1_v_safe [m/s],r1_R1_omega_safe [rad/s]"
        ),
        "{header}"
    );
    assert_eq!(header.split(',').count(), 1 + 4 * 12);
    assert!(csv.lines().count() > 100);
    for png in ["paths", "velocities", "errors", "wheels"] {
        let bytes = std::fs::read(exp.join(format!("{png}.png"))).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
    }
}

#[test]
fn the_original_order_of_experiment_4_is_refused_collides_if_forced_and_reorders() {
    let out = convoy(&["4-original"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("order the robots along the route"), "{err}");
    let out = convoy(&["4-original", "--start-order", "ignore", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["collisions"].as_u64().unwrap() > 0, "{v}");
    assert!(v["start_order"].as_str().unwrap().starts_with("ignored"));
    let out = convoy(&["4-original", "--start-order", "reorder", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["collisions"], 0, "{v}");
    assert_eq!(v["completed"], true);
}

#[test]
fn unknown_experiments_fail_with_a_message() {
    let out = convoy(&["nine"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown experiment"));
}

fn json_of(args: &[&str]) -> serde_json::Value {
    let out = convoy(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn law_selects_the_coupling_law_and_defaults_to_the_literal_one() {
    let rel = json_of(&["2", "--json", "--law", "relative"]);
    let lit = json_of(&["2", "--json", "--law", "literal"]);
    let default = json_of(&["2", "--json"]);
    assert_eq!(rel["coupling_law"], "relative_position");
    assert_eq!(lit["coupling_law"], "error_difference");
    assert_eq!(default, lit);
    for v in [&rel, &lit] {
        assert_eq!(v["completed"], true, "{v}");
        assert_eq!(v["collisions"], 0, "{v}");
    }
    // The literal law's CB leader drives with k_x + C_x: it finishes sooner.
    let t = |v: &serde_json::Value| v["completion_time_s"].as_f64().unwrap();
    assert!(t(&lit) < t(&rel), "{} vs {}", t(&lit), t(&rel));
    let table = String::from_utf8_lossy(&convoy(&["all", "--law", "relative"]).stdout).to_string();
    assert!(table.contains("coupling law: RelativePosition"), "{table}");
    let out = convoy(&["2", "--law", "sideways"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--law"));
}
