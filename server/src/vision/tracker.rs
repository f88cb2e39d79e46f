//! Marker tracking: detection in small search windows around each robot's predicted pixel
//! position. While some configured marker is not tracked, a sweep searches a few overlapping
//! tiles of the frame per frame until it is found again, so that no single frame pays for a
//! full-frame search once any marker is tracked. The whole frame is searched only while no
//! marker is tracked at all (start-up, camera covered).
//!
//! A robot is reported only when its marker is detected in *this* frame (in its window, an
//! enlarged window after a miss, or a sweep tile of the same frame): a lost marker is "not
//! seen", never a stale pose.

use super::VisionError;
use super::aruco::{DetectorTuning, Frame, MarkerDetector};
use super::camera_model::CameraModel;
use super::marker::RobotObservation;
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
    /// Search window side as a multiple of the marker's side in pixels (plus the predicted
    /// motion). A marker missing from its window is searched once more, in the same frame,
    /// in a window [`LOST_WINDOW_FACTOR`] times as large around its last position.
    pub window_scale: f64,
    /// Side of the square tiles of the re-acquire sweep, pixels (at least 64). Tiles overlap
    /// by a quarter of their side, so every marker up to a quarter of a tile across (64 px
    /// by default; the thesis's 8 cm marker is ≈ 26 px) lies wholly inside some tile.
    pub sweep_tile_px: u32,
    /// Tiles searched per frame while some configured marker is not tracked (at least 1).
    /// A 1280×720 frame has 28 tiles of 256 px: four per frame cover it in 7 frames
    /// (233 ms at 30 fps). Once every configured marker is tracked there is nothing left to
    /// find and the sweep stops.
    pub sweep_tiles_per_frame: u32,
}

/// The enlarged window searched around a marker that is missing from its tracking window
/// (a multiple of that window's side): in the same frame, then in each later frame while the
/// track coasts.
pub const LOST_WINDOW_FACTOR: f64 = 2.5;

/// Frames a lost marker's track is kept (searched in the enlarged window around its last
/// position, as well as by the sweep) before it is forgotten: 0.5 s at 30 fps, covering a
/// hand or a passing object over the marker.
pub const COAST_FRAMES: u32 = 15;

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
            window_scale: 2.6,
            sweep_tile_px: 256,
            sweep_tiles_per_frame: 4,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Track {
    centre_px: Point,
    velocity_px: Point,
    side_px: f64,
    /// Consecutive frames the marker was not found (0 = seen in the last frame).
    missed: u32,
}

/// What one frame gave.
#[derive(Debug, Clone, Default)]
pub struct TrackResult {
    /// Robots seen in this frame, by robot id order.
    pub robots: Vec<RobotObservation>,
    /// Whether a full-frame search ran (only while no marker was tracked).
    pub full_search: bool,
    /// Sweep tiles searched in this frame.
    pub swept_tiles: u32,
}

/// The marker tracker (owns its OpenCV detector: `Send`, not `Sync`).
pub struct Tracker {
    detector: MarkerDetector,
    model: CameraModel,
    robot_of_marker: BTreeMap<u32, u32>,
    tracks: BTreeMap<u32, Track>,
    config: TrackerConfig,
    sweep: Sweep,
}

/// The re-acquire sweep: the frame cut into overlapping square tiles, visited in turn.
#[derive(Debug, Clone, Default)]
struct Sweep {
    /// The frame size the tiles were cut for.
    frame: (u32, u32),
    tiles: Vec<PixelRect>,
    next: usize,
}

impl Sweep {
    /// The next `count` tiles (wrapping) of a `width × height` frame.
    fn take(&mut self, width: u32, height: u32, tile: u32, count: u32) -> Vec<PixelRect> {
        if self.frame != (width, height) {
            self.frame = (width, height);
            self.tiles = tiles(width, height, tile);
            self.next = 0;
        }
        let count = (count as usize).min(self.tiles.len());
        let picked = (0..count)
            .map(|k| self.tiles[(self.next + k) % self.tiles.len()])
            .collect();
        if !self.tiles.is_empty() {
            self.next = (self.next + count) % self.tiles.len();
        }
        picked
    }
}

