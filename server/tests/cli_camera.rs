//! `convoy camera snapshot` and `convoy bench vision` end to end: the real binary.

use convoy::vision::Frame;
use std::path::PathBuf;
use std::process::{Command, Output};

fn convoy(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_convoy"))
        .args(args)
        .output()
        .expect("run convoy")
}

fn map(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../maps")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

#[test]
fn snapshot_renders_robots_and_overlay() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.png");
    let raw = dir.path().join("raw.png");
    let result = convoy(&[
        "camera",
        "snapshot",
        "--map",
        &map("thesis-5x5.map"),
        "--out",
        out.to_str().unwrap(),
        "--raw",
        raw.to_str().unwrap(),
        "--robot",
        "0,0.5,0.5,90",
        "--robot",
        "1,1.2,1.0,-45",
        "--route",
        "0.5,0.5 0.5,1.5 1.5,1.5",
    ]);
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert_eq!(
        result.status.code(),
        Some(0),
        "{stdout} {:?}",
        result.stderr
    );
    assert!(stdout.contains("2 of 2 robots detected"), "{stdout}");
    let line = stdout
        .lines()
        .find(|l| l.contains("robot 2 (marker 1): x 1.200 m, y 1.000 m, theta "))
        .unwrap_or_else(|| panic!("robot 2 not at (1.2, 1.0): {stdout}"));
    let theta: f64 = line
        .rsplit("theta ")
        .next()
        .and_then(|t| t.trim_end_matches(" deg").parse().ok())
        .unwrap();
    assert!((theta + 45.0).abs() <= 2.0, "{line}");
    let overlay = Frame::decode_gray(&std::fs::read(&out).unwrap()).unwrap();
    let plain = Frame::decode_gray(&std::fs::read(&raw).unwrap()).unwrap();
    assert_eq!((overlay.width(), overlay.height()), (1280, 720));
    // The overlay changes the image (grid lines, blocked cells), the raw frame is untouched
    // floor away from markers.
    let differing = overlay
        .gray_bytes()
        .unwrap()
        .iter()
        .zip(plain.gray_bytes().unwrap())
        .filter(|(a, b)| a != b)
        .count();
    assert!(differing > 5_000, "overlay changed only {differing} pixels");
    assert_eq!(plain.gray_at(1270, 5), Some(150));
}

#[test]
fn snapshot_rejects_bad_input_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.png");
    let result = convoy(&[
        "camera",
        "snapshot",
        "--map",
        &map("thesis-5x5.map"),
        "--out",
        out.to_str().unwrap(),
        "--robot",
        "0,abc,1,0",
    ]);
    assert_eq!(result.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("--robot"), "{stderr}");
    let missing = convoy(&[
        "camera",
        "snapshot",
        "--map",
        "/nonexistent.map",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(missing.status.code(), Some(2));
}

#[test]
fn bench_vision_prints_the_issue_json() {
    let result = convoy(&["bench", "vision", "--json", "--frames", "40"]);
    assert_eq!(result.status.code(), Some(0), "{:?}", result.stderr);
    let stdout = String::from_utf8_lossy(&result.stdout);
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["frame"], "1280x720");
    assert_eq!(v["robots"], 4);
    assert_eq!(v.as_object().unwrap().len(), 6, "{stdout}");
    assert!(v["tracked_ms_median"].as_f64().unwrap() > 0.0);
    assert!(v["full_frame_ms_median"].as_f64().unwrap() > 0.0);
    assert!(v["position_error_m_max"].as_f64().unwrap() <= 0.01);
    assert!(v["heading_error_deg_max"].as_f64().unwrap() <= 2.0);
}
