//! ArUco markers as geometry: dictionaries, detected corners, and the robot pose a marker
//! gives through a camera model (the thesis's §4.2 marker centre, heading from the corner
//! order — the marker's own x axis).

use super::camera_model::CameraModel;
use crate::pose::{Point, Pose};
use serde::{Deserialize, Serialize};

/// Default marker side on a robot's top, in metres. Under the default pinhole model
/// (f_x / d = 915 / 2.872 m ≈ 319 px/m) a 0.08 m marker spans ≈ 25.5 px at 1280×720
/// (0.10 m ≈ 32 px).
pub const DEFAULT_MARKER_SIDE_M: f64 = 0.08;

/// ArUco dictionaries the detector can use (OpenCV's predefined names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Dictionary {
    /// 4×4 bits, 50 markers (the default).
    #[default]
    #[serde(rename = "DICT_4X4_50")]
    Dict4x4_50,
    /// 4×4 bits, 100 markers.
    #[serde(rename = "DICT_4X4_100")]
    Dict4x4_100,
    /// 4×4 bits, 250 markers.
    #[serde(rename = "DICT_4X4_250")]
    Dict4x4_250,
    /// 5×5 bits, 50 markers.
    #[serde(rename = "DICT_5X5_50")]
    Dict5x5_50,
    /// 5×5 bits, 100 markers.
    #[serde(rename = "DICT_5X5_100")]
    Dict5x5_100,
    /// 6×6 bits, 50 markers.
    #[serde(rename = "DICT_6X6_50")]
    Dict6x6_50,
    /// 6×6 bits, 250 markers.
    #[serde(rename = "DICT_6X6_250")]
    Dict6x6_250,
    /// The original ArUco library's 5×5 dictionary, 1024 markers.
    #[serde(rename = "DICT_ARUCO_ORIGINAL")]
    ArucoOriginal,
}

impl Dictionary {
    /// Bits per marker side (without the black border).
    pub fn bits(self) -> u32 {
        match self {
            Self::Dict4x4_50 | Self::Dict4x4_100 | Self::Dict4x4_250 => 4,
            Self::Dict5x5_50 | Self::Dict5x5_100 | Self::ArucoOriginal => 5,
            Self::Dict6x6_50 | Self::Dict6x6_250 => 6,
        }
    }

    /// Number of markers in the dictionary (valid ids are `0..len`).
    pub fn len(self) -> u32 {
        match self {
            Self::Dict4x4_50 | Self::Dict5x5_50 | Self::Dict6x6_50 => 50,
            Self::Dict4x4_100 | Self::Dict5x5_100 => 100,
            Self::Dict4x4_250 | Self::Dict6x6_250 => 250,
            Self::ArucoOriginal => 1024,
        }
    }

    /// Always false: every dictionary has markers.
    pub fn is_empty(self) -> bool {
        false
    }
}

/// A rectangle of pixels (search window, occlusion), OpenCV-style: top-left and size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelRect {
    /// Left column.
    pub x: i32,
    /// Top row.
    pub y: i32,
    /// Width in pixels.
    pub width: i32,
    /// Height in pixels.
    pub height: i32,
}

impl PixelRect {
    /// The part of the rectangle inside a `width` × `height` image, `None` if empty.
    pub fn clamped(self, width: u32, height: u32) -> Option<Self> {
        let x0 = self.x.max(0);
        let y0 = self.y.max(0);
        let x1 = self.x.saturating_add(self.width).min(width as i32);
        let y1 = self.y.saturating_add(self.height).min(height as i32);
        (x1 > x0 && y1 > y0).then_some(Self {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        })
    }
}

/// One detected marker: its id and its four corners in pixels, in ArUco order (the
/// marker's top-left, top-right, bottom-right, bottom-left).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerCorners {
    /// Marker id in the dictionary.
    pub id: u32,
    /// Corners in full-frame pixels.
    pub corners_px: [[f32; 2]; 4],
}

impl MarkerCorners {
    /// Centre of the corners, in pixels.
    pub fn centre_px(&self) -> Point {
        let (sx, sy) = self
            .corners_px
            .iter()
            .fold((0.0, 0.0), |(x, y), c| (x + c[0] as f64, y + c[1] as f64));
        Point::new(sx / 4.0, sy / 4.0)
    }

