//! Runtime tests without I/O: the fleet ticked in closed loop with the simulated world, on
//! synthetic time.

use crate::config::Config;
use crate::control::Velocity;
use crate::control::wheels::WheelSpeeds;
use crate::fleet::maps::embedded_map;
use crate::fleet::model::{FormationRequest, MemberRequest, RouteRequest, Topology};
use crate::fleet::ports::{ObservedPoses, SeenRobot};
use crate::fleet::telemetry::{Event, EventKind, FaultCode, FormationState};
use crate::fleet::{Fleet, FleetError};
use crate::map::Cell;
use crate::pose::Pose;
use crate::sim::warehouse::wheel_params;
use crate::sim::world::{World, WorldConfig};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn fleet() -> (Arc<Fleet>, World) {
    let starts: BTreeMap<u32, Pose> = Config::default()
        .robots
        .iter()
        .map(|r| (r.id, r.sim_start))
        .collect();
    fleet_starting_at(|id| starts[&id])
}

/// The fleet on environment 1 with the default robots, each simulated from `start(id)`.
fn fleet_starting_at(start: impl Fn(u32) -> Pose) -> (Arc<Fleet>, World) {
    let config = Arc::new(Config::default());
    let map = embedded_map("env1.map").expect("env1");
    let mut world = World::new(WorldConfig::default()).expect("world");
    for r in &config.robots {
        world
            .add_robot(r.id, start(r.id), wheel_params(r))
            .expect("robot");
    }
    (Fleet::new(config, map, BTreeMap::new(), Vec::new()), world)
}

/// A bidirectional formation of `members` (`(robot, offset_m)`, leader first) on a new route
/// from `from` to `to`, the fleet given its poses by one frame of `world`; not started.
fn formation_on(f: &Fleet, world: &World, from: Cell, to: Cell, members: &[(u32, f64)]) -> u64 {
    let route = f
        .create_route(&RouteRequest::between(from, to))
        .expect("route");
    let members = members
        .iter()
        .map(|&(robot_id, offset_m)| MemberRequest {
            robot_id,
            offset_m,
            gains: None,
        })
        .collect();
    let id = f
        .create_formation(&FormationRequest {
            route_id: route.id,
            members,
            topology: Some(Topology::Bidirectional),
            links: None,
            coupling: None,
            tolerances: None,
            direction: None,
        })
        .expect("formation")
        .id;
    let t0 = Instant::now();
    f.tick(t0, Some(&frame(world, 0, t0)), 0.02);
    id
}

fn frame(world: &World, seq: u64, at: Instant) -> ObservedPoses {
    ObservedPoses {
        seq,
        captured_at: at,
        robots: world
            .poses()
            .into_iter()
            .map(|(robot_id, pose)| SeenRobot { robot_id, pose })
            .collect(),
    }
}

/// A formation of `robot` alone on route `route_id`, default gains and tolerances.
fn solo(route_id: u64, robot: u32) -> FormationRequest {
    FormationRequest {
        route_id,
        members: vec![MemberRequest {
            robot_id: robot,
            offset_m: 0.0,
            gains: None,
        }],
        topology: None,
        links: None,
        coupling: None,
        tolerances: None,
        direction: None,
    }
}

/// Ticks the fleet in closed loop with `world` (50 Hz) while formation `id` runs; panics
/// after `limit_s` simulated seconds.
fn drive_while_running(f: &Fleet, world: &mut World, id: u64, limit_s: f64) {
    let ran_out = drive_until(f, world, limit_s, || {
        f.formation(id).expect("formation").state != FormationState::Running
    });
    assert!(!ran_out, "not complete after {limit_s} simulated seconds");
}

/// Ticks the fleet in closed loop with `world` (50 Hz) until `done()`; whether `limit_s`
/// simulated seconds ran out first.
fn drive_until(f: &Fleet, world: &mut World, limit_s: f64, mut done: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    let dt = 0.02;
    let mut k = 0u64;
    while !done() {
        k += 1;
        if (k as f64) * dt >= limit_s {
            return true;
        }
        let now = t0 + Duration::from_secs_f64(k as f64 * dt);
        for c in f.tick(now, Some(&frame(world, k, now)), dt) {
            let w = WheelSpeeds {
                left: c.left,
                right: c.right,
            };
            world.set_wheel_command(c.robot_id, w).expect("command");
        }
        world.step(dt).expect("step");
    }
    false
}

