//! Calibration: the camera's intrinsics and lens distortion from views of a ChArUco board,
//! and the floor homography from reference markers at known floor positions.

use super::VisionError;
use super::aruco::{
    CharucoDetector, DetectorTuning, Frame, MarkerDetector, calibrate_charuco, warp_into,
};
use super::board::{BoardCalibration, CharucoBoard, CharucoCorner};
use super::camera_model::{CameraModel, FloorHomography, LensDistortion, PinholeScaling};
use super::marker::{DEFAULT_MARKER_SIDE_M, Dictionary, MarkerCorners, floor_corners};
use crate::pose::{Point, Pose};
use serde::{Deserialize, Serialize};

/// A reference marker fixed at a known floor pose (at the height of the robots' markers).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceMarker {
    /// Marker id (must not be a robot's marker).
    pub marker_id: u32,
    /// Pose of the marker's centre and x axis on the floor (world frame).
    pub pose: Pose,
    /// Marker side, metres.
    #[serde(default = "default_side")]
    pub side_m: f64,
}

fn default_side() -> f64 {
    DEFAULT_MARKER_SIDE_M
}

/// Fits the floor homography to the four corners of every reference marker found in
/// `detections` (pixels are undistorted first when `distortion` is given). Every reference
/// must be detected; at least four corner pairs not on one line are needed.
pub fn fit_floor_homography(
    detections: &[MarkerCorners],
    references: &[ReferenceMarker],
    distortion: Option<&LensDistortion>,
) -> Result<FloorHomography, VisionError> {
    let mut pairs = Vec::with_capacity(references.len() * 4);
    for r in references {
        let Some(d) = detections.iter().find(|d| d.id == r.marker_id) else {
            return Err(VisionError::ReferenceMarkerNotSeen(r.marker_id));
        };
        for (px, floor) in d.corners_px.iter().zip(floor_corners(&r.pose, r.side_m)) {
            let recorded = Point::new(px[0] as f64, px[1] as f64);
            let ideal = distortion.map_or(recorded, |l| l.undistort(recorded));
            pairs.push((ideal, floor));
        }
    }
    FloorHomography::fit(&pairs)
}

/// Detects the reference markers in `frame` and returns the fitted homography camera model.
pub fn calibrate(
    frame: &Frame,
    dictionary: Dictionary,
    references: &[ReferenceMarker],
    distortion: Option<LensDistortion>,
) -> Result<CameraModel, VisionError> {
    let mut detector = MarkerDetector::new(dictionary, DetectorTuning::Tracking)?;
    let detections = detector.detect(frame, None)?;
    let h = fit_floor_homography(&detections, references, distortion.as_ref())?;
    Ok(CameraModel::homography(h).with_distortion(distortion))
}

/// Fewest board corners a view must show to be used for the intrinsics.
pub const MIN_VIEW_CORNERS: usize = 6;

/// Collects views of a ChArUco board and fits the camera's intrinsics and distortion to
/// them. Every frame must have the same size.
pub struct IntrinsicsCalibration {
    board: CharucoBoard,
    detector: CharucoDetector,
    views: Vec<Vec<CharucoCorner>>,
    size: Option<(u32, u32)>,
}

impl IntrinsicsCalibration {
    /// An empty calibration for `board` (checked first).
    pub fn new(board: CharucoBoard) -> Result<Self, VisionError> {
        Ok(Self {
            detector: CharucoDetector::new(&board)?,
            board,
            views: Vec::new(),
            size: None,
        })
    }

    /// Detects the board in `frame` and keeps the view when it shows at least
    /// [`MIN_VIEW_CORNERS`] corners; returns the corners found (kept or not).
    pub fn add(&mut self, frame: &Frame) -> Result<usize, VisionError> {
        let size = (frame.width(), frame.height());
        if let Some(first) = self.size
            && first != size
        {
            return Err(VisionError::BadFrame(format!(
                "calibration frames must have one size: {}x{} after {}x{}",
                size.0, size.1, first.0, first.1
            )));
        }
        self.size = Some(size);
        let corners = self.detector.detect(frame)?;
        let found = corners.len();
        if found >= MIN_VIEW_CORNERS {
            self.views.push(corners);
        }
        Ok(found)
    }

