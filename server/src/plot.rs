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
    // The map, widened to every recorded position (a robot that left the map is drawn where
    // it went, inside the frame).
    let (mut x0, mut x1, mut y0, mut y1) = (o.x, o.x + w_m, o.y, o.y + h_m);
    for robot in 0..recording.robots() {
        for (_, p) in recording.series(robot) {
            if p.x.is_finite() && p.y.is_finite() {
                (x0, x1) = (x0.min(p.x - 0.02), x1.max(p.x + 0.02));
                (y0, y1) = (y0.min(p.y - 0.02), y1.max(p.y + 0.02));
            }
        }
    }
    // 250 px per metre for the thesis environments, at most ~1400 px wide for big maps.
    let px_per_m = (1400.0 / (x1 - x0)).min(250.0);
    let legend_px = if text { LEGEND_WIDTH_PX } else { 0 };
    let size = (
        ((x1 - x0) * px_per_m) as u32 + 120 + legend_px,
        ((y1 - y0) * px_per_m) as u32 + if text { 110 } else { 40 },
    );
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let (area, legend) = root.split_horizontally(size.0 - legend_px);
    let mut builder = ChartBuilder::on(&area);
    builder.margin(15);
    if text {
        builder
            .caption(title, ("sans-serif", 22))
            .x_label_area_size(35)
            .y_label_area_size(45);
    }
    let mut chart = builder
        .build_cartesian_2d(x0..x1, y0..y1)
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
    let mut entries = Vec::new();
    for robot in 0..recording.robots() {
        let color = PALETTE[robot % PALETTE.len()];
        let pts: Vec<(f64, f64)> = recording
            .series(robot)
            .map(|(_, s)| (s.x, s.y))
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        chart
            .draw_series(segments(&pts, color.stroke_width(2)))
            .map_err(|e| draw_err(path, e))?;
        entries.push(LegendEntry {
            label: recording.labels()[robot].clone(),
            style: color.stroke_width(2),
        });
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
        draw_legend(&legend, &entries, 50).map_err(|e| draw_err(path, e))?;
    }
    root.present().map_err(|e| draw_err(path, e))
}

/// A polyline as its segments, each drawn on its own: plotters joins a wide polyline's
/// segments with mitres, and where a signal steps (or a path turns back) the mitre spikes far
/// out of the data, beyond the panel.
fn segments(
    points: &[(f64, f64)],
    style: ShapeStyle,
) -> impl Iterator<Item = PathElement<(f64, f64)>> + '_ {
    points
        .windows(2)
        .map(move |w| PathElement::new(vec![w[0], w[1]], style))
}

/// Width of the legend column beside a plot, pixels.
const LEGEND_WIDTH_PX: u32 = 150;

/// One line of a legend: a label and the line style it names.
struct LegendEntry {
    label: String,
    style: ShapeStyle,
}

/// Draws `entries` one under the other in `area` (a column beside the plot, so a legend never
/// covers the data), from `top` pixels down.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[LegendEntry],
    top: i32,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    for (k, entry) in entries.iter().enumerate() {
        let y = top + 20 * k as i32;
        area.draw(&PathElement::new(vec![(5, y), (31, y)], entry.style))?;
        area.draw(&Text::new(
            entry.label.clone(),
            (37, y - 7),
            ("sans-serif", 14).into_font().color(&BLACK),
        ))?;
    }
    Ok(())
}

