//! ChArUco calibration boards as geometry: the board's layout, the chessboard corners found
//! in an image, and the camera intrinsics a calibration returns. Pure; the OpenCV side
//! (rendering, detection, `calibrateCameraCharuco`) is in `aruco.rs`.

use super::VisionError;
use super::camera_model::LensDistortion;
use super::marker::Dictionary;
use crate::pose::Point;

/// A ChArUco board: a chessboard of `squares_x` × `squares_y` squares with an ArUco marker
/// (ids 0, 1, … in OpenCV's order) in every white square.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CharucoBoard {
    /// Squares along the board's x axis (columns).
    pub squares_x: u32,
    /// Squares along the board's y axis (rows).
    pub squares_y: u32,
    /// Side of a chessboard square, metres.
    pub square_m: f64,
    /// Side of a marker inside a white square, metres (less than `square_m`).
    pub marker_m: f64,
    /// Dictionary of the board's markers.
    pub dictionary: Dictionary,
}

impl CharucoBoard {
    /// Checks the layout: at least 3 × 3 squares (at most 64 a side), positive finite
    /// lengths with the marker inside its square, and enough markers in the dictionary.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |m: String| Err(VisionError::InvalidConfig(format!("ChArUco board: {m}")));
        if !(3..=64).contains(&self.squares_x) || !(3..=64).contains(&self.squares_y) {
            return bad(format!(
                "{} x {} squares; each side needs 3 to 64",
                self.squares_x, self.squares_y
            ));
        }
        if !(self.square_m.is_finite() && self.square_m > 0.0) {
            return bad(format!("square length {} m must be > 0", self.square_m));
        }
        if !(self.marker_m.is_finite() && self.marker_m > 0.0 && self.marker_m < self.square_m) {
            return bad(format!(
                "marker length {} m must be > 0 and less than the square length {} m",
                self.marker_m, self.square_m
            ));
        }
        if self.marker_count() > self.dictionary.len() {
            return bad(format!(
                "{} markers do not fit in {:?} ({} markers)",
                self.marker_count(),
                self.dictionary,
                self.dictionary.len()
            ));
        }
        Ok(())
    }

    /// Markers on the board (one per white square).
    pub fn marker_count(&self) -> u32 {
        self.squares_x * self.squares_y / 2
    }

    /// Inner chessboard corners (the points a calibration uses).
    pub fn corner_count(&self) -> u32 {
        (self.squares_x - 1) * (self.squares_y - 1)
    }

    /// Width and height of the board, metres.
    pub fn size_m(&self) -> (f64, f64) {
        (
            self.squares_x as f64 * self.square_m,
            self.squares_y as f64 * self.square_m,
        )
    }
}

/// One inner chessboard corner found in an image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CharucoCorner {
    /// Corner id (OpenCV's numbering: row-major over the inner corners).
    pub id: u32,
    /// Sub-pixel position in the image, pixels.
    pub pixel: Point,
}

/// Camera intrinsics and distortion fitted to views of a board.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardCalibration {
    /// Image width the intrinsics belong to, pixels.
    pub width_px: u32,
    /// Image height the intrinsics belong to, pixels.
    pub height_px: u32,
    /// Camera matrix (`f_x`, `f_y`, `c_x`, `c_y`) and `k1 k2 p1 p2 k3`.
    pub lens: LensDistortion,
    /// RMS reprojection error over every corner of every view, pixels.
    pub rms_px: f64,
    /// RMS reprojection error of each view used, pixels.
    pub view_rms_px: Vec<f64>,
    /// Corners used, over all views.
    pub corners: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board() -> CharucoBoard {
        CharucoBoard {
            squares_x: 7,
            squares_y: 5,
            square_m: 0.04,
            marker_m: 0.03,
            dictionary: Dictionary::Dict4x4_50,
        }
    }

    #[test]
    fn board_layout_counts_and_checks() {
        let b = board();
        b.validate().unwrap();
        assert_eq!(b.marker_count(), 17);
        assert_eq!(b.corner_count(), 24);
        let (w, h) = b.size_m();
        assert!((w - 0.28).abs() < 1e-12 && (h - 0.2).abs() < 1e-12);
        for bad in [
            CharucoBoard {
                squares_x: 2,
                ..board()
            },
            CharucoBoard {
                marker_m: 0.04,
                ..board()
            },
            CharucoBoard {
                square_m: f64::NAN,
                ..board()
            },
            CharucoBoard {
                squares_x: 12,
                squares_y: 10,
                ..board()
            },
        ] {
            assert!(
                matches!(bad.validate(), Err(VisionError::InvalidConfig(_))),
                "{bad:?}"
            );
        }
    }
}
