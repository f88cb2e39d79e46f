//! `convoy camera calibrate`: the camera's intrinsics and lens distortion from images or a
//! video of a ChArUco board, printed as the `[camera]` section of the server config; with
//! `--reference` also the floor homography from reference markers at measured positions,
//! and each marker's residual in millimetres.

use anyhow::{Context, bail};
use convoy::vision::board::{BoardCalibration, CharucoBoard};
use convoy::vision::calibration::{
    IntrinsicsCalibration, MIN_VIEW_CORNERS, ReferenceResidual, reference_residuals,
};
use convoy::vision::{
    CameraModel, DetectorTuning, Frame, MarkerDetector, ReferenceMarker, VideoFileSource,
    fit_floor_homography,
};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `convoy camera calibrate`.
#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// Images of the board: files or folders of images (in name order); repeatable.
    #[arg(long = "images", required_unless_present = "video", num_args = 1..)]
    images: Vec<PathBuf>,
    /// A video of the board (every `--every`-th frame is used).
    #[arg(long, conflicts_with = "images")]
    video: Option<PathBuf>,
    /// With `--video`: use every N-th frame.
    #[arg(long, default_value_t = 10)]
    every: usize,
    /// With `--video`: stop after this many views of the board.
    #[arg(long, default_value_t = 40)]
    max_views: usize,
    /// Chessboard squares along the board's x axis.
    #[arg(long)]
    squares_x: u32,
    /// Chessboard squares along the board's y axis.
    #[arg(long)]
    squares_y: u32,
    /// Side of a chessboard square as printed, millimetres.
    #[arg(long)]
    square_mm: f64,
    /// Side of a marker as printed, millimetres.
    #[arg(long)]
    marker_mm: f64,
    /// The board's ArUco dictionary by OpenCV name.
    #[arg(long, default_value = "DICT_4X4_50")]
    dictionary: String,
    /// TOML file of reference markers at measured floor positions (`[[references]]` with
    /// `marker_id`, `pose = { x, y, theta }` in metres/radians, optional `side_m`): fit the
    /// floor homography and print each marker's residual.
    #[arg(long, requires = "floor_image")]
    reference: Option<PathBuf>,
    /// The mounted camera's image of the floor with the reference markers in view.
    #[arg(long, requires = "reference")]
    floor_image: Option<PathBuf>,
    /// Also fit the radial coefficient k3 (wide-angle lenses; views must reach the
    /// frame's corners), which otherwise stays 0.
    #[arg(long)]
    k3: bool,
    /// Dictionary of the reference markers (the robots' dictionary).
    #[arg(long, default_value = "DICT_4X4_50")]
    reference_dictionary: String,
}

/// Arguments of `convoy camera board`.
#[derive(clap::Args)]
pub struct BoardArgs {
    /// Output image (.png).
    #[arg(long)]
    out: PathBuf,
    /// Chessboard squares along the board's x axis.
    #[arg(long, default_value_t = 7)]
    squares_x: u32,
    /// Chessboard squares along the board's y axis.
    #[arg(long, default_value_t = 5)]
    squares_y: u32,
    /// Side of a chessboard square, millimetres (at `--dpi`).
    #[arg(long, default_value_t = 40.0)]
    square_mm: f64,
    /// Side of a marker, millimetres.
    #[arg(long, default_value_t = 30.0)]
    marker_mm: f64,
    /// The board's ArUco dictionary by OpenCV name.
    #[arg(long, default_value = "DICT_4X4_50")]
    dictionary: String,
    /// Print resolution, dots per inch.
    #[arg(long, default_value_t = 300.0)]
    dpi: f64,
}

/// The board the flags describe (sides in millimetres, the dictionary by OpenCV name).
fn charuco_board(
    squares_x: u32,
    squares_y: u32,
    square_mm: f64,
    marker_mm: f64,
    dictionary_name: &str,
) -> anyhow::Result<CharucoBoard> {
    Ok(CharucoBoard {
        squares_x,
        squares_y,
        square_m: square_mm / 1000.0,
        marker_m: marker_mm / 1000.0,
        dictionary: dictionary(dictionary_name, "--dictionary")?,
    })
}