    /// Views kept so far.
    pub fn views(&self) -> usize {
        self.views.len()
    }

    /// Fits the camera matrix and distortion to the views kept (at least 3); `k3` only
    /// when `estimate_k3` (wide-angle lenses, views reaching the frame's corners).
    pub fn finish(&self, estimate_k3: bool) -> Result<BoardCalibration, VisionError> {
        let Some((width, height)) = self.size else {
            return Err(VisionError::InvalidConfig(
                "no calibration frames were given".into(),
            ));
        };
        calibrate_charuco(&self.board, &self.views, width, height, estimate_k3)
    }
}

/// A rendered ChArUco board image and its scale, the source of synthetic views.
pub struct BoardImage {
    /// The board as [`super::aruco::render_charuco_board`] draws it.
    pub frame: Frame,
    /// Pixels per chessboard square.
    pub px_per_square: u32,
    /// White margin around the squares, pixels.
    pub margin_px: u32,
}

impl BoardImage {
    /// Renders `board` at `px_per_square` with a margin of `margin_px`.
    pub fn render(
        board: &CharucoBoard,
        px_per_square: u32,
        margin_px: u32,
    ) -> Result<Self, VisionError> {
        Ok(Self {
            frame: super::aruco::render_charuco_board(board, px_per_square, margin_px)?,
            px_per_square,
            margin_px,
        })
    }
}

/// A view of a ChArUco board through an ideal camera: `image` placed in the board plane,
/// projected with the camera matrix of `lens` (its distortion coefficients are not
/// applied) from the pose `camera_from_board` (board frame: origin at the first square's
/// outer corner, x along the squares' columns, y along its rows, metres) into a
/// `width` × `height` frame of gray `background`. The board must lie in front of the
/// camera.
pub fn render_board_view(
    board: &CharucoBoard,
    image: &BoardImage,
    lens: &LensDistortion,
    camera_from_board: &nalgebra::Isometry3<f64>,
    (width, height): (u32, u32),
    background: u8,
) -> Result<Frame, VisionError> {
    let (board_image, px_per_square, margin_px) =
        (&image.frame, image.px_per_square, image.margin_px);
    let metres_per_px = board.square_m / px_per_square as f64;
    let (w, h) = (board_image.width() as f64, board_image.height() as f64);
    let margin = margin_px as f64;
    let mut quad = [Point::new(0.0, 0.0); 4];
    for (q, (ex, ey)) in quad
        .iter_mut()
        .zip([(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)])
    {
        let on_board = nalgebra::Point3::new(
            (ex - margin) * metres_per_px,
            (ey - margin) * metres_per_px,
            0.0,
        );
        let in_camera = camera_from_board * on_board;
        if in_camera.z <= 1e-6 {
            return Err(VisionError::InvalidConfig(
                "the board is not in front of the camera".into(),
            ));
        }
        *q = Point::new(
            lens.c_x + lens.f_x * in_camera.x / in_camera.z,
            lens.c_y + lens.f_y * in_camera.y / in_camera.z,
        );
    }
    let mut frame = Frame::filled(width, height, background)?;
    warp_into(&mut frame, board_image, &quad)?;
    Ok(frame)
}

/// Twelve poses from which a camera sees the whole of `board` at about `distance_m`: the
/// board tilted up to 30° about its x and y axes, turned up to 20° in its plane and moved
/// towards the frame's edges and corners (varied tilts are what fix the focal length). For synthetic views.
pub fn synthetic_view_poses(
    board: &CharucoBoard,
    distance_m: f64,
) -> Vec<nalgebra::Isometry3<f64>> {
    let (w, h) = board.size_m();
    let centre = nalgebra::Translation3::new(-w / 2.0, -h / 2.0, 0.0);
    let deg = f64::to_radians;
    // (tilt about x, tilt about y, turn in plane) in degrees, offset in board widths.
    let views: [(f64, f64, f64, f64, f64); 12] = [
        (0.0, 0.0, 0.0, 0.0, 0.0),
        (30.0, 0.0, 5.0, 0.1, 0.0),
        (-30.0, 0.0, -5.0, -0.1, 0.0),
        (0.0, 30.0, 10.0, 0.0, 0.1),
        (0.0, -30.0, -10.0, 0.0, -0.1),
        (20.0, 20.0, 15.0, 0.4, 0.2),
        (-20.0, 20.0, -15.0, -0.4, 0.2),
        (20.0, -20.0, 20.0, 0.4, -0.2),
        (-20.0, -20.0, -20.0, -0.4, -0.2),
        (10.0, -25.0, 0.0, 0.45, 0.0),
        (-25.0, 10.0, 0.0, -0.45, 0.05),
        (15.0, 15.0, -5.0, 0.0, -0.2),
    ];
    views
        .iter()
        .map(|&(about_x, about_y, turn, dx, dy)| {
            let rotation =
                nalgebra::UnitQuaternion::from_euler_angles(deg(about_x), deg(about_y), deg(turn));
            let placed = nalgebra::Translation3::new(dx * w, dy * w, distance_m);
            placed * rotation * centre
        })
        .collect()
}

