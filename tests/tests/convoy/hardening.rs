//! Issue 8: safety in the loop, fault injection, access and limits. Each fault is injected
//! into a running formation over HTTP (`POST /api/v1/sim/faults`); the tests read every
//! control tick's telemetry frame in-process and the simulated world's ground truth.

use convoy::config::Config;
use convoy::fleet::Fleet;
use convoy::fleet::telemetry::{
    EventKind, FaultCode, FormationState, LinkStateView, RobotTelemetry, TelemetryFrame,
};
use convoy_tests::{TestServer, sim_config};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// The pose watchdog (default `control.pose_timeout_ms`), ms.
const POSE_TIMEOUT_MS: f64 = 250.0;
/// How long a driving robot may go unseen: `control.moving_unseen_frames` (3) frames at
/// the camera's 30 fps, ms.
const MOVING_UNSEEN_MS: f64 = 100.0;
/// One control period at the default 50 Hz, ms.
const TICK_MS: f64 = 20.0;
/// The guard distance 1.25·D with the default D = 0.15 m.
const GUARD_M: f64 = 0.1875;

/// Every control tick's telemetry frame and every event, recorded in-process.
struct Recorder {
    frames: Arc<Mutex<Vec<Arc<TelemetryFrame>>>>,
    events: Arc<Mutex<Vec<EventKind>>>,
}

impl Recorder {
    fn start(fleet: &Arc<Fleet>) -> Self {
        let frames = Arc::new(Mutex::new(Vec::new()));
        let events = Arc::new(Mutex::new(Vec::new()));
        let mut rx = fleet.subscribe_telemetry();
        let sink = frames.clone();
        tokio::spawn(async move {
            while rx.changed().await.is_ok() {
                let f = rx.borrow_and_update().clone();
                sink.lock().expect("frames").push(f);
            }
        });
        let mut ev = fleet.subscribe_events();
        let sink = events.clone();
        tokio::spawn(async move {
            while let Ok(e) = ev.recv().await {
                sink.lock().expect("events").push(e.event);
            }
        });
        Self { frames, events }
    }

    fn frames_since(&self, tick: u64) -> Vec<Arc<TelemetryFrame>> {
        let f = self.frames.lock().expect("frames");
        f.iter().filter(|f| f.tick > tick).cloned().collect()
    }

    fn last_tick(&self) -> u64 {
        self.frames
            .lock()
            .expect("frames")
            .last()
            .map_or(0, |f| f.tick)
    }

    fn events(&self) -> Vec<EventKind> {
        self.events.lock().expect("events").clone()
    }

    fn has_fault(&self, code: FaultCode, robot: Option<u32>) -> bool {
        self.events().iter().any(|e| {
            matches!(e, EventKind::Fault { code: c, robot_id, .. }
                if *c == code && (robot.is_none() || *robot_id == robot))
        })
    }

    /// The message of the first `code` fault about `robot`.
    fn fault_message(&self, code: FaultCode, robot: u32) -> Option<String> {
        self.events().into_iter().find_map(|e| match e {
            EventKind::Fault {
                code: c,
                robot_id: Some(r),
                message,
                ..
            } if c == code && r == robot => Some(message),
            _ => None,
        })
    }

    fn has_recovered(&self, code: FaultCode, robot: u32) -> bool {
        self.events().iter().any(|e| {
            matches!(e, EventKind::Recovered { code: c, robot_id } if *c == code && *robot_id == robot)
        })
    }
}

fn robot(f: &TelemetryFrame, id: u32) -> &RobotTelemetry {
    f.robots
        .iter()
        .find(|r| r.id == id)
        .expect("robot in frame")
}

fn stopped(r: &RobotTelemetry) -> bool {
    r.wheels.left == 0.0 && r.wheels.right == 0.0
}

fn moving(r: &RobotTelemetry) -> bool {
    r.wheels.left.abs() + r.wheels.right.abs() > 0.05
}

