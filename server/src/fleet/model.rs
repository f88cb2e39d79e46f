//! Requests and views of the fleet runtime: the JSON bodies the REST API accepts and returns.
//!
//! Cells are `[column, row]` pairs (row 0 at the top of the map, as in MovingAI files);
//! positions are metres in the world frame of [`crate::pose`].

use crate::fleet::telemetry::{
    ErrorView, FormationState, LinkStateView, PoseView, RobotStatus, TelemetryFrame, WheelsView,
};
use crate::map::{Cell, Grid};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use utoipa::ToSchema;

/// A map as JSON: MovingAI-style rows (`.` free, `@` blocked) plus its metric placement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MapView {
    /// Map name.
    pub name: String,
    /// Width in cells (columns).
    pub width: u32,
    /// Height in cells (rows).
    pub height: u32,
    /// Side of one cell, metres.
    pub cell_size_m: f64,
    /// World position of the map's lower-left corner, metres `[x, y]`.
    #[serde(default)]
    pub origin_m: [f64; 2],
    /// One string per row, top row first; `.` free, `@` (or `T`, `O`, `W`) blocked.
    pub rows: Vec<String>,
    /// Named stations: name → `[column, row]`.
    #[serde(default)]
    pub stations: BTreeMap<String, [u32; 2]>,
    /// Names of the stations that are parking places: robots whose task is over wait there,
    /// off the corridors.
    #[serde(default)]
    pub parking: Vec<String>,
}

impl MapView {
    /// The JSON view of a grid.
    pub fn from_grid(grid: &Grid) -> Self {
        let rows = (0..grid.height())
            .map(|y| {
                (0..grid.width())
                    .map(|x| {
                        if grid.is_blocked(Cell::new(x, y)) {
                            '@'
                        } else {
                            '.'
                        }
                    })
                    .collect()
            })
            .collect();
        Self {
            name: grid.name().to_string(),
            width: grid.width(),
            height: grid.height(),
            cell_size_m: grid.cell_size_m(),
            origin_m: [grid.origin_m().x, grid.origin_m().y],
            rows,
            stations: grid
                .stations()
                .iter()
                .map(|(k, c)| (k.clone(), [c.x, c.y]))
                .collect(),
            parking: grid
                .stations()
                .keys()
                .filter(|k| grid.station_kind(k) == crate::map::StationKind::Parking)
                .cloned()
                .collect(),
        }
    }

    /// Builds the grid, checking that the rows match the stated size.
    pub fn to_grid(&self) -> Result<Grid, String> {
        let mut grid =
            Grid::new(self.name.clone(), self.width, self.height).map_err(|e| e.to_string())?;
        grid.set_cell_size_m(self.cell_size_m)
            .map_err(|e| e.to_string())?;
        if !(self.origin_m[0].is_finite() && self.origin_m[1].is_finite()) {
            return Err("origin_m must be finite".into());
        }
        grid.set_origin_m(crate::pose::Point::new(self.origin_m[0], self.origin_m[1]));
        if self.rows.len() != self.height as usize {
            return Err(format!(
                "rows has {} entries, height is {}",
                self.rows.len(),
                self.height
            ));
        }
        for (y, row) in self.rows.iter().enumerate() {
            if row.chars().count() != self.width as usize {
                return Err(format!(
                    "row {y} has {} cells, width is {}",
                    row.chars().count(),
                    self.width
                ));
            }
            for (x, ch) in row.chars().enumerate() {
                let blocked = match ch {
                    '.' | 'G' | 'S' => false,
                    '@' | 'O' | 'T' | 'W' => true,
                    other => {
                        return Err(format!(
                            "row {y} column {x}: unknown cell character {other:?} (use '.' or '@')"
                        ));
                    }
                };
                grid.set_blocked(Cell::new(x as u32, y as u32), blocked)
                    .map_err(|e| e.to_string())?;
            }
        }
        for (name, [x, y]) in &self.stations {
            grid.set_station(name.clone(), Cell::new(*x, *y))
                .map_err(|e| format!("station {name:?}: {e}"))?;
        }
        for name in &self.parking {
            if !self.stations.contains_key(name) {
                return Err(format!("parking {name:?} is not a station"));
            }
            grid.set_station_kind(name, crate::map::StationKind::Parking);
        }
        Ok(grid)
    }
}

/// A map shipped with the server (`GET /maps`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ShippedMap {
    /// File name under the maps directory.
    pub file: String,
    /// The map itself (PUT it to `/map` to use it).
    pub map: MapView,
}

/// Search neighbourhood for route planning.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ConnectivityParam {
    /// 4-connected moves (the thesis).
    #[default]
    Four,
    /// 8-connected moves, diagonals cost √2, no corner cutting.
    Eight,
}

