//! The only OpenCV code in Convoy: frames, ArUco detection, marker rendering and warping
//! (for the simulated camera), video capture, overlay drawing and image encoding.
//!
//! Everything OpenCV-typed stays private to this file behind plain functions and opaque
//! types ([`Frame`], [`MarkerDetector`], [`VideoCapture`]), so moving to OpenCV 4.7+
//! (`objdetect::ArucoDetector`) touches this file only.

use super::VisionError;
use super::board::{BoardCalibration, CharucoBoard, CharucoCorner};
use super::camera_model::LensDistortion;
use super::marker::{Dictionary, MarkerCorners, PixelRect};
use super::overlay::{Colour, Shape};
use crate::pose::Point;
use opencv::core::{self, Mat, Point2f, Rect, Scalar, Size, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgcodecs, imgproc, videoio};
use std::path::Path;

impl From<opencv::Error> for VisionError {
    fn from(err: opencv::Error) -> Self {
        VisionError::OpenCv(err.message)
    }
}

type Result<T> = std::result::Result<T, VisionError>;

/// Limits OpenCV's internal worker threads (1 = run detection on the calling thread only,
/// which is fastest for the small search windows of the tracker).
pub fn set_opencv_threads(threads: i32) -> Result<()> {
    core::set_num_threads(threads)?;
    Ok(())
}

/// An image: 8-bit grayscale (camera frames) or 8-bit BGR (overlays).
pub struct Frame {
    mat: Mat,
}

impl Frame {
    /// A grayscale frame of one value.
    pub fn filled(width: u32, height: u32, gray: u8) -> Result<Self> {
        if width == 0 || height == 0 || width > 16384 || height > 16384 {
            return Err(VisionError::BadFrame(format!("size {width}x{height}")));
        }
        let mat = Mat::new_rows_cols_with_default(
            height as i32,
            width as i32,
            core::CV_8UC1,
            Scalar::all(gray as f64),
        )?;
        Ok(Self { mat })
    }

    /// A grayscale frame from row-major bytes.
    pub fn from_gray_bytes(width: u32, height: u32, bytes: &[u8]) -> Result<Self> {
        if bytes.len() != width as usize * height as usize {
            return Err(VisionError::BadFrame(format!(
                "{} bytes for {width}x{height}",
                bytes.len()
            )));
        }
        let mut frame = Self::filled(width, height, 0)?;
        frame.mat.data_bytes_mut()?.copy_from_slice(bytes);
        Ok(frame)
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.mat.cols().max(0) as u32
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.mat.rows().max(0) as u32
    }

    /// Whether the frame has three (BGR) channels.
    pub fn is_color(&self) -> bool {
        self.mat.channels() == 3
    }

    /// A deep copy.
    pub fn try_clone(&self) -> Result<Self> {
        Ok(Self {
            mat: self.mat.try_clone()?,
        })
    }

    /// The grayscale value at a pixel (`None` outside, or for colour frames).
    pub fn gray_at(&self, x: u32, y: u32) -> Option<u8> {
        if self.is_color() || x >= self.width() || y >= self.height() {
            return None;
        }
        self.mat.at_2d::<u8>(y as i32, x as i32).ok().copied()
    }

    /// The grayscale bytes, row-major (`None` for colour frames).
    pub fn gray_bytes(&self) -> Option<&[u8]> {
        if self.is_color() {
            return None;
        }
        self.mat.data_bytes().ok()
    }

    /// Fills a rectangle (clipped to the frame) with one gray value — an occluder.
    pub fn fill_rect(&mut self, rect: PixelRect, gray: u8) -> Result<()> {
        if let Some(r) = rect.clamped(self.width(), self.height()) {
            imgproc::rectangle(
                &mut self.mat,
                Rect::new(r.x, r.y, r.width, r.height),
                Scalar::all(gray as f64),
                imgproc::FILLED,
                imgproc::LINE_8,
                0,
            )?;
        }
        Ok(())
    }

    /// Adds noise: `noise()` is called once per byte and gives its offset in gray levels.
    pub fn add_noise(&mut self, mut noise: impl FnMut() -> f64) -> Result<()> {
        for b in self.mat.data_bytes_mut()? {
            *b = (*b as f64 + noise()).round().clamp(0.0, 255.0) as u8;
        }
        Ok(())
    }

