//! `convoy camera track --image DIR` on rendered stills of every supported dictionary: every
//! marker is found, with its corners within 0.5 px of where it was drawn.

use convoy::vision::Frame;
use convoy::vision::sheet::{self, DICTIONARIES};
use std::process::Command;

/// Draws markers `ids` axis-aligned, `side` pixels square, with their top-left corners at
/// `origins`, on a white 800×600 frame.
fn render(
    dictionary: convoy::vision::Dictionary,
    ids: &[u32],
    origins: &[(usize, usize)],
    side: usize,
) -> Frame {
    let (width, height) = (800usize, 600usize);
    let mut gray = vec![255u8; width * height];
    for (&id, &(x0, y0)) in ids.iter().zip(origins) {
        let modules = sheet::marker_modules(dictionary, id).unwrap();
        let n = modules.len();
        for y in 0..side {
            for x in 0..side {
                if modules[y * n / side][x * n / side] {
                    gray[(y0 + y) * width + x0 + x] = 0;
                }
            }
        }
    }
    Frame::from_gray_bytes(width as u32, height as u32, &gray).unwrap()
}

#[test]
fn track_finds_every_marker_of_every_dictionary_in_stills_with_exact_corners() {
    let origins = [(60, 60), (460, 80), (100, 330), (480, 360)];
    let side = 168; // a multiple of 6, 7 and 8 modules: module edges fall on pixel edges
    for dictionary in DICTIONARIES {
        let ids = [0, 1, dictionary.len() / 2, dictionary.len() - 1];
        let dir = tempfile::tempdir().unwrap();
        render(dictionary, &ids, &origins, side)
            .write(&dir.path().join("a.png"))
            .unwrap();
        let name = sheet::dictionary_name(dictionary);
        let id_list = ids.map(|i| i.to_string()).join(",");
        let output = Command::new(env!("CARGO_BIN_EXE_convoy"))
            .args([
                "camera",
                "track",
                "--dictionary",
                &name,
                "--ids",
                &id_list,
                "--image",
            ])
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(output.status.success(), "{name}: {output:?}");
        let stdout = String::from_utf8(output.stdout).unwrap();
        let lines: Vec<serde_json::Value> = stdout
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 1, "{name}: {stdout}");
        let line = &lines[0];
        assert!(line["source"].as_str().unwrap().ends_with("a.png"));
        assert!(line["detect_ms"].as_f64().unwrap() > 0.0);
        let robots = line["robots"].as_array().unwrap();
        assert_eq!(robots.len(), 4, "{name}: {line}");
        for (&id, &(x0, y0)) in ids.iter().zip(&origins) {
            let robot = robots
                .iter()
                .find(|r| r["marker_id"] == id)
                .unwrap_or_else(|| panic!("{name}: marker {id} not found: {line}"));
            // Pixel centres are integers, so the black square's edges are at -0.5.
            let (l, t) = (x0 as f64 - 0.5, y0 as f64 - 0.5);
            let (r, b) = (l + side as f64, t + side as f64);
            let want = [[l, t], [r, t], [r, b], [l, b]];
            let got = robot["corners_px"].as_array().unwrap();
            for (corner, want) in got.iter().zip(want) {
                let (x, y) = (corner[0].as_f64().unwrap(), corner[1].as_f64().unwrap());
                assert!(
                    (x - want[0]).abs() <= 0.5 && (y - want[1]).abs() <= 0.5,
                    "{name} marker {id}: corner ({x}, {y}), drawn at {want:?}"
                );
            }
            assert!(robot["x"].as_f64().is_some() && robot["theta"].as_f64().is_some());
        }
    }
}

#[test]
fn track_refuses_ids_outside_the_dictionary() {
    let dir = tempfile::tempdir().unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_convoy"))
        .args([
            "camera",
            "track",
            "--dictionary",
            "DICT_4X4_50",
            "--ids",
            "50",
        ])
        .arg("--image")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!output.status.success());
}
