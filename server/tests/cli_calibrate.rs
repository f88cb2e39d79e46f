//! `convoy camera calibrate` on a folder of ChArUco board views rendered with a known
//! camera: the printed `[camera]` section parses as server config and holds the focal
//! length within 1 %, at an RMS reprojection error below 0.5 px; with reference markers
//! the floor homography puts each marker within a millimetre of its measured centre.

use convoy::pose::Pose;
use convoy::vision::board::CharucoBoard;
use convoy::vision::calibration::{BoardImage, render_board_view, synthetic_view_poses};
use convoy::vision::sheet;
use convoy::vision::{Dictionary, Frame, LensDistortion};
use std::path::Path;
use std::process::Command;

const BOARD: CharucoBoard = CharucoBoard {
    squares_x: 7,
    squares_y: 5,
    square_m: 0.04,
    marker_m: 0.03,
    dictionary: Dictionary::Dict5x5_50,
};

/// The camera the views are rendered with.
const TRUTH: LensDistortion = LensDistortion {
    f_x: 1100.0,
    f_y: 1080.0,
    c_x: 650.0,
    c_y: 350.0,
    k1: 0.0,
    k2: 0.0,
    p1: 0.0,
    p2: 0.0,
    k3: 0.0,
};

fn write_views(dir: &Path) {
    let image = BoardImage::render(&BOARD, 100, 40).unwrap();
    for (k, pose) in synthetic_view_poses(&BOARD, 0.55).iter().enumerate() {
        let mut frame = render_board_view(&BOARD, &image, &TRUTH, pose, (1280, 720), 128).unwrap();
        frame.blur(0.6).unwrap();
        frame.write(&dir.join(format!("view{k:02}.png"))).unwrap();
    }
}

/// Pixels per metre of the floor image: the floor point of pixel (u, v) is
/// `(u + 0.5, 720 − (v + 0.5)) / FLOOR_PX_PER_M` (pixel edges at half-integers).
const FLOOR_PX_PER_M: f64 = 500.0;

/// Four DICT_4X4_50 markers of 120 px drawn axis-aligned on a white 1280×720 floor image,
/// and their reference poses.
fn write_floor(path: &Path) -> Vec<(u32, Pose, f64)> {
    let (width, height, side) = (1280usize, 720usize, 120usize);
    let mut gray = vec![255u8; width * height];
    let placed = [
        (40u32, 100, 80),
        (41, 1000, 90),
        (42, 120, 500),
        (43, 1010, 480),
    ];
    let mut references = Vec::new();
    for (id, x0, y0) in placed {
        let modules = sheet::marker_modules(Dictionary::Dict4x4_50, id).unwrap();
        let n = modules.len();
        for y in 0..side {
            for x in 0..side {
                if modules[y * n / side][x * n / side] {
                    gray[(y0 + y) * width + x0 + x] = 0;
                }
            }
        }
        let centre_u = x0 as f64 + side as f64 / 2.0;
        let centre_v = y0 as f64 + side as f64 / 2.0;
        references.push((
            id,
            Pose::new(
                centre_u / FLOOR_PX_PER_M,
                (height as f64 - centre_v) / FLOOR_PX_PER_M,
                0.0,
            ),
            side as f64 / FLOOR_PX_PER_M,
        ));
    }
    Frame::from_gray_bytes(width as u32, height as u32, &gray)
        .unwrap()
        .write(path)
        .unwrap();
    references
}

fn calibrate(extra: &[&std::ffi::OsStr], dir: &Path) -> (String, convoy::config::Config) {
    let output = Command::new(env!("CARGO_BIN_EXE_convoy"))
        .args([
            "camera",
            "calibrate",
            "--squares-x",
            "7",
            "--squares-y",
            "5",
            "--square-mm",
            "40",
            "--marker-mm",
            "30",
            "--dictionary",
            "DICT_5X5_50",
            "--images",
        ])
        .arg(dir)
        .args(extra)
        .output()
        .unwrap();
    assert!(output.status.success(), "{output:?}");
    let stdout = String::from_utf8(output.stdout).unwrap();
    let config = convoy::config::Config::from_toml(&stdout)
        .unwrap_or_else(|e| panic!("printed section does not parse: {e}\n{stdout}"));
    (stdout, config)
}

fn rms_px(stdout: &str) -> f64 {
    let after = stdout
        .split("RMS reprojection error ")
        .nth(1)
        .expect("RMS line");
    after
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .expect("RMS value")
}

#[test]
fn calibrate_prints_a_camera_section_with_the_rendering_cameras_focal_length() {
    let dir = tempfile::tempdir().unwrap();
    write_views(dir.path());
    let (stdout, config) = calibrate(&[], dir.path());
    let camera = &config.camera;
    assert_eq!((camera.width_px, camera.height_px), (1280, 720));
    assert!(
        (camera.fx_px - TRUTH.f_x).abs() / TRUTH.f_x < 0.01,
        "{stdout}"
    );
    assert!(
        (camera.fy_px - TRUTH.f_y).abs() / TRUTH.f_y < 0.01,
        "{stdout}"
    );
    let lens = camera.distortion.expect("[camera.distortion]");
    assert!((lens.c_x - TRUTH.c_x).abs() < 10.0 && (lens.c_y - TRUTH.c_y).abs() < 10.0);
    assert!(camera.image_from_floor.is_none());
    eprintln!("{stdout}");
    let rms = rms_px(&stdout);
    assert!(rms < 0.5, "RMS {rms} px");
    assert!(stdout.contains("12 of 12 images used"), "{stdout}");
}

#[test]
fn calibrate_with_reference_markers_fits_the_floor_and_prints_residuals() {
    let dir = tempfile::tempdir().unwrap();
    let views = dir.path().join("views");
    std::fs::create_dir(&views).unwrap();
    write_views(&views);
    let floor = dir.path().join("floor.png");
    let references = write_floor(&floor);
    let mut toml = String::new();
    for (id, pose, side_m) in &references {
        toml.push_str(&format!(
            "[[references]]\nmarker_id = {id}\npose = {{ x = {:?}, y = {:?}, theta = 0.0 }}\n\
             side_m = {side_m:?}\n",
            pose.x, pose.y
        ));
    }
    let reference = dir.path().join("reference.toml");
    std::fs::write(&reference, toml).unwrap();
    let (stdout, config) = calibrate(
        &[
            "--reference".as_ref(),
            reference.as_os_str(),
            "--floor-image".as_ref(),
            floor.as_os_str(),
        ],
        &views,
    );
    let residuals: Vec<f64> = stdout
        .lines()
        .filter(|l| l.starts_with("# reference marker"))
        .map(|l| {
            let mm = l.split("residual ").nth(1).unwrap();
            mm.trim_end_matches(" mm").parse().unwrap()
        })
        .collect();
    eprintln!("{stdout}");
    assert_eq!(residuals.len(), 4, "{stdout}");
    assert!(residuals.iter().all(|r| *r < 1.0), "{stdout}");
    // The printed model maps every reference marker's centre pixel to its floor centre.
    let model = config.camera.model().unwrap();
    assert!(config.camera.image_from_floor.is_some());
    for (_, pose, _) in &references {
        let pixel = convoy::pose::Point::new(
            pose.x * FLOOR_PX_PER_M - 0.5,
            720.0 - pose.y * FLOOR_PX_PER_M - 0.5,
        );
        let seen = model.floor_from_image(pixel).unwrap();
        let error_mm = (seen.x - pose.x).hypot(seen.y - pose.y) * 1000.0;
        assert!(error_mm < 1.0, "{error_mm} mm\n{stdout}");
    }
}
