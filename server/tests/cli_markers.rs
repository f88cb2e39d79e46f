//! `convoy markers` end to end: the real binary writes a PDF whose markers measure the
//! requested side on paper, and a PNG the detector reads back.

use convoy::vision::{DetectorTuning, Dictionary, Frame, MarkerDetector};
use std::process::Command;

/// PDF points per millimetre.
const PT_PER_MM: f64 = 72.0 / 25.4;

#[test]
fn markers_pdf_measures_the_requested_side_and_png_is_detected() {
    let dir = tempfile::tempdir().unwrap();
    let pdf_path = dir.path().join("markers.pdf");
    let png_path = dir.path().join("markers.png");
    let output = Command::new(env!("CARGO_BIN_EXE_convoy"))
        .args(["markers", "--dictionary", "DICT_6X6_250", "--ids", "1-4"])
        .args(["--side-mm", "42.5", "--dpi", "200", "--out"])
        .arg(&pdf_path)
        .arg("--png")
        .arg(&png_path)
        .output()
        .unwrap();
    assert!(output.status.success(), "{output:?}");
    let pdf = String::from_utf8(std::fs::read(&pdf_path).unwrap()).unwrap();
    assert!(pdf.starts_with("%PDF-1.4") && pdf.trim_end().ends_with("%%EOF"));
    for id in 1..=4 {
        assert!(
            pdf.contains(&format!("(DICT_6X6_250 id {id} - 42.5 mm)")),
            "label {id}"
        );
    }
    // The first marker's black square: the rectangles drawn before the first cut mark.
    let content = pdf.split("stream\n").nth(1).unwrap();
    let first_marker: Vec<[f64; 4]> = content
        .lines()
        .take_while(|line| !line.ends_with(" w"))
        .filter(|line| line.ends_with(" re f"))
        .map(|line| {
            let v: Vec<f64> = line
                .split_whitespace()
                .take(4)
                .map(|t| t.parse().unwrap())
                .collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect();
    assert!(!first_marker.is_empty());
    let left = first_marker
        .iter()
        .map(|r| r[0])
        .fold(f64::INFINITY, f64::min);
    let right = first_marker.iter().map(|r| r[0] + r[2]).fold(0.0, f64::max);
    let bottom = first_marker
        .iter()
        .map(|r| r[1])
        .fold(f64::INFINITY, f64::min);
    let top = first_marker.iter().map(|r| r[1] + r[3]).fold(0.0, f64::max);
    let (width_mm, height_mm) = ((right - left) / PT_PER_MM, (top - bottom) / PT_PER_MM);
    assert!(
        (width_mm - 42.5).abs() < 0.1 && (height_mm - 42.5).abs() < 0.1,
        "marker measures {width_mm} × {height_mm} mm on paper"
    );

    let png = Frame::decode_gray(&std::fs::read(&png_path).unwrap()).unwrap();
    let mut detector =
        MarkerDetector::new(Dictionary::Dict6x6_250, DetectorTuning::OpenCvDefaults).unwrap();
    let mut ids: Vec<u32> = detector
        .detect(&png, None)
        .unwrap()
        .iter()
        .map(|m| m.id)
        .collect();
    ids.sort_unstable();
    assert_eq!(ids, vec![1, 2, 3, 4]);
}

#[test]
fn markers_refuses_unknown_dictionaries_and_ids_outside_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.pdf");
    for args in [
        ["--dictionary", "DICT_9X9_1", "--ids", "1"],
        ["--dictionary", "DICT_4X4_50", "--ids", "49-50"],
    ] {
        let output = Command::new(env!("CARGO_BIN_EXE_convoy"))
            .arg("markers")
            .args(args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!output.status.success());
        assert!(!out.exists());
        assert!(!output.stderr.is_empty());
    }
}
