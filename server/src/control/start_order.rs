//! The start-order check: members of a formation must stand along the route in the order
//! of their offsets (largest `δ` in front), or the coupling makes them swap places through
//! each other (the thesis's experiment 4 collided this way and was re-run with robots 2 and
//! 3 swapped by hand).

use crate::pose::Point;

/// A formation whose members do not stand in offset order along the route.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartOrderError {
    /// The route has no points.
    #[error("the route has no points")]
    EmptyRoute,
    /// Positions and offsets differ in length.
    #[error("{positions} positions but {offsets} offsets")]
    Mismatch {
        /// Number of positions.
        positions: usize,
        /// Number of offsets.
        offsets: usize,
    },
    /// Member `behind` should be in front of member `ahead` (its offset is larger) but
    /// stands behind it along the route.
    #[error(
        "member {behind} (offset {behind_offset_m:+.2} m) stands behind member {ahead} (offset {ahead_offset_m:+.2} m) along the route; order the robots along the route by offset (front = largest offset) before starting"
    )]
    OutOfOrder {
        /// The member that should be further ahead.
        behind: usize,
        /// Its offset.
        behind_offset_m: f64,
        /// The member in front of it that should be behind.
        ahead: usize,
        /// Its offset.
        ahead_offset_m: f64,
    },
}

/// Arc length along `route` of `p`'s closest point, metres from the route's first point;
/// points behind the start (projecting before the first segment) get minus their distance
/// to the first point.
pub fn route_arc_length(route: &[Point], p: Point) -> Option<f64> {
    let first = *route.first()?;
    if route.len() == 1 {
        return Some(-p.distance(first));
    }
    let mut best = (f64::INFINITY, 0.0);
    let mut along = 0.0;
    for (k, seg) in route.windows(2).enumerate() {
        let (a, b) = (seg[0], seg[1]);
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let len2 = dx * dx + dy * dy;
        let len = len2.sqrt();
        let raw = if len2 > 0.0 {
            ((p.x - a.x) * dx + (p.y - a.y) * dy) / len2
        } else {
            0.0
        };
        let t = raw.clamp(0.0, 1.0);
        let q = Point::new(a.x + t * dx, a.y + t * dy);
        let d = p.distance(q);
        if d < best.0 {
            let s = if k == 0 && raw <= 0.0 {
                -p.distance(first)
            } else {
                along + t * len
            };
            best = (d, s);
        }
        along += len;
    }
    Some(best.1)
}

/// Member indices ordered front to back along `route` (largest arc length first).
pub fn order_along_route(route: &[Point], positions: &[Point]) -> Vec<usize> {
    let s: Vec<f64> = positions
        .iter()
        .map(|p| route_arc_length(route, *p).unwrap_or(0.0))
        .collect();
    let mut order: Vec<usize> = (0..positions.len()).collect();
    order.sort_by(|&a, &b| s[b].total_cmp(&s[a]).then(a.cmp(&b)));
    order
}

/// `Ok(())` when the members stand along `route` in offset order: every member with a
/// larger offset is ahead of every member with a smaller one.
pub fn check_start_order(
    route: &[Point],
    positions: &[Point],
    offsets_m: &[f64],
) -> Result<(), StartOrderError> {
    if route.is_empty() {
        return Err(StartOrderError::EmptyRoute);
    }
    if positions.len() != offsets_m.len() {
        return Err(StartOrderError::Mismatch {
            positions: positions.len(),
            offsets: offsets_m.len(),
        });
    }
    let order = order_along_route(route, positions);
    for w in order.windows(2) {
        let (front, back) = (w[0], w[1]);
        if offsets_m[back] > offsets_m[front] {
            return Err(StartOrderError::OutOfOrder {
                behind: back,
                behind_offset_m: offsets_m[back],
                ahead: front,
                ahead_offset_m: offsets_m[front],
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn route() -> Vec<Point> {
        vec![
            Point::new(0.0, 0.0),
            Point::new(0.0, -1.0),
            Point::new(1.0, -1.0),
        ]
    }

    #[test]
    fn arc_length_measures_along_the_route_and_behind_it() {
        let r = route();
        assert!((route_arc_length(&r, Point::new(0.0, -0.5)).unwrap() - 0.5).abs() < 1e-12);
        assert!((route_arc_length(&r, Point::new(0.5, -1.0)).unwrap() - 1.5).abs() < 1e-12);
        assert!((route_arc_length(&r, Point::new(0.0, 0.25)).unwrap() + 0.25).abs() < 1e-12);
    }

    #[test]
    fn ordered_members_pass_and_swapped_ones_are_refused() {
        let r = route();
        let positions = [
            Point::new(0.0, 0.0),
            Point::new(0.0, 0.2),
            Point::new(0.0, 0.4),
        ];
        assert_eq!(order_along_route(&r, &positions), vec![0, 1, 2]);
        assert!(check_start_order(&r, &positions, &[0.4, 0.2, 0.0]).is_ok());
        // The thesis's original experiment 4: robot 2 (index 1) at the back, robot 3 middle.
        let swapped = [positions[0], positions[2], positions[1]];
        let err = check_start_order(&r, &swapped, &[0.4, 0.2, 0.0]).unwrap_err();
        assert_eq!(
            err,
            StartOrderError::OutOfOrder {
                behind: 1,
                behind_offset_m: 0.2,
                ahead: 2,
                ahead_offset_m: 0.0
            }
        );
        assert!(err.to_string().contains("before starting"));
        assert_eq!(order_along_route(&r, &swapped), vec![0, 2, 1]);
        assert!(matches!(
            check_start_order(&r, &positions, &[0.0]),
            Err(StartOrderError::Mismatch { .. })
        ));
    }
}