fn two_robot_formation(f: &Fleet) -> u64 {
    let route = f
        .create_route(&RouteRequest::between(Cell::new(0, 3), Cell::new(10, 5)))
        .expect("route");
    let members = vec![
        MemberRequest {
            robot_id: 1,
            offset_m: 0.0,
            gains: None,
        },
        MemberRequest {
            robot_id: 2,
            offset_m: -0.25,
            gains: None,
        },
    ];
    f.create_formation(&FormationRequest {
        route_id: route.id,
        members,
        topology: None,
        links: None,
        coupling: None,
        tolerances: None,
        direction: None,
    })
    .expect("formation")
    .id
}

#[test]
fn formation_completes_in_closed_loop_and_reports_every_waypoint() {
    let (f, mut world) = fleet();
    let mut events = f.subscribe_events();
    let id = two_robot_formation(&f);
    f.start_formation(id).expect("start");
    drive_while_running(&f, &mut world, id, 100.0);
    let view = f.formation(id).expect("formation");
    assert_eq!(view.state, FormationState::Completed);
    assert_eq!(world.contact_events(), 0);
    let mut reached = Vec::new();
    let mut completed = false;
    while let Ok(e) = events.try_recv() {
        match e.event {
            EventKind::WaypointReached { index, .. } => reached.push(index),
            EventKind::Completed { formation_id, .. } => completed = formation_id == id,
            _ => {}
        }
    }
    assert!(completed);
    assert_eq!(reached, (0..view.waypoint_count).collect::<Vec<_>>());
    // Members are free again and commanded to zero.
    for r in f.robots() {
        assert_eq!(r.formation_id, None);
        assert_eq!((r.wheels.left, r.wheels.right), (0.0, 0.0));
    }
}

/// The `pose_stale` faults received so far.
fn stale_pose_faults(events: &mut tokio::sync::broadcast::Receiver<Event>) -> Vec<Event> {
    std::iter::from_fn(|| events.try_recv().ok())
        .filter(
            |e| matches!(&e.event, EventKind::Fault { code, .. } if *code == FaultCode::PoseStale),
        )
        .collect()
}

#[test]
fn stale_pose_stops_the_robot_and_raises_a_fault_once() {
    let (f, world) = fleet();
    let mut events = f.subscribe_events();
    let id = two_robot_formation(&f);
    f.start_formation(id).expect("start");
    let t0 = Instant::now();
    let seen = frame(&world, 1, t0);
    let moving = f.tick(t0 + Duration::from_millis(20), Some(&seen), 0.02);
    assert!(moving.iter().any(|c| c.robot_id == 1 && c.left != 0.0));
    // The same frame 300 ms later is older than the 250 ms timeout.
    for ms in [300, 320] {
        let stopped = f.tick(t0 + Duration::from_millis(ms), Some(&seen), 0.02);
        assert!(stopped.iter().all(|c| (c.left, c.right) == (0.0, 0.0)));
    }
    let faults = stale_pose_faults(&mut events);
    assert_eq!(faults.len(), 4, "one fault per robot, once: {faults:?}");
    // A fresh frame: the robots drive again and each recovery is reported.
    let fresh = frame(&world, 2, t0 + Duration::from_millis(330));
    let moving = f.tick(t0 + Duration::from_millis(340), Some(&fresh), 0.02);
    assert!(moving.iter().any(|c| c.robot_id == 1 && c.left != 0.0));
}

/// The robots named by `faults`, sorted.
fn faulted_robots(faults: &[Event]) -> Vec<u32> {
    let mut ids: Vec<u32> = faults
        .iter()
        .filter_map(|e| match &e.event {
            EventKind::Fault { robot_id, .. } => *robot_id,
            _ => None,
        })
        .collect();
    ids.sort_unstable();
    ids
}

