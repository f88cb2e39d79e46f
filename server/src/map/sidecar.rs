//! The map metadata sidecar and loading/saving a map with it.
//!
//! A map `maps/NAME.map` may have a sidecar `maps/NAME.toml` holding what the MovingAI format
//! cannot: the cell side in metres, the world position of the map's lower-left corner and
//! named stations (pickup / drop-off cells, `x` = column, `y` = row). Every key is optional;
//! unknown keys are an error:
//!
//! ```toml
//! cell_size_m = 0.353            # default: the thesis's node side
//! origin_m = { x = 0.0, y = 0.0 } # world position of the lower-left corner
//!
//! [stations]
//! pickup = { x = 0, y = 4 }
//! dropoff = { x = 4, y = 4, kind = "dropoff" }
//! park-1 = { x = 0, y = 0, kind = "parking" }   # idle robots wait here
//! ```

use crate::map::error::MapError;
use crate::map::grid::{Cell, DEFAULT_CELL_SIZE_M, Grid, StationKind};
use crate::map::movingai::{parse_map, write_map};
use crate::pose::Point;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn default_cell_size() -> f64 {
    DEFAULT_CELL_SIZE_M
}

/// The contents of a `NAME.toml` metadata sidecar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapMetadata {
    /// Side of one cell in metres (default 0.353).
    #[serde(default = "default_cell_size")]
    pub cell_size_m: f64,
    /// World position of the map's lower-left corner, metres (default 0, 0).
    #[serde(default)]
    pub origin_m: Point,
    /// Named stations.
    #[serde(default)]
    pub stations: BTreeMap<String, Station>,
}

/// One station of the sidecar: its cell (`x` = column, `y` = row) and what it is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Station {
    /// Column.
    pub x: u32,
    /// Row (MovingAI order: row 0 at the top).
    pub y: u32,
    /// What the station is for (default `other`).
    #[serde(default, skip_serializing_if = "is_other")]
    pub kind: StationKind,
}

fn is_other(kind: &StationKind) -> bool {
    *kind == StationKind::Other
}

impl Default for MapMetadata {
    fn default() -> Self {
        Self {
            cell_size_m: DEFAULT_CELL_SIZE_M,
            origin_m: Point::default(),
            stations: BTreeMap::new(),
        }
    }
}

impl MapMetadata {
    /// The metadata a grid carries.
    pub fn of(grid: &Grid) -> Self {
        Self {
            cell_size_m: grid.cell_size_m(),
            origin_m: grid.origin_m(),
            stations: grid
                .stations()
                .iter()
                .map(|(name, c)| {
                    let station = Station {
                        x: c.x,
                        y: c.y,
                        kind: grid.station_kind(name),
                    };
                    (name.clone(), station)
                })
                .collect(),
        }
    }

    /// Parses a sidecar's TOML text.
    pub fn from_toml(text: &str) -> Result<Self, MapError> {
        toml::from_str(text).map_err(|e| MapError::Metadata(e.message().to_string()))
    }

    /// The sidecar's TOML text.
    pub fn to_toml(&self) -> String {
        // Serialising plain numbers, strings and tables cannot fail.
        toml::to_string(self).unwrap_or_default()
    }

    /// Applies the metadata to a grid; a station outside the map is an error naming it.
    pub fn apply(&self, grid: &mut Grid) -> Result<(), MapError> {
        grid.set_cell_size_m(self.cell_size_m)?;
        grid.set_origin_m(self.origin_m);
        for (name, station) in &self.stations {
            grid.set_station(name.clone(), Cell::new(station.x, station.y))
                .map_err(|e| MapError::Metadata(format!("station `{name}`: {e}")))?;
            grid.set_station_kind(name, station.kind);
        }
        Ok(())
    }
}

/// The sidecar path of a map file: the same path with the extension `toml`.
pub fn sidecar_path(map_path: &Path) -> PathBuf {
    map_path.with_extension("toml")
}