fn formation_state(f: &TelemetryFrame, id: u64) -> Option<FormationState> {
    f.formations.iter().find(|p| p.id == id).map(|p| p.state)
}

async fn wait_for(what: &str, timeout: Duration, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !cond() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Starts the simulated warehouse, drives robots 1 and 2 (0.35 m apart) along
/// environment 1's corridor and waits until both move. Returns the formation id.
async fn driving(s: &TestServer, rec: &Recorder) -> anyhow::Result<u64> {
    s.wait_ready(Duration::from_secs(15)).await?;
    let (st, route) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5]}))
        .await?;
    assert_eq!(st, 201, "{route}");
    let members = json!([{"robot_id": 1, "offset_m": 0.0}, {"robot_id": 2, "offset_m": -0.35}]);
    let fid = s
        .start_formation(
            &json!({"route_id": route["id"], "members": members, "topology": "unidirectional"}),
        )
        .await?;
    wait_for("robot 1 to drive", Duration::from_secs(10), || {
        rec.frames_since(0)
            .last()
            .is_some_and(|f| moving(robot(f, 1)))
    })
    .await;
    Ok(fid)
}

async fn fault(s: &TestServer, body: Value) -> anyhow::Result<(u16, Value)> {
    s.post("/sim/faults", &body).await
}

/// Ground truth: no two simulated robots touched.
fn no_contact(s: &TestServer) {
    let world = s.server.warehouse().expect("simulated").world();
    let w = world.lock().expect("world");
    assert_eq!(
        w.contact_events(),
        0,
        "robots touched (min {} m)",
        w.min_distance_m()
    );
}

