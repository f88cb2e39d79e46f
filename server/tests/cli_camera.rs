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
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "frame",
            "full_frame_ms_median",
            "heading_error_deg_max",
            "position_error_m_max",
            "robots",
            "tracked_ms_median",
        ],
        "{stdout}"
    );
    assert!(v["tracked_ms_median"].as_f64().unwrap() > 0.0);
    assert!(v["full_frame_ms_median"].as_f64().unwrap() > 0.0);
    assert!(v["position_error_m_max"].as_f64().unwrap() <= 0.01);
    assert!(v["heading_error_deg_max"].as_f64().unwrap() <= 2.0);
}

#[test]
fn recorded_video_replays_through_camera_track() {
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("clip.avi");
    let rec = convoy(&[
        "camera",
        "record",
        "--out",
        clip.to_str().unwrap(),
        "--frames",
        "12",
    ]);
    assert_eq!(rec.status.code(), Some(0), "{:?}", rec.stderr);
    let out = convoy(&["camera", "track", "--video", clip.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0), "{:?}", out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 12);
    for (k, line) in lines.iter().enumerate() {
        let truth = convoy::sim::camera::moving_robot_poses(k);
        let robots = line["robots"].as_array().unwrap();
        assert_eq!(robots.len(), 4, "{line}");
        for r in robots {
            let id = r["marker_id"].as_u64().unwrap() as u32;
            let (_, t) = truth.iter().find(|(m, _)| *m == id).unwrap();
            let dx = r["x"].as_f64().unwrap() - t.x;
            let dy = r["y"].as_f64().unwrap() - t.y;
            assert!(dx.hypot(dy) < 0.01, "frame {k}: {r} vs {t:?}");
        }
    }
    let neither = convoy(&["camera", "track"]);
    assert_eq!(neither.status.code(), Some(2));
}