    /// Gaussian blur with standard deviation `sigma` pixels (no-op for `sigma <= 0`).
    pub fn blur(&mut self, sigma: f64) -> Result<()> {
        if sigma.is_nan() || sigma <= 0.0 {
            return Ok(());
        }
        let mut out = Mat::default();
        imgproc::gaussian_blur(
            &self.mat,
            &mut out,
            Size::new(0, 0),
            sigma,
            sigma,
            core::BORDER_REPLICATE,
        )?;
        self.mat = out;
        Ok(())
    }

    /// Writes the frame as an image file (format from the extension, e.g. `.png`).
    pub fn write(&self, path: &Path) -> Result<()> {
        let fail = |message: String| VisionError::Write {
            path: path.display().to_string(),
            message,
        };
        match imgcodecs::imwrite(path, &self.mat, &Vector::new()) {
            Ok(true) => Ok(()),
            Ok(false) => Err(fail("OpenCV could not encode or write it".into())),
            Err(e) => Err(fail(e.message)),
        }
    }

    /// JPEG bytes of the frame at `quality` (1–100).
    pub fn encode_jpeg(&self, quality: u8) -> Result<Vec<u8>> {
        let mut buf = Vector::<u8>::new();
        let params = Vector::from_slice(&[
            imgcodecs::IMWRITE_JPEG_QUALITY,
            quality.clamp(1, 100) as i32,
        ]);
        if !imgcodecs::imencode(".jpg", &self.mat, &mut buf, &params)? {
            return Err(VisionError::BadFrame("JPEG encoding failed".into()));
        }
        Ok(buf.to_vec())
    }

    /// Decodes an encoded image (PNG, JPEG) to grayscale.
    pub fn decode_gray(bytes: &[u8]) -> Result<Self> {
        let buf = Vector::from_slice(bytes);
        let mat = imgcodecs::imdecode(&buf, imgcodecs::IMREAD_GRAYSCALE)?;
        if mat.empty() {
            return Err(VisionError::BadFrame("cannot decode image".into()));
        }
        Ok(Self { mat })
    }

    fn gray_mat(&self) -> Result<std::borrow::Cow<'_, Mat>> {
        if self.is_color() {
            let mut g = Mat::default();
            imgproc::cvt_color(&self.mat, &mut g, imgproc::COLOR_BGR2GRAY, 0)?;
            Ok(std::borrow::Cow::Owned(g))
        } else {
            Ok(std::borrow::Cow::Borrowed(&self.mat))
        }
    }
}

/// Detector parameter sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DetectorTuning {
    /// OpenCV's defaults (the reference full-frame detector).
    OpenCvDefaults,
    /// Tuned for overhead markers of ≈ 20–60 px: one adaptive-threshold window size instead
    /// of three, sub-pixel corner refinement, and a minimum marker perimeter in pixels
    /// ([`MIN_MARKER_PERIMETER_PX`]) rather than as a fraction of the searched image, so that
    /// small search windows do not examine every speck of noise as a candidate.
    Tracking,
}

/// The smallest marker perimeter the tuned detector considers, pixels (a 12 px side; the
/// thesis's 8 cm marker is ≈ 26 px at 1280×720 from 3 m).
pub const MIN_MARKER_PERIMETER_PX: f64 = 48.0;

/// ArUco detection for one dictionary and parameter set.
pub struct MarkerDetector {
    dictionary: core::Ptr<aruco::Dictionary>,
    params: core::Ptr<aruco::DetectorParameters>,
    /// Minimum perimeter in pixels, turned into OpenCV's per-image rate at each call.
    min_perimeter_px: Option<f64>,
}

fn opencv_dictionary(d: Dictionary) -> i32 {
    match d {
        Dictionary::Dict4x4_50 => aruco::DICT_4X4_50,
        Dictionary::Dict4x4_100 => aruco::DICT_4X4_100,
        Dictionary::Dict4x4_250 => aruco::DICT_4X4_250,
        Dictionary::Dict5x5_50 => aruco::DICT_5X5_50,
        Dictionary::Dict5x5_100 => aruco::DICT_5X5_100,
        Dictionary::Dict6x6_50 => aruco::DICT_6X6_50,
        Dictionary::Dict6x6_250 => aruco::DICT_6X6_250,
        Dictionary::ArucoOriginal => aruco::DICT_ARUCO_ORIGINAL,
    }
}