/// In every frame where `id`'s pose is older than `limit_ms`, it and every member of its
/// formation are commanded zero; the first such frame comes within one tick (plus one for
/// scheduling jitter) of the limit. Returns whether any such frame was seen.
fn stale_robot_stopped_within_a_tick(
    frames: &[Arc<TelemetryFrame>],
    id: u32,
    members: &[u32],
    limit_ms: f64,
) -> bool {
    let mut first = true;
    let mut any = false;
    for f in frames {
        let r = robot(f, id);
        let Some(age) = r.pose_age_ms else { continue };
        if age <= limit_ms {
            continue;
        }
        any = true;
        if first {
            println!("robot {id} first seen stale (stopped) at pose age {age:.1} ms");
            assert!(
                age <= limit_ms + 2.0 * TICK_MS,
                "first stale frame of robot {id} only at pose age {age} ms"
            );
            first = false;
        }
        for m in members {
            assert!(
                stopped(robot(f, *m)),
                "tick {}: robot {m} moves while robot {id} is unseen ({age} ms)",
                f.tick
            );
        }
    }
    any
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hidden_marker_stops_the_formation_within_a_tick_and_it_resumes() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let rec = Recorder::start(s.server.fleet());
    let fid = driving(&s, &rec).await?;
    let before = rec.last_tick();
    let (st, ack) = fault(
        &s,
        json!({"kind": "hide_marker", "robot_id": 2, "duration_s": 0.8}),
    )
    .await?;
    assert_eq!(
        (st, ack["kind"].as_str()),
        (200, Some("hide_marker")),
        "{ack}"
    );
    wait_for("pose_stale fault", Duration::from_secs(3), || {
        rec.has_fault(FaultCode::PoseStale, Some(2))
    })
    .await;
    wait_for("robot 2 seen again", Duration::from_secs(5), || {
        rec.has_recovered(FaultCode::PoseStale, 2)
    })
    .await;
    wait_for(
        "the formation to drive again",
        Duration::from_secs(5),
        || {
            rec.frames_since(0)
                .last()
                .is_some_and(|f| moving(robot(f, 1)))
        },
    )
    .await;
    let frames = rec.frames_since(before);
    assert!(
        stale_robot_stopped_within_a_tick(&frames, 2, &[1, 2], MOVING_UNSEEN_MS),
        "robot 2 never went stale"
    );
    // Held, not paused: the formation stayed running and drove on by itself.
    assert!(
        frames
            .iter()
            .all(|f| formation_state(f, fid) == Some(FormationState::Running))
    );
    no_contact(&s);
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_resume_when_seen_off_an_unseen_member_pauses_the_formation() -> anyhow::Result<()> {
    let mut config = sim_config();
    config.control.resume_when_seen = false;
    let s = TestServer::start(config).await?;
    let rec = Recorder::start(s.server.fleet());
    let fid = driving(&s, &rec).await?;
    fault(
        &s,
        json!({"kind": "hide_marker", "robot_id": 1, "duration_s": 0.5}),
    )
    .await?;
    wait_for("formation paused", Duration::from_secs(3), || {
        rec.frames_since(0)
            .last()
            .and_then(|f| formation_state(f, fid))
            == Some(FormationState::Paused)
    })
    .await;
    wait_for("robot 1 seen again", Duration::from_secs(5), || {
        rec.has_recovered(FaultCode::PoseStale, 1)
    })
    .await;
    let (_, f) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(
        f["state"], "paused",
        "stays paused until an operator resumes"
    );
    // The pause says why, in the operator's words (not "paused by an operator").
    assert_eq!(f["paused_for"], "robot 1 is not seen by the camera", "{f}");
    let (st, f) = s.post_empty(&format!("/formations/{fid}/resume")).await?;
    assert_eq!((st, f["state"].as_str()), (200, Some("running")));
    assert!(f["paused_for"].is_null(), "cleared on resume: {f}");
    no_contact(&s);
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frozen_camera_stops_every_robot_and_the_formation_resumes() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let rec = Recorder::start(s.server.fleet());
    let _fid = driving(&s, &rec).await?;
    let before = rec.last_tick();
    let (st, _) = fault(&s, json!({"kind": "freeze_camera", "duration_s": 0.8})).await?;
    assert_eq!(st, 200);
    wait_for("both stale", Duration::from_secs(3), || {
        rec.has_fault(FaultCode::PoseStale, Some(1)) && rec.has_fault(FaultCode::PoseStale, Some(2))
    })
    .await;
    wait_for(
        "the formation to drive again",
        Duration::from_secs(5),
        || {
            rec.has_recovered(FaultCode::PoseStale, 1)
                && rec
                    .frames_since(0)
                    .last()
                    .is_some_and(|f| moving(robot(f, 1)))
        },
    )
    .await;
    let frames = rec.frames_since(before);
    assert!(stale_robot_stopped_within_a_tick(
        &frames,
        1,
        &[1, 2, 3, 4],
        MOVING_UNSEEN_MS
    ));
    assert!(stale_robot_stopped_within_a_tick(
        &frames,
        2,
        &[1, 2, 3, 4],
        MOVING_UNSEEN_MS
    ));
    // The driving robots were stopped after 3 frames; robot 3, standing idle, only after
    // the pose timeout.
    let driving = rec
        .fault_message(FaultCode::PoseStale, 1)
        .unwrap_or_default();
    assert!(driving.contains("3 camera frames (100 ms)"), "{driving}");
    let standing = rec
        .fault_message(FaultCode::PoseStale, 3)
        .unwrap_or_default();
    assert!(
        standing.contains(&format!("more than {POSE_TIMEOUT_MS} ms")),
        "{standing}"
    );
    no_contact(&s);
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn occluding_a_robot_stops_it_and_holds_its_formation() -> anyhow::Result<()> {
    let config = sim_config();
    let model = convoy::server::camera_model(&config);
    let s = TestServer::start(config).await?;
    let rec = Recorder::start(s.server.fleet());
    let _fid = driving(&s, &rec).await?;
    // Black out a 100-pixel square (about 0.3 m) around robot 2; robot 1 is 0.35 m ahead.
    let truth = {
        let world = s.server.warehouse().expect("simulated").world();
        let w = world.lock().expect("world");
        w.pose(2).expect("robot 2")
    };
    let px = model
        .image_from_floor(truth.point())
        .expect("robot 2 in view");
    let before = rec.last_tick();
    let (st, ack) = fault(
        &s,
        json!({"kind": "occlude", "x": px.x as i32 - 50, "y": px.y as i32 - 50,
               "width": 100, "height": 100, "duration_s": 0.8}),
    )
    .await?;
    assert_eq!(st, 200, "{ack}");
    wait_for("robot 2 stale", Duration::from_secs(3), || {
        rec.has_fault(FaultCode::PoseStale, Some(2))
    })
    .await;
    wait_for("robot 2 seen again", Duration::from_secs(5), || {
        rec.has_recovered(FaultCode::PoseStale, 2)
    })
    .await;
    let frames = rec.frames_since(before);
    assert!(stale_robot_stopped_within_a_tick(
        &frames,
        2,
        &[1, 2],
        MOVING_UNSEEN_MS
    ));
    // Robot 1 was never occluded: it stayed seen throughout.
    assert!(!rec.has_fault(FaultCode::PoseStale, Some(1)));
    no_contact(&s);
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cut_link_takes_the_robot_offline_holds_the_formation_and_it_resumes() -> anyhow::Result<()>
{
    let s = TestServer::start(sim_config()).await?;
    let rec = Recorder::start(s.server.fleet());
    let fid = driving(&s, &rec).await?;
    let before = rec.last_tick();
    let (st, _) = fault(&s, json!({"kind": "cut_link", "robot_id": 2})).await?;
    assert_eq!(st, 200);
    wait_for("link_offline fault", Duration::from_secs(5), || {
        rec.has_fault(FaultCode::LinkOffline, Some(2))
    })
    .await;
    let (_, r) = s.get("/robots/2").await?;
    assert_eq!(r["link"], "offline");
    // The robot's own watchdog stops it (no command for 500 ms).
    wait_for(
        "robot 2 wheels stopped by its watchdog",
        Duration::from_secs(2),
        || {
            let c = s
                .server
                .warehouse()
                .expect("sim")
                .robot(2)
                .expect("robot 2")
                .wheel_command();
            c.left == 0.0 && c.right == 0.0
        },
    )
    .await;
    let (st, _) = fault(&s, json!({"kind": "restore_link", "robot_id": 2})).await?;
    assert_eq!(st, 200);
    wait_for("link back", Duration::from_secs(10), || {
        rec.has_recovered(FaultCode::LinkOffline, 2)
    })
    .await;
    wait_for(
        "the formation to drive again",
        Duration::from_secs(5),
        || {
            rec.frames_since(0)
                .last()
                .is_some_and(|f| moving(robot(f, 1)))
        },
    )
    .await;
    // In every tick with robot 2 offline, robot 1 (same formation) was held at zero; the
    // first offline tick already held it.
    let frames = rec.frames_since(before);
    let offline: Vec<_> = frames
        .iter()
        .filter(|f| robot(f, 2).link == LinkStateView::Offline)
        .collect();
    assert!(!offline.is_empty());
    for f in offline {
        assert!(
            stopped(robot(f, 1)),
            "tick {}: robot 1 moves while robot 2 is offline",
            f.tick
        );
    }
    assert!(
        frames
            .iter()
            .all(|f| formation_state(f, fid) == Some(FormationState::Running))
    );
    no_contact(&s);
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pose_noise_is_survived_without_contact() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let rec = Recorder::start(s.server.fleet());
    let fid = driving(&s, &rec).await?;
    let (st, _) = fault(
        &s,
        json!({"kind": "pose_noise", "robot_id": 2, "sigma_m": 0.02, "sigma_rad": 0.05, "duration_s": 2.0}),
    )
    .await?;
    assert_eq!(st, 200);
    tokio::time::sleep(Duration::from_millis(2500)).await;
    let (_, f) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(f["state"], "running", "{f}");
    assert!(f["progress"].as_f64().unwrap_or(0.0) > 0.0, "{f}");
    assert!(!rec.has_fault(FaultCode::CollisionGuard, None));
    no_contact(&s);
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn push_below_the_guard_distance_holds_whoever_drives_closer_and_the_formation_drives_on()
-> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let rec = Recorder::start(s.server.fleet());
    let fid = driving(&s, &rec).await?;
    // Push robot 2 to 0.17 m from robot 1 (guard: 0.1875 m, contact: 0.15 m).
    let (p1, p2) = {
        let world = s.server.warehouse().expect("simulated").world();
        let w = world.lock().expect("world");
        (w.pose(1).expect("1"), w.pose(2).expect("2"))
    };
    let (ux, uy) = (p2.x - p1.x, p2.y - p1.y);
    let d = ux.hypot(uy);
    let k = (0.17 - d) / d;
    let before = rec.last_tick();
    let (st, _) = fault(
        &s,
        json!({"kind": "push", "robot_id": 2, "dx": ux * k, "dy": uy * k}),
    )
    .await?;
    assert_eq!(st, 200);
    wait_for("collision_guard fault", Duration::from_secs(3), || {
        rec.has_fault(FaultCode::CollisionGuard, Some(1))
    })
    .await;
    // Every tick in which the tracked poses were closer than 1.25·D, neither robot drove
    // towards the other: each was held (no speed; it may turn in place) or drove its centre
    // away (the guard lets a robot that came too close separate).
    let frames = rec.frames_since(before);
    let mut close = 0;
    for f in &frames {
        let (a, b) = (robot(f, 1), robot(f, 2));
        let (Some(pa), Some(pb)) = (a.pose, b.pose) else {
            continue;
        };
        if (pa.x - pb.x).hypot(pa.y - pb.y) < GUARD_M {
            close += 1;
            for (r, p, q) in [(a, pa, pb), (b, pb, pa)] {
                let away = (p.x - q.x) * p.theta.cos() + (p.y - q.y) * p.theta.sin();
                assert!(
                    r.v == 0.0 || r.v * away > 0.0,
                    "tick {}: robot {} drives towards the other below the guard distance",
                    f.tick,
                    r.id
                );
            }
        }
    }
    assert!(close > 0, "the tracker never saw them close");
    // The trip is counted, and the formation is not held for it: the leader draws ahead,
    // the follower falls back behind it, and they reach the goal without touching.
    let (_, r1) = s.get("/robots/1").await?;
    assert!(
        r1["safety"]["guard_trips"].as_u64().unwrap_or(0) >= 1,
        "{r1}"
    );
    let deadline = tokio::time::Instant::now() + Duration::from_secs(120);
    let view = loop {
        let (_, view) = s.get(&format!("/formations/{fid}")).await?;
        assert_ne!(view["state"], "paused", "{view}");
        if view["state"] == "completed" {
            break view;
        }
        anyhow::ensure!(
            tokio::time::Instant::now() < deadline,
            "formation not completed in 120 s: {view}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert!(
        view["safety"]["guard_trips"].as_u64().unwrap_or(0) >= 1,
        "{view}"
    );
    no_contact(&s);
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robots_closing_in_are_slowed_by_the_filter_before_the_guard() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(15)).await?;
    // Robot 1 alone drives up column 0 straight at robot 2, parked 0.353 m ahead (a robot
    // outside any formation is an obstacle): the filter must hold it off above the guard.
    let (st, route) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [0, 1]}))
        .await?;
    assert_eq!(st, 201, "{route}");
    let members = json!([{"robot_id": 1, "offset_m": 0.0}]);
    let (st, f) = s
        .post(
            "/formations",
            &json!({"route_id": route["id"], "members": members}),
        )
        .await?;
    assert_eq!(st, 201, "{f}");
    let fid = f["id"].as_u64().expect("id");
    s.post_empty(&format!("/formations/{fid}/start")).await?;
    tokio::time::sleep(Duration::from_secs(4)).await;
    let (_, view) = s.get(&format!("/formations/{fid}")).await?;
    assert!(
        view["safety"]["filter_interventions"].as_u64().unwrap_or(0) > 0,
        "{view}"
    );
    assert_eq!(view["safety"]["guard_trips"], 0, "{view}");
    let world = s.server.warehouse().expect("simulated").world();
    let min = world.lock().expect("world").min_distance_m();
    assert!(min > GUARD_M - 0.01, "closest approach {min} m");
    no_contact(&s);
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estop_zeroes_every_robot_within_a_tick_and_resume_all_resumes() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let rec = Recorder::start(s.server.fleet());
    let fid = driving(&s, &rec).await?;
    let (st, _) = s.post_empty("/estop").await?;
    assert_eq!(st, 200);
    let after = s.server.fleet().health().ticks;
    tokio::time::sleep(Duration::from_millis(100)).await;
    for f in rec.frames_since(after) {
        assert!(f.estop);
        assert!(
            f.robots.iter().all(stopped),
            "tick {}: a robot moves under e-stop",
            f.tick
        );
    }
    let (_, v) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(v["state"], "paused", "paused, not lost");
    let (st, _) = s.post_empty("/estop/clear").await?;
    assert_eq!(st, 200);
    let (_, v) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(v["state"], "paused", "clearing restarts nothing");
    let (st, _) = s.post_empty("/resume-all").await?;
    assert_eq!(st, 200);
    let (_, v) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(v["state"], "running", "resume all resumes");
    wait_for("driving again", Duration::from_secs(3), || {
        rec.frames_since(0)
            .last()
            .is_some_and(|f| moving(robot(f, 1)))
    })
    .await;
    s.server.shutdown().await;
    Ok(())
}

