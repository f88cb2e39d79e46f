//! Fitting the floor homography to reference markers at known floor positions.

use super::VisionError;
use super::aruco::{DetectorTuning, Frame, MarkerDetector};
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