fn dictionary_ptr(d: Dictionary) -> Result<core::Ptr<aruco::Dictionary>> {
    Ok(aruco::get_predefined_dictionary_i32(opencv_dictionary(d))?)
}

impl MarkerDetector {
    /// A detector for `dictionary` with the given parameter set.
    pub fn new(dictionary: Dictionary, tuning: DetectorTuning) -> Result<Self> {
        let mut params = aruco::DetectorParameters::create()?;
        if tuning == DetectorTuning::Tracking {
            params.set_adaptive_thresh_win_size_min(9);
            params.set_adaptive_thresh_win_size_max(9);
            params.set_adaptive_thresh_win_size_step(10);
            params.set_corner_refinement_method(
                aruco::CornerRefineMethod::CORNER_REFINE_SUBPIX as i32,
            );
            params.set_corner_refinement_win_size(3);
            params.set_corner_refinement_max_iterations(20);
            params.set_corner_refinement_min_accuracy(0.02);
            params.set_perspective_remove_pixel_per_cell(4);
            params.set_min_distance_to_border(1);
        }
        Ok(Self {
            dictionary: dictionary_ptr(dictionary)?,
            params,
            min_perimeter_px: (tuning == DetectorTuning::Tracking)
                .then_some(MIN_MARKER_PERIMETER_PX),
        })
    }

    /// OpenCV measures the minimum perimeter as a fraction of the searched image's larger
    /// side; keep it at `min_perimeter_px` whatever the image or window size.
    fn scale_min_perimeter(&mut self, width: i32, height: i32) {
        if let Some(px) = self.min_perimeter_px {
            let side = width.max(height).max(1) as f64;
            self.params
                .set_min_marker_perimeter_rate((px / side).min(4.0));
        }
    }

    /// Detects markers in the whole frame or only inside `window` (clipped to the frame);
    /// corners are returned in full-frame pixels.
    pub fn detect(
        &mut self,
        frame: &Frame,
        window: Option<PixelRect>,
    ) -> Result<Vec<MarkerCorners>> {
        let gray = frame.gray_mat()?;
        let ((corners, ids), (dx, dy)) = match window {
            None => {
                self.scale_min_perimeter(frame.width() as i32, frame.height() as i32);
                (
                    detect_quads(&*gray, &self.dictionary, &self.params)?,
                    (0.0, 0.0),
                )
            }
            Some(w) => {
                let Some(r) = w.clamped(frame.width(), frame.height()) else {
                    return Ok(Vec::new());
                };
                let roi = Mat::roi(&*gray, Rect::new(r.x, r.y, r.width, r.height))?;
                self.scale_min_perimeter(r.width, r.height);
                (
                    detect_quads(&roi, &self.dictionary, &self.params)?,
                    (r.x as f32, r.y as f32),
                )
            }
        };
        let mut out = Vec::with_capacity(ids.len());
        for (id, quad) in ids.iter().zip(corners.iter()) {
            if quad.len() != 4 || id < 0 {
                continue;
            }
            let mut corners_px = [[0.0f32; 2]; 4];
            for (c, p) in corners_px.iter_mut().zip(quad.iter()) {
                *c = [p.x + dx, p.y + dy];
            }
            out.push(MarkerCorners {
                id: id as u32,
                corners_px,
            });
        }
        Ok(out)
    }
}

