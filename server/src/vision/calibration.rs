//! Fitting the floor homography to reference markers at known floor positions.

use super::VisionError;
use super::aruco::{DetectorTuning, Frame, MarkerDetector};
use super::camera_model::{CameraModel, FloorHomography, LensDistortion};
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
    let detector = MarkerDetector::new(dictionary, DetectorTuning::Tracking)?;
    let detections = detector.detect(frame, None)?;
    let h = fit_floor_homography(&detections, references, distortion.as_ref())?;
    Ok(CameraModel::homography(h).with_distortion(distortion))
}
