//! Marker tracking: detection in small search windows around each robot's predicted pixel
//! position, with a full-frame search periodically and whenever a tracked marker is lost.
//!
//! A robot is reported only when its marker is detected in *this* frame (in its window or
//! by the full-frame search of the same frame): a lost marker is "not seen", never a stale
//! pose.

use super::VisionError;
use super::aruco::{DetectorTuning, Frame, MarkerDetector};
use super::camera_model::CameraModel;
use super::capture::RobotObservation;
use super::marker::{Dictionary, MarkerCorners, PixelRect, pose_from_corners};
use crate::pose::Point;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Which marker a robot carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerAssignment {
    /// Marker id in the dictionary.
    pub marker_id: u32,
    /// Robot id in the fleet.
    pub robot_id: u32,
}

/// Tracker settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// ArUco dictionary of the robot markers.
    pub dictionary: Dictionary,
    /// Marker id → robot id.
    pub markers: Vec<MarkerAssignment>,
    /// Full-frame search every this many frames (also on loss). 1 = always full frame.
    pub full_search_every: u32,
    /// Search window side as a multiple of the marker's side in pixels (plus the predicted
    /// motion).
    pub window_scale: f64,
    /// While some configured markers are not tracked, search the full frame at least every
    /// this many frames to pick them up again.
    pub reacquire_every: u32,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            dictionary: Dictionary::default(),
            markers: (0..4)
                .map(|i| MarkerAssignment {
                    marker_id: i,
                    robot_id: i + 1,
                })
                .collect(),
            full_search_every: 30,
            window_scale: 2.6,
            reacquire_every: 5,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Track {
    centre_px: Point,
    velocity_px: Point,
    side_px: f64,
}

/// What one frame gave.
#[derive(Debug, Clone, Default)]
pub struct TrackResult {
    /// Robots seen in this frame, by robot id order.
    pub robots: Vec<RobotObservation>,
    /// Whether a full-frame search ran.
    pub full_search: bool,
}

/// The marker tracker (owns its OpenCV detector: `Send`, not `Sync`).
pub struct Tracker {
    detector: MarkerDetector,
    model: CameraModel,
    robot_of_marker: BTreeMap<u32, u32>,
    tracks: BTreeMap<u32, Track>,
    config: TrackerConfig,
    frames: u64,
    frames_since_full: u64,
}

impl Tracker {
    /// A tracker for `config`'s markers seen through `model`.
    pub fn new(config: TrackerConfig, model: CameraModel) -> Result<Self, VisionError> {
        let mut robot_of_marker = BTreeMap::new();
        for m in &config.markers {
            if m.marker_id >= config.dictionary.len() {
                return Err(VisionError::InvalidConfig(format!(
                    "marker id {} is not in {:?}",
                    m.marker_id, config.dictionary
                )));
            }
            if robot_of_marker.insert(m.marker_id, m.robot_id).is_some() {
                return Err(VisionError::InvalidConfig(format!(
                    "marker id {} is assigned twice",
                    m.marker_id
                )));
            }
        }
        if !(config.window_scale.is_finite() && config.window_scale >= 1.5) {
            return Err(VisionError::InvalidConfig(format!(
                "window_scale {} must be at least 1.5",
                config.window_scale
            )));
        }
        Ok(Self {
            detector: MarkerDetector::new(config.dictionary, DetectorTuning::Tracking)?,
            model,
            robot_of_marker,
            tracks: BTreeMap::new(),
            config,
            frames: 0,
            frames_since_full: 0,
        })
    }

    /// The camera model in use.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    /// Replaces the camera model (e.g. after fitting a homography).
    pub fn set_model(&mut self, model: CameraModel) {
        self.model = model;
    }

    /// Forgets all tracks: the next frame is searched in full.
    pub fn reset(&mut self) {
        self.tracks.clear();
    }

    /// Finds the robots in a frame.
    pub fn process(&mut self, frame: &Frame) -> Result<TrackResult, VisionError> {
        let every = self.config.full_search_every.max(1) as u64;
        let missing = self.tracks.len() < self.robot_of_marker.len();
        let periodic = self.frames.is_multiple_of(every)
            || (missing && self.frames_since_full + 1 >= self.config.reacquire_every.max(1) as u64);
        self.frames += 1;
        let mut found: BTreeMap<u32, MarkerCorners> = BTreeMap::new();
        let mut full_search = periodic || self.tracks.is_empty();
        if !full_search {
            for (marker_id, track) in &self.tracks {
                let predicted = Point::new(
                    track.centre_px.x + track.velocity_px.x,
                    track.centre_px.y + track.velocity_px.y,
                );
                let motion = track.velocity_px.x.hypot(track.velocity_px.y);
                let side = track.side_px * self.config.window_scale + 2.0 * motion + 8.0;
                let window = PixelRect {
                    x: (predicted.x - side / 2.0).floor() as i32,
                    y: (predicted.y - side / 2.0).floor() as i32,
                    width: side.ceil() as i32,
                    height: side.ceil() as i32,
                };
                for m in self.detector.detect(frame, Some(window))? {
                    if self.robot_of_marker.contains_key(&m.id) {
                        found.entry(m.id).or_insert(m);
                    }
                }
                if !found.contains_key(marker_id) {
                    full_search = true;
                    break;
                }
            }
        }
        if full_search {
            self.frames_since_full = 0;
            found.clear();
            for m in self.detector.detect(frame, None)? {
                if self.robot_of_marker.contains_key(&m.id) {
                    found.entry(m.id).or_insert(m);
                }
            }
        }
        if !full_search {
            self.frames_since_full += 1;
        }
        let mut tracks = BTreeMap::new();
        let mut robots = Vec::with_capacity(found.len());
        for (marker_id, m) in found {
            let Some(&robot_id) = self.robot_of_marker.get(&marker_id) else {
                continue;
            };
            let Some(pose) = pose_from_corners(&self.model, &m.corners_px) else {
                continue;
            };
            let centre = m.centre_px();
            let velocity = match self.tracks.get(&marker_id) {
                Some(old) => Point::new(centre.x - old.centre_px.x, centre.y - old.centre_px.y),
                None => Point::default(),
            };
            tracks.insert(
                marker_id,
                Track {
                    centre_px: centre,
                    velocity_px: velocity,
                    side_px: m.side_px(),
                },
            );
            robots.push(RobotObservation {
                robot_id,
                marker_id,
                pose,
                corners_px: m.corners_px,
            });
        }
        robots.sort_by_key(|r| r.robot_id);
        self.tracks = tracks;
        Ok(TrackResult {
            robots,
            full_search,
        })
    }
}