/// Runs `convoy camera board`: a ChArUco board image to print (then measure a square).
pub fn board(args: BoardArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.dpi.is_finite() && args.dpi > 0.0 && args.square_mm.is_finite(),
        "--dpi and --square-mm must be positive"
    );
    let board = charuco_board(
        args.squares_x,
        args.squares_y,
        args.square_mm,
        args.marker_mm,
        &args.dictionary,
    )?;
    let px_per_square = (args.square_mm / 25.4 * args.dpi).round();
    anyhow::ensure!(
        (8.0..=512.0).contains(&px_per_square),
        "{px_per_square} px per square at {} dpi: choose --dpi so a square is 8-512 px",
        args.dpi
    );
    let image = convoy::vision::calibration::BoardImage::render(
        &board,
        px_per_square as u32,
        px_per_square as u32 / 2,
    )?;
    image.frame.write(&args.out)?;
    println!(
        "wrote {} ({}x{} px, {px_per_square} px per square = {:.2} mm at {} dpi): print at \
         100 %, measure a square and pass that to `convoy camera calibrate --square-mm`",
        args.out.display(),
        image.frame.width(),
        image.frame.height(),
        px_per_square / args.dpi * 25.4,
        args.dpi
    );
    Ok(ExitCode::SUCCESS)
}

/// The `--reference` file.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ReferenceFile {
    references: Vec<ReferenceMarker>,
}

fn dictionary(name: &str, flag: &str) -> anyhow::Result<convoy::vision::Dictionary> {
    convoy::vision::sheet::dictionary_from_name(name)
        .with_context(|| format!("{flag}: unknown dictionary {name:?}"))
}

fn read_gray(path: &Path) -> anyhow::Result<Frame> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Frame::decode_gray(&bytes).with_context(|| format!("decoding {}", path.display()))
}

/// Runs `convoy camera calibrate`.
pub fn run(args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.square_mm.is_finite() && args.marker_mm.is_finite(),
        "--square-mm and --marker-mm must be finite"
    );
    let board = charuco_board(
        args.squares_x,
        args.squares_y,
        args.square_mm,
        args.marker_mm,
        &args.dictionary,
    )?;
    let mut calibration = IntrinsicsCalibration::new(board)?;
    let mut inputs = 0usize;
    let mut skipped = Vec::new();
    if let Some(video) = &args.video {
        anyhow::ensure!(args.every > 0, "--every must be at least 1");
        use convoy::vision::FrameSource;
        let mut source = VideoFileSource::open(video, false)?;
        let mut index = 0usize;
        while let Some(captured) = source.next_frame()? {
            if index.is_multiple_of(args.every) {
                inputs += 1;
                let found = calibration.add(&captured.frame)?;
                if found < MIN_VIEW_CORNERS {
                    skipped.push(format!("frame {index} ({found} corners)"));
                }
                if calibration.views() >= args.max_views {
                    break;
                }
            }
            index += 1;
        }
    } else {
        for path in &args.images {
            for image in crate::cli::camera::still_images(path)? {
                inputs += 1;
                let frame = read_gray(&image)?;
                let found = calibration
                    .add(&frame)
                    .with_context(|| format!("{}", image.display()))?;
                if found < MIN_VIEW_CORNERS {
                    skipped.push(format!("{} ({found} corners)", image.display()));
                }
            }
        }
    }
    if calibration.views() < 3 {
        bail!(
            "the board ({} x {} squares, {}) was found with at least {MIN_VIEW_CORNERS} \
             corners in {} of {inputs} images; calibration needs 3 or more (10-20 views at \
             varied tilts are best)",
            board.squares_x,
            board.squares_y,
            args.dictionary,
            calibration.views()
        );
    }
    let fit = calibration.finish(args.k3)?;

    let floor = match (&args.reference, &args.floor_image) {
        (Some(reference), Some(floor_image)) => Some(fit_reference(
            &fit,
            reference,
            floor_image,
            &args.reference_dictionary,
        )?),
        _ => None,
    };

    println!(
        "# convoy camera calibrate: board {} x {} squares of {} mm, markers {} mm, {}",
        board.squares_x, board.squares_y, args.square_mm, args.marker_mm, args.dictionary
    );
    println!(
        "# {} of {inputs} images used, {} corners, RMS reprojection error {:.3} px \
         (worst view {:.3} px)",
        calibration.views(),
        fit.corners,
        fit.rms_px,
        fit.view_rms_px.iter().copied().fold(0.0, f64::max)
    );
    for s in &skipped {
        println!("# skipped: {s}");
    }
    if fit.rms_px > 1.0 {
        println!(
            "# warning: an RMS above 1 px means views the model does not explain (a wrong \
             --square-mm/--marker-mm, a board that is not flat, motion blur, or too few \
             distinct tilts); the values below are not to be trusted"
        );
    }
    if let Some((_, residuals)) = &floor {
        for r in residuals {
            println!(
                "# reference marker {}: seen at x {:.4} m, y {:.4} m, residual {:.1} mm",
                r.marker_id,
                r.seen.x,
                r.seen.y,
                r.residual_m * 1000.0
            );
        }
        let worst = residuals.iter().map(|r| r.residual_m).fold(0.0, f64::max);
        println!(
            "# worst reference residual {:.1} mm over {} markers",
            worst * 1000.0,
            residuals.len()
        );
    }
    println!("# paste into the server config:");
    print!("{}", camera_section(&fit, floor.as_ref().map(|(m, _)| m)));
    Ok(ExitCode::SUCCESS)
}