/// Renders marker `id` as a grayscale image: `cell_px` pixels per bit cell, the black
/// border cell, and `quiet_cells` cells of white quiet zone around it. The image side is
/// `(bits + 2 + 2·quiet_cells) · cell_px`.
pub fn render_marker(
    dictionary: Dictionary,
    id: u32,
    cell_px: u32,
    quiet_cells: u32,
) -> Result<Frame> {
    if id >= dictionary.len() {
        return Err(VisionError::InvalidConfig(format!(
            "marker id {id} is not in {dictionary:?} (0..{})",
            dictionary.len()
        )));
    }
    if cell_px == 0 || cell_px > 64 || quiet_cells > 8 {
        return Err(VisionError::InvalidConfig(format!(
            "marker rendering {cell_px} px/cell, {quiet_cells} quiet cells"
        )));
    }
    let dict = dictionary_ptr(dictionary)?;
    let side = ((dictionary.bits() + 2) * cell_px) as i32;
    let mut marker = Mat::default();
    aruco::draw_marker(&dict, id as i32, side, &mut marker, 1)?;
    let pad = (quiet_cells * cell_px) as i32;
    let mut out = Mat::default();
    core::copy_make_border(
        &marker,
        &mut out,
        pad,
        pad,
        pad,
        pad,
        core::BORDER_CONSTANT,
        Scalar::all(255.0),
    )?;
    Ok(Frame { mat: out })
}

/// Warps the whole of `src` (grayscale) onto the quadrilateral `quad` of `dst` (corners in
/// `src`'s TL, TR, BR, BL order, full-frame pixels), touching only the quadrilateral's
/// bounding box; parts outside `dst` are cut off.
pub fn warp_into(dst: &mut Frame, src: &Frame, quad: &[Point; 4]) -> Result<()> {
    if dst.is_color() || src.is_color() {
        return Err(VisionError::BadFrame(
            "warp_into needs grayscale frames".into(),
        ));
    }
    if quad.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Ok(());
    }
    let extreme = |coord: fn(&Point) -> f64, init: f64, pick: fn(f64, f64) -> f64| {
        quad.iter().map(coord).fold(init, pick)
    };
    let min_x = extreme(|p| p.x, f64::INFINITY, f64::min).floor() - 1.0;
    let min_y = extreme(|p| p.y, f64::INFINITY, f64::min).floor() - 1.0;
    let max_x = extreme(|p| p.x, f64::NEG_INFINITY, f64::max).ceil() + 1.0;
    let max_y = extreme(|p| p.y, f64::NEG_INFINITY, f64::max).ceil() + 1.0;
    if max_x - min_x > 4096.0 || max_y - min_y > 4096.0 {
        return Err(VisionError::BadFrame("warp target is too large".into()));
    }
    let bbox = PixelRect {
        x: min_x as i32,
        y: min_y as i32,
        width: (max_x - min_x) as i32,
        height: (max_y - min_y) as i32,
    };
    let Some(r) = bbox.clamped(dst.width(), dst.height()) else {
        return Ok(());
    };
    let (w, h) = (src.width() as f32, src.height() as f32);
    // Pixel centres: the src image's outer edges are at -0.5 and size - 0.5.
    let src_pts = Vector::from_slice(&[
        Point2f::new(-0.5, -0.5),
        Point2f::new(w - 0.5, -0.5),
        Point2f::new(w - 0.5, h - 0.5),
        Point2f::new(-0.5, h - 0.5),
    ]);
    let dst_pts: Vector<Point2f> = quad
        .iter()
        .map(|p| Point2f::new((p.x - r.x as f64) as f32, (p.y - r.y as f64) as f32))
        .collect();
    let m = imgproc::get_perspective_transform(&src_pts, &dst_pts, core::DECOMP_LU)?;
    let rect = Rect::new(r.x, r.y, r.width, r.height);
    let mut patch = Mat::roi(&dst.mat, rect)?.try_clone()?;
    imgproc::warp_perspective(
        &src.mat,
        &mut patch,
        &m,
        Size::new(r.width, r.height),
        imgproc::INTER_LINEAR,
        core::BORDER_TRANSPARENT,
        Scalar::all(0.0),
    )?;
    let mut target = Mat::roi_mut(&mut dst.mat, rect)?;
    patch.copy_to(&mut target)?;
    Ok(())
}

fn charuco_board_ptr(board: &CharucoBoard) -> Result<core::Ptr<aruco::CharucoBoard>> {
    board.validate()?;
    Ok(aruco::CharucoBoard::create(
        board.squares_x as i32,
        board.squares_y as i32,
        board.square_m as f32,
        board.marker_m as f32,
        &dictionary_ptr(board.dictionary)?,
    )?)
}