/// How far one reference marker lies from where a camera model puts it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceResidual {
    /// The reference marker's id.
    pub marker_id: u32,
    /// Its centre on the floor through the model (mean of its four corners), metres.
    pub seen: Point,
    /// Distance from its measured centre, metres.
    pub residual_m: f64,
}

/// The residual of every reference marker under `model`: its detected corners mapped to
/// the floor, their mean compared with the measured centre. Every reference must be in
/// `detections`.
pub fn reference_residuals(
    model: &CameraModel,
    detections: &[MarkerCorners],
    references: &[ReferenceMarker],
) -> Result<Vec<ReferenceResidual>, VisionError> {
    references
        .iter()
        .map(|r| {
            let d = detections
                .iter()
                .find(|d| d.id == r.marker_id)
                .ok_or(VisionError::ReferenceMarkerNotSeen(r.marker_id))?;
            let mut sum = Point::new(0.0, 0.0);
            for c in &d.corners_px {
                let p = model
                    .floor_from_image(Point::new(c[0] as f64, c[1] as f64))
                    .ok_or_else(|| {
                        VisionError::DegenerateReference(format!(
                            "marker {} maps past the horizon",
                            r.marker_id
                        ))
                    })?;
                sum = Point::new(sum.x + p.x / 4.0, sum.y + p.y / 4.0);
            }
            Ok(ReferenceResidual {
                marker_id: r.marker_id,
                seen: sum,
                residual_m: (sum.x - r.pose.x).hypot(sum.y - r.pose.y),
            })
        })
        .collect()
}

/// The camera model as configured (TOML): either the thesis's pinhole scaling, or a floor
/// homography fitted at start-up to reference markers seen in the first frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CameraModelConfig {
    /// Pinhole scaling (4.18).
    Pinhole {
        /// `d`, `f_x`, `f_y`, `Co_x`, `Co_y` (defaults: the thesis's).
        #[serde(default)]
        scaling: PinholeScaling,
        /// Optional lens distortion.
        #[serde(default)]
        distortion: Option<LensDistortion>,
    },
    /// Homography fitted to reference markers.
    Homography {
        /// At least one marker (four corners each); four spread markers are best.
        references: Vec<ReferenceMarker>,
        /// Optional lens distortion, removed before fitting.
        #[serde(default)]
        distortion: Option<LensDistortion>,
    },
}

impl Default for CameraModelConfig {
    fn default() -> Self {
        Self::Pinhole {
            scaling: PinholeScaling::default(),
            distortion: None,
        }
    }
}

impl CameraModelConfig {
    /// Whether building the model needs a calibration frame.
    pub fn needs_calibration_frame(&self) -> bool {
        matches!(self, Self::Homography { .. })
    }

