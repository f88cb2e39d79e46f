//! `convoy bench latency` end to end: the real binary, a short measurement window.

use std::process::{Command, Output};

fn convoy(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_convoy"))
        .args(args)
        .output()
        .expect("run convoy")
}

#[test]
fn latency_json_reports_four_plausible_p99s() {
    let result = convoy(&[
        "bench",
        "latency",
        "--json",
        "--seconds",
        "3",
        "--clients",
        "5",
    ]);
    let stdout = String::from_utf8_lossy(&result.stdout);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(0), "{stdout}\n{stderr}");
    let report: serde_json::Value =
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    let object = report.as_object().expect("a JSON object");
    let mut keys: Vec<&str> = object.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "detect_p99_ms",
            "pose_age_at_use_p99_ms",
            "tick_period_p99_ms",
            "tick_to_write_p99_ms",
        ],
        "{stdout}"
    );
    let value = |key: &str| {
        let v = object[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} is not a number: {stdout}"));
        assert!(v.is_finite() && v > 0.0, "{key} = {v}: {stdout}");
        v
    };
    let tick_period = value("tick_period_p99_ms");
    let pose_age = value("pose_age_at_use_p99_ms");
    let detect = value("detect_p99_ms");
    value("tick_to_write_p99_ms");
    // Nominal 20 ms: a p99 below 15 means bursting ticks, above 40 a loop that misses
    // every other tick.
    assert!(
        (15.0..=40.0).contains(&tick_period),
        "tick period p99 {tick_period} ms: {stdout}"
    );
    // The stale-pose limit is 250 ms: above it the robots would be stopped.
    assert!(pose_age < 250.0, "pose age p99 {pose_age} ms: {stdout}");
    // Detection must keep up with the 30 fps camera.
    assert!(detect < 33.0, "detect p99 {detect} ms: {stdout}");
}

#[test]
fn latency_rejects_a_zero_window_with_a_message() {
    let result = convoy(&["bench", "latency", "--json", "--seconds", "0"]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_ne!(result.status.code(), Some(0), "{stderr}");
    assert!(result.status.code().is_some(), "killed by a signal");
    assert!(stderr.contains("--seconds must be in (0, 600]"), "{stderr}");
    assert!(result.stdout.is_empty(), "{:?}", result.stdout);
}
