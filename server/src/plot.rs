//! PNG plots like the thesis figures (paths over the map, v and ω, errors, wheel speeds),
//! drawn with `plotters` from a [`Recording`], independent of how the run was produced.
//!
//! Text needs a TrueType font, loaded at run time from [`FONT_PATH`] (Debian's
//! `fonts-dejavu-core`). Without it the plots are drawn without text rather than failing.

use crate::map::{Cell, Grid};
use crate::pose::Point;
use crate::recording::{Recording, RobotSample};
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// The font used for labels when present.
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Errors drawing a plot.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The recording has no rows.
    #[error("the recording is empty")]
    Empty,
    /// The plotting backend failed (file not writable, …).
    #[error("drawing {path}: {message}")]
    Draw {
        /// The output file.
        path: String,
        /// The backend's message.
        message: String,
    },
}

/// Whether label text can be drawn (registers the font on first call).
pub fn fonts_available() -> bool {
    static LOADED: OnceLock<bool> = OnceLock::new();
    *LOADED.get_or_init(|| match std::fs::read(FONT_PATH) {
        Ok(bytes) => {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
        }
        Err(_) => false,
    })
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
];

fn draw_err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Draws the map (obstacles red, grid blue as in the thesis's overlay), the routes (green
/// points and lines) and every robot's recorded path, to a PNG at `path`.
pub fn plot_paths(
    recording: &Recording,
    grid: &Grid,
    routes: &[Vec<Point>],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    if recording.is_empty() {
        return Err(PlotError::Empty);
    }
    let text = fonts_available();
    let (w_m, h_m) = grid.size_m();
    let o = grid.origin_m();
    // 250 px per metre for the thesis environments, at most ~1400 px wide for big maps.
    let px_per_m = (1400.0 / w_m).min(250.0);
    let size = (
        (w_m * px_per_m) as u32 + 120,
        (h_m * px_per_m) as u32 + if text { 110 } else { 40 },
    );
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(15);
    if text {
        builder
            .caption(title, ("sans-serif", 22))
            .x_label_area_size(35)
            .y_label_area_size(45);
    }
    let mut chart = builder
        .build_cartesian_2d(o.x..o.x + w_m, o.y..o.y + h_m)
        .map_err(|e| draw_err(path, e))?;
    let s = grid.cell_size_m();
    let blocked = (0..grid.height())
        .flat_map(|y| (0..grid.width()).map(move |x| Cell::new(x, y)))
        .filter(|c| grid.is_blocked(*c))
        .map(|c| {
            let p = grid.cell_center_m(c);
            Rectangle::new(
                [
                    (p.x - s / 2.0, p.y - s / 2.0),
                    (p.x + s / 2.0, p.y + s / 2.0),
                ],
                RGBColor(240, 120, 120).filled(),
            )
        });
    chart.draw_series(blocked).map_err(|e| draw_err(path, e))?;
    let grid_lines = (0..=grid.width())
        .map(|x| vec![(o.x + x as f64 * s, o.y), (o.x + x as f64 * s, o.y + h_m)])
        .chain(
            (0..=grid.height())
                .map(|y| vec![(o.x, o.y + y as f64 * s), (o.x + w_m, o.y + y as f64 * s)]),
        )
        .map(|pts| PathElement::new(pts, RGBColor(120, 150, 230)));
    chart
        .draw_series(grid_lines)
        .map_err(|e| draw_err(path, e))?;
    for route in routes {
        let pts: Vec<(f64, f64)> = route.iter().map(|p| (p.x, p.y)).collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                pts.clone(),
                RGBColor(60, 170, 60).stroke_width(1),
            )))
            .map_err(|e| draw_err(path, e))?;
        chart
            .draw_series(
                pts.iter()
                    .map(|p| Circle::new(*p, 3, RGBColor(30, 150, 30).filled())),
            )
            .map_err(|e| draw_err(path, e))?;
    }
    for robot in 0..recording.robots() {
        let color = PALETTE[robot % PALETTE.len()];
        let pts: Vec<(f64, f64)> = recording.series(robot).map(|(_, s)| (s.x, s.y)).collect();
        let series = chart
            .draw_series(std::iter::once(PathElement::new(
                pts.clone(),
                color.stroke_width(2),
            )))
            .map_err(|e| draw_err(path, e))?;
        if text {
            let label = recording.labels()[robot].clone();
            series
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        if let Some(first) = pts.first() {
            chart
                .draw_series(std::iter::once(Circle::new(*first, 5, color.filled())))
                .map_err(|e| draw_err(path, e))?;
        }
    }
    if text {
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .draw()
            .map_err(|e| draw_err(path, e))?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| draw_err(path, e))?;
    }
    root.present().map_err(|e| draw_err(path, e))
}

