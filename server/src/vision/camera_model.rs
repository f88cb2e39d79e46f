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
//! OpenCV: `x` right, `y` down, pixel centres at integers. Everything here is pure maths,
//! done with `nalgebra`; the public API speaks [`Point`] and row-major [`Matrix3`] arrays.

use super::VisionError;
use crate::pose::Point;
use nalgebra as na;
use serde::{Deserialize, Serialize};

/// A 3×3 matrix, row-major (the interchange form of a homography).
pub type Matrix3 = [[f64; 3]; 3];

/// `w` (homogeneous scale) below which a point is treated as on the horizon.
const HORIZON_W: f64 = 1e-12;

/// Relative size `|det| / max|m|³` below which a 3×3 matrix counts as singular.
const SINGULAR_DET: f64 = 1e-12;

/// Ratio of the second-smallest to the largest singular value of the DLT system below which
/// its null space has more than one dimension (the points do not fix a homography).
const RANK_DEFICIENT: f64 = 1e-9;

/// Sweeps allowed to nalgebra's SVD before it gives up (it needs a few dozen at most).
const SVD_MAX_ITERATIONS: usize = 10_000;

fn to_na(p: Point) -> na::Point2<f64> {
    na::Point2::new(p.x, p.y)
}

fn from_na(p: na::Point2<f64>) -> Point {
    Point::new(p.x, p.y)
}

fn to_na_matrix(m: &Matrix3) -> na::Matrix3<f64> {
    na::Matrix3::from_fn(|r, c| m[r][c])
}

fn from_na_matrix(m: &na::Matrix3<f64>) -> Matrix3 {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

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

    /// `Co`: the pixel at which the world origin is seen.
    fn origin_px(&self) -> na::Point2<f64> {
        na::Point2::new(self.co_x, self.co_y)
    }

    /// Metres on the floor per pixel along each image axis, `(d/f_x, −d/f_y)`; the sign
    /// flips y because image rows grow downwards and the world's y grows upwards.
    fn metres_per_pixel(&self) -> na::Vector2<f64> {
        let d_m = self.distance_cm / 100.0;
        na::Vector2::new(d_m / self.f_x, -d_m / self.f_y)
    }

    /// Floor point (metres) seen at an (undistorted) pixel — equation (4.18):
    /// `floor = (pixel − Co) ⊙ (d/f_x, −d/f_y)`.
    pub fn floor_from_image(&self, pixel: Point) -> Point {
        let floor = (to_na(pixel) - self.origin_px()).component_mul(&self.metres_per_pixel());
        Point::new(floor.x, floor.y)
    }

    /// Pixel at which a floor point (metres) is seen — the inverse of (4.18):
    /// `pixel = Co + floor ⊘ (d/f_x, −d/f_y)`.
    pub fn image_from_floor(&self, floor: Point) -> Point {
        let offset = na::Vector2::new(floor.x, floor.y).component_div(&self.metres_per_pixel());
        from_na(self.origin_px() + offset)
    }

    /// Pixels per metre along x at the marker plane (`f_x / d`).
    pub fn pixels_per_metre(&self) -> f64 {
        self.f_x / (self.distance_cm / 100.0)
    }
}

/// A floor homography: `floor ~ H · image` in homogeneous coordinates, and its inverse.
///
/// Both matrices are kept scaled so that their bottom-right entry is 1 (when it is not
/// zero), which makes [`Self::image_from_floor_matrix`] comparable with the matrix a
/// homography was built from. Serialised as two row-major [`Matrix3`] arrays.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "HomographyMatrices", into = "HomographyMatrices")]
pub struct FloorHomography {
    floor_from_image: na::Matrix3<f64>,
    image_from_floor: na::Matrix3<f64>,
}

/// The serialised form of [`FloorHomography`] (row-major arrays, as before nalgebra).
#[derive(Clone, Copy, Serialize, Deserialize)]
struct HomographyMatrices {
    floor_from_image: Matrix3,
    image_from_floor: Matrix3,
}

impl From<HomographyMatrices> for FloorHomography {
    fn from(m: HomographyMatrices) -> Self {
        Self {
            floor_from_image: to_na_matrix(&m.floor_from_image),
            image_from_floor: to_na_matrix(&m.image_from_floor),
        }
    }
}

impl From<FloorHomography> for HomographyMatrices {
    fn from(h: FloorHomography) -> Self {
        Self {
            floor_from_image: from_na_matrix(&h.floor_from_image),
            image_from_floor: from_na_matrix(&h.image_from_floor),
        }
    }
}