/// Renders a ChArUco board as a grayscale image: `px_per_square` pixels per chessboard
/// square and a white margin of `margin_px` pixels around the squares. The image is
/// `(squares_x · px_per_square + 2·margin_px) × (squares_y · px_per_square + 2·margin_px)`.
pub fn render_charuco_board(
    board: &CharucoBoard,
    px_per_square: u32,
    margin_px: u32,
) -> Result<Frame> {
    if !(8..=512).contains(&px_per_square) || margin_px > 4096 {
        return Err(VisionError::InvalidConfig(format!(
            "ChArUco rendering {px_per_square} px per square, {margin_px} px margin"
        )));
    }
    let mut ptr = charuco_board_ptr(board)?;
    let size = Size::new(
        (board.squares_x * px_per_square + 2 * margin_px) as i32,
        (board.squares_y * px_per_square + 2 * margin_px) as i32,
    );
    let mut mat = Mat::default();
    ptr.draw(size, &mut mat, margin_px as i32, 1)?;
    Ok(Frame { mat })
}

/// Finds a ChArUco board's inner chessboard corners in images: its ArUco markers first
/// (OpenCV's default detector parameters, whole image), then the corners between them,
/// interpolated and refined to sub-pixel positions.
pub struct CharucoDetector {
    board: core::Ptr<aruco::CharucoBoard>,
    dictionary: core::Ptr<aruco::Dictionary>,
    params: core::Ptr<aruco::DetectorParameters>,
}

/// OpenCV's `detectMarkers` on `image`: the quads found (corners in `image`'s pixels) and
/// their ids, rejected candidates dropped.
fn detect_quads(
    image: &impl core::ToInputArray,
    dictionary: &core::Ptr<aruco::Dictionary>,
    params: &core::Ptr<aruco::DetectorParameters>,
) -> Result<(Vector<Vector<Point2f>>, Vector<i32>)> {
    let mut corners = Vector::<Vector<Point2f>>::new();
    let mut ids = Vector::<i32>::new();
    let mut rejected = Vector::<Vector<Point2f>>::new();
    aruco::detect_markers(
        image,
        dictionary,
        &mut corners,
        &mut ids,
        params,
        &mut rejected,
    )?;
    Ok((corners, ids))
}

impl CharucoDetector {
    /// A detector for `board` (checked first).
    pub fn new(board: &CharucoBoard) -> Result<Self> {
        Ok(Self {
            board: charuco_board_ptr(board)?,
            dictionary: dictionary_ptr(board.dictionary)?,
            params: aruco::DetectorParameters::create()?,
        })
    }

    /// The board's corners seen in `frame` (none when no marker of the board is found).
    pub fn detect(&mut self, frame: &Frame) -> Result<Vec<CharucoCorner>> {
        let gray = frame.gray_mat()?;
        let (corners, ids) = detect_quads(&*gray, &self.dictionary, &self.params)?;
        if ids.is_empty() {
            return Ok(Vec::new());
        }
        let mut board_corners = Vector::<Point2f>::new();
        let mut board_ids = Vector::<i32>::new();
        aruco::interpolate_corners_charuco_def(
            &corners,
            &ids,
            &*gray,
            &self.board,
            &mut board_corners,
            &mut board_ids,
        )?;
        Ok(board_ids
            .iter()
            .zip(board_corners.iter())
            .filter(|(id, _)| *id >= 0)
            .map(|(id, p)| CharucoCorner {
                id: id as u32,
                pixel: Point::new(p.x as f64, p.y as f64),
            })
            .collect())
    }
}