/// Fits the floor homography to the reference markers seen in `floor_image` (pixels
/// undistorted with the calibrated lens) and measures each marker's residual.
fn fit_reference(
    fit: &BoardCalibration,
    reference: &Path,
    floor_image: &Path,
    dictionary_name: &str,
) -> anyhow::Result<(CameraModel, Vec<ReferenceResidual>)> {
    let text = std::fs::read_to_string(reference)
        .with_context(|| format!("reading {}", reference.display()))?;
    let file: ReferenceFile =
        toml::from_str(&text).with_context(|| format!("parsing {}", reference.display()))?;
    anyhow::ensure!(
        !file.references.is_empty(),
        "{}: no [[references]]",
        reference.display()
    );
    let frame = read_gray(floor_image)?;
    anyhow::ensure!(
        (frame.width(), frame.height()) == (fit.width_px, fit.height_px),
        "--floor-image is {}x{}, the calibration images {}x{}",
        frame.width(),
        frame.height(),
        fit.width_px,
        fit.height_px
    );
    let mut detector = MarkerDetector::new(
        dictionary(dictionary_name, "--reference-dictionary")?,
        DetectorTuning::Tracking,
    )?;
    let detections = detector.detect(&frame, None)?;
    let h = fit_floor_homography(&detections, &file.references, Some(&fit.lens))
        .with_context(|| format!("fitting the floor homography in {}", floor_image.display()))?;
    let model = CameraModel::homography(h).with_distortion(Some(fit.lens));
    let residuals = reference_residuals(&model, &detections, &file.references)?;
    Ok((model, residuals))
}

/// The `[camera]` TOML section for the calibration (and the floor homography, if fitted).
fn camera_section(fit: &BoardCalibration, floor: Option<&CameraModel>) -> String {
    let l = &fit.lens;
    let mut out = format!(
        "[camera]\nwidth_px = {}\nheight_px = {}\nfx_px = {:?}\nfy_px = {:?}\n",
        fit.width_px, fit.height_px, l.f_x, l.f_y
    );
    if let Some(CameraModel {
        floor: convoy::vision::FloorModel::Homography(h),
        ..
    }) = floor
    {
        let rows: Vec<String> = h
            .image_from_floor_matrix()
            .iter()
            .map(|r| format!("[{:?}, {:?}, {:?}]", r[0], r[1], r[2]))
            .collect();
        out.push_str(&format!("image_from_floor = [{}]\n", rows.join(", ")));
    }
    out.push_str(&format!(
        "\n[camera.distortion]\nf_x = {:?}\nf_y = {:?}\nc_x = {:?}\nc_y = {:?}\n\
         k1 = {:?}\nk2 = {:?}\np1 = {:?}\np2 = {:?}\nk3 = {:?}\n",
        l.f_x, l.f_y, l.c_x, l.c_y, l.k1, l.k2, l.p1, l.p2, l.k3
    ));
    out
}
