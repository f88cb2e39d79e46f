//! Restart continues from where robots stand: the real `convoy serve` binary, killed with
//! SIGKILL and started again on the same database, puts the embedded simulator's robots back
//! where they stood (not at their configured start poses), and a task paused by the restart
//! replans from there when resumed.

use super::helpers::{Api, SERIAL, ServeProcess, spawn_serve, state_is};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// Environment 1's cell size, metres.
const CELL_M: f64 = 0.353;

/// A robot's reported pose `(x, y, theta)`.
async fn pose(api: &Api, id: u32) -> (f64, f64, f64) {
    let (status, r) = api.get(&format!("/robots/{id}")).await;
    assert_eq!(status, 200, "{r}");
    let p = &r["pose"];
    match (p["x"].as_f64(), p["y"].as_f64(), p["theta"].as_f64()) {
        (Some(x), Some(y), Some(t)) => (x, y, t),
        _ => panic!("robot {id} has no pose: {r}"),
    }
}

/// Every robot's pose, by id.
async fn poses(api: &Api) -> Vec<(u32, (f64, f64, f64))> {
    let mut out = Vec::new();
    for id in 1..=4 {
        out.push((id, pose(api, id).await));
    }
    out
}

fn distance(a: (f64, f64, f64), b: (f64, f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

fn heading_gap(a: (f64, f64, f64), b: (f64, f64, f64)) -> f64 {
    let d = (a.2 - b.2).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

/// The cell `[column, row]` (rows counted from the map's top, as the API's cells are) under
/// a pose on environment 1 (6 rows).
fn cell_of(p: (f64, f64, f64)) -> Value {
    json!([
        (p.0 / CELL_M).floor() as u64,
        5 - (p.1 / CELL_M).floor() as u64
    ])
}

/// Waits until every robot has stood still (within 2 mm) for a second.
async fn wait_still(api: &Api) -> Vec<(u32, (f64, f64, f64))> {
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut last = poses(api).await;
    let mut since = Instant::now();
    loop {
        tokio::time::sleep(Duration::from_millis(250)).await;
        let now = poses(api).await;
        let moved = now
            .iter()
            .zip(&last)
            .any(|((_, a), (_, b))| distance(*a, *b) > 0.002);
        if moved {
            since = Instant::now();
        } else if since.elapsed() > Duration::from_secs(1) {
            return now;
        }
        last = now;
        assert!(
            Instant::now() < deadline,
            "robots never stood still: {last:?}"
        );
    }
}

fn kill(mut server: ServeProcess) {
    // SIGKILL (std's Child::kill): no shutdown code runs.
    server.child.kill().expect("kill -9");
    server.child.wait().expect("reap");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_and_restarted_the_simulated_robots_stand_where_they_stood() {
    let _one = SERIAL.lock().await;
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("convoy.db");

    // Robot 1 drives from column 0 round the corner to (2, 2).
    let first = spawn_serve(&db).await;
    let api = first.api.clone();
    let start = pose(&api, 1).await;
    let away = api
        .submit(json!({"from": [0, 4], "to": [2, 2], "robots": [1]}))
        .await;
    api.wait_task(away, Duration::from_secs(120), state_is("completed"))
        .await;
    let stood = wait_still(&api).await;
    let robot_1 = stood[0].1;
    assert!(
        distance(robot_1, start) > 2.0 * CELL_M,
        "robot 1 drove away from its start {start:?}: {robot_1:?}"
    );
    // The poses are saved at least every second.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    kill(first);

    let second = spawn_serve(&db).await;
    let api = second.api.clone();
    for ((id, before), (_, after)) in stood.iter().zip(poses(&api).await) {
        assert!(
            distance(*before, after) < 0.03 && heading_gap(*before, after) < 0.1,
            "robot {id} stood at {before:?} and is back at {after:?}"
        );
    }

    // Killed mid-drive: robot 1 comes back (nearly) where it was, and the paused task
    // replans from there.
    let task = api
        .submit(json!({"from": [6, 0], "to": [10, 4], "robots": [1]}))
        .await;
    // Killed once robot 1 has driven more than a cell on this task (the task's progress
    // fraction alone does not say so: a phase whose target the robot stands near is done
    // at once).
    let deadline = Instant::now() + Duration::from_secs(60);
    let (before, last_seen) = loop {
        let t = api.task(task).await;
        let p = pose(&api, 1).await;
        if t["state"] == "running" && distance(p, robot_1) > 1.5 * CELL_M {
            break (t, p);
        }
        assert!(
            Instant::now() < deadline,
            "robot 1 did not drive a cell and a half from {robot_1:?} within 60 s: {t}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    kill(second);

    let mut third = spawn_serve(&db).await;
    let api = third.api.clone();
    let back = pose(&api, 1).await;
    assert!(
        distance(back, last_seen) < 0.15,
        "robot 1 was last seen at {last_seen:?}, back at {back:?}"
    );
    assert!(
        distance(back, robot_1) > CELL_M,
        "robot 1 is back where it was driving, not where the task started: {back:?}"
    );
    let paused = api.task(task).await;
    assert_eq!(paused["state"], "paused", "{paused}");
    assert_eq!(paused["pause_cause"], "restart");
    let (status, resumed) = api.post_empty(&format!("/tasks/{task}/resume")).await;
    assert_eq!(status, 200, "{resumed}");
    let replanned = api
        .wait_task(task, Duration::from_secs(30), |t| {
            t["state"] == "running" && !t["route_ids"].as_array().is_none_or(Vec::is_empty)
        })
        .await;
    assert_ne!(
        replanned["route_ids"], before["route_ids"],
        "a task resumed after a restart plans new routes: {replanned}"
    );
    let route = replanned["route_ids"][0].as_u64().expect("route id");
    let (status, route) = api.get(&format!("/routes/{route}")).await;
    assert_eq!(status, 200, "{route}");
    assert_eq!(
        route["cells"][0],
        cell_of(back),
        "the replanned route starts where robot 1 stands ({back:?}): {route}"
    );
    api.wait_task(task, Duration::from_secs(150), state_is("completed"))
        .await;
    third.child.kill().expect("kill");
    third.child.wait().expect("reap");
}