/// A signal of [`RobotSample`] to plot against time.
pub type Signal = (&'static str, fn(&RobotSample) -> f64);

/// One panel of a signal plot: a signal of every robot, and optionally a second one drawn
/// over it (the command after the safety stage over the controller's): the second bold in
/// the robot's colour, the first then thin and pale under it, so it shows only where they
/// part. The second is left out where it equals the first at every sample (no safety stage
/// ran) or was not recorded. (Not dashed: plotters' dashed paths overshoot at steps.)
#[derive(Debug, Clone, Copy)]
pub struct Panel {
    /// The signal.
    pub signal: Signal,
    /// The signal drawn over it; its name is the legend's suffix for both (the first's is
    /// "controller").
    pub beside: Option<Signal>,
}

impl Panel {
    const fn of(signal: Signal) -> Self {
        Self {
            signal,
            beside: None,
        }
    }
}

/// The signal plots the thesis shows, each `(file stem, title, panels)`.
pub fn thesis_panels() -> Vec<(&'static str, &'static str, Vec<Panel>)> {
    vec![
        (
            "velocities",
            "Control inputs: v [m/s] (top), omega [rad/s] (bottom)",
            vec![
                Panel {
                    signal: ("v [m/s]", |s| s.v),
                    beside: Some(("after safety", |s| s.v_safe)),
                },
                Panel {
                    signal: ("omega [rad/s]", |s| s.omega),
                    beside: Some(("after safety", |s| s.omega_safe)),
                },
            ],
        ),
        (
            "errors",
            "Errors: e_x [m], e_y [m], e_theta [rad]",
            vec![
                Panel::of(("e_x [m]", |s| s.e_x)),
                Panel::of(("e_y [m]", |s| s.e_y)),
                Panel::of(("e_theta [rad]", |s| s.e_theta)),
            ],
        ),
        (
            "wheels",
            "Wheel speeds sent: left, right [rad/s]",
            vec![
                Panel::of(("w_l [rad/s]", |s| s.wheel_left)),
                Panel::of(("w_r [rad/s]", |s| s.wheel_right)),
            ],
        ),
    ]
}

/// Draws stacked time plots, one per panel, every robot in each, to a PNG. Time runs from
/// the recording's first sample (a run's own time, whatever clock its rows were stamped
/// with); each panel's range covers all its data, and the legend stands beside the data.
pub fn plot_signals(
    recording: &Recording,
    panels: &[Panel],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    let (Some(&t0), Some(&t_last)) = (recording.times().first(), recording.times().last()) else {
        return Err(PlotError::Empty);
    };
    let t1 = if t_last > t0 { t_last - t0 } else { 1.0 };
    let text = fonts_available();
    let width = 1000 + if text { LEGEND_WIDTH_PX } else { 0 };
    let height = 260 * panels.len().max(1) as u32 + if text { 40 } else { 0 };
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
    let root = if text {
        root.titled(title, ("sans-serif", 20))
            .map_err(|e| draw_err(path, e))?
    } else {
        root
    };
    let areas = root.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let (name, get) = panel.signal;
        let beside = panel
            .beside
            .filter(|(_, other)| differs(recording, get, *other));
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for robot in 0..recording.robots() {
            for (_, s) in recording.series(robot) {
                for v in [Some(get(s)), beside.map(|(_, b)| b(s))]
                    .into_iter()
                    .flatten()
                {
                    if v.is_finite() {
                        lo = lo.min(v);
                        hi = hi.max(v);
                    }
                }
            }
        }
        if !(lo.is_finite() && hi.is_finite()) {
            (lo, hi) = (-1.0, 1.0);
        }
        let pad = ((hi - lo) * 0.05).max(1e-3);
        let (plot_area, legend) = if text {
            area.split_horizontally(width - LEGEND_WIDTH_PX)
        } else {
            area.split_horizontally(width)
        };
        let mut builder = ChartBuilder::on(&plot_area);
        builder.margin(10);
        if text {
            builder
                .caption(name, ("sans-serif", 16))
                .x_label_area_size(30)
                .y_label_area_size(55);
        }
        let mut chart = builder
            .build_cartesian_2d(0.0..t1, lo - pad..hi + pad)
            .map_err(|e| draw_err(path, e))?;
        if text {
            chart
                .configure_mesh()
                .x_desc("time since the start [s]")
                .draw()
                .map_err(|e| draw_err(path, e))?;
        }
        let mut entries = Vec::new();
        for robot in 0..recording.robots() {
            let color = PALETTE[robot % PALETTE.len()];
            let points = |value: fn(&RobotSample) -> f64| {
                recording
                    .series(robot)
                    .map(move |(t, s)| (t - t0, value(s)))
                    .filter(|(_, v)| v.is_finite())
                    .collect::<Vec<_>>()
            };
            let label = recording.labels()[robot].clone();
            let bold = color.stroke_width(2);
            match beside {
                Some((suffix, value)) => {
                    let pale = color.mix(0.5).stroke_width(1);
                    chart
                        .draw_series(segments(&points(get), pale))
                        .map_err(|e| draw_err(path, e))?;
                    chart
                        .draw_series(segments(&points(value), bold))
                        .map_err(|e| draw_err(path, e))?;
                    entries.push(LegendEntry {
                        label: format!("{label} {suffix}"),
                        style: bold,
                    });
                    entries.push(LegendEntry {
                        label: format!("{label} controller"),
                        style: pale,
                    });
                }
                None => {
                    chart
                        .draw_series(segments(&points(get), bold))
                        .map_err(|e| draw_err(path, e))?;
                    entries.push(LegendEntry { label, style: bold });
                }
            }
        }
        if text {
            draw_legend(&legend, &entries, 40).map_err(|e| draw_err(path, e))?;
        }
    }
    root.present().map_err(|e| draw_err(path, e))
}

