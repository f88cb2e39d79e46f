//! Camera models: pixel ↔ floor transforms in the world frame of [`crate::pose`].
//!
//! Two floor models, both named `floor_from_image` / `image_from_floor`:
//! - [`PinholeScaling`], the thesis's scaling (4.18) of an overhead camera looking straight
//!   down, with the origin at the image's lower-left corner;
//! - [`FloorHomography`], a plane-to-plane homography fitted to four or more reference
//!   points at known floor positions (a tilted camera, a camera not over the origin).
//!
//! Optional [`LensDistortion`] (Brown–Conrady, OpenCV's `k1 k2 p1 p2 k3`) is removed from
//! pixels before the floor model and added back when projecting. Pixel coordinates follow
//! OpenCV: `x` right, `y` down, pixel centres at integers. Everything here is pure maths.

use super::VisionError;
use crate::pose::Point;
use serde::{Deserialize, Serialize};

/// A 3×3 matrix, row-major.
pub type Matrix3 = [[f64; 3]; 3];

/// The thesis's pinhole scaling (4.18): `x[cm] = d (x_px − Co_x)/f_x`,
/// `y[cm] = d (Co_y − y_px)/f_y`, output here in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PinholeScaling {
    /// `d`: camera height above the marker plane, in centimetres (thesis: 300 − 12.8).
    pub distance_cm: f64,
    /// `f_x`: focal length along the image x axis, in pixels.
    pub f_x: f64,
    /// `f_y`: focal length along the image y axis, in pixels.
    pub f_y: f64,
    /// `Co_x`: pixel column of the world origin.
    pub co_x: f64,
    /// `Co_y`: pixel row of the world origin (720 = the lower-left corner of a 720-row image).
    pub co_y: f64,
}

impl Default for PinholeScaling {
    fn default() -> Self {
        Self {
            distance_cm: 287.2,
            f_x: 915.0,
            f_y: 930.0,
            co_x: 0.0,
            co_y: 720.0,
        }
    }
}

impl PinholeScaling {
    /// Checks that every parameter is finite and `d`, `f_x`, `f_y` are positive.
    pub fn validate(&self) -> Result<(), VisionError> {
        let all_finite = [self.distance_cm, self.f_x, self.f_y, self.co_x, self.co_y]
            .iter()
            .all(|v| v.is_finite());
        if !all_finite || self.distance_cm <= 0.0 || self.f_x <= 0.0 || self.f_y <= 0.0 {
            return Err(VisionError::InvalidConfig(format!(
                "pinhole model needs finite parameters and positive d, f_x, f_y: {self:?}"
            )));
        }
        Ok(())
    }

    /// Floor point (metres) seen at an (undistorted) pixel — equation (4.18).
    pub fn floor_from_image(&self, pixel: Point) -> Point {
        let d_m = self.distance_cm / 100.0;
        Point::new(
            d_m * (pixel.x - self.co_x) / self.f_x,
            d_m * (self.co_y - pixel.y) / self.f_y,
        )
    }

    /// Pixel at which a floor point (metres) is seen — the inverse of (4.18).
    pub fn image_from_floor(&self, floor: Point) -> Point {
        let d_m = self.distance_cm / 100.0;
        Point::new(
            self.co_x + floor.x * self.f_x / d_m,
            self.co_y - floor.y * self.f_y / d_m,
        )
    }

    /// Pixels per metre along x at the marker plane (`f_x / d`).
    pub fn pixels_per_metre(&self) -> f64 {
        self.f_x / (self.distance_cm / 100.0)
    }
}

/// A floor homography: `floor ~ H · image` in homogeneous coordinates, and its inverse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FloorHomography {
    floor_from_image: Matrix3,
    image_from_floor: Matrix3,
}

impl FloorHomography {
    /// A homography from its `image_from_floor` matrix (floor metres → pixels).
    pub fn from_image_from_floor(image_from_floor: Matrix3) -> Result<Self, VisionError> {
        let floor_from_image = invert3(&image_from_floor).ok_or_else(|| {
            VisionError::DegenerateReference("the homography matrix is singular".into())
        })?;
        Ok(Self {
            floor_from_image,
            image_from_floor,
        })
    }

