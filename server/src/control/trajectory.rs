//! Consensus trajectory tracking (the thesis's future work 1): the trimmed route becomes a
//! curvature-continuous path, the path is time-parameterised within the wheel limit and a
//! lateral-acceleration bound, and the formation tracks a virtual leader moving along it
//! whose progress the members agree on by consensus over the formation's own graph.
//!
//! # Construction (readings, also in `docs/arch/control.md`)
//!
//! * **Path** ([`SmoothPath`]): every segment of the trimmed route is cut into equal pieces
//!   no longer than `control_spacing_m`; the points (route vertices included) are the
//!   control points of a uniform cubic B-spline, which is C² (curvature-continuous) and lies
//!   in the convex hull of each four consecutive control points: on straight stretches it is
//!   the route itself, and it only rounds the trimmed corners. The control polygon is
//!   extended straight back from the route's start (members with `δ < 0` start behind it)
//!   and straight on past the goal, so the spline passes through both.
//! * **Speed profile** ([`SpeedProfile`]): over the virtual leader's progress `σ`, each
//!   member `i` sits at `s_i = σ + δ_i` (its offset along the path). The speed limit at `σ`
//!   is the smallest over the members of `min(f · a R / (1 + |κ| L / 2), √(a_lat / |κ|))`:
//!   the outer wheel of a robot turning with curvature `κ` at speed `v` spins at
//!   `v (1 + |κ| L / 2) / R`, so it stays at `f · a` (`f` = `speed_fraction`, the rest left
//!   to the feedback), and the lateral acceleration `v² |κ|` stays under `a_lat`. A
//!   forward pass (tangential acceleration `a_t`) and a backward pass (deceleration `a_t`)
//!   from rest to rest give the time-optimal profile under these bounds (a trapezoid on
//!   straight stretches, the curvature limit in corners).
//! * **Virtual leader and consensus** ([`TrajectoryFormation`]): each member `i` holds its
//!   own copy `τ_i` of the virtual leader's clock (progress `σ(τ)` along the profile). Member
//!   0 plays the thesis's leader, the only one connected to the reference (`a_{i,n+1} = 1`
//!   in (2.11)); the others integrate the consensus of (2.11) over the formation's links,
//!   `τ̇_i = r_i + γ Σ_{j ∈ N_i} (τ_j − τ_i)`, with the reference's own rate `r_i`
//!   (`ξ̇^r = f(t, ξ^r)`, §2.4) fed forward. `r_i = 1` unless robot `i` or a neighbour it
//!   hears lags its reference by more than `lag_dead_zone_m`: then the clock slows
//!   linearly and stops at `lag_stop_m` beyond the dead zone, so that, as in the thesis's
//!   CB runs, the front robot waits for a rear one it hears (in CU the leader hears nobody).
//! * **Tracking law** (per member, its reference `(x_r, y_r, θ_r)` the path at `s_i` with
//!   `v_r = σ̇ τ̇_i` and `ω_r = κ v_r`): the thesis's error (3.14) and the regulation law
//!   (3.11)/(3.12) with the reference's velocity fed forward,
//!   `v = v_r cos e_θ + k_x e_x`, `ω = ω_r + k_y v_r sinc(e_θ) e_y + k_θ e_θ`
//!   (the classic tracking form whose Lyapunov function is
//!   `k_y (e_x² + e_y²) / 2 + (1 − cos e_θ)`); gains [`TrackingGains`], not the thesis's,
//!   which are tuned for point regulation.
//! * **Completion**: every clock at the profile's end and every member within
//!   `arrive_m` of its end point; then every command is zero.

use crate::control::error::{RobotError, robot_frame_error};
use crate::control::formation::{Formation, FormationError, FormationSpec, MemberCommand};
use crate::control::regulation::{GainsError, Velocity, check_gain, sinc};
use crate::control::sequencer::Tolerances;
use crate::control::wheels::{WheelParams, WheelSpeeds, unicycle_from_wheels};
use crate::pose::{Point, Pose, wrap_angle};
use serde::{Deserialize, Serialize};

/// How a formation follows its route: the thesis's point regulation or trajectory tracking.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// The thesis's law: the leader regulates to one route point at a time, followers to
    /// their parent ([`Formation`]).
    #[default]
    Regulation,
    /// Consensus tracking of a virtual leader along the smoothed, time-parameterised route
    /// ([`TrajectoryFormation`]).
    Trajectory,
}

