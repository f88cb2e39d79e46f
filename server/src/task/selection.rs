//! Choosing robots for a task: the free robots nearest the pickup, then their order along the
//! route (leader first).
//!
//! Distance for choosing is Euclidean between the robot and the pickup cell's centre by
//! default ([`select_nearest`]): cheap and independent of the planner, and on the thesis's
//! warehouse layouts (open aisles) it ranks robots as A* would in most cases. Where walls make
//! it mislead, the runtime passes its own distance (A* path length over the map with the
//! current reservations) to [`select_nearest_by`].
//!
//! Order: the thesis's experiment 4 collided because robots started in the wrong order for the
//! bidirectional chain; here the server orders them itself. A robot's place along the route is
//! the arc length of its projection on the route polyline; the robot furthest along (nearest
//! the route's goal end) leads, the others follow in decreasing arc length, so no follower has
//! to overtake the robot ahead of it.

use crate::pose::Point;

/// Up to `n` ids of `candidates` in increasing `distance` (ties by id). Candidates whose
/// distance is `None` (unreachable) are left out, so fewer than `n` may come back.
pub fn select_nearest_by(
    candidates: &[(u32, Point)],
    n: usize,
    distance: impl FnMut(u32, Point) -> Option<f64>,
) -> Vec<u32> {
    rank_by(candidates, distance)
        .into_iter()
        .take(n)
        .map(|(_, id, _)| id)
        .collect()
}

/// Every candidate that `distance` reaches, as `(distance, id, position)` in increasing
/// distance (ties by id); those whose distance is `None` or not finite are left out.
pub fn rank_by(
    candidates: &[(u32, Point)],
    mut distance: impl FnMut(u32, Point) -> Option<f64>,
) -> Vec<(f64, u32, Point)> {
    let mut ranked: Vec<(f64, u32, Point)> = candidates
        .iter()
        .filter_map(|&(id, p)| {
            distance(id, p)
                .filter(|d| d.is_finite())
                .map(|d| (d, id, p))
        })
        .collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    ranked
}

/// Up to `n` ids of `candidates` nearest `target` by Euclidean distance (ties by id).
pub fn select_nearest(candidates: &[(u32, Point)], target: Point, n: usize) -> Vec<u32> {
    select_nearest_by(candidates, n, |_, p| Some(p.distance(target)))
}

/// Where `p` projects on the polyline `route`: (arc length from the first point to the
/// projection, distance from `p` to it), both in metres. `None` for an empty route.
pub fn arc_position(route: &[Point], p: Point) -> Option<(f64, f64)> {
    let first = *route.first()?;
    let mut best = (0.0, p.distance(first));
    let mut s0 = 0.0;
    for w in route.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let len2 = dx * dx + dy * dy;
        let len = len2.sqrt();
        let t = if len2 > 0.0 {
            (((p.x - a.x) * dx + (p.y - a.y) * dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = Point::new(a.x + t * dx, a.y + t * dy);
        let d = p.distance(q);
        if d < best.1 {
            best = (s0 + t * len, d);
        }
        s0 += len;
    }
    Some(best)
}

/// The ids of `robots` ordered along `route`: the robot furthest along (nearest the goal end)
/// first — the leader — then decreasing arc length; ties by distance to the route, then id.
/// With an empty route the order is by id.
pub fn order_along_route(robots: &[(u32, Point)], route: &[Point]) -> Vec<u32> {
    let mut placed: Vec<(f64, f64, u32)> = robots
        .iter()
        .map(|&(id, p)| {
            let (s, d) = arc_position(route, p).unwrap_or((0.0, 0.0));
            (s, d, id)
        })
        .collect();
    placed.sort_by(|a, b| {
        b.0.total_cmp(&a.0)
            .then(a.1.total_cmp(&b.1))
            .then(a.2.cmp(&b.2))
    });
    placed.into_iter().map(|(_, _, id)| id).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_robots_are_chosen_in_distance_order() {
        let robots = [
            (1, Point::new(5.0, 0.0)),
            (2, Point::new(1.0, 0.0)),
            (3, Point::new(0.0, 3.0)),
            (4, Point::new(-1.0, 0.0)),
        ];
        assert_eq!(
            select_nearest(&robots, Point::new(0.0, 0.0), 3),
            vec![2, 4, 3]
        );
        assert_eq!(select_nearest(&robots, Point::new(0.0, 0.0), 9).len(), 4);
    }

    #[test]
    fn unreachable_robots_are_skipped() {
        let robots = [(1, Point::new(0.0, 0.0)), (2, Point::new(9.0, 0.0))];
        let got = select_nearest_by(&robots, 2, |id, p| (id != 1).then_some(p.x));
        assert_eq!(got, vec![2]);
    }

    #[test]
    fn leader_is_the_robot_nearest_the_goal_end() {
        // An L-shaped route: (0,0) → (4,0) → (4,3).
        let route = [
            Point::new(0.0, 0.0),
            Point::new(4.0, 0.0),
            Point::new(4.0, 3.0),
        ];
        let robots = [
            (7, Point::new(1.0, 0.1)),  // s ≈ 1
            (8, Point::new(4.1, 2.0)),  // s ≈ 6 (on the second leg)
            (9, Point::new(3.0, -0.2)), // s ≈ 3
        ];
        assert_eq!(order_along_route(&robots, &route), vec![8, 9, 7]);
        let (s, d) = arc_position(&route, Point::new(4.1, 2.0)).unwrap();
        assert!((s - 6.0).abs() < 1e-12 && (d - 0.1).abs() < 1e-12);
        assert_eq!(arc_position(&[], Point::new(0.0, 0.0)), None);
    }
}
