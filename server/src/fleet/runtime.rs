//! The fleet runtime: the one owner of map, routes, robots and formations.
//!
//! All state sits behind one `Mutex` held only for short, non-async critical sections: API
//! commands and the control tick each take it once. Discrete events go out on a
//! `broadcast` channel, the latest telemetry frame on a `watch`.

use crate::clock::{Clock, SystemClock};
use crate::config::Config;
use crate::fleet::error::FleetError;
use crate::fleet::guard::{SafetyCounters, SafetyStage};
use crate::fleet::law::{self, LawInput};
use crate::fleet::lifecycle::{FormationAction, FormationEvent};
use crate::fleet::metrics::LoopMetrics;
use crate::fleet::model::{
    Direction, FormationRequest, FormationView, Health, MapView, MemberView, RobotView,
    RouteRequest, RouteView, Snapshot, Topology,
};
use crate::fleet::ports::{MemberStep, ObservedPoses, RobotLink};
use crate::fleet::routing;
use crate::fleet::state::{
    FleetState, FormationRecord, RobotRecord, RouteRecord, elapsed_s, ms, progress,
    release_members, robot_statuses, standing_robots, telemetry_frame,
};
use crate::fleet::status::{Duties, StatusReport};
use crate::fleet::telemetry::{Event, EventKind, FormationState, LinkStateView, TelemetryFrame};
use crate::fleet::tick::{TickInput, WheelCommand};
use crate::fleet::watchdog::ProgressWatch;
use crate::map::{Cell, Grid};
use crate::pose::Point;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, watch};

/// Capacity of the discrete-event channel; slower receivers get `Lagged`.
pub const EVENT_CAPACITY: usize = 1024;
/// Added to a robot's radius when computing the cells its body covers, metres.
pub const BODY_MARGIN_M: f64 = 0.02;
/// Samples kept per timing window.
pub const METRIC_WINDOW: usize = 100_000;

/// Why a formation aborted by request says it ended.
const ABORT_REASON: &str = "aborted by request";

/// A planned route with its id, not reserved yet ([`Fleet::prepare_route`]).
pub struct PreparedRoute {
    view: RouteView,
    record: RouteRecord,
}

impl PreparedRoute {
    /// The route as it will be reserved.
    pub fn view(&self) -> &RouteView {
        &self.view
    }
}

/// A validated formation with its id and controller, not in the fleet yet
/// ([`Fleet::prepare_formation`]).
pub struct PreparedFormation {
    view: FormationView,
    record: FormationRecord,
    robots: Vec<u32>,
}

impl PreparedFormation {
    /// The formation as it will be created (state `created`).
    pub fn view(&self) -> &FormationView {
        &self.view
    }
}

/// The fleet: state, event channel and telemetry watch. Shared as `Arc<Fleet>`.
pub struct Fleet {
    state: Mutex<FleetState>,
    /// Each linked robot's serial link, by robot id (fixed at start-up; outside the state
    /// so the tick's stages stay pure).
    links: Vec<(u32, Arc<dyn RobotLink>)>,
    metrics: Mutex<LoopMetrics>,
    events: broadcast::Sender<Event>,
    telemetry: watch::Sender<Arc<TelemetryFrame>>,
    event_seq: AtomicU64,
    started: Instant,
    config: Arc<Config>,
    simulated: bool,
    shipped_maps: Vec<crate::fleet::model::ShippedMap>,
    /// Where the control tick offers run samples (set by the run recorder).
    run_sink: Mutex<Option<crate::fleet::runs::RunSink>>,
    /// Where every timestamp comes from (the system clock, or a simulated one).
    clock: Arc<dyn Clock>,
}

impl Fleet {
    /// A fleet on `map` with the configured robots; `links` gives each robot's link (by
    /// robot id) and its port path. Robots without a link are reported offline.
    pub fn new(
        config: Arc<Config>,
        map: Grid,
        links: BTreeMap<u32, (Arc<dyn RobotLink>, Option<String>)>,
        shipped_maps: Vec<crate::fleet::model::ShippedMap>,
    ) -> Arc<Self> {
        Self::with_clock(config, map, links, shipped_maps, Arc::new(SystemClock))
    }

    /// As [`Fleet::new`], reading every timestamp from `clock` (a lockstep simulation passes a
    /// [`crate::clock::SimClock`]; the control tick's `now` should come from the same clock).
    pub fn with_clock(
        config: Arc<Config>,
        map: Grid,
        links: BTreeMap<u32, (Arc<dyn RobotLink>, Option<String>)>,
        shipped_maps: Vec<crate::fleet::model::ShippedMap>,
        clock: Arc<dyn Clock>,
    ) -> Arc<Self> {
        let mut links = links;
        let mut robot_links = Vec::new();
        let robots = config
            .robots
            .iter()
            .map(|r| {
                let (has_link, serial) = match links.remove(&r.id) {
                    Some((l, s)) => {
                        robot_links.push((r.id, l));
                        (true, s)
                    }
                    None => (false, r.serial.as_ref().map(|p| p.display().to_string())),
                };
                RobotRecord {
                    observed_only: config.is_observed_only(r),
                    config: r.clone(),
                    has_link,
                    serial,
                    pose: None,
                    seen_at: None,
                    command: MemberStep::default(),
                    formation: None,
                    stale: false,
                    link_state: LinkStateView::Offline,
                    link_lost: false,
                    safety: SafetyCounters::default(),
                    guard_hold: None,
                }
            })
            .collect();
        let started = clock.now();
        let (events, _) = broadcast::channel(EVENT_CAPACITY);
        let walls = crate::safety::Walls::of(&map);
        let state = FleetState {
            map,
            routes: BTreeMap::new(),
            next_route_id: 1,
            robots,
            formations: BTreeMap::new(),
            next_formation_id: 1,
            estop: false,
            tick: 0,
            last_frame_seq: None,
            estop_paused: Vec::new(),
            body_radius_m: config.safety.robot_diameter_m / 2.0 + BODY_MARGIN_M,
            walls,
            duties: Duties::default(),
            safety: SafetyStage::new(config.safety)
                .inspect_err(|e| tracing::error!("invalid safety parameters ({e}): robots held"))
                .ok(),
        };
        let pose_limit_ms = config.control.pose_timeout_ms as f64;
        let first = Arc::new(telemetry_frame(&state, started, started, pose_limit_ms));
        let (telemetry, _) = watch::channel(first);
        Arc::new(Self {
            state: Mutex::new(state),
            links: robot_links,
            metrics: Mutex::new(LoopMetrics::new(METRIC_WINDOW)),
            events,
            telemetry,
            event_seq: AtomicU64::new(0),
            started,
            simulated: config.is_simulated(),
            config,
            shipped_maps,
            run_sink: Mutex::new(None),
            clock,
        })
    }