/// Gains of the tracking law (see the module docs); all positive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrackingGains {
    /// `k_x`, 1/s: longitudinal error gain.
    pub k_x: f64,
    /// `k_y`, 1/m²: lateral error gain (multiplied by `v_r`).
    pub k_y: f64,
    /// `k_θ`, 1/s: heading error gain.
    pub k_theta: f64,
}

impl Default for TrackingGains {
    /// `k_x = 1` (the thesis's CU `k_x`), `k_y = 60`, `k_θ = 3`: at 0.2 m/s the lateral
    /// error is damped with `ω_n ≈ 1.5 rad/s`, `ζ ≈ 1`.
    fn default() -> Self {
        Self {
            k_x: 1.0,
            k_y: 60.0,
            k_theta: 3.0,
        }
    }
}

/// Settings of trajectory mode (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryParams {
    /// Longest piece of the route between two spline control points, metres.
    pub control_spacing_m: f64,
    /// `f`: the share of the wheel limit the profile may use (the rest is the feedback's).
    pub speed_fraction: f64,
    /// `a_lat`: lateral acceleration bound, m/s².
    pub lateral_accel_m_s2: f64,
    /// `a_t`: tangential acceleration (and deceleration) bound, m/s².
    pub tangential_accel_m_s2: f64,
    /// The tracking law's gains.
    pub gains: TrackingGains,
    /// `γ`: consensus gain on the clocks, 1/s.
    pub consensus_gain: f64,
    /// Tracking error below which a robot does not hold the clock back, metres.
    pub lag_dead_zone_m: f64,
    /// Tracking error beyond the dead zone at which the clock stops, metres.
    pub lag_stop_m: f64,
    /// Distance to its end point within which a member has arrived, metres.
    pub arrive_m: f64,
}

impl Default for TrajectoryParams {
    /// 0.35 m control spacing (about a cell), `f` = 1 (the whole wheel limit: the
    /// saturation keeps `ω / v`, so the feedback still steers), `a_lat` = 0.3 m/s²,
    /// `a_t` = 0.5 m/s², default gains, `γ` = 2 /s, clock held back from 2 cm of lag and
    /// stopped 10 cm beyond, arrival within 3 cm (measured in `docs/benchmark.md`).
    fn default() -> Self {
        Self {
            control_spacing_m: 0.35,
            speed_fraction: 1.0,
            lateral_accel_m_s2: 0.3,
            tangential_accel_m_s2: 0.5,
            gains: TrackingGains::default(),
            consensus_gain: 2.0,
            lag_dead_zone_m: 0.02,
            lag_stop_m: 0.10,
            arrive_m: 0.03,
        }
    }
}

/// Errors building a trajectory.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// The route has fewer than two distinct points.
    #[error("a trajectory needs a route of at least two distinct points")]
    TooShort,
    /// A route point is not finite.
    #[error("route point {0} is not finite")]
    NonFinite(usize),
    /// A setting is not positive and finite (or the speed fraction is above 1).
    #[error("trajectory setting {name} = {value} is invalid")]
    Setting {
        /// The setting.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A tracking gain is not positive.
    #[error("tracking gains: {0}")]
    Gain(GainsError),
    /// The formation spec is invalid.
    #[error(transparent)]
    Formation(#[from] FormationError),
}

impl TrajectoryParams {
    /// `Ok(())` when every setting is positive and finite and `speed_fraction ≤ 1`.
    pub fn validate(&self) -> Result<(), TrajectoryError> {
        for (name, value) in [
            ("control_spacing_m", self.control_spacing_m),
            ("speed_fraction", self.speed_fraction),
            ("lateral_accel_m_s2", self.lateral_accel_m_s2),
            ("tangential_accel_m_s2", self.tangential_accel_m_s2),
            ("consensus_gain", self.consensus_gain),
            ("lag_dead_zone_m", self.lag_dead_zone_m),
            ("lag_stop_m", self.lag_stop_m),
            ("arrive_m", self.arrive_m),
        ] {
            if !(value.is_finite() && value > 0.0) || (name == "speed_fraction" && value > 1.0) {
                return Err(TrajectoryError::Setting { name, value });
            }
        }
        for (name, g) in [
            ("k_x", self.gains.k_x),
            ("k_y", self.gains.k_y),
            ("k_theta", self.gains.k_theta),
        ] {
            check_gain(name, g).map_err(TrajectoryError::Gain)?;
        }
        Ok(())
    }
}

/// One sample of a [`SmoothPath`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathPoint {
    /// Arc length from the path's start, metres.
    pub s: f64,
    /// Position.
    pub point: Point,
    /// Tangent heading, radians.
    pub theta: f64,
    /// Signed curvature `κ`, 1/m (positive turning left).
    pub kappa: f64,
}

