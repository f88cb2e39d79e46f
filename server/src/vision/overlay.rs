//! The virtual environment drawn over the camera image, as in the thesis's Fig. 4.6: grid,
//! blocked cells, route points and the detected markers with their axes. This module only
//! builds pixel-space [`Shape`]s through the camera model; [`super::aruco::draw_overlay`]
//! draws them.

use super::camera_model::CameraModel;
use super::marker::RobotObservation;
use crate::map::{Cell, Grid};
use crate::pose::Point;

/// An RGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Colour {
    /// Red.
    pub r: u8,
    /// Green.
    pub g: u8,
    /// Blue.
    pub b: u8,
}

impl Colour {
    /// A colour from its components.
    pub const fn rgb(r: u8, g: u8, b: u8) -> Self {
        Self { r, g, b }
    }
}

/// Grid lines.
pub const GRID_COLOUR: Colour = Colour::rgb(0, 170, 255);
/// Blocked cells (blended).
pub const BLOCKED_COLOUR: Colour = Colour::rgb(220, 30, 30);
/// Route points.
pub const ROUTE_COLOUR: Colour = Colour::rgb(30, 200, 30);
/// Marker outline and labels.
pub const MARKER_COLOUR: Colour = Colour::rgb(255, 0, 255);
/// A marker's x axis (its heading).
pub const X_AXIS_COLOUR: Colour = Colour::rgb(255, 40, 40);
/// A marker's y axis.
pub const Y_AXIS_COLOUR: Colour = Colour::rgb(40, 255, 40);

/// One thing to draw, in image pixels.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A straight line.
    Line {
        /// Start.
        from: Point,
        /// End.
        to: Point,
        /// Colour.
        colour: Colour,
        /// Thickness, pixels.
        thickness: i32,
    },
    /// A convex filled polygon, blended under everything else.
    Filled {
        /// Corners in order.
        corners: Vec<Point>,
        /// Colour.
        colour: Colour,
    },
    /// A closed polygon outline.
    Polygon {
        /// Corners in order.
        corners: Vec<Point>,
        /// Colour.
        colour: Colour,
        /// Thickness, pixels.
        thickness: i32,
    },
    /// A circle.
    Circle {
        /// Centre.
        centre: Point,
        /// Radius, pixels.
        radius_px: f64,
        /// Colour.
        colour: Colour,
        /// Filled or outline.
        filled: bool,
    },
    /// An arrow from `from` to `to`.
    Arrow {
        /// Tail.
        from: Point,
        /// Head.
        to: Point,
        /// Colour.
        colour: Colour,
        /// Thickness, pixels.
        thickness: i32,
    },
    /// A text label with its baseline starting at `at`.
    Text {
        /// Baseline start.
        at: Point,
        /// Text.
        text: String,
        /// Colour.
        colour: Colour,
    },
}

/// What to draw over a frame.
#[derive(Debug, Clone, Default)]
pub struct OverlayScene<'a> {
    /// The map: grid lines and blocked cells.
    pub grid: Option<&'a Grid>,
    /// Routes as floor points (metres); each point is drawn as a dot, joined by lines.
    pub routes: Vec<Vec<Point>>,
    /// Detected robots: marker outline, axes and a label.
    pub robots: Vec<RobotObservation>,
    /// Length of the drawn marker axes, metres.
    pub axis_length_m: f64,
}

/// The shapes of a scene, projected through `model`. Floor points that cannot be projected
/// are skipped.
pub fn shapes(model: &CameraModel, scene: &OverlayScene<'_>) -> Vec<Shape> {
    let px = |p: Point| model.image_from_floor(p);
    let mut out = Vec::new();
    if let Some(grid) = scene.grid {
        let o = grid.origin_m();
        let s = grid.cell_size_m();
        let (w, h) = grid.size_m();
        for (i, blocked) in grid.blocked_cells().iter().enumerate() {
            if !blocked {
                continue;
            }
            let cell: Cell = grid.cell_of_index(i);
            let c = grid.cell_center_m(cell);
            let corners: Option<Vec<Point>> = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
                .iter()
                .map(|(dx, dy)| px(Point::new(c.x + dx * s, c.y + dy * s)))
                .collect();
            if let Some(corners) = corners {
                out.push(Shape::Filled {
                    corners,
                    colour: BLOCKED_COLOUR,
                });
            }
        }
        for col in 0..=grid.width() {
            let x = o.x + col as f64 * s;
            if let (Some(a), Some(b)) = (px(Point::new(x, o.y)), px(Point::new(x, o.y + h))) {
                out.push(Shape::Line {
                    from: a,
                    to: b,
                    colour: GRID_COLOUR,
                    thickness: 1,
                });
            }
        }
        for row in 0..=grid.height() {
            let y = o.y + row as f64 * s;
            if let (Some(a), Some(b)) = (px(Point::new(o.x, y)), px(Point::new(o.x + w, y))) {
                out.push(Shape::Line {
                    from: a,
                    to: b,
                    colour: GRID_COLOUR,
                    thickness: 1,
                });
            }
        }
    }
    for route in &scene.routes {
        let points: Vec<Point> = route.iter().filter_map(|p| px(*p)).collect();
        for pair in points.windows(2) {
            out.push(Shape::Line {
                from: pair[0],
                to: pair[1],
                colour: ROUTE_COLOUR,
                thickness: 1,
            });
        }
        for p in points {
            out.push(Shape::Circle {
                centre: p,
                radius_px: 4.0,
                colour: ROUTE_COLOUR,
                filled: true,
            });
        }
    }
    let axis = if scene.axis_length_m > 0.0 {
        scene.axis_length_m
    } else {
        0.1
    };
    for robot in &scene.robots {
        let corners: Vec<Point> = robot
            .corners_px
            .iter()
            .map(|c| Point::new(c[0] as f64, c[1] as f64))
            .collect();
        out.push(Shape::Polygon {
            corners,
            colour: MARKER_COLOUR,
            thickness: 1,
        });
        let p = robot.pose;
        let (s, c) = p.theta.sin_cos();
        if let (Some(o), Some(xe), Some(ye)) = (
            px(p.point()),
            px(Point::new(p.x + axis * c, p.y + axis * s)),
            px(Point::new(p.x - axis * s, p.y + axis * c)),
        ) {
            out.push(Shape::Arrow {
                from: o,
                to: xe,
                colour: X_AXIS_COLOUR,
                thickness: 2,
            });
            out.push(Shape::Arrow {
                from: o,
                to: ye,
                colour: Y_AXIS_COLOUR,
                thickness: 2,
            });
            out.push(Shape::Text {
                at: Point::new(o.x + 8.0, o.y - 8.0),
                text: format!("R{}", robot.robot_id),
                colour: MARKER_COLOUR,
            });
        }
    }
    out
}