/// Fits the camera matrix and `k1 k2 p1 p2` (and `k3` when `estimate_k3`; otherwise it
/// stays 0, as OpenCV advises for lenses that are not wide-angle: from views that do not
/// reach the frame's corners a free `k3` bends the image edges) to views of `board` in
/// images of `width_px` × `height_px` (OpenCV's `calibrateCameraCharuco`). Every view needs at least
/// 4 corners (views with fewer are the caller's to leave out); at least 3 views are needed.
pub fn calibrate_charuco(
    board: &CharucoBoard,
    views: &[Vec<CharucoCorner>],
    width_px: u32,
    height_px: u32,
    estimate_k3: bool,
) -> Result<BoardCalibration> {
    if views.len() < 3 {
        return Err(VisionError::InvalidConfig(format!(
            "calibration needs at least 3 views of the board, got {}",
            views.len()
        )));
    }
    if let Some(n) = views.iter().map(Vec::len).find(|n| *n < 4) {
        return Err(VisionError::InvalidConfig(format!(
            "every calibration view needs at least 4 board corners, one has {n}"
        )));
    }
    if width_px == 0 || height_px == 0 {
        return Err(VisionError::BadFrame(format!(
            "size {width_px}x{height_px}"
        )));
    }
    let ptr = charuco_board_ptr(board)?;
    let corners: Vector<Vector<Point2f>> = views
        .iter()
        .map(|v| {
            v.iter()
                .map(|c| Point2f::new(c.pixel.x as f32, c.pixel.y as f32))
                .collect()
        })
        .collect();
    let ids: Vector<Vector<i32>> = views
        .iter()
        .map(|v| v.iter().map(|c| c.id as i32).collect())
        .collect();
    let mut camera_matrix = Mat::default();
    let mut dist_coeffs = Mat::default();
    let mut rvecs = Vector::<Mat>::new();
    let mut tvecs = Vector::<Mat>::new();
    let mut std_intrinsics = Mat::default();
    let mut std_extrinsics = Mat::default();
    let mut per_view = Mat::default();
    let criteria = core::TermCriteria {
        typ: core::TermCriteria_Type::COUNT as i32 + core::TermCriteria_Type::EPS as i32,
        max_count: 100,
        epsilon: f64::EPSILON,
    };
    let rms_px = aruco::calibrate_camera_charuco_extended(
        &corners,
        &ids,
        &ptr,
        Size::new(width_px as i32, height_px as i32),
        &mut camera_matrix,
        &mut dist_coeffs,
        &mut rvecs,
        &mut tvecs,
        &mut std_intrinsics,
        &mut std_extrinsics,
        &mut per_view,
        if estimate_k3 {
            0
        } else {
            opencv::calib3d::CALIB_FIX_K3
        },
        criteria,
    )?;
    let k = |r: i32, c: i32| -> Result<f64> { Ok(*camera_matrix.at_2d::<f64>(r, c)?) };
    let dist: Vec<f64> = (0..dist_coeffs.total() as i32)
        .map(|i| dist_coeffs.at::<f64>(i).copied())
        .collect::<std::result::Result<_, _>>()?;
    let coefficient = |i: usize| dist.get(i).copied().unwrap_or(0.0);
    let view_rms_px = (0..per_view.total() as i32)
        .map(|i| per_view.at::<f64>(i).copied())
        .collect::<std::result::Result<_, _>>()?;
    let lens = LensDistortion {
        f_x: k(0, 0)?,
        f_y: k(1, 1)?,
        c_x: k(0, 2)?,
        c_y: k(1, 2)?,
        k1: coefficient(0),
        k2: coefficient(1),
        p1: coefficient(2),
        p2: coefficient(3),
        k3: coefficient(4),
    };
    Ok(BoardCalibration {
        width_px,
        height_px,
        lens,
        rms_px,
        view_rms_px,
        corners: views.iter().map(Vec::len).sum(),
    })
}

/// A camera or video file opened through OpenCV's videoio.
pub struct VideoCapture {
    cap: videoio::VideoCapture,
    name: String,
}

impl VideoCapture {
    /// Opens a V4L2/USB camera by index at the requested size.
    pub fn open_device(index: u32, width: u32, height: u32, fps: f64) -> Result<Self> {
        let name = format!("/dev/video{index}");
        let mut cap = videoio::VideoCapture::new(index as i32, videoio::CAP_V4L2)
            .map_err(|e| VisionError::SourceUnavailable(format!("{name}: {}", e.message)))?;
        if !cap.is_opened()? {
            return Err(VisionError::SourceUnavailable(name));
        }
        cap.set(videoio::CAP_PROP_FRAME_WIDTH, width as f64)?;
        cap.set(videoio::CAP_PROP_FRAME_HEIGHT, height as f64)?;
        if fps > 0.0 {
            cap.set(videoio::CAP_PROP_FPS, fps)?;
        }
        Ok(Self { cap, name })
    }