    /// Sets where each control tick offers its run samples ([`crate::fleet::runs`]); the
    /// tick never waits on it.
    pub fn set_run_sink(&self, sink: crate::fleet::runs::RunSink) {
        *self.run_sink.lock().unwrap_or_else(|p| p.into_inner()) = Some(sink);
    }

    /// Emits a discrete event (task state changes come from the task runner this way).
    pub fn emit_event(&self, kind: EventKind) {
        self.emit(kind);
    }

    /// Plans and reserves the routes of one task in one step: leg `i + 1` may reuse the cells
    /// of the legs before it (the same formation drives them one after the other) but avoids
    /// every other reservation. All legs are reserved, or none.
    /// The robots outside `members` are obstacles (the cells their bodies cover).
    pub fn create_route_chain(
        &self,
        legs: &[RouteRequest],
        members: &[u32],
    ) -> Result<Vec<RouteView>, FleetError> {
        let mut s = self.lock();
        let reserved: Vec<Vec<Cell>> = s.routes.values().map(|r| r.cells.clone()).collect();
        let robots = standing_robots(&s, |r| !members.contains(&r.config.id));
        let mut records = Vec::with_capacity(legs.len());
        for req in legs {
            let start = routing::place_cell(&s.map, &req.start)?;
            let goal = routing::place_cell(&s.map, &req.goal)?;
            let planned = routing::plan_route_around(
                &s.map,
                &reserved,
                &robots,
                start,
                goal,
                req.connectivity.unwrap_or_default(),
                req.heuristic,
            )?;
            records.push((start, goal, planned));
        }
        Ok(records
            .into_iter()
            .map(|(start, goal, planned)| Self::reserve(&mut s, start, goal, planned))
            .collect())
    }

    /// Puts back a route read from the store after a restart (its cells reserved again).
    pub fn restore_route(&self, id: u64, cells: Vec<Cell>, waypoints: Vec<Point>, cost: f64) {
        let mut s = self.lock();
        let (Some(&start), Some(&goal)) = (cells.first(), cells.last()) else {
            return;
        };
        s.next_route_id = s.next_route_id.max(id + 1);
        s.routes.insert(
            id,
            RouteRecord {
                id,
                start,
                goal,
                cells,
                waypoints,
                cost,
            },
        );
    }

    /// Makes new route and formation ids start above the given ones (ids the store already
    /// used before a restart are never reused).
    pub fn reserve_ids(&self, next_route_id: u64, next_formation_id: u64) {
        let mut s = self.lock();
        s.next_route_id = s.next_route_id.max(next_route_id);
        s.next_formation_id = s.next_formation_id.max(next_formation_id);
    }

    /// Puts back a formation read from the store after a restart, with its old id, in
    /// `state` (`paused` for one that was running: it does not move until resumed).
    pub fn restore_formation(
        &self,
        id: u64,
        req: &FormationRequest,
        state: FormationState,
    ) -> Result<FormationView, FleetError> {
        {
            let mut s = self.lock();
            if s.formations.contains_key(&id) {
                return Err(FleetError::conflict(
                    "formation_exists",
                    format!("formation {id} exists already"),
                ));
            }
            s.next_formation_id = id;
        }
        let view = self.create_formation(req)?;
        let mut s = self.lock();
        s.next_formation_id = s.next_formation_id.max(id + 1);
        if let Some(f) = s.formations.get_mut(&view.id) {
            if state != FormationState::Created {
                f.started_at = Some(self.now());
            }
            f.state = state;
        }
        if state.is_terminal() {
            release_members(&mut s, view.id);
        }
        let now = self.now();
        Ok(s.formations
            .get(&view.id)
            .map(|f| self.formation_view(f, now))
            .unwrap_or(view))
    }

    /// The current instant on the fleet's clock.
    pub fn now(&self) -> Instant {
        self.clock.now()
    }

    fn lock(&self) -> MutexGuard<'_, FleetState> {
        // A panic while holding the lock cannot leave the state half-written in a way that
        // matters more than stopping the fleet: keep serving.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The configuration the fleet runs with.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Subscribes to discrete events.
    pub fn subscribe_events(&self) -> broadcast::Receiver<Event> {
        self.events.subscribe()
    }

    /// Subscribes to the latest telemetry frame (updated every control tick).
    pub fn subscribe_telemetry(&self) -> watch::Receiver<Arc<TelemetryFrame>> {
        self.telemetry.subscribe()
    }