    /// Fits the homography to `(pixel, floor point)` pairs by the normalised direct linear
    /// transform (least squares over all pairs). Needs at least 4 pairs not all on one line.
    pub fn fit(pairs: &[(Point, Point)]) -> Result<Self, VisionError> {
        if pairs.len() < 4 {
            return Err(VisionError::NotEnoughReferencePoints(pairs.len()));
        }
        let finite = pairs
            .iter()
            .all(|(a, b)| a.x.is_finite() && a.y.is_finite() && b.x.is_finite() && b.y.is_finite());
        if !finite {
            return Err(VisionError::DegenerateReference(
                "a reference point is not finite".into(),
            ));
        }
        let image: Vec<Point> = pairs.iter().map(|p| p.0).collect();
        let floor: Vec<Point> = pairs.iter().map(|p| p.1).collect();
        let t_image = normalising_transform(&image, "image")?;
        let t_floor = normalising_transform(&floor, "floor")?;
        // Rows of A h = b with h33 = 1, for normalised points.
        let mut ata = [[0.0f64; 8]; 8];
        let mut atb = [0.0f64; 8];
        for (img, flr) in image.iter().zip(&floor) {
            let (x, y) = apply_affine(&t_image, *img);
            let (u, v) = apply_affine(&t_floor, *flr);
            let rows = [
                ([x, y, 1.0, 0.0, 0.0, 0.0, -x * u, -y * u], u),
                ([0.0, 0.0, 0.0, x, y, 1.0, -x * v, -y * v], v),
            ];
            for (a, b) in rows {
                for i in 0..8 {
                    atb[i] += a[i] * b;
                    for j in 0..8 {
                        ata[i][j] += a[i] * a[j];
                    }
                }
            }
        }
        let h = solve8(ata, atb).ok_or_else(|| {
            VisionError::DegenerateReference("the reference points do not fix a homography".into())
        })?;
        let normalised = [[h[0], h[1], h[2]], [h[3], h[4], h[5]], [h[6], h[7], 1.0]];
        let t_floor_inv = invert3(&t_floor).ok_or_else(|| {
            VisionError::DegenerateReference("floor normalisation is singular".into())
        })?;
        let floor_from_image = mul3(&mul3(&t_floor_inv, &normalised), &t_image);
        let image_from_floor = invert3(&floor_from_image).ok_or_else(|| {
            VisionError::DegenerateReference("the fitted homography is singular".into())
        })?;
        let fitted = Self {
            floor_from_image,
            image_from_floor,
        };
        // A fit through points on one side of the horizon must keep them there.
        for img in &image {
            if fitted.floor_from_image(*img).is_none() {
                return Err(VisionError::DegenerateReference(
                    "a reference point maps to infinity".into(),
                ));
            }
        }
        Ok(fitted)
    }

    /// Floor point (metres) seen at an (undistorted) pixel; `None` at or beyond the horizon.
    pub fn floor_from_image(&self, pixel: Point) -> Option<Point> {
        apply_projective(&self.floor_from_image, pixel)
    }

    /// Pixel at which a floor point is seen; `None` for points behind the camera.
    pub fn image_from_floor(&self, floor: Point) -> Option<Point> {
        apply_projective(&self.image_from_floor, floor)
    }

    /// The `image_from_floor` matrix.
    pub fn image_from_floor_matrix(&self) -> Matrix3 {
        self.image_from_floor
    }
}

/// Lens distortion (Brown–Conrady, OpenCV's model): camera matrix and `k1 k2 p1 p2 k3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LensDistortion {
    /// Camera matrix focal length x, pixels.
    pub f_x: f64,
    /// Camera matrix focal length y, pixels.
    pub f_y: f64,
    /// Principal point x, pixels.
    pub c_x: f64,
    /// Principal point y, pixels.
    pub c_y: f64,
    /// Radial coefficient k1.
    pub k1: f64,
    /// Radial coefficient k2.
    pub k2: f64,
    /// Tangential coefficient p1.
    pub p1: f64,
    /// Tangential coefficient p2.
    pub p2: f64,
    /// Radial coefficient k3.
    #[serde(default)]
    pub k3: f64,
}

