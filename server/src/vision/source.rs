//! Frame sources behind one trait: a V4L2/USB camera, a video file, the simulated camera
//! ([`crate::sim::camera::SimCamera`]).

use super::VisionError;
use super::aruco::{Frame, VideoCapture};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A frame and the instant it was captured.
pub struct CapturedFrame {
    /// The image (grayscale).
    pub frame: Frame,
    /// When the source produced it.
    pub captured_at: Instant,
}

/// Anything that yields camera frames. Implementations pace themselves (a camera blocks
/// until its next frame; the simulated camera sleeps to its configured rate).
pub trait FrameSource: Send {
    /// The next frame; `Ok(None)` at the end of the stream (a video file that ended).
    fn next_frame(&mut self) -> Result<Option<CapturedFrame>, VisionError>;

    /// A short human-readable name (device path, file name, "simulated").
    fn name(&self) -> String;
}

/// Default camera size (the thesis's Logitech C920 setting).
pub const DEFAULT_CAMERA_SIZE: (u32, u32) = (1280, 720);

/// A V4L2/USB camera through OpenCV's videoio.
pub struct CameraSource {
    capture: VideoCapture,
}

impl CameraSource {
    /// Opens `/dev/video{index}` at `width` × `height` (1280×720 by default) and `fps`.
    pub fn open(index: u32, width: u32, height: u32, fps: f64) -> Result<Self, VisionError> {
        Ok(Self {
            capture: VideoCapture::open_device(index, width, height, fps)?,
        })
    }
}

impl FrameSource for CameraSource {
    fn next_frame(&mut self) -> Result<Option<CapturedFrame>, VisionError> {
        let frame = self.capture.read_gray()?;
        Ok(frame.map(|frame| CapturedFrame {
            frame,
            captured_at: Instant::now(),
        }))
    }

    fn name(&self) -> String {
        self.capture.name().to_string()
    }
}

/// A recorded video replayed as a camera, paced at its own frame rate (or as fast as it
/// decodes when `realtime` is false).
pub struct VideoFileSource {
    capture: VideoCapture,
    path: PathBuf,
    period: Option<Duration>,
    next_due: Option<Instant>,
}

impl VideoFileSource {
    /// Opens a video file.
    pub fn open(path: &Path, realtime: bool) -> Result<Self, VisionError> {
        let capture = VideoCapture::open_file(path)?;
        let fps = capture.fps();
        let period =
            (realtime && fps.is_finite() && fps > 0.0).then(|| Duration::from_secs_f64(1.0 / fps));
        Ok(Self {
            capture,
            path: path.to_path_buf(),
            period,
            next_due: None,
        })
    }
}

impl FrameSource for VideoFileSource {
    fn next_frame(&mut self) -> Result<Option<CapturedFrame>, VisionError> {
        if let (Some(period), Some(due)) = (self.period, self.next_due) {
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            self.next_due = Some(due.max(now) + period);
        } else if let Some(period) = self.period {
            self.next_due = Some(Instant::now() + period);
        }
        let frame = self.capture.read_gray()?;
        Ok(frame.map(|frame| CapturedFrame {
            frame,
            captured_at: Instant::now(),
        }))
    }

    fn name(&self) -> String {
        self.path.display().to_string()
    }
}
