//! Overhead camera tracking: camera frames → ArUco markers → robot poses in metres on the
//! floor (world frame of [`crate::pose`]).
//!
//! - [`camera_model`]: pixel ↔ floor transforms (thesis pinhole scaling (4.18), fitted floor
//!   homography, optional lens distortion) — pure maths.
//! - [`marker`]: dictionaries, detected corners, pose from corners — pure.
//! - [`aruco`]: the only OpenCV code (frames, detection, rendering, warping, video I/O,
//!   overlay drawing, JPEG/PNG encoding).
//! - [`board`]: ChArUco calibration boards, their corners and the intrinsics fitted to them.
//! - [`tracker`]: search windows around predicted poses, coasting lost tracks, a tile sweep to
//!   re-acquire missing markers.
//! - [`calibration`]: homography from reference markers.
//! - [`source`]: the [`FrameSource`] trait, camera and video-file sources.
//! - [`capture`]: the capture thread publishing [`PoseFrame`]s on a `watch` channel.
//! - [`overlay`]: the virtual environment (grid, blocked cells, routes, marker axes) as shapes.
//! - [`sheet`]: printable marker sheets (PDF at exact scale, PNG).

pub mod aruco;
pub mod board;
pub mod calibration;
pub mod camera_model;
pub mod capture;
mod error;
pub mod marker;
pub mod overlay;
pub mod sheet;
pub mod source;
pub mod tracker;

pub use aruco::{DetectorTuning, Frame, MarkerDetector};
pub use calibration::{ReferenceMarker, calibrate, fit_floor_homography};
pub use camera_model::{CameraModel, FloorHomography, FloorModel, LensDistortion, PinholeScaling};
pub use capture::{
    CaptureHandle, CaptureOptions, CaptureStatus, DetectSummary, DetectTimes, PoseFrame,
    spawn_capture,
};
pub use error::VisionError;
pub use marker::{DEFAULT_MARKER_SIDE_M, Dictionary, MarkerCorners, PixelRect, RobotObservation};
pub use source::{CameraSource, CapturedFrame, FrameSource, VideoFileSource};
pub use tracker::{MarkerAssignment, TrackResult, Tracker, TrackerConfig};