/// A signal of [`RobotSample`] to plot against time.
pub type Signal = (&'static str, fn(&RobotSample) -> f64);

/// The signal panels the thesis plots, each `(file stem, title, signals)`.
pub fn thesis_panels() -> Vec<(&'static str, &'static str, Vec<Signal>)> {
    vec![
        (
            "velocities",
            "Control inputs: v [m/s] (top), omega [rad/s] (bottom)",
            vec![("v", |s| s.v), ("omega", |s| s.omega)],
        ),
        (
            "errors",
            "Errors: e_x [m], e_y [m], e_theta [rad]",
            vec![
                ("e_x", |s| s.e_x),
                ("e_y", |s| s.e_y),
                ("e_theta", |s| s.e_theta),
            ],
        ),
        (
            "wheels",
            "Wheel speeds: left, right [rad/s]",
            vec![("w_l", |s| s.wheel_left), ("w_r", |s| s.wheel_right)],
        ),
    ]
}

/// Draws stacked time plots, one panel per signal, every robot in each, to a PNG.
pub fn plot_signals(
    recording: &Recording,
    signals: &[Signal],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let (Some(t0), Some(t1)) = (recording.times().first(), recording.times().last()) else {
        return Err(PlotError::Empty);
    };
    let t1 = if *t1 > *t0 { *t1 } else { t0 + 1.0 };
    let text = fonts_available();
    let height = 260 * signals.len().max(1) as u32 + if text { 40 } else { 0 };
    let root = BitMapBackend::new(path, (1000, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let root = if text {
        root.titled(title, ("sans-serif", 22))
            .map_err(|e| draw_err(path, e))?
    } else {
        root
    };
    let panels = root.split_evenly((signals.len().max(1), 1));
    for ((name, get), area) in signals.iter().zip(panels.iter()) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for robot in 0..recording.robots() {
            for (_, s) in recording.series(robot) {
                let v = get(s);
                if v.is_finite() {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
        }
        if !(lo.is_finite() && hi.is_finite()) {
            (lo, hi) = (-1.0, 1.0);
        }
        let pad = ((hi - lo) * 0.05).max(1e-3);
        let mut builder = ChartBuilder::on(area);
        builder.margin(10);
        if text {
            builder
                .caption(*name, ("sans-serif", 16))
                .x_label_area_size(30)
                .y_label_area_size(55);
        }
        let mut chart = builder
            .build_cartesian_2d(*t0..t1, lo - pad..hi + pad)
            .map_err(|e| draw_err(path, e))?;
        if text {
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .draw()
                .map_err(|e| draw_err(path, e))?;
        }
        for robot in 0..recording.robots() {
            let color = PALETTE[robot % PALETTE.len()];
            let series = chart
                .draw_series(LineSeries::new(
                    recording.series(robot).map(|(t, s)| (t, get(s))),
                    color.stroke_width(2),
                ))
                .map_err(|e| draw_err(path, e))?;
            if text {
                series
                    .label(recording.labels()[robot].clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| draw_err(path, e))?;
        }
    }
    root.present().map_err(|e| draw_err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recording() -> Recording {
        let mut r = Recording::new(vec!["r1".into()]);
        for k in 0..50 {
            let t = k as f64 * 0.1;
            let s = RobotSample {
                x: 0.2 + t * 0.1,
                y: 0.5,
                v: t.sin(),
                ..RobotSample::default()
            };
            r.push(t, &[s]).unwrap();
        }
        r
    }

    #[test]
    fn plots_are_written_as_png_files() {
        let dir = tempfile::tempdir().unwrap();
        let mut grid = Grid::new("t", 4, 3).unwrap();
        grid.set_blocked(Cell::new(1, 1), true).unwrap();
        let paths = dir.path().join("paths.png");
        plot_paths(
            &recording(),
            &grid,
            &[vec![Point::new(0.2, 0.5)]],
            "paths",
            &paths,
        )
        .unwrap();
        let signals = dir.path().join("v.png");
        let (_, title, sig) = thesis_panels().remove(0);
        plot_signals(&recording(), &sig, title, &signals).unwrap();
        for p in [paths, signals] {
            let bytes = std::fs::read(&p).unwrap();
            assert_eq!(&bytes[1..4], b"PNG", "{p:?}");
            assert!(bytes.len() > 1000);
        }
    }

    #[test]
    fn empty_recordings_are_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let r = Recording::new(vec!["r1".into()]);
        let grid = Grid::new("t", 2, 2).unwrap();
        assert!(matches!(
            plot_paths(&r, &grid, &[], "x", &dir.path().join("a.png")),
            Err(PlotError::Empty)
        ));
    }
}