    /// Opens a video file (any format the installed backends decode).
    pub fn open_file(path: &Path) -> Result<Self> {
        let name = path.display().to_string();
        if !path.exists() {
            return Err(VisionError::SourceUnavailable(format!(
                "{name}: no such file"
            )));
        }
        let cap = videoio::VideoCapture::from_file(path, videoio::CAP_ANY)
            .map_err(|e| VisionError::SourceUnavailable(format!("{name}: {}", e.message)))?;
        if !cap.is_opened()? {
            return Err(VisionError::SourceUnavailable(name));
        }
        Ok(Self { cap, name })
    }

    /// The next frame as grayscale, `None` at the end of the stream.
    pub fn read_gray(&mut self) -> Result<Option<Frame>> {
        let mut raw = Mat::default();
        if !self.cap.read(&mut raw)? || raw.empty() {
            return Ok(None);
        }
        let mat = match raw.channels() {
            1 => raw,
            3 => {
                let mut g = Mat::default();
                imgproc::cvt_color(&raw, &mut g, imgproc::COLOR_BGR2GRAY, 0)?;
                g
            }
            n => {
                return Err(VisionError::BadFrame(format!(
                    "{}: {n} channels",
                    self.name
                )));
            }
        };
        Ok(Some(Frame { mat }))
    }

    /// The frame rate the source reports (0 if unknown).
    pub fn fps(&self) -> f64 {
        self.cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0)
    }

    /// Device path or file name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// Writes grayscale frames to a video file (MJPG in `.avi`), e.g. to record a replayable clip.
pub struct VideoWriter {
    writer: videoio::VideoWriter,
}

impl VideoWriter {
    /// Creates `path` for `width` × `height` grayscale frames at `fps`.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self> {
        let fourcc = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G')?;
        let writer = videoio::VideoWriter::new(
            path,
            fourcc,
            fps,
            Size::new(width as i32, height as i32),
            false,
        )?;
        if !writer.is_opened()? {
            return Err(VisionError::Write {
                path: path.display().to_string(),
                message: "no video backend could open it".into(),
            });
        }
        Ok(Self { writer })
    }

    /// Appends a frame.
    pub fn write(&mut self, frame: &Frame) -> Result<()> {
        self.writer.write(&frame.mat)?;
        Ok(())
    }
}

fn cv_point(p: Point) -> core::Point {
    core::Point::new(p.x.round() as i32, p.y.round() as i32)
}

fn bgr(c: Colour) -> Scalar {
    Scalar::new(c.b as f64, c.g as f64, c.r as f64, 0.0)
}

fn finite(points: &[Point]) -> bool {
    points
        .iter()
        .all(|p| p.x.is_finite() && p.y.is_finite() && p.x.abs() < 1e6 && p.y.abs() < 1e6)
}

/// The font scale of overlay labels on a frame `width` pixels wide: 1.4 (about 30 px high)
/// on a 1280 px frame, never below 0.6.
fn text_scale(width: i32) -> f64 {
    (f64::from(width) / 900.0).max(0.6)
}