    /// The control loop's timing windows.
    pub fn metrics(&self) -> LoopMetrics {
        self.metrics
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    /// Forgets the timing samples so far (benchmarks call it after warm-up).
    pub fn clear_metrics(&self) {
        self.metrics
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clear();
    }

    fn emit(&self, kind: EventKind) {
        let seq = self.event_seq.fetch_add(1, Ordering::Relaxed) + 1;
        let event = Event {
            seq,
            t_s: self
                .now()
                .saturating_duration_since(self.started)
                .as_secs_f64(),
            event: kind,
        };
        // No receiver is fine: events are for whoever listens now.
        let _ = self.events.send(event);
    }

    /// `GET /health`.
    pub fn health(&self) -> Health {
        let s = self.lock();
        Health {
            status: "ok".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            simulated: self.simulated,
            uptime_s: self
                .now()
                .saturating_duration_since(self.started)
                .as_secs_f64(),
            ticks: s.tick,
            estop: s.estop,
        }
    }

    /// The map in use.
    pub fn map(&self) -> MapView {
        MapView::from_grid(&self.lock().map)
    }

    /// A copy of the grid in use.
    pub fn grid(&self) -> Grid {
        self.lock().map.clone()
    }

    /// Maps shipped with the server.
    pub fn shipped_maps(&self) -> Vec<crate::fleet::model::ShippedMap> {
        self.shipped_maps.clone()
    }

    /// Replaces the map; refused while any formation is created, running or paused. Every
    /// route (reservation) is released, since its cells refer to the old map.
    pub fn replace_map(&self, view: &MapView) -> Result<MapView, FleetError> {
        let grid = self.prepare_map(view)?;
        self.install_map(grid)
    }

    /// Checks that `view` is a valid map that may replace the one in use now (no formation
    /// created, running or paused); returns its grid. Changes nothing.
    pub fn prepare_map(&self, view: &MapView) -> Result<Grid, FleetError> {
        let grid = view
            .to_grid()
            .map_err(|m| FleetError::invalid("invalid_map", m))?;
        map_replaceable(&self.lock())?;
        Ok(grid)
    }

    /// Puts `grid` in use and releases every route, checking again that no formation is
    /// active; returns the map as now in use.
    pub fn install_map(&self, grid: Grid) -> Result<MapView, FleetError> {
        let mut s = self.lock();
        map_replaceable(&s)?;
        s.routes.clear();
        s.walls = crate::safety::Walls::of(&grid);
        s.map = grid;
        Ok(MapView::from_grid(&s.map))
    }

    fn route_view(s: &FleetState, r: &RouteRecord) -> RouteView {
        RouteView {
            id: r.id,
            start: [r.start.x, r.start.y],
            goal: [r.goal.x, r.goal.y],
            cells: r.cells.iter().map(|c| [c.x, c.y]).collect(),
            waypoints_m: r.waypoints.iter().map(|p| [p.x, p.y]).collect(),
            cost: r.cost,
            in_use_by: s
                .formations
                .values()
                .find(|f| f.route_id == r.id && !f.state.is_terminal())
                .map(|f| f.id),
        }
    }

    /// Plans and reserves a route (thesis Algorithm 2: reserved cells count as obstacles).
    /// Robots in no formation are avoided too (but on the start cell, where the formation's
    /// leader will stand); when every way passes one, the route goes through it as asked
    /// (an explicit route is the operator's call; the task runner moves such robots aside).
    pub fn create_route(&self, req: &RouteRequest) -> Result<RouteView, FleetError> {
        let prepared = self.prepare_route(req)?;
        self.reserve_prepared(prepared)
    }

    /// Plans a route like [`Fleet::create_route`] and gives it the next route id, but
    /// reserves nothing yet: [`Fleet::reserve_prepared`] does, once the route is stored.
    pub fn prepare_route(&self, req: &RouteRequest) -> Result<PreparedRoute, FleetError> {
        let mut s = self.lock();
        let mut record = Self::plan_request(&s, req)?;
        record.id = s.next_route_id;
        s.next_route_id += 1;
        let view = Self::route_view(&s, &record);
        Ok(PreparedRoute { view, record })
    }

    /// Plans a route as [`Fleet::create_route`] would now, and changes nothing: no cell is
    /// reserved and no route id is taken (the view's `id` is 0).
    pub fn preview_route(&self, req: &RouteRequest) -> Result<RouteView, FleetError> {
        let s = self.lock();
        let record = Self::plan_request(&s, req)?;
        Ok(Self::route_view(&s, &record))
    }

    /// The route `req` asks for on the current state (id 0): reserved cells are obstacles,
    /// standing robots are avoided when a way around them exists.
    fn plan_request(s: &FleetState, req: &RouteRequest) -> Result<RouteRecord, FleetError> {
        let start = routing::place_cell(&s.map, &req.start)?;
        let goal = routing::place_cell(&s.map, &req.goal)?;
        let reserved: Vec<Vec<Cell>> = s.routes.values().map(|r| r.cells.clone()).collect();
        let robots = standing_robots(s, |r| r.formation.is_none());
        let connectivity = req.connectivity.unwrap_or_default();
        let planned = match routing::plan_route_around(
            &s.map,
            &reserved,
            &robots,
            start,
            goal,
            connectivity,
            req.heuristic,
        ) {
            Err(FleetError::RobotsInTheWay { .. }) => {
                routing::plan_route(&s.map, &reserved, start, goal, connectivity, req.heuristic)?
            }
            other => other?,
        };
        Ok(RouteRecord {
            id: 0,
            start,
            goal,
            cells: planned.cells,
            waypoints: planned.waypoints,
            cost: planned.cost,
        })
    }

    /// Reserves a prepared route; refused (`route_conflict`) if another route reserved one of
    /// its cells since it was planned.
    pub fn reserve_prepared(&self, prepared: PreparedRoute) -> Result<RouteView, FleetError> {
        let mut s = self.lock();
        let PreparedRoute { record, .. } = prepared;
        if let Some(other) = s
            .routes
            .values()
            .find(|r| r.cells.iter().any(|c| record.cells.contains(c)))
        {
            return Err(FleetError::conflict(
                "route_conflict",
                format!(
                    "route {} reserved some of these cells meanwhile: plan again",
                    other.id
                ),
            ));
        }
        let view = Self::route_view(&s, &record);
        s.routes.insert(record.id, record);
        Ok(view)
    }

    /// Records a planned route under the next route id (its cells are reserved from now on).
    fn reserve(
        s: &mut FleetState,
        start: Cell,
        goal: Cell,
        planned: routing::PlannedRoute,
    ) -> RouteView {
        let id = s.next_route_id;
        s.next_route_id += 1;
        let record = RouteRecord {
            id,
            start,
            goal,
            cells: planned.cells,
            waypoints: planned.waypoints,
            cost: planned.cost,
        };
        let view = Self::route_view(s, &record);
        s.routes.insert(id, record);
        view
    }

    /// The reserved routes in the way from `start` to `goal` (see
    /// [`routing::reserved_in_the_way`]), by id.
    pub fn routes_in_the_way(&self, start: Cell, goal: Cell) -> Vec<u64> {
        let s = self.lock();
        let reserved: Vec<(u64, Vec<Cell>)> =
            s.routes.values().map(|r| (r.id, r.cells.clone())).collect();
        routing::reserved_in_the_way(&s.map, &reserved, start, goal)
    }

    /// Every reserved route.
    pub fn routes(&self) -> Vec<RouteView> {
        let s = self.lock();
        s.routes.values().map(|r| Self::route_view(&s, r)).collect()
    }

    /// One route.
    pub fn route(&self, id: u64) -> Result<RouteView, FleetError> {
        let s = self.lock();
        let r = s
            .routes
            .get(&id)
            .ok_or_else(|| FleetError::not_found("route", id))?;
        Ok(Self::route_view(&s, r))
    }

    /// Releases a route's reservation; refused while a formation uses it.
    pub fn delete_route(&self, id: u64) -> Result<(), FleetError> {
        let mut s = self.lock();
        Self::route_releasable(&s, id)?;
        s.routes.remove(&id);
        Ok(())
    }

    /// Checks that route `id` exists and may be released now; changes nothing.
    pub fn check_delete_route(&self, id: u64) -> Result<(), FleetError> {
        Self::route_releasable(&self.lock(), id)
    }

    fn route_releasable(s: &FleetState, id: u64) -> Result<(), FleetError> {
        let r = s
            .routes
            .get(&id)
            .ok_or_else(|| FleetError::not_found("route", id))?;
        if let Some(f) = Self::route_view(s, r).in_use_by {
            return Err(FleetError::conflict(
                "route_in_use",
                format!("route {id} is in use by formation {f}: abort or complete it first"),
            ));
        }
        Ok(())
    }

    fn robot_view(&self, r: &RobotRecord, now: Instant, status: StatusReport) -> RobotView {
        RobotView {
            id: r.config.id,
            marker_id: r.config.marker_id,
            link: r.link_state,
            serial: r.serial.clone(),
            pose: r.pose.map(Into::into),
            pose_age_ms: r.seen_at.map(|t| ms(now.saturating_duration_since(t))),
            v: r.command.v,
            omega: r.command.omega,
            error: r.command.error,
            wheels: r.command.wheels,
            formation_id: r.formation,
            wheel_radius_m: r.config.wheel_radius_m,
            wheel_base_m: r.config.wheel_base_m,
            max_wheel_speed_rad_s: r.config.max_wheel_speed_rad_s,
            safety: r.safety,
            status: status.status,
            status_reason: status.reason,
        }
    }

    /// The cell a robot's centre stands in (`None`: unknown robot, never seen, or off the
    /// map).
    pub fn robot_cell(&self, id: u32) -> Option<Cell> {
        let s = self.lock();
        let p = s.robots.iter().find(|r| r.config.id == id)?.pose?;
        s.map.free_cell_near_m(Point::new(p.x, p.y))
    }

    /// Where robot `id` should go to leave a route: the nearest cell it can reach through
    /// free, unreserved cells no other robot covers, that is not in `avoid` (the route and
    /// the cells of its formation). The cells of the robots in `movable` (idle robots that
    /// can themselves be moved on) may be driven through, and with `onto_movable` are targets
    /// too (their robots must then be pushed on first).
    pub fn yield_target(
        &self,
        id: u32,
        avoid: &[Cell],
        movable: &[u32],
        onto_movable: bool,
    ) -> Option<Cell> {
        let s = self.lock();
        let from = {
            let p = s.robots.iter().find(|r| r.config.id == id)?.pose?;
            s.map.free_cell_near_m(Point::new(p.x, p.y))?
        };
        let blocked = obstacle_cells(&s, id);
        let through: std::collections::BTreeSet<Cell> =
            standing_robots(&s, |r| r.config.id != id && movable.contains(&r.config.id))
                .into_iter()
                .flat_map(|r| r.covers)
                .collect();
        crate::plan::nearest_where(
            &s.map,
            from,
            |c| !blocked.contains(&c) || through.contains(&c),
            |c| {
                (!blocked.contains(&c) || (onto_movable && through.contains(&c)))
                    && !avoid.contains(&c)
            },
        )
        .map(|(c, _)| c)
    }

    /// The cells robot `id` may not drive through: reserved routes and the cells other
    /// robots' bodies cover.
    pub fn obstacles_for(&self, id: u32) -> std::collections::BTreeSet<Cell> {
        obstacle_cells(&self.lock(), id)
    }

    /// The nearest free parking station robot `id` can reach through free, unreserved cells
    /// no other robot covers, leaving out the cells in `taken` (targets of other moves).
    pub fn parking_target(&self, id: u32, taken: &[Cell]) -> Option<Cell> {
        let s = self.lock();
        let parking = s.map.parking_cells();
        let from = {
            let p = s.robots.iter().find(|r| r.config.id == id)?.pose?;
            s.map.free_cell_near_m(Point::new(p.x, p.y))?
        };
        let blocked = obstacle_cells(&s, id);
        crate::plan::nearest_where(
            &s.map,
            from,
            |c| !blocked.contains(&c),
            |c| parking.contains(&c) && !blocked.contains(&c) && !taken.contains(&c),
        )
        .map(|(c, _)| c)
    }

    /// The ids of the robots the fleet can drive: every robot but those only observed.
    pub fn drivable_robots(&self) -> BTreeSet<u32> {
        self.lock()
            .robots
            .iter()
            .filter(|r| !r.observed_only)
            .map(|r| r.config.id)
            .collect()
    }

    /// Whether robot `id` is only observed (it has no serial port: tracked, never driven).
    pub fn is_observed_only(&self, id: u32) -> bool {
        self.lock()
            .robots
            .iter()
            .any(|r| r.config.id == id && r.observed_only)
    }

    /// Every robot.
    pub fn robots(&self) -> Vec<RobotView> {
        let now = self.now();
        let s = self.lock();
        let statuses = robot_statuses(&s, now, self.pose_limit_ms());
        s.robots
            .iter()
            .zip(statuses)
            .map(|(r, status)| self.robot_view(r, now, status))
            .collect()
    }

    /// One robot.
    pub fn robot(&self, id: u32) -> Result<RobotView, FleetError> {
        let now = self.now();
        let s = self.lock();
        let statuses = robot_statuses(&s, now, self.pose_limit_ms());
        s.robots
            .iter()
            .zip(statuses)
            .find(|(r, _)| r.config.id == id)
            .map(|(r, status)| self.robot_view(r, now, status))
            .ok_or_else(|| FleetError::not_found("robot", id))
    }

    /// Takes what the task runner does with robots (its moves, the robots its tasks hold,
    /// its blocked tasks): each robot's status reads it from now on.
    pub fn set_duties(&self, duties: Duties) {
        self.lock().duties = duties;
    }

    /// A pose older than this makes a robot lost, ms (`control.pose_timeout_ms`).
    fn pose_limit_ms(&self) -> f64 {
        self.config.control.pose_timeout_ms as f64
    }

    fn formation_view(&self, f: &FormationRecord, now: Instant) -> FormationView {
        let count = f.law.waypoint_count() + f.skipped;
        FormationView {
            id: f.id,
            route_id: f.route_id,
            state: f.state,
            members: f.members.clone(),
            links: f.links.clone(),
            coupling: f.coupling,
            tolerances: f.tolerances,
            direction: f.direction,
            waypoint_index: f.law.waypoint_index() + f.skipped,
            waypoint_count: count,
            progress: progress(f.reached, count, f.state),
            elapsed_s: elapsed_s(f, now),
            reason: f.reason.clone(),
            safety: f.safety,
            blocked: f.blocked.clone(),
            paused_for: f.paused_for.clone(),
        }
    }

    /// Creates a formation on a reserved route: validates members, links and gains and
    /// builds its controller. Members must be free (in no other active formation).
    pub fn create_formation(&self, req: &FormationRequest) -> Result<FormationView, FleetError> {
        let prepared = self.prepare_formation(req)?;
        self.insert_prepared(prepared)
    }

    /// Validates and builds a formation like [`Fleet::create_formation`] and gives it the
    /// next formation id, but changes nothing else: [`Fleet::insert_prepared`] puts it in the
    /// fleet (and takes its robots), once it is stored.
    pub fn prepare_formation(
        &self,
        req: &FormationRequest,
    ) -> Result<PreparedFormation, FleetError> {
        let mut s = self.lock();
        Self::formation_admissible(&s, req.route_id, &[])?;
        let route = s
            .routes
            .get(&req.route_id)
            .ok_or_else(|| FleetError::not_found("route", req.route_id))?;
        if req.members.is_empty() {
            return Err(FleetError::invalid(
                "invalid_formation",
                "a formation needs at least one member (the leader)",
            ));
        }
        let mut ids: Vec<u32> = Vec::with_capacity(req.members.len());
        for m in &req.members {
            if ids.contains(&m.robot_id) {
                return Err(FleetError::invalid(
                    "invalid_formation",
                    format!("robot {} is listed twice", m.robot_id),
                ));
            }
            let robot = s
                .robots
                .iter()
                .find(|r| r.config.id == m.robot_id)
                .ok_or_else(|| {
                    // As for a task naming one: a body that names a robot the fleet lacks.
                    FleetError::invalid("unknown_robot", format!("unknown robot {}", m.robot_id))
                })?;
            if robot.observed_only {
                return Err(FleetError::invalid(
                    "robot_observed_only",
                    format!(
                        "robot {} is only observed: its [[robots]] entry has no serial port, so it cannot be driven",
                        m.robot_id
                    ),
                ));
            }
            if let Some(f) = robot.formation {
                return Err(FleetError::conflict(
                    "robot_busy",
                    format!("robot {} already belongs to formation {f}", m.robot_id),
                ));
            }
            ids.push(m.robot_id);
        }
        let links = match (&req.topology, &req.links) {
            (Some(_), Some(_)) => {
                return Err(FleetError::invalid(
                    "invalid_formation",
                    "give either topology or links, not both",
                ));
            }
            (_, Some(links)) => {
                for [a, b] in links {
                    if !ids.contains(a) || !ids.contains(b) || a == b {
                        return Err(FleetError::invalid(
                            "invalid_links",
                            format!("link [{a}, {b}] must join two different members"),
                        ));
                    }
                }
                links.clone()
            }
            (topology, None) => chain_links(&ids, topology.unwrap_or(Topology::Unidirectional)),
        };
        let direction = req.direction.unwrap_or_default();
        let mut waypoints = route.waypoints.clone();
        let mut cells = route.cells.clone();
        if direction == Direction::Reverse {
            waypoints.reverse();
            cells.reverse();
        }
        let path = waypoints.clone();
        check_member_order(&s, &ids, &path, req.route_id)?;
        let all = waypoints.len();
        let waypoints = ahead_of_leader(&s, ids[0], waypoints);
        let skipped = all - waypoints.len();
        let coupling = req.coupling.unwrap_or(law::DEFAULT_COUPLING);
        let tolerances = req.tolerances.unwrap_or(law::DEFAULT_TOLERANCES);
        let members: Vec<MemberView> = req.members.iter().map(law::requested_member).collect();
        let wheels = req
            .members
            .iter()
            .filter_map(|m| s.robots.iter().find(|r| r.config.id == m.robot_id))
            .map(|r| r.config.clone())
            .collect::<Vec<_>>();
        let index_links = links
            .iter()
            .filter_map(|[a, b]| {
                let ia = ids.iter().position(|x| x == a)?;
                let ib = ids.iter().position(|x| x == b)?;
                Some((ia, ib))
            })
            .collect::<Vec<_>>();
        let law = law::build(&LawInput {
            members: &members,
            robots: &wheels,
            links: &index_links,
            coupling,
            tolerances,
            waypoints,
        })?;
        let id = s.next_formation_id;
        s.next_formation_id += 1;
        let record = FormationRecord {
            id,
            route_id: req.route_id,
            members,
            links,
            coupling,
            tolerances,
            direction,
            state: FormationState::Created,
            law,
            started_at: None,
            finished_at: None,
            reached: 0,
            reason: None,
            safety: SafetyCounters::default(),
            filter_mark: vec![0; ids.len()],
            watched_index: 0,
            skipped,
            cells,
            path,
            watch: ProgressWatch::new(self.now()),
            blocked: None,
            paused_for: None,
        };
        let view = self.formation_view(&record, self.now());
        Ok(PreparedFormation {
            view,
            record,
            robots: ids,
        })
    }

    /// Puts a prepared formation in the fleet; refused if its route was released or taken,
    /// or one of its robots joined another formation, since it was prepared.
    pub fn insert_prepared(
        &self,
        prepared: PreparedFormation,
    ) -> Result<FormationView, FleetError> {
        let mut s = self.lock();
        let PreparedFormation { record, robots, .. } = prepared;
        Self::formation_admissible(&s, record.route_id, &robots)?;
        for r in s
            .robots
            .iter_mut()
            .filter(|r| robots.contains(&r.config.id))
        {
            r.formation = Some(record.id);
        }
        let view = self.formation_view(&record, self.now());
        s.formations.insert(record.id, record);
        Ok(view)
    }

    /// Whether a formation on `route_id` with `robots` may be created now: the route is
    /// reserved and not driven by another formation, the robots are in no formation.
    fn formation_admissible(
        s: &FleetState,
        route_id: u64,
        robots: &[u32],
    ) -> Result<(), FleetError> {
        if !s.routes.contains_key(&route_id) {
            return Err(FleetError::not_found("route", route_id));
        }
        if let Some(f) = s
            .formations
            .values()
            .find(|f| f.route_id == route_id && !f.state.is_terminal())
        {
            return Err(FleetError::conflict(
                "route_in_use",
                format!("route {route_id} is already used by formation {}", f.id),
            ));
        }
        if let Some((id, f)) = s
            .robots
            .iter()
            .filter(|r| robots.contains(&r.config.id))
            .find_map(|r| r.formation.map(|f| (r.config.id, f)))
        {
            return Err(FleetError::conflict(
                "robot_busy",
                format!("robot {id} already belongs to formation {f}"),
            ));
        }
        Ok(())
    }

    /// Every formation.
    pub fn formations(&self) -> Vec<FormationView> {
        let now = self.now();
        let s = self.lock();
        s.formations
            .values()
            .map(|f| self.formation_view(f, now))
            .collect()
    }

    /// One formation.
    pub fn formation(&self, id: u64) -> Result<FormationView, FleetError> {
        let now = self.now();
        let s = self.lock();
        s.formations
            .get(&id)
            .map(|f| self.formation_view(f, now))
            .ok_or_else(|| FleetError::not_found("formation", id))
    }

    /// Checks that `action` is allowed on formation `id` now and returns the formation as it
    /// would be after it (state, and for an abort its reason); changes nothing. An abort
    /// also releases the formation's route (see [`Fleet::apply_action`]).
    pub fn preview_action(
        &self,
        id: u64,
        action: FormationAction,
    ) -> Result<FormationView, FleetError> {
        self.preview_action_for(id, action, ABORT_REASON)
    }

    /// [`Fleet::preview_action`], an abort saying `reason`.
    pub fn preview_action_for(
        &self,
        id: u64,
        action: FormationAction,
        reason: &str,
    ) -> Result<FormationView, FleetError> {
        let s = self.lock();
        let (f, to) = Self::action_allowed(&s, id, action)?;
        let mut view = self.formation_view(f, self.now());
        view.state = to;
        if action == FormationAction::Abort {
            view.reason = Some(reason.into());
        }
        Ok(view)
    }

    /// Does `action` on formation `id` (checked as [`Fleet::preview_action`] does). An abort
    /// frees the robots and releases the route the formation drove, as a task cancel does.
    pub fn apply_action(
        &self,
        id: u64,
        action: FormationAction,
    ) -> Result<FormationView, FleetError> {
        self.apply_action_for(id, action, ABORT_REASON)
    }

    /// [`Fleet::apply_action`], an abort saying `reason` (in the formation, its `aborted`
    /// event and so its run).
    fn apply_action_for(
        &self,
        id: u64,
        action: FormationAction,
        reason: &str,
    ) -> Result<FormationView, FleetError> {
        let now = self.now();
        let mut s = self.lock();
        let (_, to) = Self::action_allowed(&s, id, action)?;
        let f = s
            .formations
            .get_mut(&id)
            .ok_or_else(|| FleetError::not_found("formation", id))?;
        f.state = to;
        if to == FormationState::Running {
            f.watch.restart(now);
            f.blocked = None;
        }
        f.paused_for = None;
        let event = match to {
            FormationState::Running if f.started_at.is_none() => {
                f.started_at = Some(now);
                EventKind::Started { formation_id: id }
            }
            FormationState::Running => EventKind::Resumed { formation_id: id },
            FormationState::Paused => EventKind::Paused { formation_id: id },
            _ => {
                f.finished_at = Some(now);
                f.reason = Some(reason.into());
                EventKind::Aborted {
                    formation_id: id,
                    reason: reason.into(),
                }
            }
        };
        let view = self.formation_view(f, now);
        let route_id = f.route_id;
        if to != FormationState::Paused {
            // Resumed or ended by hand: no longer waiting for "resume all".
            s.estop_paused.retain(|f| *f != id);
        }
        if to.is_terminal() {
            release_members(&mut s, id);
            s.routes.remove(&route_id);
        }
        drop(s);
        self.emit(event);
        Ok(view)
    }

    fn action_allowed(
        s: &FleetState,
        id: u64,
        action: FormationAction,
    ) -> Result<(&FormationRecord, FormationState), FleetError> {
        let f = s
            .formations
            .get(&id)
            .ok_or_else(|| FleetError::not_found("formation", id))?;
        let to = f.state.next(action.event()).map_err(|e| {
            FleetError::conflict(
                "invalid_state",
                format!(
                    "cannot {} formation {id}: it is {}",
                    e.event.as_str(),
                    e.from.as_str()
                ),
            )
        })?;
        if s.estop && to == FormationState::Running {
            return Err(FleetError::conflict(
                "estop_engaged",
                "the emergency stop is engaged: POST /api/v1/estop/clear first",
            ));
        }
        Ok((f, to))
    }

    /// Starts a created formation.
    pub fn start_formation(&self, id: u64) -> Result<FormationView, FleetError> {
        self.apply_action(id, FormationAction::Start)
    }

    /// Pauses a running formation (its robots get zero wheel speeds).
    pub fn pause_formation(&self, id: u64) -> Result<FormationView, FleetError> {
        self.apply_action(id, FormationAction::Pause)
    }

    /// Resumes a paused formation.
    pub fn resume_formation(&self, id: u64) -> Result<FormationView, FleetError> {
        self.apply_action(id, FormationAction::Resume)
    }

    /// Aborts a formation that has not ended; its robots are freed and its route released.
    pub fn abort_formation(&self, id: u64) -> Result<FormationView, FleetError> {
        self.apply_action(id, FormationAction::Abort)
    }

    /// Aborts a formation as [`Fleet::abort_formation`] does, saying why (the task runner
    /// stopping a blocked, failed or cancelled task's formation).
    pub fn abort_formation_for(&self, id: u64, reason: &str) -> Result<FormationView, FleetError> {
        self.apply_action_for(id, FormationAction::Abort, reason)
    }

    /// Engages the emergency stop: from the next tick on every robot gets zero wheel speeds;
    /// running formations are paused (never lost) and stay paused until an operator resumes
    /// them ([`Fleet::estop_paused`]). Idempotent. Returns whether the e-stop is engaged, as
    /// read after the change.
    pub fn estop(&self) -> bool {
        let mut s = self.lock();
        let was = s.estop;
        s.estop = true;
        let mut paused = Vec::new();
        for f in s.formations.values_mut() {
            if f.apply(FormationEvent::Hold) {
                paused.push(f.id);
            }
        }
        s.estop_paused.extend(paused.iter().copied());
        for r in s.robots.iter_mut() {
            r.command = MemberStep::default();
        }
        let engaged = s.estop;
        drop(s);
        let now = self.now();
        for (_, l) in &self.links {
            l.send(0.0, 0.0, now);
        }
        if !was {
            self.emit(EventKind::EstopEngaged);
        }
        for id in paused {
            self.emit(EventKind::Paused { formation_id: id });
        }
        engaged
    }

    /// Clears the emergency stop. Nothing starts moving: the formations it paused stay
    /// paused until an operator resumes them (one by one, or all at once). Returns whether
    /// the e-stop is engaged, as read after the change.
    pub fn estop_clear(&self) -> bool {
        let mut s = self.lock();
        let was = s.estop;
        s.estop = false;
        let engaged = s.estop;
        drop(s);
        if was {
            self.emit(EventKind::EstopCleared);
        }
        engaged
    }

    /// Whether the emergency stop is engaged now.
    pub fn estop_engaged(&self) -> bool {
        self.lock().estop
    }

    /// The formations the e-stop paused that are still paused, by id: what "resume all"
    /// resumes.
    pub fn estop_paused(&self) -> Vec<u64> {
        let s = self.lock();
        let mut ids: Vec<u64> = s
            .estop_paused
            .iter()
            .copied()
            .filter(|id| {
                s.formations
                    .get(id)
                    .is_some_and(|f| f.state == FormationState::Paused)
            })
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// Commands zero wheel speeds to every robot now (shutdown, before anything else stops).
    pub fn stop_all(&self) {
        for r in self.lock().robots.iter_mut() {
            r.command = MemberStep::default();
        }
        let now = self.now();
        for (_, l) in &self.links {
            l.send(0.0, 0.0, now);
        }
    }

    /// Everything a newly connected client needs.
    pub fn snapshot(&self) -> Snapshot {
        let telemetry = self.telemetry.borrow().as_ref().clone();
        Snapshot {
            map: self.map(),
            routes: self.routes(),
            robots: self.robots(),
            formations: self.formations(),
            telemetry,
        }
    }

    /// One control tick ([`FleetState::tick`]): the state's stages run under the lock; then
    /// the telemetry frame is published, run samples offered to the recorder, pose ages
    /// counted and events emitted. `dt` is the controller's time step, seconds.
    pub fn tick(&self, now: Instant, frame: Option<&ObservedPoses>, dt: f64) -> Vec<WheelCommand> {
        let sink = self
            .run_sink
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        let links: Vec<(u32, LinkStateView)> =
            self.links.iter().map(|(id, l)| (*id, l.state())).collect();
        let input = TickInput {
            now,
            started: self.started,
            frame,
            links: &links,
            dt,
            record: sink.is_some(),
        };
        let out = self.lock().tick(&self.config, &input);
        self.telemetry.send_replace(Arc::new(out.telemetry));
        if let Some(sink) = sink {
            for sample in out.samples {
                sink.offer(sample);
            }
        }
        if !out.pose_ages_ms.is_empty() {
            let mut m = self.metrics.lock().unwrap_or_else(|p| p.into_inner());
            for a in out.pose_ages_ms {
                m.pose_age_at_use_ms.push(a);
            }
        }
        for e in out.events {
            self.emit(e);
        }
        out.commands
    }

    /// Hands a tick's commands to the robots' links (never blocks).
    pub fn send_commands(&self, commands: &[WheelCommand], tick: Instant) {
        for c in commands {
            if let Some((_, l)) = self.links.iter().find(|(id, _)| *id == c.robot_id) {
                l.send(c.left, c.right, tick);
            }
        }
    }

    /// Records the timing of a finished tick: its period, and (for the previous tick) the
    /// time from its start to the last byte its commands put on the wire.
    pub fn record_tick(&self, period: Option<Duration>, previous_tick: Option<Instant>) {
        let latency = previous_tick.and_then(|t| {
            self.links
                .iter()
                .filter_map(|(_, l)| l.last_write())
                .filter(|w| *w >= t)
                .map(|w| ms(w - t))
                .reduce(f64::max)
        });
        let mut m = self.metrics.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = period {
            m.tick_period_ms.push(ms(p));
        }
        if let Some(l) = latency {
            m.tick_to_write_ms.push(l);
        }
    }
}

/// Refuses members listed in an order that cannot drive `path` (the route's points in
/// driving order): a follower standing on the route ahead of the leader would have the
/// leader drive through it. Members without a pose are not checked.
fn check_member_order(
    s: &FleetState,
    ids: &[u32],
    path: &[Point],
    route_id: u64,
) -> Result<(), FleetError> {
    let cell_size = s.map.cell_size_m();
    let place = |id: u32| -> Option<(Point, f64, f64)> {
        let p = s.robots.iter().find(|r| r.config.id == id)?.pose?;
        let at = Point::new(p.x, p.y);
        let (arc, off) = crate::task::arc_position(path, at)?;
        Some((at, arc, off))
    };
    let Some(&leader) = ids.first() else {
        return Ok(());
    };
    let Some((leader_at, leader_arc, _)) = place(leader) else {
        return Ok(());
    };
    let cell_of = |p: Point| {
        s.map.cell_at_m(p).map_or_else(
            || "off the map".to_string(),
            |c| format!("({},{})", c.x, c.y),
        )
    };
    for &id in &ids[1..] {
        let Some((at, arc, off)) = place(id) else {
            continue;
        };
        if off < cell_size / 2.0 && arc > leader_arc + cell_size / 2.0 {
            return Err(FleetError::invalid(
                "member_order",
                format!(
                    "robot {id} at {} stands on route {route_id} ahead of the leader, robot \
                     {leader} at {}: list the members front to back (the leader is the robot \
                     furthest along the route)",
                    cell_of(at),
                    cell_of(leader_at)
                ),
            ));
        }
    }
    Ok(())
}

/// The route points from the first one ahead of where `leader` stands: a leader standing
/// past the route's start (a cell ahead, or off the centre of its start cell) drives on
/// from there instead of turning back to points behind it, towards its followers. The last
/// point is always kept.
fn ahead_of_leader(s: &FleetState, leader: u32, waypoints: Vec<Point>) -> Vec<Point> {
    let Some(p) = s
        .robots
        .iter()
        .find(|r| r.config.id == leader)
        .and_then(|r| r.pose)
    else {
        return waypoints;
    };
    let Some((arc, _)) = crate::task::arc_position(&waypoints, Point::new(p.x, p.y)) else {
        return waypoints;
    };
    let mut along = 0.0;
    let mut first = waypoints.len().saturating_sub(1);
    for (k, w) in waypoints.iter().enumerate() {
        if k > 0 {
            along += waypoints[k - 1].distance(*w);
        }
        if along > arc + 1e-6 {
            first = k;
            break;
        }
    }
    waypoints[first..].to_vec()
}

/// The cells reserved by routes or covered by robots other than `except`.
fn obstacle_cells(s: &FleetState, except: u32) -> std::collections::BTreeSet<Cell> {
    let mut cells: std::collections::BTreeSet<Cell> = s
        .routes
        .values()
        .flat_map(|r| r.cells.iter().copied())
        .collect();
    for r in standing_robots(s, |r| r.config.id != except) {
        cells.extend(r.covers);
    }
    cells
}

fn chain_links(ids: &[u32], topology: Topology) -> Vec<[u32; 2]> {
    let mut links = Vec::new();
    for w in ids.windows(2) {
        links.push([w[0], w[1]]);
        if topology == Topology::Bidirectional {
            links.push([w[1], w[0]]);
        }
    }
    links
}

/// Refuses a map change while a formation is created, running or paused.
fn map_replaceable(s: &FleetState) -> Result<(), FleetError> {
    match s.formations.values().find(|f| !f.state.is_terminal()) {
        Some(f) => Err(FleetError::conflict(
            "map_in_use",
            format!(
                "formation {} is {}: abort it (or let it complete) before replacing the map",
                f.id,
                f.state.as_str()
            ),
        )),
        None => Ok(()),
    }
}