impl LensDistortion {
    /// The distorted pixel at which an ideal (undistorted) pixel is recorded.
    pub fn distort(&self, ideal: Point) -> Point {
        let x = (ideal.x - self.c_x) / self.f_x;
        let y = (ideal.y - self.c_y) / self.f_y;
        let (xd, yd) = self.distort_normalised(x, y);
        Point::new(xd * self.f_x + self.c_x, yd * self.f_y + self.c_y)
    }

    /// The ideal pixel of a recorded (distorted) pixel, by fixed-point iteration as OpenCV's
    /// `undistortPoints` does.
    pub fn undistort(&self, recorded: Point) -> Point {
        let xd = (recorded.x - self.c_x) / self.f_x;
        let yd = (recorded.y - self.c_y) / self.f_y;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            if radial.abs() < 1e-12 {
                break;
            }
            x = (xd - dx) / radial;
            y = (yd - dy) / radial;
        }
        Point::new(x * self.f_x + self.c_x, y * self.f_y + self.c_y)
    }

    fn distort_normalised(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }
}

/// Which plane model maps undistorted pixels to the floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FloorModel {
    /// The thesis's scaling (4.18).
    Pinhole(PinholeScaling),
    /// A fitted floor homography.
    Homography(FloorHomography),
}

/// A complete camera model: optional lens distortion, then a floor model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraModel {
    /// Undistorted pixel ↔ floor.
    pub floor: FloorModel,
    /// Lens distortion removed before [`Self::floor`], if any.
    pub distortion: Option<LensDistortion>,
}

impl Default for CameraModel {
    fn default() -> Self {
        Self::pinhole(PinholeScaling::default())
    }
}

impl CameraModel {
    /// The pinhole scaling without lens distortion.
    pub fn pinhole(scaling: PinholeScaling) -> Self {
        Self {
            floor: FloorModel::Pinhole(scaling),
            distortion: None,
        }
    }

    /// A homography model without lens distortion.
    pub fn homography(h: FloorHomography) -> Self {
        Self {
            floor: FloorModel::Homography(h),
            distortion: None,
        }
    }

    /// Adds lens distortion to the model.
    pub fn with_distortion(mut self, distortion: Option<LensDistortion>) -> Self {
        self.distortion = distortion;
        self
    }

    /// Floor point (metres, world frame) seen at a recorded pixel; `None` past the horizon.
    pub fn floor_from_image(&self, pixel: Point) -> Option<Point> {
        let ideal = match &self.distortion {
            Some(d) => d.undistort(pixel),
            None => pixel,
        };
        let floor = match &self.floor {
            FloorModel::Pinhole(p) => Some(p.floor_from_image(ideal)),
            FloorModel::Homography(h) => h.floor_from_image(ideal),
        }?;
        (floor.x.is_finite() && floor.y.is_finite()).then_some(floor)
    }

    /// Recorded pixel at which a floor point is seen; `None` if it cannot be projected.
    pub fn image_from_floor(&self, floor: Point) -> Option<Point> {
        let ideal = match &self.floor {
            FloorModel::Pinhole(p) => Some(p.image_from_floor(floor)),
            FloorModel::Homography(h) => h.image_from_floor(floor),
        }?;
        let pixel = match &self.distortion {
            Some(d) => d.distort(ideal),
            None => ideal,
        };
        (pixel.x.is_finite() && pixel.y.is_finite()).then_some(pixel)
    }

    /// Approximate pixels per metre at a floor point (from a 1 cm step along x).
    pub fn pixels_per_metre_at(&self, floor: Point) -> Option<f64> {
        let a = self.image_from_floor(floor)?;
        let b = self.image_from_floor(Point::new(floor.x + 0.01, floor.y))?;
        Some(a.distance(b) / 0.01)
    }
}

