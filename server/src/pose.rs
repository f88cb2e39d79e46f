//! Planar poses and angles shared by control, vision and the simulator.
//!
//! World frame: metres, origin at the map's lower-left corner, `x` to the right along the
//! map's columns, `y` up (against the map's rows), `theta` counter-clockwise from `+x`.
//! This is the frame of the thesis's camera model (4.18), whose origin is the image's
//! lower-left corner.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A point on the floor, in metres (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// Metres along the world x axis.
    pub x: f64,
    /// Metres along the world y axis.
    pub y: f64,
}

impl Point {
    /// A point from its coordinates in metres.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean distance to `other`, in metres.
    pub fn distance(self, other: Point) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// A unicycle pose (x, y, θ): position in metres and heading in radians (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Metres along the world x axis.
    pub x: f64,
    /// Metres along the world y axis.
    pub y: f64,
    /// Heading in radians, counter-clockwise from +x, kept in (-π, π].
    pub theta: f64,
}

impl Pose {
    /// A pose; `theta` is wrapped to (-π, π].
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self {
            x,
            y,
            theta: wrap_angle(theta),
        }
    }

    /// The position part of the pose.
    pub fn point(&self) -> Point {
        Point::new(self.x, self.y)
    }
}

/// Wraps an angle to (-π, π] — the thesis's (3.27), `e = (e + π) mod 2π − π`, with the
/// boundary taken so that π maps to π rather than −π.
pub fn wrap_angle(angle: f64) -> f64 {
    if !angle.is_finite() {
        return angle;
    }
    let wrapped = (angle + PI).rem_euclid(2.0 * PI) - PI;
    if wrapped <= -PI {
        wrapped + 2.0 * PI
    } else {
        wrapped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_stays_in_half_open_interval() {
        for k in -20..=20 {
            let a = k as f64 * 0.77;
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(
                ((a - w) / (2.0 * PI)).fract().abs() < 1e-9
                    || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
            );
        }
        assert!((wrap_angle(PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
    }
}
