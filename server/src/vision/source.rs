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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use crate::sim::camera::{SimCamera, SimCameraConfig, StaticTruth};
    use crate::vision::aruco::VideoWriter;
    use crate::vision::{CameraModel, Tracker, TrackerConfig};
    use std::sync::Arc;

    #[test]
    fn recorded_video_replays_through_the_tracker() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("clip.avi");
        let config = SimCameraConfig {
            paced: false,
            ..SimCameraConfig::default()
        };
        let mut cam = SimCamera::new(config, Arc::new(StaticTruth::default())).unwrap();
        let mut writer = VideoWriter::create(&path, 1280, 720, 30.0).unwrap();
        for k in 0..5 {
            let poses = [(0, Pose::new(1.0 + 0.02 * k as f64, 1.0, 0.3))];
            writer.write(&cam.render(&poses).unwrap()).unwrap();
        }
        drop(writer);
        let mut source = VideoFileSource::open(&path, false).unwrap();
        let mut tracker = Tracker::new(TrackerConfig::default(), CameraModel::default()).unwrap();
        let mut n = 0;
        while let Some(f) = source.next_frame().unwrap() {
            let seen = tracker.process(&f.frame).unwrap();
            let r = seen
                .robots
                .first()
                .expect("marker seen in the replayed frame");
            assert!((r.pose.x - (1.0 + 0.02 * n as f64)).abs() < 0.01, "{r:?}");
            n += 1;
        }
        assert_eq!(n, 5);
    }

    #[test]
    fn missing_sources_are_typed_errors() {
        assert!(matches!(
            VideoFileSource::open(Path::new("/nonexistent/clip.avi"), true),
            Err(VisionError::SourceUnavailable(_))
        ));
        assert!(matches!(
            CameraSource::open(99, 1280, 720, 30.0),
            Err(VisionError::SourceUnavailable(_))
        ));
    }
}