#[test]
fn a_driving_robot_stops_after_three_frames_unseen_a_standing_one_after_250_ms() {
    let (f, world) = fleet();
    let mut events = f.subscribe_events();
    let id = two_robot_formation(&f);
    f.start_formation(id).expect("start");
    let t0 = Instant::now();
    let seen = frame(&world, 1, t0);
    // The same frame reused: 20, 60 and 95 ms old, within 3 frames at 30 fps (100 ms).
    for ms in [20, 60, 95] {
        let commands = f.tick(t0 + Duration::from_millis(ms), Some(&seen), 0.02);
        assert!(
            commands.iter().any(|c| c.robot_id == 1 && c.left != 0.0),
            "robot 1 stopped with a {ms} ms old pose: {commands:?}"
        );
    }
    assert_eq!(
        stale_pose_faults(&mut events).len(),
        0,
        "no fault below 100 ms"
    );
    // Just past 3 frames the driving members (1, 2) stop; robots 3 and 4 stand idle.
    let stopped = f.tick(t0 + Duration::from_millis(110), Some(&seen), 0.02);
    assert!(stopped.iter().all(|c| (c.left, c.right) == (0.0, 0.0)));
    assert_eq!(faulted_robots(&stale_pose_faults(&mut events)), vec![1, 2]);
    assert_eq!(f.formation(id).expect("f").state, FormationState::Running);
    // Stopped, they stay stopped until seen again (no stop-start chatter) ...
    let still = f.tick(t0 + Duration::from_millis(130), Some(&seen), 0.02);
    assert!(still.iter().all(|c| (c.left, c.right) == (0.0, 0.0)));
    // ... and the standing robots keep the 250 ms limit.
    f.tick(t0 + Duration::from_millis(240), Some(&seen), 0.02);
    assert!(
        stale_pose_faults(&mut events).is_empty(),
        "no fault at 240 ms"
    );
    f.tick(t0 + Duration::from_millis(260), Some(&seen), 0.02);
    assert_eq!(faulted_robots(&stale_pose_faults(&mut events)), vec![3, 4]);
    // A fresh frame: the formation drives again.
    let fresh = frame(&world, 2, t0 + Duration::from_millis(270));
    let moving = f.tick(t0 + Duration::from_millis(280), Some(&fresh), 0.02);
    assert!(moving.iter().any(|c| c.robot_id == 1 && c.left != 0.0));
}

#[test]
fn estop_zeroes_every_robot_pauses_and_blocks_start_until_cleared() {
    let (f, world) = fleet();
    let id = two_robot_formation(&f);
    f.start_formation(id).expect("start");
    let t0 = Instant::now();
    assert!(f.estop());
    let commands = f.tick(t0, Some(&frame(&world, 1, t0)), 0.02);
    assert!(commands.iter().all(|c| (c.left, c.right) == (0.0, 0.0)));
    assert_eq!(f.formation(id).expect("f").state, FormationState::Paused);
    let e = f.resume_formation(id).expect_err("estop engaged");
    assert_eq!(e.code(), "estop_engaged");
    assert!(!f.estop_clear());
    // Clearing restarts nothing: the formation waits for an operator.
    assert_eq!(f.formation(id).expect("f").state, FormationState::Paused);
    assert_eq!(f.estop_paused(), vec![id]);
    let commands = f.tick(t0, Some(&frame(&world, 2, t0)), 0.02);
    assert!(commands.iter().all(|c| (c.left, c.right) == (0.0, 0.0)));
    f.resume_formation(id).expect("resume");
    assert!(f.estop_paused().is_empty());
    let commands = f.tick(t0, Some(&frame(&world, 3, t0)), 0.02);
    assert!(commands.iter().any(|c| c.left != 0.0));
}