    /// Builds the camera model; a homography is fitted to `calibration_frame`, which it
    /// therefore requires.
    pub fn build(
        &self,
        dictionary: Dictionary,
        calibration_frame: Option<&Frame>,
    ) -> Result<CameraModel, VisionError> {
        match self {
            Self::Pinhole {
                scaling,
                distortion,
            } => {
                scaling.validate()?;
                Ok(CameraModel::pinhole(*scaling).with_distortion(*distortion))
            }
            Self::Homography {
                references,
                distortion,
            } => {
                let frame = calibration_frame.ok_or_else(|| {
                    VisionError::InvalidConfig(
                        "a homography camera model needs a calibration frame".into(),
                    )
                })?;
                calibrate(frame, dictionary, references, *distortion)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ideal_camera() -> LensDistortion {
        LensDistortion {
            f_x: 1000.0,
            f_y: 1000.0,
            c_x: 640.0,
            c_y: 360.0,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
            k3: 0.0,
        }
    }

    #[test]
    fn charuco_views_of_a_known_camera_give_back_its_intrinsics() {
        let board = CharucoBoard {
            squares_x: 7,
            squares_y: 5,
            square_m: 0.04,
            marker_m: 0.03,
            dictionary: Dictionary::Dict4x4_50,
        };
        let image = BoardImage::render(&board, 100, 40).unwrap();
        assert_eq!((image.frame.width(), image.frame.height()), (780, 580));
        let truth = ideal_camera();
        let mut calibration = IntrinsicsCalibration::new(board).unwrap();
        for pose in synthetic_view_poses(&board, 0.5) {
            let mut frame =
                render_board_view(&board, &image, &truth, &pose, (1280, 720), 128).unwrap();
            frame.blur(0.6).unwrap();
            let found = calibration.add(&frame).unwrap();
            assert!(found as u32 >= board.corner_count() - 2, "{found} corners");
        }
        assert_eq!(calibration.views(), 12);
        let fit = calibration.finish(false).unwrap();
        let f_error = |f: f64| (f - 1000.0).abs() / 1000.0;
        assert!(
            f_error(fit.lens.f_x) < 0.01 && f_error(fit.lens.f_y) < 0.01,
            "{fit:?}"
        );
        assert!((fit.lens.c_x - 640.0).abs() < 10.0 && (fit.lens.c_y - 360.0).abs() < 10.0);
        assert!(fit.rms_px < 0.5, "RMS {} px", fit.rms_px);
        assert_eq!(fit.view_rms_px.len(), 12);
        assert!(fit.corners >= 12 * 22);
    }

    #[test]
    fn too_few_views_or_mixed_sizes_are_typed_errors() {
        let board = CharucoBoard {
            squares_x: 5,
            squares_y: 4,
            square_m: 0.04,
            marker_m: 0.03,
            dictionary: Dictionary::Dict5x5_50,
        };
        let mut calibration = IntrinsicsCalibration::new(board).unwrap();
        assert!(matches!(
            calibration.finish(false),
            Err(VisionError::InvalidConfig(_))
        ));
        let blank = Frame::filled(640, 480, 200).unwrap();
        assert_eq!(calibration.add(&blank).unwrap(), 0);
        assert_eq!(calibration.views(), 0);
        assert!(matches!(
            calibration.finish(false),
            Err(VisionError::InvalidConfig(_))
        ));
        let other = Frame::filled(320, 240, 200).unwrap();
        assert!(matches!(
            calibration.add(&other),
            Err(VisionError::BadFrame(_))
        ));
    }

    #[test]
    fn camera_model_config_parses_from_toml() {
        let pinhole: CameraModelConfig = toml::from_str(
            "kind = \"pinhole\"\n[scaling]\ndistance_cm = 300.0\nf_x = 900.0\nf_y = 900.0\nco_x = 0.0\nco_y = 720.0\n",
        )
        .unwrap();
        let model = pinhole.build(Dictionary::default(), None).unwrap();
        let p = model.floor_from_image(Point::new(900.0, 720.0)).unwrap();
        assert!((p.x - 3.0).abs() < 1e-12 && p.y.abs() < 1e-12);

        let homography: CameraModelConfig = toml::from_str(
            "kind = \"homography\"\n[[references]]\nmarker_id = 40\npose = { x = 0.2, y = 0.2, theta = 0.0 }\n",
        )
        .unwrap();
        assert!(homography.needs_calibration_frame());
        assert!(matches!(
            homography.build(Dictionary::default(), None),
            Err(VisionError::InvalidConfig(_))
        ));
        let bad: Result<CameraModelConfig, _> = toml::from_str("kind = \"fisheye\"\n");
        assert!(bad.is_err());
        let bad_scaling = CameraModelConfig::Pinhole {
            scaling: PinholeScaling {
                f_x: 0.0,
                ..PinholeScaling::default()
            },
            distortion: None,
        };
        assert!(bad_scaling.build(Dictionary::default(), None).is_err());
    }
}