/// A curvature-continuous path through a trimmed route (uniform cubic B-spline, densely
/// sampled by arc length).
#[derive(Debug, Clone, PartialEq)]
pub struct SmoothPath {
    samples: Vec<PathPoint>,
    /// Arc length at the route's first point.
    route_start_s: f64,
    /// Arc length at the route's last point.
    route_end_s: f64,
}

/// Samples of the spline per control-point span.
const SAMPLES_PER_SPAN: usize = 16;

impl SmoothPath {
    /// The spline through `waypoints`, extended `extend_back_m` straight back from the first
    /// point (and a few control points on past the last).
    pub fn through(
        waypoints: &[Point],
        control_spacing_m: f64,
        extend_back_m: f64,
    ) -> Result<Self, TrajectoryError> {
        if let Some(k) = waypoints
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(TrajectoryError::NonFinite(k));
        }
        let mut route: Vec<Point> = Vec::with_capacity(waypoints.len());
        for p in waypoints {
            if route.last().is_none_or(|q: &Point| q.distance(*p) > 1e-9) {
                route.push(*p);
            }
        }
        if route.len() < 2 {
            return Err(TrajectoryError::TooShort);
        }
        let h = control_spacing_m;
        let unit = |a: Point, b: Point| {
            let d = a.distance(b);
            Point::new((b.x - a.x) / d, (b.y - a.y) / d)
        };
        let first = unit(route[1], route[0]);
        let last = unit(route[route.len() - 2], route[route.len() - 1]);
        // Straight extensions: enough control points for the spline to reach the ends.
        let back = extend_back_m.max(0.0) + 3.0 * h;
        let pieces = (back / h).ceil() as usize;
        let mut control = Vec::new();
        for k in (1..=pieces).rev() {
            let d = back * k as f64 / pieces as f64;
            control.push(Point::new(
                route[0].x + first.x * d,
                route[0].y + first.y * d,
            ));
        }
        for w in route.windows(2) {
            let (a, b) = (w[0], w[1]);
            let n = (a.distance(b) / h).ceil().max(1.0) as usize;
            for k in 0..n {
                let t = k as f64 / n as f64;
                control.push(Point::new(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)));
            }
        }
        let end = route[route.len() - 1];
        for k in 0..=3 {
            let d = k as f64 * h;
            control.push(Point::new(end.x + last.x * d, end.y + last.y * d));
        }
        let mut samples: Vec<PathPoint> = Vec::new();
        let mut s = 0.0;
        for span in control.windows(4) {
            for k in 0..SAMPLES_PER_SPAN {
                let u = k as f64 / SAMPLES_PER_SPAN as f64;
                let (p, d1, d2) = bspline(span, u);
                if let Some(prev) = samples.last() {
                    s += prev.point.distance(p);
                }
                let speed = d1.x.hypot(d1.y);
                let kappa = if speed > 1e-12 {
                    (d1.x * d2.y - d1.y * d2.x) / speed.powi(3)
                } else {
                    0.0
                };
                samples.push(PathPoint {
                    s,
                    point: p,
                    theta: d1.y.atan2(d1.x),
                    kappa,
                });
            }
        }
        let mut path = Self {
            samples,
            route_start_s: 0.0,
            route_end_s: 0.0,
        };
        path.route_start_s = path.project(route[0], 0.0, f64::INFINITY);
        path.route_end_s = path.project(end, path.length(), f64::INFINITY);
        Ok(path)
    }

    /// Total arc length, metres.
    pub fn length(&self) -> f64 {
        self.samples.last().map_or(0.0, |p| p.s)
    }

    /// Arc length at the route's first point.
    pub fn route_start_s(&self) -> f64 {
        self.route_start_s
    }

    /// Arc length at the route's last point.
    pub fn route_end_s(&self) -> f64 {
        self.route_end_s
    }

    /// The samples, in order.
    pub fn samples(&self) -> &[PathPoint] {
        &self.samples
    }

    /// The path at arc length `s` (clamped), interpolated between samples.
    pub fn at(&self, s: f64) -> PathPoint {
        let s = s.clamp(0.0, self.length());
        let k = self.samples.partition_point(|p| p.s < s);
        let (Some(b), Some(a)) = (
            self.samples.get(k),
            k.checked_sub(1).and_then(|j| self.samples.get(j)),
        ) else {
            return self.samples.get(k).copied().unwrap_or(PathPoint {
                s,
                point: Point::default(),
                theta: 0.0,
                kappa: 0.0,
            });
        };
        let len = b.s - a.s;
        let t = if len > 0.0 { (s - a.s) / len } else { 0.0 };
        PathPoint {
            s,
            point: Point::new(
                a.point.x + t * (b.point.x - a.point.x),
                a.point.y + t * (b.point.y - a.point.y),
            ),
            theta: a.theta + t * wrap_angle(b.theta - a.theta),
            kappa: a.kappa + t * (b.kappa - a.kappa),
        }
    }

    /// Arc length of the point of the path nearest `p` within `window` of `near` (the
    /// nearest sample, refined on the chords to its neighbours).
    pub fn project(&self, p: Point, near: f64, window: f64) -> f64 {
        let lo = self.samples.partition_point(|q| q.s < near - window);
        let hi = self.samples.partition_point(|q| q.s <= near + window);
        let Some(k) = (lo..hi.max(lo)).min_by(|&a, &b| {
            self.samples[a]
                .point
                .distance(p)
                .total_cmp(&self.samples[b].point.distance(p))
        }) else {
            return near;
        };
        let mut best = (self.samples[k].point.distance(p), self.samples[k].s);
        for (a, b) in [(k.wrapping_sub(1), k), (k, k + 1)] {
            let (Some(a), Some(b)) = (self.samples.get(a), self.samples.get(b)) else {
                continue;
            };
            let (dx, dy) = (b.point.x - a.point.x, b.point.y - a.point.y);
            let len2 = dx * dx + dy * dy;
            if len2 <= 0.0 {
                continue;
            }
            let t = (((p.x - a.point.x) * dx + (p.y - a.point.y) * dy) / len2).clamp(0.0, 1.0);
            let q = Point::new(a.point.x + t * dx, a.point.y + t * dy);
            let d = q.distance(p);
            if d < best.0 {
                best = (d, a.s + t * (b.s - a.s));
            }
        }
        best.1
    }
}