/// A* heuristic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum HeuristicParam {
    /// |dx| + |dy| (default for 4-connected).
    Manhattan,
    /// √(dx² + dy²).
    Euclidean,
    /// Octile distance (default for 8-connected).
    Octile,
}

/// `POST /routes`: plan and reserve a route (thesis Algorithm 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RouteRequest {
    /// Start: a cell `[column, row]` or a station name of the map in use.
    pub start: Place,
    /// Goal: a cell `[column, row]` or a station name.
    pub goal: Place,
    /// `four` (default) or `eight`.
    #[serde(default)]
    pub connectivity: Option<ConnectivityParam>,
    /// Heuristic; default Manhattan for `four`, octile for `eight`.
    #[serde(default)]
    pub heuristic: Option<HeuristicParam>,
}

impl RouteRequest {
    /// A request from cell `start` to cell `goal` with the default connectivity and
    /// heuristic.
    pub fn between(start: Cell, goal: Cell) -> Self {
        Self {
            start: Place::Cell([start.x, start.y]),
            goal: Place::Cell([goal.x, goal.y]),
            connectivity: None,
            heuristic: None,
        }
    }
}

/// A reserved route.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RouteView {
    /// Route id.
    pub id: u64,
    /// Start cell.
    pub start: [u32; 2],
    /// Goal cell.
    pub goal: [u32; 2],
    /// The A* cells from start to goal, all reserved for this route.
    pub cells: Vec<[u32; 2]>,
    /// Corner-trimmed route points in metres `[x, y]` (thesis Algorithm 3).
    pub waypoints_m: Vec<[f64; 2]>,
    /// Path cost (cells moved; diagonals √2).
    pub cost: f64,
    /// The formation currently driving (or about to drive) it, if any.
    pub in_use_by: Option<u64>,
}

/// Communication topology of a formation: one type (and one OpenAPI schema) for formation
/// and task requests.
pub use crate::task::Topology;

/// A place on the map, as a task's `from`/`to` take it: one type (and one OpenAPI schema)
/// for route and task requests.
pub use crate::task::Place;

/// Which way a formation drives its route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// From the route's start to its goal.
    #[default]
    Forward,
    /// From the goal back to the start (the return trip).
    Reverse,
}

/// Regulation gains of one robot (thesis 3.11/3.12, 4.2/4.3); all must be > 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// k_x.
    pub k_x: f64,
    /// k_y.
    pub k_y: f64,
    /// k_θ.
    pub k_theta: f64,
}

/// Consensus coupling gains (thesis 4.4); both must be > 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Coupling {
    /// C_x.
    pub c_x: f64,
    /// C_y.
    pub c_y: f64,
}

/// Waypoint tolerances (the thesis's cota_xy and cota_θ).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Tolerances {
    /// Radius inside which a route point counts as reached, metres (thesis 0.10).
    pub xy_m: f64,
    /// Radius inside which the reference heading is held at its last value, metres
    /// (thesis 0.10).
    pub theta_m: f64,
}

/// One member of a formation request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MemberRequest {
    /// Robot id.
    pub robot_id: u32,
    /// Longitudinal offset Δ relative to the route, metres (> 0 ahead, < 0 behind).
    #[serde(default)]
    pub offset_m: f64,
    /// Gains; default: the thesis's experiment-1 gains.
    #[serde(default)]
    pub gains: Option<Gains>,
}

/// `POST /formations`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FormationRequest {
    /// The reserved route to drive.
    pub route_id: u64,
    /// Members, leader first.
    pub members: Vec<MemberRequest>,
    /// Chain topology (default unidirectional); exclusive with `links`.
    #[serde(default)]
    pub topology: Option<Topology>,
    /// Explicit links `[from_robot, to_robot]`: `to` listens to `from`.
    #[serde(default)]
    pub links: Option<Vec<[u32; 2]>>,
    /// Coupling gains; default the thesis's experiment-1 coupling.
    #[serde(default)]
    pub coupling: Option<Coupling>,
    /// Tolerances; default 0.10 m / 0.10 m (thesis).
    #[serde(default)]
    pub tolerances: Option<Tolerances>,
    /// Direction along the route (default forward).
    #[serde(default)]
    pub direction: Option<Direction>,
}

/// One member of a formation, as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MemberView {
    /// Robot id.
    pub robot_id: u32,
    /// Longitudinal offset Δ, metres.
    pub offset_m: f64,
    /// Gains in use.
    pub gains: Gains,
    /// Latest tracking errors (3.14).
    pub error: ErrorView,
}