/// Whether `b` differs from `a` at some sample where `b` was recorded (is finite).
fn differs(recording: &Recording, a: fn(&RobotSample) -> f64, b: fn(&RobotSample) -> f64) -> bool {
    (0..recording.robots()).any(|robot| {
        recording
            .series(robot)
            .any(|(_, s)| b(s).is_finite() && (b(s) - a(s)).abs() > 1e-9)
    })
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

    /// The robot colour's pixels of a PNG, as `(x, y)`.
    fn pixels_of(png: &Path, color: RGBColor) -> (u32, u32, Vec<(u32, u32)>) {
        let image = image::open(png).expect("png").to_rgb8();
        let found = image
            .enumerate_pixels()
            .filter(|(_, _, p)| p.0 == [color.0, color.1, color.2])
            .map(|(x, y, _)| (x, y))
            .collect();
        (image.width(), image.height(), found)
    }

    /// A robot that drove over the map's top edge is drawn inside the frame (widened to it),
    /// not over the margin and title; its legend stands in the column beside the map.
    #[test]
    fn a_path_off_the_map_stays_inside_the_frame_and_the_legend_beside_it() {
        let dir = tempfile::tempdir().unwrap();
        let grid = Grid::new("t", 4, 3).unwrap();
        let (_, h_m) = grid.size_m();
        let mut r = Recording::new(vec!["r1".into()]);
        for k in 0..40 {
            let s = RobotSample {
                x: 0.3 + 0.02 * f64::from(k),
                y: 0.5 + (h_m + 0.3 - 0.5) * f64::from(k) / 39.0,
                ..RobotSample::default()
            };
            r.push(f64::from(k) * 0.1, &[s]).unwrap();
        }
        let file = dir.path().join("paths.png");
        plot_paths(&r, &grid, &[], "paths", &file).unwrap();
        let (width, height, drawn) = pixels_of(&file, PALETTE[0]);
        assert!(!drawn.is_empty());
        let margin = 15;
        assert!(
            drawn
                .iter()
                .all(|&(_, y)| y >= margin && y < height - margin),
            "a robot pixel in the top or bottom margin"
        );
        if fonts_available() {
            let legend_x = width - LEGEND_WIDTH_PX;
            let (in_legend, in_plot): (Vec<_>, Vec<_>) =
                drawn.iter().partition(|&&(x, _)| x >= legend_x);
            assert!(!in_legend.is_empty(), "the legend's line");
            assert!(in_plot.iter().all(|&&(x, _)| x < legend_x - margin));
        }
    }

    /// A signal that steps (as a braked command does) stays inside its panel: no mitre spikes
    /// into the axis labels below it or the title above.
    #[test]
    fn a_stepping_signal_stays_inside_its_panel() {
        let mut r = Recording::new(vec!["r1".into()]);
        // A sawtooth of held values (a command braked step by step, then released), 50 Hz.
        for k in 0..2000 {
            let phase = f64::from((k / 2) % 60);
            let s = RobotSample {
                v: 0.19 - 0.002 * phase,
                ..RobotSample::default()
            };
            r.push(f64::from(k) * 0.02, &[s]).unwrap();
        }
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("v.png");
        let panel = [Panel::of(("v [m/s]", |s| s.v))];
        plot_signals(&r, &panel, "steps", &file).unwrap();
        let (width, height, drawn) = pixels_of(&file, PALETTE[0]);
        let legend_x = width
            - if fonts_available() {
                LEGEND_WIDTH_PX
            } else {
                0
            };
        let (top, bottom) = if fonts_available() {
            // Title (40 px), margin 10, caption; x labels 30 and margin 10 below.
            (50, height - 40)
        } else {
            (10, height - 10)
        };
        let outside: Vec<_> = drawn
            .iter()
            .filter(|&&(x, y)| x < legend_x && !(top..=bottom).contains(&y))
            .collect();
        assert!(!drawn.is_empty());
        assert!(
            outside.is_empty(),
            "{} pixels outside, e.g. {:?}",
            outside.len(),
            outside.first()
        );
    }

    /// Times start at the recording's first sample; the command after the safety stage is
    /// drawn only where it differs from the controller's.
    #[test]
    fn signal_panels_draw_the_safety_command_only_where_it_differs() {
        let mut same = recording();
        let v_safe = |s: &RobotSample| s.v_safe;
        let v = |s: &RobotSample| s.v;
        assert!(differs(&same, v, v_safe), "v_safe 0 where v = sin t");
        let mut copy = Recording::new(vec!["r1".into()]);
        for (t, s) in same.series(0) {
            let s = RobotSample { v_safe: s.v, ..*s };
            copy.push(t + 100.0, &[s]).unwrap();
        }
        assert!(!differs(&copy, v, v_safe), "equal everywhere");
        same = Recording::new(vec!["r1".into()]);
        same.push(
            0.0,
            &[RobotSample {
                v_safe: f64::NAN,
                ..RobotSample::default()
            }],
        )
        .unwrap();
        assert!(!differs(&same, v, v_safe), "not recorded");
        // A recording stamped from t = 100 s plots from 0 like one stamped from 0.
        let dir = tempfile::tempdir().unwrap();
        let (_, title, panels) = thesis_panels().remove(0);
        let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
        let mut from_zero = Recording::new(vec!["r1".into()]);
        for (t, s) in copy.series(0) {
            from_zero.push(t - 100.0, &[*s]).unwrap();
        }
        plot_signals(&copy, &panels, title, &a).unwrap();
        plot_signals(&from_zero, &panels, title, &b).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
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