    /// Longest side, in pixels.
    pub fn side_px(&self) -> f64 {
        (0..4)
            .map(|i| {
                let a = self.corners_px[i];
                let b = self.corners_px[(i + 1) % 4];
                ((a[0] - b[0]) as f64).hypot((a[1] - b[1]) as f64)
            })
            .fold(0.0, f64::max)
    }
}

/// The robot pose a marker gives: each corner mapped to the floor, centre = mean of the
/// floor corners (the thesis's midpoints of the corner pairs), heading = direction of the
/// marker's x axis on the floor (right edge midpoint − left edge midpoint, averaged with the
/// y axis turned by −90°). Computed on the
/// floor, not in pixels, because the image's y axis points the other way. `None` if a
/// corner cannot be mapped.
pub fn pose_from_corners(model: &CameraModel, corners_px: &[[f32; 2]; 4]) -> Option<Pose> {
    let mut floor = [Point::default(); 4];
    for (f, c) in floor.iter_mut().zip(corners_px) {
        *f = model.floor_from_image(Point::new(c[0] as f64, c[1] as f64))?;
    }
    let [tl, tr, br, bl] = floor;
    let centre = Point::new(
        (tl.x + tr.x + br.x + bl.x) / 4.0,
        (tl.y + tr.y + br.y + bl.y) / 4.0,
    );
    // The x axis from the left and right edges, plus the y axis (top − bottom edges)
    // turned by −90°: both edge pairs vote, halving the corner noise's effect.
    let ax = (tr.x + br.x - tl.x - bl.x) / 2.0;
    let ay = (tr.y + br.y - tl.y - bl.y) / 2.0;
    let bx = (tl.x + tr.x - bl.x - br.x) / 2.0;
    let by = (tl.y + tr.y - bl.y - br.y) / 2.0;
    let (hx, hy) = (ax + by, ay - bx);
    if hx == 0.0 && hy == 0.0 {
        return None;
    }
    Some(Pose::new(centre.x, centre.y, hy.atan2(hx)))
}

/// The floor corners (ArUco order TL, TR, BR, BL) of a square of side `side_m` centred on a
/// pose with its x axis along the heading — where a marker of that side lies on the floor.
pub fn floor_corners(pose: &Pose, side_m: f64) -> [Point; 4] {
    let h = side_m / 2.0;
    let (s, c) = pose.theta.sin_cos();
    let at = |ux: f64, uy: f64| Point::new(pose.x + ux * c - uy * s, pose.y + ux * s + uy * c);
    [at(-h, h), at(h, h), at(h, -h), at(-h, -h)]
}

/// One robot seen in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotObservation {
    /// Fleet robot id (from the marker map).
    pub robot_id: u32,
    /// The marker's id.
    pub marker_id: u32,
    /// Pose on the floor, world frame (metres, radians).
    pub pose: Pose,
    /// The marker's corners in pixels (TL, TR, BR, BL of the marker).
    pub corners_px: [[f32; 2]; 4],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trips_through_floor_corners() {
        let model = CameraModel::default();
        for theta in [-3.0, -1.2, 0.0, 0.7, 2.5] {
            let truth = Pose::new(1.5, 0.9, theta);
            let corners = floor_corners(&truth, 0.08).map(|p| {
                let px = model.image_from_floor(p).unwrap();
                [px.x as f32, px.y as f32]
            });
            let est = pose_from_corners(&model, &corners).unwrap();
            assert!(est.point().distance(truth.point()) < 1e-4);
            assert!(crate::pose::wrap_angle(est.theta - truth.theta).abs() < 1e-4);
        }
    }

    #[test]
    fn rect_clamping() {
        let r = PixelRect {
            x: -10,
            y: 700,
            width: 50,
            height: 50,
        };
        assert_eq!(
            r.clamped(1280, 720),
            Some(PixelRect {
                x: 0,
                y: 700,
                width: 40,
                height: 20
            })
        );
        let out = PixelRect {
            x: 1300,
            y: 0,
            width: 10,
            height: 10,
        };
        assert_eq!(out.clamped(1280, 720), None);
    }
}