fn with_token(token: &str, protect_reads: bool) -> Config {
    let mut c = sim_config();
    c.auth.token = Some(token.into());
    c.auth.protect_reads = protect_reads;
    c
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mutating_endpoints_need_the_bearer_token() -> anyhow::Result<()> {
    let s = TestServer::start(with_token("s3cret", false)).await?;
    let url = format!("{}/estop", s.api);
    let r = s.http.post(&url).send().await?;
    assert_eq!(r.status(), 401);
    assert_eq!(r.headers()["www-authenticate"], "Bearer");
    let body: Value = r.json().await?;
    assert_eq!(body["error"], "unauthorized", "{body}");
    let r = s.http.post(&url).bearer_auth("wrong").send().await?;
    assert_eq!(r.status(), 401);
    let r = s.http.post(&url).bearer_auth("s3cret").send().await?;
    assert_eq!(r.status(), 200);
    let (st, _) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5]}))
        .await?;
    assert_eq!(st, 401);
    // Reads stay open.
    assert_eq!(s.get("/robots").await?.0, 200);
    s.telemetry().await?;
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn protected_reads_need_the_token_except_health() -> anyhow::Result<()> {
    let s = TestServer::start(with_token("s3cret", true)).await?;
    assert_eq!(s.get("/robots").await?.0, 401);
    assert_eq!(s.get("/health").await?.0, 200);
    let r = s
        .http
        .get(format!("{}/robots", s.api))
        .bearer_auth("s3cret")
        .send()
        .await?;
    assert_eq!(r.status(), 200);
    assert!(
        s.telemetry().await.is_err(),
        "WebSocket without token must be refused"
    );
    let url = format!("{}?token=s3cret", s.telemetry_url());
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await?;
    let first = ws.next().await.expect("message")?;
    assert!(first.to_text()?.contains("\"snapshot\""));
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cors_allows_only_listed_origins() -> anyhow::Result<()> {
    let mut c = with_token("s3cret", false);
    c.auth.cors_origins = vec!["http://dash.example:5173".into()];
    let s = TestServer::start(c).await?;
    let preflight = |origin: &'static str| {
        s.http
            .request(reqwest::Method::OPTIONS, format!("{}/estop", s.api))
            .header("origin", origin)
            .header("access-control-request-method", "POST")
            .header("access-control-request-headers", "authorization")
            .send()
    };
    let ok = preflight("http://dash.example:5173").await?;
    assert!(ok.status().is_success(), "{}", ok.status());
    assert_eq!(
        ok.headers()["access-control-allow-origin"],
        "http://dash.example:5173"
    );
    let other = preflight("http://evil.example").await?;
    assert!(other.headers().get("access-control-allow-origin").is_none());
    // A 401 to an allowed origin still carries CORS headers (the browser can read it).
    let r = s
        .http
        .post(format!("{}/estop", s.api))
        .header("origin", "http://dash.example:5173")
        .send()
        .await?;
    assert_eq!(r.status(), 401);
    assert_eq!(
        r.headers()["access-control-allow-origin"],
        "http://dash.example:5173"
    );
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn body_and_websocket_limits_and_client_cap() -> anyhow::Result<()> {
    let mut c = sim_config();
    c.body_limit_bytes = 2048;
    c.telemetry.max_clients = 2;
    c.telemetry.max_message_bytes = 1024;
    let s = TestServer::start(c).await?;
    let big = format!(
        "{{\"start\":[0,3],\"goal\":[10,5],\"pad\":\"{}\"}}",
        "x".repeat(4096)
    );
    let (st, body) = s
        .raw(reqwest::Method::POST, "/routes", "application/json", big)
        .await?;
    assert_eq!(
        (st, body["error"].as_str()),
        (413, Some("payload_too_large")),
        "{body}"
    );

    let mut a = s.telemetry().await?;
    let _b = s.telemetry().await?;
    let refused = tokio_tungstenite::connect_async(s.telemetry_url()).await;
    match refused {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => assert_eq!(r.status(), 503),
        other => panic!("third client not refused with 503: {:?}", other.map(|_| ())),
    }
    let r = s
        .http
        .get(format!("{}/telemetry", s.api))
        .header("connection", "upgrade")
        .header("upgrade", "websocket")
        .header("sec-websocket-version", "13")
        .header("sec-websocket-key", "dGhlIHNhbXBsZSBub25jZQ==")
        .send()
        .await?;
    assert_eq!(r.status(), 503);
    let body: Value = r.json().await?;
    assert_eq!(body["error"], "too_many_clients");

    // A message above the limit closes that client; its slot frees.
    assert!(a.next_json(Duration::from_secs(2)).await.is_some());
    let (mut raw, _) = {
        drop(a);
        tokio::time::sleep(Duration::from_millis(100)).await;
        tokio_tungstenite::connect_async(s.telemetry_url()).await?
    };
    raw.send(Message::Text("y".repeat(4096).into())).await?;
    let closed = tokio::time::timeout(Duration::from_secs(3), async {
        loop {
            match raw.next().await {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return true,
                Some(Ok(_)) => continue,
            }
        }
    })
    .await
    .unwrap_or(false);
    assert!(closed, "oversized message did not close the socket");
    drop(raw);
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(
        s.telemetry().await.is_ok(),
        "slot not freed after the client closed"
    );
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn faults_are_validated_and_unknown_robots_are_422_as_elsewhere() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let (st, b) = fault(
        &s,
        json!({"kind": "hide_marker", "robot_id": 99, "duration_s": 1.0}),
    )
    .await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (422, Some("unknown_robot")),
        "{b}"
    );
    assert_eq!(b["message"], "unknown robot 99", "{b}");
    let (st, b) = fault(
        &s,
        json!({"kind": "hide_marker", "robot_id": 1, "duration_s": -1.0}),
    )
    .await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (422, Some("invalid_fault")),
        "{b}"
    );
    let (st, b) = fault(
        &s,
        json!({"kind": "push", "robot_id": 1, "dx": 5.0, "dy": 0.0}),
    )
    .await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (422, Some("invalid_fault")),
        "{b}"
    );
    let (st, b) = fault(&s, json!({"kind": "teleport"})).await?;
    assert_eq!(st, 422, "{b}");
    let (st, _) = fault(&s, json!({"kind": "clear"})).await?;
    assert_eq!(st, 200);
    s.server.shutdown().await;
    Ok(())
}