/// Similarity transform moving points' centroid to 0 and their mean distance to √2.
fn normalising_transform(points: &[Point], what: &str) -> Result<Matrix3, VisionError> {
    let n = points.len() as f64;
    let cx = points.iter().map(|p| p.x).sum::<f64>() / n;
    let cy = points.iter().map(|p| p.y).sum::<f64>() / n;
    let mean_dist = points
        .iter()
        .map(|p| (p.x - cx).hypot(p.y - cy))
        .sum::<f64>()
        / n;
    if mean_dist <= 1e-12 {
        return Err(VisionError::DegenerateReference(format!(
            "all {what} points coincide"
        )));
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    // Collinearity: the normalised points' scatter matrix must have two non-zero eigenvalues.
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in points {
        let (x, y) = ((p.x - cx) * s, (p.y - cy) * s);
        sxx += x * x;
        syy += y * y;
        sxy += x * y;
    }
    let trace = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let disc = (trace * trace / 4.0 - det).max(0.0).sqrt();
    let smallest = trace / 2.0 - disc;
    let largest = trace / 2.0 + disc;
    if smallest <= 1e-6 * largest {
        return Err(VisionError::DegenerateReference(format!(
            "the {what} points are collinear"
        )));
    }
    Ok([[s, 0.0, -s * cx], [0.0, s, -s * cy], [0.0, 0.0, 1.0]])
}

fn apply_affine(m: &Matrix3, p: Point) -> (f64, f64) {
    (
        m[0][0] * p.x + m[0][1] * p.y + m[0][2],
        m[1][0] * p.x + m[1][1] * p.y + m[1][2],
    )
}

fn apply_projective(m: &Matrix3, p: Point) -> Option<Point> {
    let w = m[2][0] * p.x + m[2][1] * p.y + m[2][2];
    if w.abs() < 1e-12 || !w.is_finite() {
        return None;
    }
    let x = (m[0][0] * p.x + m[0][1] * p.y + m[0][2]) / w;
    let y = (m[1][0] * p.x + m[1][1] * p.y + m[1][2]) / w;
    (x.is_finite() && y.is_finite()).then_some(Point::new(x, y))
}

fn mul3(a: &Matrix3, b: &Matrix3) -> Matrix3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// Inverse of a 3×3 matrix, `None` when (numerically) singular.
pub(crate) fn invert3(m: &Matrix3) -> Option<Matrix3> {
    let c =
        |r0: usize, c0: usize, r1: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let cof = [
        [c(1, 1, 2, 2), -c(1, 0, 2, 2), c(1, 0, 2, 1)],
        [-c(0, 1, 2, 2), c(0, 0, 2, 2), -c(0, 0, 2, 1)],
        [c(0, 1, 1, 2), -c(0, 0, 1, 2), c(0, 0, 1, 1)],
    ];
    let det = m[0][0] * cof[0][0] + m[0][1] * cof[0][1] + m[0][2] * cof[0][2];
    let scale = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if !det.is_finite() || scale == 0.0 || det.abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = cof[j][i] / det;
        }
    }
    Some(inv)
}