#[test]
fn routes_in_use_cannot_be_released_and_robots_cannot_join_twice() {
    let (f, _) = fleet();
    let id = two_robot_formation(&f);
    let route = f.formation(id).expect("f").route_id;
    assert!(matches!(
        f.delete_route(route),
        Err(FleetError::Conflict {
            code: "route_in_use",
            ..
        })
    ));
    assert_eq!(f.route(route).expect("route").in_use_by, Some(id));
    let other = f
        .create_route(&RouteRequest::between(Cell::new(0, 1), Cell::new(0, 0)))
        .expect("second route");
    let busy = f.create_formation(&solo(other.id, 1));
    assert_eq!(busy.map(|v| v.id).map_err(|e| e.code()), Err("robot_busy"));
    // Aborting releases the formation's route, as a task cancel does.
    f.abort_formation(id).expect("abort");
    assert!(matches!(f.route(route), Err(FleetError::NotFound { .. })));
    f.delete_route(other.id).expect("released");
    assert!(matches!(
        f.route(other.id),
        Err(FleetError::NotFound { .. })
    ));
}

#[test]
fn a_robot_left_below_the_guard_distance_drives_away_without_its_formation_being_held() {
    let (f, mut world) = fleet();
    let mut events = f.subscribe_events();
    // Robot 2 pushed to 0.17 m from robot 1 (guard 0.1875 m): a pair left too close.
    let (p1, p2) = (world.pose(1).expect("1"), world.pose(2).expect("2"));
    let d = (p2.x - p1.x).hypot(p2.y - p1.y);
    let k = (0.17 - d) / d;
    world
        .push(2, (p2.x - p1.x) * k, (p2.y - p1.y) * k)
        .expect("push");
    // Robot 1 alone drives away from robot 2, round the corner at the bottom of column 0.
    let route = f
        .create_route(&RouteRequest::between(Cell::new(0, 3), Cell::new(2, 2)))
        .expect("route");
    let id = f
        .create_formation(&solo(route.id, 1))
        .expect("formation")
        .id;
    f.start_formation(id).expect("start");
    drive_while_running(&f, &mut world, id, 60.0);
    assert_eq!(
        f.formation(id).expect("formation").state,
        FormationState::Completed
    );
    let mut guard_faults = Vec::new();
    while let Ok(e) = events.try_recv() {
        match e.event {
            EventKind::Fault {
                code: FaultCode::CollisionGuard,
                message,
                ..
            } => guard_faults.push(message),
            EventKind::Paused { formation_id } => panic!("formation {formation_id} was held"),
            _ => {}
        }
    }
    assert_eq!(guard_faults.len(), 1, "{guard_faults:?}");
    assert!(
        guard_faults[0].contains("robots 1 and 2 are 0.17"),
        "{guard_faults:?}"
    );
    assert!(!guard_faults[0].contains("paused"), "{guard_faults:?}");
    assert_eq!(world.contact_events(), 0);
}

/// The fleet and formation of the dead-end case below: robots 1, 3 and 4 in column 10 as a
/// soak left them, their formation (not started) on a route from (10,3) to (8,3).
fn formation_in_the_dead_end() -> (Arc<Fleet>, World, u64) {
    let (f, world) = fleet_starting_at(|id| match id {
        1 => Pose::new(3.655, 0.887, 0.0),
        3 => Pose::new(3.740, 0.549, (-115f64).to_radians()),
        4 => Pose::new(3.681, 0.206, (-76f64).to_radians()),
        _ => Pose::new(0.181, 1.904, (92f64).to_radians()),
    });
    let members = [(1, 0.0), (3, -0.25), (4, -0.5)];
    let id = formation_on(&f, &world, Cell::new(10, 3), Cell::new(8, 3), &members);
    (f, world, id)
}

/// Leaving a dead end three deep: in environment 1's column 10 (cells (10,3) to (10,5), the
/// column closed below and on both sides) a formation that drove in leaves with its last
/// robot leading. The poses are those a 200-task soak (seed 1) left there: the leader faces
/// the column's east side, the followers face down, the first 0.25 m behind the leader. The
/// leader's first turn (half a turn, toward the route) heads it at the corner of blocked cell
/// (9,4); the safety filter all but stops it, and before the filter kept a braked robot's turn
/// rate the three stood there for good ("safety filter holding robots 1, 3 and 4").
#[test]
fn a_formation_leaves_a_dead_end_three_deep_without_contact() {
    let (f, mut world, id) = formation_in_the_dead_end();
    f.start_formation(id).expect("start");
    drive_while_running(&f, &mut world, id, 60.0);
    assert_eq!(
        f.formation(id).expect("formation").state,
        FormationState::Completed
    );
    assert_eq!(world.contact_events(), 0);
}