/// A formation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FormationView {
    /// Formation id.
    pub id: u64,
    /// The route it drives.
    pub route_id: u64,
    /// Life-cycle state.
    pub state: FormationState,
    /// Members, leader first.
    pub members: Vec<MemberView>,
    /// Links `[from_robot, to_robot]`.
    pub links: Vec<[u32; 2]>,
    /// Coupling gains.
    pub coupling: Coupling,
    /// Tolerances.
    pub tolerances: Tolerances,
    /// Direction along the route.
    pub direction: Direction,
    /// Route point the leader regulates to.
    pub waypoint_index: usize,
    /// Number of route points.
    pub waypoint_count: usize,
    /// Fraction of route points reached, 0..1.
    pub progress: f64,
    /// Seconds spent since start (0 before).
    pub elapsed_s: f64,
    /// Why the formation ended, when aborted.
    pub reason: Option<String>,
    /// Collision-guard trips and safety-filter interventions of its members.
    pub safety: crate::fleet::guard::SafetyCounters,
    /// Why it makes no progress: the progress watchdog fired (its members gained no distance
    /// along the route for the stall timeout), or the collision guard paused it.
    pub blocked: Option<String>,
    /// Why the fleet paused it by itself, while it stays paused: a member unseen by the
    /// camera or with its link offline (`control.resume_when_seen = false`).
    pub paused_for: Option<String>,
}

/// A robot's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RobotView {
    /// Robot id.
    pub id: u32,
    /// ArUco marker id.
    pub marker_id: u32,
    /// Serial link state.
    pub link: LinkStateView,
    /// Serial port path, when known.
    pub serial: Option<String>,
    /// Last observed pose.
    pub pose: Option<PoseView>,
    /// Age of that pose, ms.
    pub pose_age_ms: Option<f64>,
    /// Commanded v, m/s.
    pub v: f64,
    /// Commanded ω, rad/s.
    pub omega: f64,
    /// Tracking errors (3.14).
    pub error: ErrorView,
    /// Commanded wheel speeds, rad/s.
    pub wheels: WheelsView,
    /// Formation membership.
    pub formation_id: Option<u64>,
    /// Wheel radius R, m.
    pub wheel_radius_m: f64,
    /// Wheel base L, m.
    pub wheel_base_m: f64,
    /// Wheel speed limit, rad/s.
    pub max_wheel_speed_rad_s: f64,
    /// Collision-guard trips and safety-filter interventions.
    pub safety: crate::fleet::guard::SafetyCounters,
    /// What the robot is doing, or what keeps it from doing it.
    pub status: RobotStatus,
    /// Why it has that status, in the operator's words ("pose 5.0 s old", "link offline",
    /// "moving out of the way of task 7"); absent for `idle`.
    pub status_reason: Option<String>,
}

/// `GET /health`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Health {
    /// Always `ok` when the server answers.
    pub status: String,
    /// Crate version.
    pub version: String,
    /// Whether the embedded simulator drives the robots.
    pub simulated: bool,
    /// Seconds since start.
    pub uptime_s: f64,
    /// Control ticks run.
    pub ticks: u64,
    /// Whether the emergency stop is engaged.
    pub estop: bool,
}

/// Count, median, 99th percentile and maximum of one timing window, milliseconds (`None`
/// before the first sample).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TimingView {
    /// Samples in the window.
    pub count: usize,
    /// Median, ms.
    pub p50_ms: Option<f64>,
    /// 99th percentile (nearest rank), ms.
    pub p99_ms: Option<f64>,
    /// Maximum, ms.
    pub max_ms: Option<f64>,
}

/// `GET /metrics`: the control loop's and the camera's timing over their newest samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MetricsView {
    /// Time between consecutive control tick starts (the configured period when on time).
    pub tick_period: TimingView,
    /// Age of each pose the controllers used: tick start − the frame's capture instant.
    pub pose_age_at_use: TimingView,
    /// Tick start → last byte of that tick's wheel commands written (max over robots).
    pub tick_to_write: TimingView,
    /// The capture thread's ArUco detection time per frame (the newest 1000 frames).
    pub detect: TimingView,
}

/// `POST /estop`, `POST /estop/clear`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EstopView {
    /// Whether the emergency stop is engaged now.
    pub engaged: bool,
}

/// Everything a client needs to draw the fleet: sent first on every WebSocket connection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Snapshot {
    /// The map in use.
    pub map: MapView,
    /// Reserved routes.
    pub routes: Vec<RouteView>,
    /// Robots.
    pub robots: Vec<RobotView>,
    /// Formations.
    pub formations: Vec<FormationView>,
    /// The latest telemetry frame.
    pub telemetry: TelemetryFrame,
}