/// Loads a MovingAI `.map` file and, when present, its `NAME.toml` sidecar. The grid is
/// named after the file stem. Errors name the file (and line and column for syntax errors).
pub fn load(path: impl AsRef<Path>) -> Result<Grid, MapError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|error| MapError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut grid = parse_map(&text, &name).map_err(|e| e.in_file(path))?;
    let side = sidecar_path(path);
    match std::fs::read_to_string(&side) {
        Ok(meta) => MapMetadata::from_toml(&meta)
            .and_then(|m| m.apply(&mut grid))
            .map_err(|e| e.in_file(&side))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(error) => return Err(MapError::Io { path: side, error }),
    }
    Ok(grid)
}

/// Writes a grid as `path` (canonical `.map`) plus its sidecar (`path` with extension `toml`).
pub fn save(grid: &Grid, path: impl AsRef<Path>) -> Result<(), MapError> {
    let path = path.as_ref();
    let write = |p: &Path, text: String| {
        std::fs::write(p, text).map_err(|error| MapError::Io {
            path: p.to_path_buf(),
            error,
        })
    };
    write(path, write_map(grid))?;
    write(&sidecar_path(path), MapMetadata::of(grid).to_toml())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn save_and_load_round_trip_with_sidecar() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("depot.map");
        let mut g = Grid::new("depot", 5, 3).unwrap();
        g.set_blocked(Cell::new(2, 1), true).unwrap();
        g.set_cell_size_m(0.5).unwrap();
        g.set_origin_m(Point::new(1.0, -2.0));
        g.set_station("pickup", Cell::new(0, 2)).unwrap();
        save(&g, &path).unwrap();
        assert_eq!(load(&path).unwrap(), g);
    }

    #[test]
    fn sidecar_is_optional_and_checked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plain.map");
        std::fs::write(&path, "type octile\nheight 1\nwidth 2\nmap\n..\n").unwrap();
        let g = load(&path).unwrap();
        assert_eq!(g.cell_size_m(), DEFAULT_CELL_SIZE_M);
        assert_eq!(g.name(), "plain");

        std::fs::write(
            dir.path().join("plain.toml"),
            "[stations]\nfar = { x = 9, y = 0 }\n",
        )
        .unwrap();
        let msg = load(&path).unwrap_err().to_string();
        assert!(msg.contains("plain.toml") && msg.contains("far"), "{msg}");
        std::fs::write(dir.path().join("plain.toml"), "cell_size = 1.0\n").unwrap();
        assert!(load(&path).is_err());
        std::fs::write(dir.path().join("plain.toml"), "cell_size_m = -1.0\n").unwrap();
        assert!(load(&path).is_err());
    }

    #[test]
    fn load_errors_name_file_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.map");
        std::fs::write(&path, "type octile\nheight 1\nwidth 2\nmap\n.?\n").unwrap();
        let msg = load(&path).unwrap_err().to_string();
        assert!(msg.contains("bad.map: line 5, column 2"), "{msg}");
        assert!(load(dir.path().join("missing.map")).is_err());
    }

    #[test]
    fn shipped_thesis_maps_match_the_text() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../maps/");
        let five = load(format!("{dir}thesis-5x5.map")).unwrap();
        assert_eq!(
            (five.width(), five.height(), five.blocked_count()),
            (5, 5, 10)
        );
        // Obstacles {B, C, E, J, L, Q, R, S, W, X}, letters A..Y row by row.
        for letter in "BCEJLQRSWX".bytes() {
            let i = (letter - b'A') as u32;
            assert!(
                five.is_blocked(Cell::new(i % 5, i / 5)),
                "{}",
                letter as char
            );
        }
        let nav = load(format!("{dir}nav-8x15.map")).unwrap();
        assert_eq!(
            (nav.width(), nav.height(), nav.blocked_count()),
            (15, 8, 66)
        );
        // The thesis's start x(0) = 1, y(0) = 6 is the centre of station `start`.
        let start = nav.station("start").unwrap();
        assert!(nav.is_free(start));
        assert_eq!(nav.cell_center_m(start), Point::new(1.0, 6.0));
        assert!(nav.is_free(nav.station("goal").unwrap()));
    }
}