impl FloorHomography {
    /// A homography from its `image_from_floor` matrix (floor metres → pixels).
    pub fn from_image_from_floor(image_from_floor: Matrix3) -> Result<Self, VisionError> {
        let image_from_floor = to_na_matrix(&image_from_floor);
        let floor_from_image = invert(&image_from_floor).ok_or_else(|| {
            VisionError::DegenerateReference("the homography matrix is singular".into())
        })?;
        Ok(Self {
            floor_from_image: unit_corner(floor_from_image),
            image_from_floor,
        })
    }

    /// Fits the homography to `(pixel, floor point)` pairs by the normalised direct linear
    /// transform: both point sets are moved to their centroid and scaled to a mean distance
    /// of √2 (Hartley), the homogeneous system `A h = 0` (two rows per pair) is solved in
    /// the least-squares sense by SVD — `h` is the right singular vector of the smallest
    /// singular value — and the result is denormalised. Needs at least 4 pairs, no three
    /// of four on one line, finite coordinates; anything else is a typed error.
    pub fn fit(pairs: &[(Point, Point)]) -> Result<Self, VisionError> {
        if pairs.len() < 4 {
            return Err(VisionError::NotEnoughReferencePoints(pairs.len()));
        }
        let finite = pairs
            .iter()
            .all(|(a, b)| a.x.is_finite() && a.y.is_finite() && b.x.is_finite() && b.y.is_finite());
        if !finite {
            return Err(degenerate("a reference point is not finite"));
        }
        let image: Vec<na::Point2<f64>> = pairs.iter().map(|p| to_na(p.0)).collect();
        let floor: Vec<na::Point2<f64>> = pairs.iter().map(|p| to_na(p.1)).collect();
        let image_norm = normalising_similarity(&image, "image")?;
        let floor_norm = normalising_similarity(&floor, "floor")?;

        // For `floor ~ H image` with x = (x, y, 1)ᵀ (image) and (u, v) (floor), both
        // normalised, each pair gives `[xᵀ 0ᵀ −u xᵀ] h = 0` and `[0ᵀ xᵀ −v xᵀ] h = 0` for
        // h = H row by row. Four pairs give 8 rows; zero rows pad A to 9 so that the thin
        // SVD returns the whole 9×9 Vᵀ (zero rows do not change its right singular vectors).
        let mut a = na::DMatrix::<f64>::zeros((2 * pairs.len()).max(9), 9);
        for (k, (img, flr)) in image.iter().zip(&floor).enumerate() {
            let x = (image_norm * img).to_homogeneous().transpose();
            let f = floor_norm * flr;
            a.fixed_view_mut::<1, 3>(2 * k, 0).copy_from(&x);
            a.fixed_view_mut::<1, 3>(2 * k, 6).copy_from(&(-f.x * x));
            a.fixed_view_mut::<1, 3>(2 * k + 1, 3).copy_from(&x);
            a.fixed_view_mut::<1, 3>(2 * k + 1, 6)
                .copy_from(&(-f.y * x));
        }
        if a.iter().any(|v| !v.is_finite()) {
            return Err(degenerate("the reference points overflow"));
        }
        let svd =
            na::linalg::SVD::try_new_unordered(a, false, true, f64::EPSILON, SVD_MAX_ITERATIONS)
                .ok_or_else(|| degenerate("the SVD of the reference system did not converge"))?;
        let v_t = svd
            .v_t
            .ok_or_else(|| degenerate("the SVD returned no right singular vectors"))?;
        let sv = &svd.singular_values;
        let mut order: Vec<usize> = (0..sv.len()).collect();
        order.sort_by(|&i, &j| sv[i].total_cmp(&sv[j]));
        let (smallest, second, largest) = (order[0], order[1], order[order.len() - 1]);
        // A second (near-)zero singular value: a family of homographies fits equally well.
        if sv[second].is_nan() || sv[second] <= RANK_DEFICIENT * sv[largest] {
            return Err(degenerate("the reference points do not fix a homography"));
        }
        let h = v_t.row(smallest);
        let normalised = na::Matrix3::from_fn(|r, c| h[3 * r + c]);
        let floor_from_image = unit_corner(
            floor_norm.inverse().to_homogeneous() * normalised * image_norm.to_homogeneous(),
        );
        let image_from_floor = invert(&floor_from_image)
            .map(unit_corner)
            .ok_or_else(|| degenerate("the fitted homography is singular"))?;
        let fitted = Self {
            floor_from_image,
            image_from_floor,
        };
        // A fit through points on one side of the horizon must keep them there.
        for img in &image {
            if fitted.floor_from_image(from_na(*img)).is_none() {
                return Err(degenerate("a reference point maps to infinity"));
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

    /// The `image_from_floor` matrix (row-major).
    pub fn image_from_floor_matrix(&self) -> Matrix3 {
        from_na_matrix(&self.image_from_floor)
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
    /// The distorted pixel at which an ideal (undistorted) pixel is recorded:
    /// `n_d = n·radial(‖n‖²) + tangential(n)` in normalised image coordinates `n`.
    pub fn distort(&self, ideal: Point) -> Point {
        let n = self.normalised(ideal);
        self.pixel(n * self.radial(n.norm_squared()) + self.tangential(&n))
    }

    /// The ideal pixel of a recorded (distorted) pixel, by fixed-point iteration as OpenCV's
    /// `undistortPoints` does: `n ← (n_d − tangential(n)) / radial(‖n‖²)`.
    pub fn undistort(&self, recorded: Point) -> Point {
        let recorded_n = self.normalised(recorded);
        let mut n = recorded_n;
        for _ in 0..20 {
            let radial = self.radial(n.norm_squared());
            if radial.abs() < 1e-12 {
                break;
            }
            n = (recorded_n - self.tangential(&n)) / radial;
        }
        self.pixel(n)
    }

    /// Focal lengths `(f_x, f_y)` of the camera matrix.
    fn focal(&self) -> na::Vector2<f64> {
        na::Vector2::new(self.f_x, self.f_y)
    }

    /// Principal point `(c_x, c_y)` of the camera matrix.
    fn principal(&self) -> na::Point2<f64> {
        na::Point2::new(self.c_x, self.c_y)
    }

    /// Normalised image coordinates of a pixel (the inverse camera matrix applied).
    fn normalised(&self, pixel: Point) -> na::Vector2<f64> {
        (to_na(pixel) - self.principal()).component_div(&self.focal())
    }

    /// The pixel of normalised image coordinates (the camera matrix applied).
    fn pixel(&self, normalised: na::Vector2<f64>) -> Point {
        from_na(self.principal() + normalised.component_mul(&self.focal()))
    }

    /// Radial factor `1 + k1 r² + k2 r⁴ + k3 r⁶`.
    fn radial(&self, r2: f64) -> f64 {
        1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
    }

    /// Tangential (decentring) displacement of normalised coordinates `n`.
    fn tangential(&self, n: &na::Vector2<f64>) -> na::Vector2<f64> {
        let (x, y) = (n.x, n.y);
        let r2 = n.norm_squared();
        na::Vector2::new(
            2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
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

fn degenerate(why: &str) -> VisionError {
    VisionError::DegenerateReference(why.into())
}

/// Hartley's normalisation: the similarity moving `points`' centroid to 0 and their mean
/// distance from it to √2. Coincident or collinear points are errors (no homography).
fn normalising_similarity(
    points: &[na::Point2<f64>],
    what: &str,
) -> Result<na::Similarity2<f64>, VisionError> {
    let n = points.len() as f64;
    let centroid = points
        .iter()
        .fold(na::Vector2::zeros(), |sum, p| sum + p.coords)
        / n;
    let mean_dist = points
        .iter()
        .map(|p| (p.coords - centroid).norm())
        .sum::<f64>()
        / n;
    if mean_dist <= 1e-12 {
        return Err(VisionError::DegenerateReference(format!(
            "all {what} points coincide"
        )));
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    // Collinearity: the normalised points' scatter matrix must have two non-zero eigenvalues.
    let scatter = points.iter().fold(na::Matrix2::zeros(), |sum, p| {
        let d = (p.coords - centroid) * s;
        sum + d * d.transpose()
    });
    let eigen = scatter.symmetric_eigenvalues();
    if eigen.min() <= 1e-6 * eigen.max() {
        return Err(VisionError::DegenerateReference(format!(
            "the {what} points are collinear"
        )));
    }
    Ok(na::Similarity2::new(-s * centroid, 0.0, s))
}

/// `m` scaled so that its bottom-right entry is 1 (left as it is when that entry is ~0: a
/// homography mapping the origin to infinity).
fn unit_corner(m: na::Matrix3<f64>) -> na::Matrix3<f64> {
    let corner = m[(2, 2)];
    if corner.abs() > 1e-12 * m.amax() {
        m / corner
    } else {
        m
    }
}

/// `m · (p, 1)` dehomogenised; `None` at the horizon (`w ≈ 0`) or on overflow.
fn apply_projective(m: &na::Matrix3<f64>, p: Point) -> Option<Point> {
    let q = m * to_na(p).to_homogeneous();
    if !(q.z.is_finite() && q.z.abs() >= HORIZON_W) {
        return None;
    }
    let out = na::Point2::from_homogeneous(q)?;
    (out.x.is_finite() && out.y.is_finite()).then_some(from_na(out))
}

/// Inverse of a 3×3 matrix, `None` when (numerically) singular: `|det|` at most
/// `SINGULAR_DET · max|m|³`, or non-finite.
fn invert(m: &na::Matrix3<f64>) -> Option<na::Matrix3<f64>> {
    let scale = m.amax();
    let det = m.determinant();
    if !det.is_finite() || scale == 0.0 || det.abs() <= SINGULAR_DET * scale.powi(3) {
        return None;
    }
    m.try_inverse()
        .filter(|inv| inv.iter().all(|v| v.is_finite()))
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

    fn tilted_truth() -> FloorHomography {
        FloorHomography::from_image_from_floor([
            [300.0, 25.0, 100.0],
            [-10.0, -310.0, 700.0],
            [0.02, 0.05, 1.0],
        ])
        .unwrap()
    }

    /// Largest floor error of `fitted` against `truth` over a 10 cm grid of the field.
    fn max_floor_error_m(truth: &FloorHomography, fitted: &FloorHomography) -> f64 {
        let mut worst = 0.0_f64;
        for i in 0..=36 {
            for j in 0..=18 {
                let probe = Point::new(0.2 + 0.1 * i as f64, 0.2 + 0.1 * j as f64);
                let px = truth.image_from_floor(probe).unwrap();
                let est = fitted.floor_from_image(px).unwrap();
                worst = worst.max(est.distance(probe));
            }
        }
        worst
    }

    #[test]
    fn homography_fit_to_noisy_correspondences_recovers_a_known_one() {
        use rand::{Rng, SeedableRng};
        use rand_distr::{Distribution, Normal};
        let truth = tilted_truth();
        let noise = Normal::new(0.0, 0.5).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // (pairs, bound on the RMS reprojection error in px, bound on the floor error in m).
        // Four pairs are interpolated exactly (zero residual), so only the floor error says
        // how far the noise moved the fit; with more pairs the residual tends to the noise's
        // 2-D RMS σ√2 ≈ 0.71 px and the floor error shrinks (a pixel is ≈ 3.3 mm here).
        for (count, rms_bound_px, floor_bound_m) in [
            (4, 1e-6, 0.006),
            (9, 1.0, 0.006),
            (25, 1.0, 0.004),
            (100, 1.0, 0.002),
        ] {
            // The first four near the field's corners (as reference markers would be), the
            // rest anywhere on it.
            let corners = [(0.3, 0.3), (3.7, 0.3), (3.7, 1.9), (0.3, 1.9)];
            let pairs: Vec<(Point, Point)> = (0..count)
                .map(|k| {
                    let f = match corners.get(k) {
                        Some(&(x, y)) => Point::new(
                            x + rng.random_range(-0.1..0.1),
                            y + rng.random_range(-0.1..0.1),
                        ),
                        None => Point::new(rng.random_range(0.2..3.8), rng.random_range(0.2..2.0)),
                    };
                    let px = truth.image_from_floor(f).unwrap();
                    let noisy =
                        Point::new(px.x + noise.sample(&mut rng), px.y + noise.sample(&mut rng));
                    (noisy, f)
                })
                .collect();
            let fitted = FloorHomography::fit(&pairs).unwrap();
            let squared: f64 = pairs
                .iter()
                .map(|(px, f)| fitted.image_from_floor(*f).unwrap().distance(*px).powi(2))
                .sum();
            let rms_px = (squared / count as f64).sqrt();
            let floor_m = max_floor_error_m(&truth, &fitted);
            println!(
                "{count} pairs: RMS reprojection {rms_px:.4} px, max floor error {floor_m:.5} m"
            );
            assert!(rms_px <= rms_bound_px, "{count} pairs: RMS {rms_px} px");
            assert!(
                floor_m <= floor_bound_m,
                "{count} pairs: floor error {floor_m} m"
            );
        }
    }

    #[test]
    fn fitted_matrix_matches_the_generating_one_and_serialises_as_arrays() {
        let truth = tilted_truth();
        let floor = [
            Point::new(0.2, 0.2),
            Point::new(3.5, 0.3),
            Point::new(3.4, 1.9),
            Point::new(0.3, 2.0),
        ];
        let pairs: Vec<_> = floor
            .iter()
            .map(|f| (truth.image_from_floor(*f).unwrap(), *f))
            .collect();
        let fitted = FloorHomography::fit(&pairs).unwrap();
        let (want, got) = (
            truth.image_from_floor_matrix(),
            fitted.image_from_floor_matrix(),
        );
        for (w, g) in want.iter().flatten().zip(got.iter().flatten()) {
            assert!(
                (w - g).abs() <= 1e-9 * w.abs().max(1.0),
                "{want:?} vs {got:?}"
            );
        }
        let json = serde_json::to_value(fitted).unwrap();
        assert_eq!(json["image_from_floor"].as_array().map(Vec::len), Some(3));
        assert_eq!(
            json["floor_from_image"][2].as_array().map(Vec::len),
            Some(3)
        );
        let back: FloorHomography = serde_json::from_value(json).unwrap();
        assert_eq!(back, fitted);
    }

    #[test]
    fn homography_fitted_to_the_pinhole_model_reproduces_it() {
        let pinhole = PinholeScaling::default();
        let pairs: Vec<_> = [(0.1, 0.1), (3.9, 0.2), (3.8, 2.1), (0.2, 2.0), (2.0, 1.0)]
            .iter()
            .map(|&(x, y)| {
                let f = Point::new(x, y);
                (pinhole.image_from_floor(f), f)
            })
            .collect();
        let fitted = FloorHomography::fit(&pairs).unwrap();
        for px in [
            Point::new(0.0, 720.0),
            Point::new(640.0, 360.0),
            Point::new(1279.0, 1.0),
        ] {
            let d = fitted
                .floor_from_image(px)
                .unwrap()
                .distance(pinhole.floor_from_image(px));
            assert!(d < 1e-9, "{px:?}: {d}");
        }
    }

    #[test]
    fn degenerate_inputs_are_typed_errors_without_panic_or_nan() {
        let truth = tilted_truth();
        let pair = |x: f64, y: f64| {
            let f = Point::new(x, y);
            (truth.image_from_floor(f).unwrap(), f)
        };
        for n in 0..4 {
            let few: Vec<_> = (0..n)
                .map(|k| pair(0.5 + k as f64, 0.5 * k as f64))
                .collect();
            assert_eq!(
                FloorHomography::fit(&few),
                Err(VisionError::NotEnoughReferencePoints(n))
            );
        }
        // Floor points on one line (and so, through a homography, their pixels too).
        let on_a_line: Vec<_> = (0..6)
            .map(|k| pair(0.3 + 0.5 * k as f64, 0.4 + 0.2 * k as f64))
            .collect();
        // Pixels on one line but floor points spread (no homography maps them).
        let pixels_on_a_line: Vec<_> = [(0.2, 0.2), (3.5, 0.3), (3.4, 1.9), (0.3, 2.0)]
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| {
                (
                    Point::new(100.0 + 50.0 * k as f64, 600.0 - 20.0 * k as f64),
                    Point::new(x, y),
                )
            })
            .collect();
        // Four pairs of which three are collinear on both sides: a family of homographies.
        let three_collinear = vec![
            pair(0.5, 0.5),
            pair(1.5, 1.0),
            pair(2.5, 1.5),
            pair(3.0, 0.3),
        ];
        // Nearly collinear: off the line by a nanometre.
        let mut nearly = on_a_line.clone();
        nearly[3].1.y += 1e-9;
        nearly[3].0 = truth.image_from_floor(nearly[3].1).unwrap();
        // Coordinates whose products overflow.
        let huge: Vec<_> = [(1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.0, 0.0)]
            .iter()
            .map(|&(x, y)| (Point::new(1e300 * x, 1e300 * y), Point::new(x, y)))
            .collect();
        let infinite = vec![
            (Point::new(f64::INFINITY, 0.0), Point::new(0.0, 0.0)),
            pair(1.0, 0.0),
            pair(1.0, 1.0),
            pair(0.0, 1.0),
        ];
        for (what, pairs) in [
            ("on a line", on_a_line),
            ("pixels on a line", pixels_on_a_line),
            ("three collinear", three_collinear),
            ("nearly collinear", nearly),
            ("huge", huge),
            ("infinite", infinite),
        ] {
            let result = FloorHomography::fit(&pairs);
            assert!(
                matches!(result, Err(VisionError::DegenerateReference(_))),
                "{what}: {result:?}"
            );
        }
    }
}
