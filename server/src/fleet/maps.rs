//! The maps the server ships: environments 1 and 2 compiled into the binary, plus every
//! `.map` file in the configured maps directory.

use crate::config::Config;
use crate::fleet::model::{MapView, ShippedMap};
use crate::map::movingai::parse_map;
use crate::map::{Grid, MapError, MapMetadata};

/// The maps compiled into the binary: (file name, map text, sidecar text).
const EMBEDDED_MAPS: &[(&str, &str, &str)] = &[
    (
        "env1.map",
        include_str!("../../../maps/env1.map"),
        include_str!("../../../maps/env1.toml"),
    ),
    (
        "env2.map",
        include_str!("../../../maps/env2.map"),
        include_str!("../../../maps/env2.toml"),
    ),
];

/// Loads the map the config names, or the embedded environment 1.
pub fn load_map(config: &Config) -> Result<Grid, MapError> {
    match &config.map {
        Some(path) => crate::map::load(path),
        None => embedded_map("env1.map"),
    }
}

/// One of the embedded maps by file name (`env1.map`, `env2.map`).
pub fn embedded_map(file: &str) -> Result<Grid, MapError> {
    let (name, text, sidecar) = EMBEDDED_MAPS
        .iter()
        .find(|(f, _, _)| *f == file)
        .copied()
        .unwrap_or(EMBEDDED_MAPS[0]);
    let stem = name.trim_end_matches(".map");
    let mut grid = parse_map(text, stem)?;
    MapMetadata::from_toml(sidecar)?.apply(&mut grid)?;
    Ok(grid)
}

/// The embedded maps plus every loadable `.map` in the config's maps directory.
pub fn shipped_maps(config: &Config) -> Vec<ShippedMap> {
    let mut maps: Vec<ShippedMap> = EMBEDDED_MAPS
        .iter()
        .filter_map(|(file, _, _)| {
            embedded_map(file).ok().map(|g| ShippedMap {
                file: (*file).to_string(),
                map: MapView::from_grid(&g),
            })
        })
        .collect();
    if let Ok(dir) = std::fs::read_dir(&config.maps_dir) {
        let mut files: Vec<_> = dir
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "map"))
            .collect();
        files.sort();
        for path in files {
            let file = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if maps.iter().any(|m| m.file == file) {
                continue;
            }
            if let Ok(g) = crate::map::load(&path) {
                maps.push(ShippedMap {
                    file,
                    map: MapView::from_grid(&g),
                });
            }
        }
    }
    maps
}