/// Position, first and second derivative of a uniform cubic B-spline span at `u ∈ [0, 1)`.
fn bspline(c: &[Point], u: f64) -> (Point, Point, Point) {
    let u2 = u * u;
    let u3 = u2 * u;
    let w = [
        (1.0 - u).powi(3) / 6.0,
        (3.0 * u3 - 6.0 * u2 + 4.0) / 6.0,
        (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) / 6.0,
        u3 / 6.0,
    ];
    let d = [
        -0.5 * (1.0 - u).powi(2),
        1.5 * u2 - 2.0 * u,
        -1.5 * u2 + u + 0.5,
        0.5 * u2,
    ];
    let dd = [1.0 - u, 3.0 * u - 2.0, -3.0 * u + 1.0, u];
    let comb = |w: &[f64; 4]| {
        Point::new(
            w.iter().zip(c).map(|(w, p)| w * p.x).sum(),
            w.iter().zip(c).map(|(w, p)| w * p.y).sum(),
        )
    };
    (comb(&w), comb(&d), comb(&dd))
}

/// The virtual leader's speed over its progress `σ` and the time it takes (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedProfile {
    sigma_start: f64,
    ds: f64,
    /// Speed at each grid point, m/s.
    v: Vec<f64>,
    /// Time at each grid point, s.
    t: Vec<f64>,
}

/// Grid step of the speed profile, metres.
const PROFILE_DS_M: f64 = 0.005;