/// Solves an 8×8 linear system by Gaussian elimination with partial pivoting.
fn solve8(mut a: [[f64; 8]; 8], mut b: [f64; 8]) -> Option<[f64; 8]> {
    let scale = a.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if scale == 0.0 || !scale.is_finite() {
        return None;
    }
    for col in 0..8 {
        let pivot = (col..8).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() <= 1e-10 * scale {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..8 {
            let f = a[row][col] / a[col][col];
            let pivot_row = a[col];
            for (v, p) in a[row].iter_mut().zip(pivot_row).skip(col) {
                *v -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; 8];
    for row in (0..8).rev() {
        let s: f64 = (row + 1..8).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinhole_matches_thesis_equation_4_18() {
        let p = PinholeScaling::default();
        // Image lower-left corner is the world origin.
        let o = p.floor_from_image(Point::new(0.0, 720.0));
        assert!(o.x.abs() < 1e-12 && o.y.abs() < 1e-12);
        // x = 287.2 * 915 / 915 cm = 2.872 m at x_px = 915; y = 287.2 cm at y_px = 720 - 930.
        let q = p.floor_from_image(Point::new(915.0, 720.0 - 465.0));
        assert!((q.x - 2.872).abs() < 1e-12, "{q:?}");
        assert!((q.y - 1.436).abs() < 1e-12, "{q:?}");
        let back = p.image_from_floor(q);
        assert!((back.x - 915.0).abs() < 1e-9 && (back.y - 255.0).abs() < 1e-9);
        // The field of view: 1280×720 px ≈ 4.02 m × 2.22 m.
        let far = p.floor_from_image(Point::new(1280.0, 0.0));
        assert!((far.x - 4.0175).abs() < 1e-3 && (far.y - 2.2235).abs() < 1e-3);
    }

    #[test]
    fn homography_fit_recovers_a_known_projection() {
        let truth = FloorHomography::from_image_from_floor([
            [300.0, 25.0, 100.0],
            [-10.0, -310.0, 700.0],
            [0.02, 0.05, 1.0],
        ])
        .unwrap();
        let floor = [
            Point::new(0.2, 0.2),
            Point::new(3.5, 0.3),
            Point::new(3.4, 1.9),
            Point::new(0.3, 2.0),
            Point::new(1.7, 1.1),
        ];
        let pairs: Vec<_> = floor
            .iter()
            .map(|f| (truth.image_from_floor(*f).unwrap(), *f))
            .collect();
        let fitted = FloorHomography::fit(&pairs).unwrap();
        for probe in [
            Point::new(1.0, 1.0),
            Point::new(2.9, 0.4),
            Point::new(0.1, 2.1),
        ] {
            let px = truth.image_from_floor(probe).unwrap();
            let est = fitted.floor_from_image(px).unwrap();
            assert!(est.distance(probe) < 1e-9, "{probe:?} -> {est:?}");
        }
    }

    #[test]
    fn degenerate_references_are_errors() {
        let few = [(Point::new(0.0, 0.0), Point::new(0.0, 0.0)); 3];
        assert_eq!(
            FloorHomography::fit(&few),
            Err(VisionError::NotEnoughReferencePoints(3))
        );
        let collinear: Vec<_> = (0..5)
            .map(|i| {
                let t = i as f64;
                (Point::new(10.0 * t, 5.0 * t), Point::new(t, t))
            })
            .collect();
        assert!(matches!(
            FloorHomography::fit(&collinear),
            Err(VisionError::DegenerateReference(_))
        ));
        let repeated = [(Point::new(1.0, 1.0), Point::new(2.0, 2.0)); 4];
        assert!(matches!(
            FloorHomography::fit(&repeated),
            Err(VisionError::DegenerateReference(_))
        ));
        let nan = [
            (Point::new(f64::NAN, 0.0), Point::new(0.0, 0.0)),
            (Point::new(1.0, 0.0), Point::new(1.0, 0.0)),
            (Point::new(1.0, 1.0), Point::new(1.0, 1.0)),
            (Point::new(0.0, 1.0), Point::new(0.0, 1.0)),
        ];
        assert!(FloorHomography::fit(&nan).is_err());
    }

    #[test]
    fn distortion_round_trips() {
        let d = LensDistortion {
            f_x: 915.0,
            f_y: 930.0,
            c_x: 640.0,
            c_y: 360.0,
            k1: -0.12,
            k2: 0.05,
            p1: 0.001,
            p2: -0.0005,
            k3: 0.0,
        };
        for (x, y) in [(0.0, 0.0), (1279.0, 719.0), (640.0, 360.0), (100.0, 600.0)] {
            let ideal = Point::new(x, y);
            let back = d.undistort(d.distort(ideal));
            assert!(back.distance(ideal) < 1e-3, "{ideal:?} -> {back:?}");
        }
        let model = CameraModel::default().with_distortion(Some(d));
        let f = Point::new(3.9, 0.1);
        let back = model
            .floor_from_image(model.image_from_floor(f).unwrap())
            .unwrap();
        assert!(back.distance(f) < 1e-5);
    }
}