/// A run's samples record the command after the safety stage beside the controller's: in
/// the dead end above the filter brakes the leader, and every sample's `v_safe`, `omega_safe`
/// and wheel speeds are those the tick sent, where `v` and `omega` stay the controller's.
#[test]
fn run_samples_record_the_command_the_safety_stage_sent_beside_the_controllers() {
    let (f, mut world, id) = formation_in_the_dead_end();
    let (sink, samples) = crate::fleet::runs::RunSink::channel(64);
    f.set_run_sink(sink);
    f.start_formation(id).expect("start");
    let (t0, dt) = (Instant::now(), 0.02);
    let (mut checked, mut braked) = (0, 0);
    let params = wheel_params(&Config::default().robots[0]);
    for k in 1..=500u64 {
        let now = t0 + Duration::from_secs_f64(k as f64 * dt);
        let commands = f.tick(now, Some(&frame(&world, k, now)), dt);
        for sample in samples.try_iter() {
            for (robot, s) in &sample.robots {
                let sent = commands
                    .iter()
                    .find(|c| c.robot_id == *robot)
                    .expect("sent");
                assert_eq!((s.wheel_left, s.wheel_right), (sent.left, sent.right));
                // The wheels sent are the command after the safety stage, saturated.
                let (wheels, _) = params.saturated_wheels(Velocity {
                    v: s.v_safe,
                    omega: s.omega_safe,
                });
                assert!(
                    (wheels.left - sent.left).abs() < 1e-9
                        && (wheels.right - sent.right).abs() < 1e-9,
                    "robot {robot}: ({}, {}) maps to {wheels:?}, sent {sent:?}",
                    s.v_safe,
                    s.omega_safe
                );
                checked += 1;
                if (s.v - s.v_safe).abs() > 0.01 {
                    braked += 1;
                }
            }
        }
        for c in commands {
            let w = WheelSpeeds {
                left: c.left,
                right: c.right,
            };
            world.set_wheel_command(c.robot_id, w).expect("command");
        }
        world.step(dt).expect("step");
    }
    assert!(checked > 300, "{checked} robot samples");
    assert!(braked > 0, "the filter braked the leader in no sample");
}

/// A formation whose follower stands far from the leader, walls between them (a formation
/// started where its members stood apart): the progress watchdog reports the follower left
/// behind, not the safety filter "holding" it (any intervention counted as holding, and
/// warehouse soaks failed tasks so with a follower 6 m away on the far side of a shelf).
#[test]
fn a_follower_left_far_behind_is_named_as_such_when_its_formation_stalls() {
    let map = embedded_map("env1.map").expect("env1");
    let at = |x: u32, y: u32, theta: f64| {
        let c = map.cell_center_m(Cell::new(x, y));
        Pose::new(c.x, c.y, theta)
    };
    let (f, mut world) = fleet_starting_at(|id| match id {
        1 => at(0, 3, std::f64::consts::FRAC_PI_2),
        2 => at(10, 5, std::f64::consts::FRAC_PI_2),
        3 => at(4, 0, 0.0),
        _ => at(6, 2, 0.0),
    });
    let id = formation_on(
        &f,
        &world,
        Cell::new(0, 3),
        Cell::new(0, 0),
        &[(1, 0.0), (2, -0.25)],
    );
    f.start_formation(id).expect("start");
    let mut blocked = None;
    drive_until(&f, &mut world, 60.0, || {
        blocked = f.formation(id).expect("formation").blocked;
        blocked.is_some()
    });
    let reason = blocked.expect("blocked within 60 s");
    assert!(
        reason.contains("robot 2 at (")
            && reason.contains("is left behind")
            && reason.contains("from robot 1 at ("),
        "{reason}"
    );
    assert_eq!(world.contact_events(), 0);
}