impl SpeedProfile {
    /// The time-optimal profile from rest at `sigma_start` to rest at `sigma_end` for
    /// members at offsets `offsets` (each with its wheels) along `path`.
    pub fn plan(
        path: &SmoothPath,
        sigma_start: f64,
        sigma_end: f64,
        members: &[(f64, WheelParams)],
        params: &TrajectoryParams,
    ) -> Self {
        let span = (sigma_end - sigma_start).max(0.0);
        let n = ((span / PROFILE_DS_M).ceil() as usize).max(1);
        let ds = span / n as f64;
        let limit = |sigma: f64| {
            members
                .iter()
                .map(|(offset, wheel)| {
                    let kappa = path.at(sigma + offset).kappa.abs();
                    let wheel_v = params.speed_fraction * wheel.max_speed_m_s()
                        / (1.0 + kappa * wheel.track_m / 2.0);
                    let lateral = if kappa > 1e-9 {
                        (params.lateral_accel_m_s2 / kappa).sqrt()
                    } else {
                        f64::INFINITY
                    };
                    wheel_v.min(lateral)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let mut v: Vec<f64> = (0..=n)
            .map(|k| limit(sigma_start + k as f64 * ds))
            .collect();
        v[0] = 0.0;
        v[n] = 0.0;
        let a = params.tangential_accel_m_s2;
        for k in 1..=n {
            v[k] = v[k].min((v[k - 1].powi(2) + 2.0 * a * ds).sqrt());
        }
        for k in (0..n).rev() {
            v[k] = v[k].min((v[k + 1].powi(2) + 2.0 * a * ds).sqrt());
        }
        let mut t = vec![0.0; n + 1];
        for k in 1..=n {
            let mean = 0.5 * (v[k - 1] + v[k]);
            t[k] = t[k - 1] + if mean > 0.0 { ds / mean } else { 0.0 };
        }
        Self {
            sigma_start,
            ds,
            v,
            t,
        }
    }

    /// Duration from rest to rest, seconds.
    pub fn duration_s(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }

    /// Largest speed of the profile, m/s.
    pub fn peak_speed_m_s(&self) -> f64 {
        self.v.iter().copied().fold(0.0, f64::max)
    }

    /// Progress `σ(τ)` and speed `σ̇(τ)` at clock time `tau` (clamped to the profile);
    /// uniform acceleration between grid points.
    pub fn at_time(&self, tau: f64) -> (f64, f64) {
        let n = self.v.len() - 1;
        let tau = tau.clamp(0.0, self.duration_s());
        let k = self.t.partition_point(|t| *t <= tau).clamp(1, n.max(1)) - 1;
        if n == 0 {
            return (self.sigma_start, 0.0);
        }
        let (v0, v1) = (self.v[k], self.v[k + 1]);
        let acc = (v1 * v1 - v0 * v0) / (2.0 * self.ds);
        let dt = tau - self.t[k];
        let speed = (v0 + acc * dt).max(0.0);
        let sigma = self.sigma_start + k as f64 * self.ds + (v0 * dt + 0.5 * acc * dt * dt);
        (
            sigma.min(self.sigma_start + (k + 1) as f64 * self.ds),
            speed,
        )
    }
}

/// A formation tracking a virtual leader along its smoothed route (module docs). Same
/// members, links, offsets and tolerances as [`Formation`]; the members' regulation gains
/// are not used (the tracking law has its own, [`TrajectoryParams::gains`]).
#[derive(Debug, Clone)]
pub struct TrajectoryFormation {
    graph: Formation,
    params: TrajectoryParams,
    path: SmoothPath,
    /// Planned at the first tick, from where member 0 stands.
    profile: Option<SpeedProfile>,
    /// Each member's copy `τ_i` of the virtual leader's clock.
    clock: Vec<f64>,
    /// Each member's distance to its reference at the last tick (what it sends its
    /// neighbours).
    lag: Vec<f64>,
    complete: bool,
}

impl TrajectoryFormation {
    /// Validates the spec (as [`Formation::new`]) and the settings, and smooths the route.
    pub fn new(
        spec: FormationSpec,
        waypoints: Vec<Point>,
        params: TrajectoryParams,
    ) -> Result<Self, TrajectoryError> {
        params.validate()?;
        let behind = spec
            .members
            .iter()
            .map(|m| m.offset_m)
            .fold(0.0f64, |a, o| a.max(-o));
        let ahead = spec
            .members
            .iter()
            .map(|m| m.offset_m)
            .fold(0.0f64, f64::max);
        let path = SmoothPath::through(&waypoints, params.control_spacing_m, behind + ahead + 0.5)?;
        let graph = Formation::new(spec, waypoints)?;
        let n = graph.len();
        Ok(Self {
            graph,
            params,
            path,
            profile: None,
            clock: vec![0.0; n],
            lag: vec![0.0; n],
            complete: false,
        })
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        self.graph.len()
    }

    /// Always false: a formation has at least one member.
    pub fn is_empty(&self) -> bool {
        self.graph.is_empty()
    }

    /// The smoothed path (the reference trajectory's geometry).
    pub fn path(&self) -> &SmoothPath {
        &self.path
    }

    /// The speed profile, once the first tick has planned it.
    pub fn profile(&self) -> Option<&SpeedProfile> {
        self.profile.as_ref()
    }

    /// The members' graph, specs and tolerances (as a regulation [`Formation`]).
    pub fn graph(&self) -> &Formation {
        &self.graph
    }

    /// The sequencing tolerances.
    pub fn tolerances(&self) -> Tolerances {
        self.graph.tolerances()
    }

    /// Each member's copy of the virtual leader's clock, seconds.
    pub fn clocks(&self) -> &[f64] {
        &self.clock
    }

    /// Every clock at the end and every member arrived: all commands are zero.
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    fn offset(&self, i: usize) -> f64 {
        self.graph.members()[i].offset_m
    }

    /// One control tick of `dt` seconds: one pose per member in, one command per member out.
    pub fn step_into(
        &mut self,
        poses: &[Pose],
        dt: f64,
        out: &mut [MemberCommand],
    ) -> Result<(), FormationError> {
        let n = self.len();
        if poses.len() != n || out.len() != n {
            return Err(FormationError::Arity {
                expected: n,
                poses: poses.len(),
                outputs: out.len(),
            });
        }
        if self.complete {
            out.fill(MemberCommand::default());
            return Ok(());
        }
        if self.profile.is_none() {
            // The virtual leader starts where member 0 stands, less its offset; the front
            // member ends on the route's last point.
            let s0 = self
                .path
                .project(poses[0].point(), self.path.route_start_s(), f64::INFINITY);
            let front = (0..n).map(|i| self.offset(i)).fold(f64::MIN, f64::max);
            let members: Vec<(f64, WheelParams)> = self
                .graph
                .members()
                .iter()
                .map(|m| (m.offset_m, m.wheel))
                .collect();
            let start = s0 - self.offset(0);
            let end = self.path.route_end_s() - front;
            self.profile = Some(SpeedProfile::plan(
                &self.path,
                start,
                end.max(start),
                &members,
                &self.params,
            ));
        }
        let Some(profile) = self.profile.as_ref() else {
            return Ok(());
        };
        let end = profile.duration_s();
        let p = &self.params;
        let mut all_arrived = true;
        let mut rates = [0.0f64; 16];
        let mut spill;
        let rates: &mut [f64] = if n <= rates.len() {
            &mut rates[..n]
        } else {
            spill = vec![0.0; n];
            &mut spill
        };
        for (i, rate) in rates.iter_mut().enumerate() {
            // r_i: held back by its own lag and its neighbours'.
            let worst = self
                .graph
                .neighbours_of(i)
                .iter()
                .map(|&j| self.lag[j])
                .fold(self.lag[i], f64::max);
            let hold = ((worst - p.lag_dead_zone_m) / p.lag_stop_m).clamp(0.0, 1.0);
            let own = if self.clock[i] < end { 1.0 - hold } else { 0.0 };
            let agree: f64 = self
                .graph
                .neighbours_of(i)
                .iter()
                .map(|&j| self.clock[j] - self.clock[i])
                .sum();
            *rate = (own + p.consensus_gain * agree).max(0.0);
        }
        for i in 0..n {
            let pose = poses[i];
            let (sigma, sigma_dot) = profile.at_time(self.clock[i]);
            let r = self.path.at(sigma + self.offset(i));
            let v_r = sigma_dot * rates[i];
            let omega_r = r.kappa * v_r;
            let e = robot_frame_error(&pose, &Pose::new(r.point.x, r.point.y, r.theta));
            let dist = e.x.hypot(e.y);
            // Lag: how far the robot is behind its reference along the path's tangent (a
            // robot beside or ahead of its reference does not hold the clock back).
            let behind =
                (r.point.x - pose.x) * r.theta.cos() + (r.point.y - pose.y) * r.theta.sin();
            self.lag[i] = if behind.is_finite() {
                behind.max(0.0)
            } else {
                f64::INFINITY
            };
            if !(self.clock[i] >= end && dist < p.arrive_m) {
                all_arrived = false;
            }
            let g = p.gains;
            let cmd = Velocity {
                v: v_r * e.theta.cos() + g.k_x * e.x,
                omega: omega_r + g.k_y * v_r * sinc(e.theta) * e.y + g.k_theta * e.theta,
            };
            let wheel = self.graph.members()[i].wheel;
            let (wheels, saturated) = wheel.saturated_wheels(cmd);
            let applied = unicycle_from_wheels(&wheel, wheels);
            out[i] = MemberCommand {
                v: applied.v,
                omega: applied.omega,
                error: RobotError { ..e },
                wheels,
                saturated,
            };
        }
        for (clock, rate) in self.clock.iter_mut().zip(rates.iter()) {
            *clock = (*clock + rate * dt).min(end);
        }
        if all_arrived {
            self.complete = true;
            for slot in out.iter_mut() {
                slot.v = 0.0;
                slot.omega = 0.0;
                slot.wheels = WheelSpeeds::default();
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::formation::{Coupling, MemberSpec};
    use crate::control::regulation::Gains;

    /// A one-cell corridor with two right-angle corners, trimmed as Algorithm 3 does
    /// (`des` = 0.1 m on 0.353 m cells).
    fn route() -> Vec<Point> {
        vec![
            Point::new(0.0, 0.0),
            Point::new(0.0, -0.959),
            Point::new(0.1, -1.059),
            Point::new(0.959, -1.059),
            Point::new(1.059, -0.959),
            Point::new(1.059, 0.0),
        ]
    }

    fn distance_to_polyline(line: &[Point], p: Point) -> f64 {
        crate::task::arc_position(line, p).map_or(f64::INFINITY, |(_, d)| d)
    }

    #[test]
    fn the_path_passes_through_both_ends_keeps_near_the_route_and_has_continuous_curvature() {
        let r = route();
        let path = SmoothPath::through(&r, 0.35, 0.5).unwrap();
        let start = path.at(path.route_start_s());
        let end = path.at(path.route_end_s());
        assert!(start.point.distance(r[0]) < 1e-3, "{start:?}");
        assert!(end.point.distance(r[5]) < 1e-3, "{end:?}");
        // Straight back from the start for the members behind it.
        assert!(path.route_start_s() > 0.5);
        let mut worst: f64 = 0.0;
        let mut jump: f64 = 0.0;
        for w in path.samples().windows(2) {
            if w[0].s >= path.route_start_s() && w[0].s <= path.route_end_s() {
                worst = worst.max(distance_to_polyline(&r, w[0].point));
            }
            jump = jump.max((w[1].kappa - w[0].kappa).abs());
        }
        // It only rounds the trimmed corners (less than 3 cm off them) and its curvature
        // changes by small steps between 2 cm samples (C²: no jump at the joints; measured
        // 0.82 1/m against a peak of several 1/m).
        assert!(worst < 0.03, "off the route by {worst}");
        assert!(jump < 1.2, "curvature jumps by {jump} 1/m");
        let peak = path
            .samples()
            .iter()
            .map(|p| p.kappa.abs())
            .fold(0.0, f64::max);
        assert!(peak > 1.0 && peak < 10.0, "peak curvature {peak}");
    }

    #[test]
    fn the_profile_keeps_every_member_within_the_wheel_limit_and_the_lateral_bound() {
        let path = SmoothPath::through(&route(), 0.35, 0.5).unwrap();
        let params = TrajectoryParams::default();
        let wheel = WheelParams::default();
        let members = [(0.0, wheel), (-0.25, wheel)];
        let start = path.route_start_s();
        let end = path.route_end_s();
        let profile = SpeedProfile::plan(&path, start, end, &members, &params);
        let top = wheel.max_speed_m_s();
        assert!((profile.peak_speed_m_s() - top).abs() < 1e-3);
        assert_eq!(profile.at_time(0.0), (start, 0.0));
        let duration = profile.duration_s();
        assert!(duration > (end - start) / top, "{duration}");
        let (last, rest) = profile.at_time(duration);
        assert!((last - end).abs() < 1e-6 && rest.abs() < 1e-6);
        let mut t = 0.0;
        while t < duration {
            let (sigma, v) = profile.at_time(t);
            for (offset, wheel) in &members {
                let kappa = path.at(sigma + offset).kappa.abs();
                let outer = v * (1.0 + kappa * wheel.track_m / 2.0) / wheel.radius_m;
                assert!(
                    outer <= wheel.max_wheel_rad_s + 0.05,
                    "t {t}: {outer} rad/s"
                );
                assert!(v * v * kappa <= params.lateral_accel_m_s2 + 0.02, "t {t}");
            }
            t += 0.05;
        }
    }

    fn spec(offsets: &[f64], links: Vec<(usize, usize)>) -> FormationSpec {
        FormationSpec {
            members: offsets
                .iter()
                .map(|o| MemberSpec {
                    gains: Gains::new(1.0, 0.0001, 1.0).unwrap(),
                    offset_m: *o,
                    wheel: WheelParams::default(),
                })
                .collect(),
            links,
            coupling: Coupling {
                c_x: 1.2,
                c_y: 0.00001,
            },
            tolerances: Tolerances::default(),
        }
    }

    /// Ideal kinematics at 30 Hz until complete: final poses, time, smallest pair distance
    /// and largest spacing error along the way.
    fn drive(f: &mut TrajectoryFormation, mut poses: Vec<Pose>) -> (Vec<Pose>, f64, f64) {
        let dt = 1.0 / 30.0;
        let mut t = 0.0;
        let mut out = vec![MemberCommand::default(); poses.len()];
        let mut gap = f64::INFINITY;
        while t < 120.0 && !f.is_complete() {
            f.step_into(&poses, dt, &mut out).unwrap();
            for (p, c) in poses.iter_mut().zip(&out) {
                *p = Pose::new(
                    p.x + c.v * p.theta.cos() * dt,
                    p.y + c.v * p.theta.sin() * dt,
                    p.theta + c.omega * dt,
                );
            }
            for a in 0..poses.len() {
                for b in a + 1..poses.len() {
                    gap = gap.min(poses[a].point().distance(poses[b].point()));
                }
            }
            t += dt;
        }
        (poses, t, gap)
    }

    #[test]
    fn unidirectional_and_bidirectional_chains_arrive_in_their_slots_without_contact() {
        let h = -std::f64::consts::FRAC_PI_2;
        for links in [
            FormationSpec::chain_links(3),
            FormationSpec::bidirectional_chain_links(3),
        ] {
            let mut f = TrajectoryFormation::new(
                spec(&[0.0, -0.25, -0.5], links.clone()),
                route(),
                TrajectoryParams::default(),
            )
            .unwrap();
            let start = (0..3).map(|k| Pose::new(0.0, 0.25 * k as f64, h)).collect();
            let (poses, t, gap) = drive(&mut f, start);
            assert!(
                f.is_complete(),
                "{links:?}: not complete after {t} s: {poses:?}"
            );
            assert!(gap > 0.2, "{links:?}: robots came within {gap} m");
            let goal = *route().last().unwrap();
            assert!(poses[0].point().distance(goal) < 0.03, "{poses:?}");
            // The followers stand behind the goal along the last (straight) stretch.
            for (k, p) in poses.iter().enumerate() {
                let slot = Point::new(goal.x, goal.y - 0.25 * k as f64);
                assert!(p.point().distance(slot) < 0.03, "{k}: {p:?}");
            }
            // The clocks agree at the end.
            assert!(f.clocks().windows(2).all(|w| (w[0] - w[1]).abs() < 1e-9));
        }
    }

    #[test]
    fn a_bidirectional_leader_waits_for_a_follower_held_back_but_a_unidirectional_one_does_not() {
        let h = -std::f64::consts::FRAC_PI_2;
        let run = |links: Vec<(usize, usize)>| {
            let mut f = TrajectoryFormation::new(
                spec(&[0.0, -0.25], links),
                route(),
                TrajectoryParams::default(),
            )
            .unwrap();
            let mut poses = vec![Pose::new(0.0, 0.0, h), Pose::new(0.0, 0.25, h)];
            let mut out = vec![MemberCommand::default(); 2];
            let dt = 1.0 / 30.0;
            // The follower is held in place for 3 s; the leader drives.
            for _ in 0..90 {
                f.step_into(&poses, dt, &mut out).unwrap();
                let (p, c) = (&mut poses[0], out[0]);
                *p = Pose::new(
                    p.x + c.v * p.theta.cos() * dt,
                    p.y + c.v * p.theta.sin() * dt,
                    p.theta + c.omega * dt,
                );
            }
            poses[0].point().distance(poses[1].point())
        };
        let cu = run(FormationSpec::chain_links(2));
        let cb = run(FormationSpec::bidirectional_chain_links(2));
        assert!(cu > 0.6, "CU leader drove on: gap {cu}");
        assert!(cb < 0.25 + 0.15, "CB leader waited: gap {cb}");
    }

    #[test]
    fn bad_settings_and_routes_are_rejected() {
        let p = TrajectoryParams {
            speed_fraction: 1.5,
            ..TrajectoryParams::default()
        };
        assert!(matches!(
            TrajectoryFormation::new(spec(&[0.0], vec![]), route(), p),
            Err(TrajectoryError::Setting {
                name: "speed_fraction",
                ..
            })
        ));
        let p = TrajectoryParams {
            lateral_accel_m_s2: 0.0,
            ..TrajectoryParams::default()
        };
        assert!(TrajectoryFormation::new(spec(&[0.0], vec![]), route(), p).is_err());
        assert_eq!(
            SmoothPath::through(&[Point::new(1.0, 1.0)], 0.35, 0.0).unwrap_err(),
            TrajectoryError::TooShort
        );
        assert_eq!(
            SmoothPath::through(
                &[Point::new(0.0, 0.0), Point::new(f64::NAN, 1.0)],
                0.35,
                0.0
            )
            .unwrap_err(),
            TrajectoryError::NonFinite(1)
        );
        let mut f =
            TrajectoryFormation::new(spec(&[0.0], vec![]), route(), TrajectoryParams::default())
                .unwrap();
        assert!(matches!(
            f.step_into(&[], 0.1, &mut []),
            Err(FormationError::Arity { expected: 1, .. })
        ));
    }
}
