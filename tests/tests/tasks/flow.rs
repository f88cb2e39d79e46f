//! Tasks over HTTP driving the simulated fleet; run recordings.

use super::helpers::{Api, SERIAL, start_in_process, state_is};
use convoy::fleet::telemetry::EventKind;
use serde_json::{Value, json};
use std::time::Duration;
use tokio::sync::broadcast::error::TryRecvError;

const DRIVE: Duration = Duration::from_secs(120);

/// Centre of cell `[c, r]` of environment 1 (0.353 m cells, 6 rows, origin at the lower left).
fn centre(c: u32, r: u32) -> (f64, f64) {
    let s = 0.353;
    ((c as f64 + 0.5) * s, (6.0 - r as f64 - 0.5) * s)
}

async fn robot_xy(api: &Api, id: u32) -> (f64, f64) {
    let (_, r) = api.get(&format!("/robots/{id}")).await;
    (
        r["pose"]["x"].as_f64().expect("x"),
        r["pose"]["y"].as_f64().expect("y"),
    )
}

fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.len() > 1000, "PNG too small: {} bytes", bytes.len());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    assert_eq!(&bytes[12..16], b"IHDR");
    let w = u32::from_be_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
    let h = u32::from_be_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
    (w, h)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn task_with_return_trip_completes_records_runs_and_releases_its_reservation() {
    let _one = SERIAL.lock().await;
    let (server, api) = start_in_process().await;
    let mut events = server.fleet().subscribe_events();

    let id = api
        .submit(json!({"from": [0, 4], "to": [2, 2], "robots": [1], "return_trip": true}))
        .await;
    let running = api
        .wait_task(id, Duration::from_secs(10), state_is("running"))
        .await;
    assert_eq!(running["robots"], json!([1]));
    let routes: Vec<u64> = running["route_ids"]
        .as_array()
        .expect("route ids")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    // Each leg is planned and reserved when it starts, from where the robots stand then.
    assert_eq!(routes.len(), 1, "the leg to the pickup: {running}");
    let reserved = api.route_ids().await;
    assert!(
        routes.iter().all(|r| reserved.contains(r)),
        "routes reserved while running"
    );
    let (_, first) = api.get(&format!("/routes/{}", routes[0])).await;
    assert_eq!(
        first["start"],
        json!([0, 3]),
        "planned from where the leader stands"
    );
    assert_eq!(first["goal"], json!([0, 4]), "to the pickup");
    let dropoff = api
        .wait_task(id, Duration::from_secs(60), |t| {
            t["progress"]["current"] == 1 && t["state"] == "running"
        })
        .await;
    let second_id = dropoff["route_ids"][0].as_u64().expect("drop-off route");
    let (_, second) = api.get(&format!("/routes/{second_id}")).await;
    let start = second["start"].as_array().expect("start").clone();
    let leader = robot_xy(&api, 1).await;
    let (sx, sy) = centre(
        start[0].as_u64().unwrap_or(0) as u32,
        start[1].as_u64().unwrap_or(0) as u32,
    );
    assert!(
        ((leader.0 - sx).powi(2) + (leader.1 - sy).powi(2)).sqrt() < 0.3,
        "the drop-off leg starts where the leader stands: {second}"
    );
    assert_eq!(second["goal"], json!([2, 2]));

    let done = api.wait_task(id, DRIVE, state_is("completed")).await;
    assert_eq!(done["progress"]["fraction"], 1.0);
    // Done, `current` still indexes a phase: the last (the return), with `done` set.
    assert_eq!(
        (&done["progress"]["current"], &done["progress"]["done"]),
        (&json!(2), &json!(true)),
        "{}",
        done["progress"]
    );
    assert!(done["times"]["finished_ms"].as_u64() >= done["times"]["started_ms"].as_u64());
    assert!(
        api.route_ids().await.is_empty(),
        "reservation released at the end"
    );
    let (_, robot) = api.get("/robots/1").await;
    assert!(robot["formation_id"].is_null(), "robot freed: {robot}");
    // Back at the pickup after the return trip (within the 10 cm tolerance plus tracking).
    let (x, y) = robot_xy(&api, 1).await;
    let (px, py) = centre(0, 4);
    let off = ((x - px).powi(2) + (y - py).powi(2)).sqrt();
    assert!(off < 0.2, "robot 1 ended {off:.3} m from the pickup");

    // Task state changes went out as events.
    let mut states = Vec::new();
    loop {
        match events.try_recv() {
            Ok(e) => {
                if let EventKind::TaskChanged { task_id, state, .. } = e.event
                    && task_id == id
                {
                    states.push(state.as_str().to_string());
                }
            }
            Err(TryRecvError::Lagged(_)) => continue,
            Err(_) => break,
        }
    }
    for s in ["queued", "running", "completed"] {
        assert!(states.iter().any(|x| x == s), "no {s} event in {states:?}");
    }

    // One run per leg: to the pickup, to the drop-off, back.
    let (status, runs) = api.get("/runs").await;
    assert_eq!(status, 200);
    let mine: Vec<&Value> = runs
        .as_array()
        .expect("runs")
        .iter()
        .filter(|r| r["task_id"] == json!(id))
        .collect();
    assert_eq!(mine.len(), 3, "three legs recorded: {runs}");
    for r in &mine {
        assert_eq!(r["state"], "completed", "{r}");
        assert!(r["rms"][0]["e_x"].as_f64().is_some());
        assert_eq!(
            r["plots"],
            json!(["paths", "velocities", "errors", "wheels"])
        );
    }
    let leg = mine[1];
    let run_id = leg["id"].as_u64().expect("run id");
    let samples = leg["samples"].as_u64().expect("samples");
    assert!(leg["duration_s"].as_f64().expect("duration") > 1.0);
    let (_, one) = api.get(&format!("/runs/{run_id}")).await;
    assert_eq!(one["id"], json!(run_id));

    let response = api
        .http
        .get(format!("{}/runs/{run_id}/telemetry.csv", api.base))
        .send()
        .await
        .expect("GET csv");
    assert_eq!(response.status(), 200);
    let header_of = |name: &str| {
        response
            .headers()
            .get(name)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string()
    };
    let ct = header_of("content-type");
    assert!(ct.starts_with("text/csv"), "{ct}");
    assert_eq!(
        header_of("content-disposition"),
        format!("attachment; filename=\"convoy-run-{run_id}.csv\"")
    );
    let csv = response.text().await.expect("utf-8 csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(header.len(), 13, "{header:?}");
    assert_eq!(header[..3], ["t [s]", "r1_x [m]", "r1_y [m]"]);
    assert_eq!(header[6..8], ["r1_v_safe [m/s]", "r1_omega_safe [rad/s]"]);
    assert_eq!(header[12], "r1_w_r [rad/s]");
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert_eq!(
        rows.len() as u64,
        samples,
        "every recorded row is in the CSV"
    );
    assert_eq!(rows[0][0], 0.0, "time since the run's first sample");
    assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]), "time increases");
    let last = rows.last().expect("rows");
    assert!(
        (last[0] - leg["duration_s"].as_f64().expect("duration")).abs() < 0.002,
        "the last sample at the run's duration"
    );
    let dt = (rows[rows.len() - 1][0] - rows[0][0]) / (rows.len() - 1) as f64;
    assert!(
        (0.019..0.05).contains(&dt),
        "about 50 Hz: mean step {dt:.4} s"
    );

    for name in ["paths", "errors"] {
        let (status, ct, png) = api
            .get_bytes(&format!("/runs/{run_id}/plots/{name}.png"))
            .await;
        assert_eq!(status, 200, "{name}");
        assert_eq!(ct, "image/png");
        let (w, h) = png_size(&png);
        assert!(w >= 400 && h >= 300, "{name}: {w}x{h}");
    }
    let (status, err) = api.get(&format!("/runs/{run_id}/plots/speed.png")).await;
    assert_eq!(status, 404);
    assert_eq!(err["error"], "unknown_plot");
    assert!(
        err["message"]
            .as_str()
            .expect("message")
            .contains("velocities.png")
    );
    let (status, err) = api.get("/runs/9999").await;
    assert_eq!(status, 404);
    assert_eq!(err["error"], "not_found");
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn conflicting_task_waits_with_its_reason_starts_after_and_cancels() {
    let _one = SERIAL.lock().await;
    let (server, api) = start_in_process().await;
    // Two robots chosen by count: the two nearest the pickup, ordered along the way.
    let first = api
        .submit(json!({"from": [0, 4], "to": [2, 2], "robots": 2, "topology": "bidirectional"}))
        .await;
    let second = api
        .submit(json!({"from": [0, 4], "to": [2, 1], "robots": [3]}))
        .await;
    let t1 = api
        .wait_task(first, Duration::from_secs(10), state_is("running"))
        .await;
    assert_eq!(
        t1["robots"],
        json!([1, 2]),
        "leader nearest the pickup first"
    );
    let waiting = api
        .wait_task(second, Duration::from_secs(10), |t| {
            !t["wait_message"].is_null()
        })
        .await;
    assert_eq!(waiting["state"], "queued");
    let msg = waiting["wait_message"].as_str().expect("reason");
    assert!(msg.contains("reserved by route"), "reason: {msg}");
    assert_eq!(waiting["wait_reason"]["kind"], "cells_reserved");

    let t1_routes: Vec<u64> = t1["route_ids"]
        .as_array()
        .expect("routes")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    let done = api.wait_task(first, DRIVE, state_is("completed")).await;
    assert_eq!(
        done["progress"]["phases"],
        json!(["to_pickup", "to_dropoff"]),
        "no return leg"
    );
    let reserved = api.route_ids().await;
    assert!(
        t1_routes.iter().all(|r| !reserved.contains(r)),
        "released without a return trip"
    );
    // Both robots ended near the drop-off, the leader on it.
    let (x, y) = robot_xy(&api, 1).await;
    let (dx, dy) = centre(2, 2);
    assert!(
        ((x - dx).powi(2) + (y - dy).powi(2)).sqrt() < 0.2,
        "leader at the drop-off"
    );
    let t2 = api
        .wait_task(second, Duration::from_secs(10), state_is("running"))
        .await;
    assert!(t2["wait_reason"].is_null());
    let t2_routes = t2["route_ids"].clone();

    // Cancel while it drives: aborted, robot stops and is freed, reservation released.
    let (status, cancelled) = api.post_empty(&format!("/tasks/{second}/cancel")).await;
    assert_eq!(status, 200, "{cancelled}");
    assert_eq!(cancelled["state"], "aborted");
    let reserved = api.route_ids().await;
    for r in t2_routes.as_array().expect("routes") {
        assert!(
            !reserved.contains(&r.as_u64().expect("id")),
            "route {r} still reserved"
        );
    }
    let (_, robot) = api.get("/robots/3").await;
    assert!(robot["formation_id"].is_null());
    assert_eq!(robot["v"], 0.0);
    // Its run says why it ended, kept with the run (not only in the event log).
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    let run = loop {
        let (_, runs) = api.get(&format!("/runs?task={second}&state=aborted")).await;
        if let Some(r) = runs.as_array().and_then(|r| r.last()).cloned() {
            break r;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "no aborted run of task {second}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(
        run["reason"],
        format!("task {second} was cancelled"),
        "{run}"
    );
    let (status, again) = api.post_empty(&format!("/tasks/{second}/cancel")).await;
    assert_eq!(status, 409, "{again}");
    assert_eq!(again["error"], "invalid_state");
    let (_, all) = api.get("/tasks").await;
    assert_eq!(all.as_array().map(Vec::len), Some(2));
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estop_pauses_a_running_task_and_resume_drives_it_to_the_end() {
    let _one = SERIAL.lock().await;
    let (server, api) = start_in_process().await;
    let id = api
        .submit(json!({"from": [0, 4], "to": [2, 2], "robots": [1]}))
        .await;
    api.wait_task(id, Duration::from_secs(10), |t| {
        t["state"] == "running" && t["progress"]["current"] == 1
    })
    .await;
    let (status, _) = api.post_empty("/estop").await;
    assert_eq!(status, 200);
    let paused = api
        .wait_task(id, Duration::from_secs(5), state_is("paused"))
        .await;
    assert_eq!(paused["pause_cause"], "estop");
    assert!(
        !api.route_ids().await.is_empty(),
        "a paused task keeps its reservation"
    );
    let (status, err) = api.post_empty(&format!("/tasks/{id}/resume")).await;
    assert_eq!(status, 409, "{err}");
    assert_eq!(err["error"], "estop_engaged");
    let (status, _) = api.post_empty("/estop/clear").await;
    assert_eq!(status, 200);
    let (status, resumed) = api.post_empty(&format!("/tasks/{id}/resume")).await;
    assert_eq!(status, 200, "{resumed}");
    assert_eq!(resumed["state"], "running");
    assert_eq!(
        resumed["route_ids"], paused["route_ids"],
        "same routes, not replanned"
    );
    api.wait_task(id, DRIVE, state_is("completed")).await;
    assert!(api.route_ids().await.is_empty());
    server.shutdown().await;
}
