//! The vision module's typed error.

/// Everything that can go wrong between a camera and a pose.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum VisionError {
    /// An OpenCV call failed (message from OpenCV).
    #[error("OpenCV: {0}")]
    OpenCv(String),
    /// Fewer correspondences than a floor homography needs.
    #[error("a floor homography needs at least 4 reference points, got {0}")]
    NotEnoughReferencePoints(usize),
    /// The reference points do not span the floor plane (collinear, repeated or non-finite).
    #[error("the reference points are degenerate (collinear or repeated): {0}")]
    DegenerateReference(String),
    /// A reference marker was not found in the calibration frame.
    #[error("reference marker {0} was not seen in the calibration frame")]
    ReferenceMarkerNotSeen(u32),
    /// A camera or video file could not be opened.
    #[error("cannot open frame source {0}")]
    SourceUnavailable(String),
    /// A frame had an unexpected size or format.
    #[error("bad frame: {0}")]
    BadFrame(String),
    /// A configuration value is out of range.
    #[error("invalid vision configuration: {0}")]
    InvalidConfig(String),
    /// The capture thread could not be started.
    #[error("cannot start the capture thread: {0}")]
    Thread(String),
    /// An image file could not be written.
    #[error("cannot write image {path}: {message}")]
    Write {
        /// Path that failed.
        path: String,
        /// Why.
        message: String,
    },
}