/// Draws overlay shapes on a colour copy of `frame` (Fig. 4.6 of the thesis): filled shapes
/// are blended at 40 % under the outlines, lines, circles, arrows and labels.
pub fn draw_overlay(frame: &Frame, shapes: &[Shape]) -> Result<Frame> {
    let mut out = if frame.is_color() {
        frame.mat.try_clone()?
    } else {
        let mut c = Mat::default();
        imgproc::cvt_color(&frame.mat, &mut c, imgproc::COLOR_GRAY2BGR, 0)?;
        c
    };
    let fills: Vec<&Shape> = shapes
        .iter()
        .filter(|s| matches!(s, Shape::Filled { .. }))
        .collect();
    if !fills.is_empty() {
        let mut layer = out.try_clone()?;
        for s in fills {
            if let Shape::Filled { corners, colour } = s
                && corners.len() >= 3
                && finite(corners)
            {
                {
                    let pts: Vector<core::Point> = corners.iter().map(|p| cv_point(*p)).collect();
                    imgproc::fill_convex_poly(&mut layer, &pts, bgr(*colour), imgproc::LINE_AA, 0)?;
                }
            }
        }
        let mut blended = Mat::default();
        core::add_weighted(&layer, 0.4, &out, 0.6, 0.0, &mut blended, -1)?;
        out = blended;
    }
    for s in shapes {
        match s {
            Shape::Filled { .. } => {}
            Shape::Line {
                from,
                to,
                colour,
                thickness,
            } => {
                if finite(&[*from, *to]) {
                    imgproc::line(
                        &mut out,
                        cv_point(*from),
                        cv_point(*to),
                        bgr(*colour),
                        (*thickness).clamp(1, 20),
                        imgproc::LINE_AA,
                        0,
                    )?;
                }
            }
            Shape::Polygon {
                corners,
                colour,
                thickness,
            } => {
                if corners.len() >= 2 && finite(corners) {
                    let pts: Vector<core::Point> = corners.iter().map(|p| cv_point(*p)).collect();
                    let polys = Vector::<Vector<core::Point>>::from_iter([pts]);
                    imgproc::polylines(
                        &mut out,
                        &polys,
                        true,
                        bgr(*colour),
                        (*thickness).clamp(1, 20),
                        imgproc::LINE_AA,
                        0,
                    )?;
                }
            }
            Shape::Circle {
                centre,
                radius_px,
                colour,
                filled,
            } => {
                if finite(&[*centre]) && radius_px.is_finite() {
                    imgproc::circle(
                        &mut out,
                        cv_point(*centre),
                        radius_px.round().clamp(1.0, 1000.0) as i32,
                        bgr(*colour),
                        if *filled { imgproc::FILLED } else { 2 },
                        imgproc::LINE_AA,
                        0,
                    )?;
                }
            }
            Shape::Arrow {
                from,
                to,
                colour,
                thickness,
            } => {
                if finite(&[*from, *to]) {
                    imgproc::arrowed_line(
                        &mut out,
                        cv_point(*from),
                        cv_point(*to),
                        bgr(*colour),
                        (*thickness).clamp(1, 20),
                        imgproc::LINE_AA,
                        0,
                        0.25,
                    )?;
                }
            }
            Shape::Text { at, text, colour } => {
                if finite(&[*at]) {
                    // Legible where the dashboard shows the frame (a card about 500 px wide
                    // for a 1280 px frame): the font scales with the frame, in the colour
                    // over a dark outline so it reads on the light floor and the dark markers.
                    let scale = text_scale(out.cols());
                    let thickness = (scale * 1.5).round().max(1.0) as i32;
                    for (c, t) in [(Scalar::all(0.0), thickness + 3), (bgr(*colour), thickness)] {
                        imgproc::put_text(
                            &mut out,
                            text,
                            cv_point(*at),
                            imgproc::FONT_HERSHEY_SIMPLEX,
                            scale,
                            c,
                            t,
                            imgproc::LINE_AA,
                            false,
                        )?;
                    }
                }
            }
        }
    }
    Ok(Frame { mat: out })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::overlay::{MARKER_COLOUR, Shape};

    /// A robot's label on a 1280 × 720 frame is about 30 px high: legible once the
    /// dashboard shrinks the frame to its card (it was 0.5 scale, 11 px, 4 px on screen).
    #[test]
    fn overlay_labels_are_drawn_large_enough_to_read_in_the_dashboard() {
        let frame = Frame::filled(1280, 720, 60).expect("frame");
        let label = Shape::Text {
            at: Point::new(600.0, 360.0),
            text: "R3".into(),
            colour: MARKER_COLOUR,
        };
        let drawn = draw_overlay(&frame, &[label]).expect("drawn");
        let jpeg = drawn.encode_jpeg(95).expect("jpeg");
        let gray = Frame::decode_gray(&jpeg).expect("gray");
        let rows: Vec<u32> = (0..gray.height())
            .filter(|&y| (500..760).any(|x| gray.gray_at(x, y).is_some_and(|g| g > 100)))
            .collect();
        let height = rows.last().expect("label pixels") - rows.first().expect("label pixels");
        assert!(height >= 25, "label {height} px high");
    }
}