/// Square tiles of side `tile` covering `width × height`, overlapping by `tile / 4`, row by
/// row (the last row and column are shifted in to end at the frame's edge).
fn tiles(width: u32, height: u32, tile: u32) -> Vec<PixelRect> {
    let starts = |extent: u32| -> Vec<i32> {
        let side = tile.min(extent);
        let step = (tile - tile / 4).max(1);
        let mut v: Vec<i32> = (0..)
            .map(|k| k * step)
            .take_while(|&s| s + side < extent)
            .map(|s| s as i32)
            .collect();
        v.push((extent - side) as i32);
        v
    };
    let (xs, ys) = (starts(width), starts(height));
    let (w, h) = (tile.min(width) as i32, tile.min(height) as i32);
    ys.iter()
        .flat_map(|&y| {
            xs.iter().map(move |&x| PixelRect {
                x,
                y,
                width: w,
                height: h,
            })
        })
        .collect()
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
        if !(64..=4096).contains(&config.sweep_tile_px) {
            return Err(VisionError::InvalidConfig(format!(
                "sweep_tile_px {} must be in 64..=4096",
                config.sweep_tile_px
            )));
        }
        if config.sweep_tiles_per_frame == 0 {
            return Err(VisionError::InvalidConfig(
                "sweep_tiles_per_frame must be at least 1".into(),
            ));
        }
        Ok(Self {
            detector: MarkerDetector::new(config.dictionary, DetectorTuning::Tracking)?,
            model,
            robot_of_marker,
            tracks: BTreeMap::new(),
            config,
            sweep: Sweep::default(),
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
        let mut found: BTreeMap<u32, MarkerCorners> = BTreeMap::new();
        let full_search = self.tracks.is_empty();
        let swept_tiles = if full_search {
            detect_into(&mut self.detector, frame, None, &mut found)?;
            0
        } else {
            for (marker_id, track) in &self.tracks {
                if found.contains_key(marker_id) {
                    continue; // already seen in a neighbour's window
                }
                let predicted = Point::new(
                    track.centre_px.x + track.velocity_px.x,
                    track.centre_px.y + track.velocity_px.y,
                );
                let motion = track.velocity_px.x.hypot(track.velocity_px.y);
                let side = track.side_px * self.config.window_scale + 2.0 * motion + 8.0;
                if track.missed == 0 {
                    let window = square(predicted, side);
                    detect_into(&mut self.detector, frame, Some(window), &mut found)?;
                }
                if !found.contains_key(marker_id) {
                    let wider = square(track.centre_px, side * LOST_WINDOW_FACTOR);
                    detect_into(&mut self.detector, frame, Some(wider), &mut found)?;
                }
            }
            let all_tracked = self.robot_of_marker.keys().all(|m| found.contains_key(m));
            let tiles = if all_tracked {
                Vec::new()
            } else {
                self.sweep.take(
                    frame.width(),
                    frame.height(),
                    self.config.sweep_tile_px,
                    self.config.sweep_tiles_per_frame,
                )
            };
            for tile in &tiles {
                detect_into(&mut self.detector, frame, Some(*tile), &mut found)?;
            }
            tiles.len() as u32
        };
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
                Some(old) if old.missed == 0 => {
                    Point::new(centre.x - old.centre_px.x, centre.y - old.centre_px.y)
                }
                _ => Point::default(),
            };
            tracks.insert(
                marker_id,
                Track {
                    centre_px: centre,
                    velocity_px: velocity,
                    side_px: m.side_px(),
                    missed: 0,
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
        // Markers not found in this frame coast for a while at their last position.
        for (marker_id, old) in &self.tracks {
            if !tracks.contains_key(marker_id) && old.missed + 1 < COAST_FRAMES {
                tracks.insert(
                    *marker_id,
                    Track {
                        velocity_px: Point::default(),
                        missed: old.missed + 1,
                        ..*old
                    },
                );
            }
        }
        self.tracks = tracks;
        Ok(TrackResult {
            robots,
            full_search,
            swept_tiles,
        })
    }
}

/// Detects markers in `window` (or the whole frame) and adds them to `found` (the first
/// detection of each id wins; markers of no configured robot are dropped with the results).
fn detect_into(
    detector: &mut MarkerDetector,
    frame: &Frame,
    window: Option<PixelRect>,
    found: &mut BTreeMap<u32, MarkerCorners>,
) -> Result<(), VisionError> {
    for m in detector.detect(frame, window)? {
        found.entry(m.id).or_insert(m);
    }
    Ok(())
}

/// The square of side `side` pixels centred on `centre`.
fn square(centre: Point, side: f64) -> PixelRect {
    PixelRect {
        x: (centre.x - side / 2.0).floor() as i32,
        y: (centre.y - side / 2.0).floor() as i32,
        width: side.ceil() as i32,
        height: side.ceil() as i32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_tiles_cover_the_frame_with_quarter_overlap() {
        let t = tiles(1280, 720, 256);
        assert_eq!(t.len(), 28, "7 columns x 4 rows");
        // Every pixel is inside some tile, and every 64 px square lies wholly in one.
        for y in (0..720 - 64).step_by(7) {
            for x in (0..1280 - 64).step_by(7) {
                assert!(
                    t.iter().any(|r| r.x <= x
                        && r.y <= y
                        && x + 64 <= r.x + r.width
                        && y + 64 <= r.y + r.height),
                    "64 px square at ({x}, {y}) not inside a tile"
                );
            }
        }
        assert!(
            t.iter()
                .all(|r| r.x >= 0 && r.y >= 0 && r.x + r.width <= 1280 && r.y + r.height <= 720)
        );
        // A frame smaller than a tile is one tile, the whole frame.
        assert_eq!(
            tiles(200, 100, 256),
            vec![PixelRect {
                x: 0,
                y: 0,
                width: 200,
                height: 100
            }]
        );
    }

    #[test]
    fn sweep_visits_every_tile_in_turn_and_wraps() {
        let mut sweep = Sweep::default();
        let mut seen = Vec::new();
        for _ in 0..7 {
            seen.extend(sweep.take(1280, 720, 256, 4));
        }
        assert_eq!(seen, tiles(1280, 720, 256));
        assert_eq!(sweep.take(1280, 720, 256, 1), vec![seen[0]]);
        // A new frame size restarts the sweep on the new tiles.
        assert_eq!(sweep.take(640, 480, 256, 1), vec![tiles(640, 480, 256)[0]]);
    }
}
