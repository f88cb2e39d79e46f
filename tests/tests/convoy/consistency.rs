//! Memory and database agree: a commit the store refuses changes nothing (also after a
//! restart), concurrent map changes store the map in use, the camera overlay and WebSocket
//! clients follow a map change, a run's plots use the run's map, and the e-stop answers
//! what it did and restarts nothing.

use convoy::config::Config;
use convoy::fleet::model::MapView;
use convoy::fleet::runs::{RunSummary, render_plot};
use convoy::vision::Frame;
use convoy_tests::{TestServer, cell_centre_m, sim_config};
use futures_util::StreamExt;
use serde_json::{Value, json};
use std::path::Path;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

/// The simulated warehouse on a database file that outlives the server.
pub(crate) fn config_on(db: &Path) -> Config {
    Config {
        db: Some(db.to_path_buf()),
        ..sim_config()
    }
}

/// Starts on `db`, waiting for a server that just shut down to let go of the file.
pub(crate) async fn start_on(db: &Path) -> anyhow::Result<TestServer> {
    let mut tries = 0;
    loop {
        match TestServer::start(config_on(db)).await {
            Ok(s) => return Ok(s),
            Err(e) if tries < 50 && e.to_string().contains("in use") => {
                tries += 1;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            Err(e) => return Err(e),
        }
    }
}

/// Switches the store's writes off (or on again).
async fn refuse_writes(s: &TestServer, refuse: bool) -> anyhow::Result<()> {
    s.server.persist().refuse_writes(refuse).await?;
    Ok(())
}

fn assert_refused(status: u16, body: &Value, what: &str) {
    assert_eq!(status, 503, "{what}: {body}");
    assert_eq!(body["error"], "store_unavailable", "{what}: {body}");
    let message = body["message"].as_str().unwrap_or_default();
    assert!(
        message.contains("could not be stored") && message.contains("refused"),
        "{what}: the message says why: {message}"
    );
}

/// What a client can read of the fleet's durable state.
async fn durable_state(s: &TestServer) -> anyhow::Result<(Value, Value, Value)> {
    let (_, routes) = s.get("/routes").await?;
    let (_, formations) = s.get("/formations").await?;
    let (_, map) = s.get("/map").await?;
    // Elapsed time and live errors are not state.
    let formations: Vec<Value> = formations
        .as_array()
        .cloned()
        .unwrap_or_default()
        .into_iter()
        .map(|f| json!({"id": f["id"], "state": f["state"], "route_id": f["route_id"]}))
        .collect();
    Ok((routes, Value::Array(formations), map))
}

/// The map `m` with cell `[c, r]` blocked and another name.
fn with_blocked(m: &Value, name: &str, c: usize, r: usize) -> Value {
    let mut m = m.clone();
    m["name"] = json!(name);
    if let Some(row) = m["rows"][r].as_str() {
        let mut chars: Vec<char> = row.chars().collect();
        chars[c] = '@';
        m["rows"][r] = json!(chars.into_iter().collect::<String>());
    }
    m
}

/// A free cell far from the robots (who start in column 0) and from the stations.
fn far_free_cell(m: &Value) -> (usize, usize) {
    let rows: Vec<&str> = m["rows"]
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    let stations: Vec<Value> = m["stations"]
        .as_object()
        .map(|o| o.values().cloned().collect())
        .unwrap_or_default();
    let mut best = (0, 0);
    for (r, row) in rows.iter().enumerate() {
        for (c, ch) in row.chars().enumerate() {
            if ch == '.' && !stations.contains(&json!([c, r])) && c >= best.0 {
                best = (c, r);
            }
        }
    }
    best
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_commit_changes_nothing_in_memory_and_nothing_after_a_restart()
-> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let db = dir.path().join("convoy.db");
    let s = start_on(&db).await?;
    // Accepted while the store works: two routes, a formation on the first.
    let (st, kept) = s
        .post("/routes", &json!({"start": [6, 0], "goal": [6, 2]}))
        .await?;
    assert_eq!(st, 201, "{kept}");
    let rid = kept["id"].as_u64().unwrap_or_default();
    let (st, other) = s
        .post("/routes", &json!({"start": [8, 3], "goal": [10, 5]}))
        .await?;
    assert_eq!(st, 201, "{other}");
    let other_id = other["id"].as_u64().unwrap_or_default();
    let f = s
        .create_formation(&json!({"route_id": rid, "members": [{"robot_id": 1}]}))
        .await?;
    let fid = f["id"].as_u64().unwrap_or_default();
    let before = durable_state(&s).await?;

    refuse_writes(&s, true).await?;
    let (st, b) = s
        .post("/routes", &json!({"start": [2, 0], "goal": [2, 2]}))
        .await?;
    assert_refused(st, &b, "POST /routes");
    let (st, b) = s
        .post(
            "/formations",
            &json!({"route_id": other_id, "members": [{"robot_id": 2}]}),
        )
        .await?;
    assert_refused(st, &b, "POST /formations");
    for action in ["start", "abort"] {
        let (st, b) = s.post_empty(&format!("/formations/{fid}/{action}")).await?;
        assert_refused(st, &b, action);
    }
    let (st, b) = s.delete(&format!("/routes/{other_id}")).await?;
    assert_refused(st, &b, "DELETE /routes");
    let (_, map) = s.get("/map").await?;
    let (st, b) = s.put("/map", &with_blocked(&map, "refused", 10, 0)).await?;
    // Refused first for the formation that exists; without it, by the store.
    assert_eq!((st, b["error"].as_str()), (409, Some("map_in_use")), "{b}");
    // The robots are never held hostage by the database: the e-stop engages regardless.
    let (st, b) = s.post_empty("/estop").await?;
    assert_eq!((st, b["engaged"].as_bool()), (200, Some(true)), "{b}");
    let (st, b) = s.post_empty("/estop/clear").await?;
    assert_eq!((st, b["engaged"].as_bool()), (200, Some(false)), "{b}");

    // Nothing of it is live: the lists are as before.
    assert_eq!(durable_state(&s).await?, before, "memory after refusals");
    refuse_writes(&s, false).await?;
    s.server.shutdown().await;

    // Nor stored: a restart on the same database shows the same.
    let s = start_on(&db).await?;
    assert_eq!(durable_state(&s).await?, before, "after a restart");

    // A map change the store refuses keeps the old map and every route.
    let (st, b) = s.post_empty(&format!("/formations/{fid}/abort")).await?;
    assert_eq!(st, 200, "{b}");
    let before = durable_state(&s).await?;
    refuse_writes(&s, true).await?;
    let (_, map) = s.get("/map").await?;
    let (st, b) = s.put("/map", &with_blocked(&map, "refused", 10, 0)).await?;
    assert_refused(st, &b, "PUT /map");
    assert_eq!(
        durable_state(&s).await?,
        before,
        "memory after a refused map"
    );
    refuse_writes(&s, false).await?;
    s.server.shutdown().await;
    let s = start_on(&db).await?;
    // Ended formations are not restored after a restart; routes and map are.
    let after = durable_state(&s).await?;
    assert_eq!(
        (after.0, after.2),
        (before.0, before.2),
        "a refused map after a restart"
    );
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_map_puts_store_the_map_in_memory() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let db = dir.path().join("convoy.db");
    let s = start_on(&db).await?;
    // Large maps: storing one takes long enough for the requests to overlap.
    let side = 400;
    let map = json!({
        "name": "large",
        "width": side,
        "height": side,
        "cell_size_m": 0.05,
        "rows": vec![".".repeat(side); side],
    });
    let width = side;
    for round in 0..6 {
        let puts = (0..24).map(|k| {
            let body = with_blocked(&map, &format!("m{round}-{k}"), width - 1 - k % 4, 0);
            let url = format!("{}/map", s.api);
            let http = s.http.clone();
            async move { http.put(url).json(&body).send().await.map(|r| r.status()) }
        });
        for status in futures_util::future::join_all(puts).await {
            assert!(status?.is_success());
        }
        let (_, in_memory) = s.get("/map").await?;
        let stored = s
            .server
            .persist()
            .call(|st| st.map())
            .await?
            .map(|r| r.name);
        assert_eq!(
            stored.as_deref(),
            in_memory["name"].as_str(),
            "round {round}: the database holds another map than memory"
        );
    }
    let (_, in_memory) = s.get("/map").await?;
    s.server.shutdown().await;
    let s = start_on(&db).await?;
    let (_, restored) = s.get("/map").await?;
    assert_eq!(restored, in_memory, "after a restart");
    s.server.shutdown().await;
    Ok(())
}

/// The gray value at `(x, y)` of the next camera frame that satisfies `done`, within 5 s.
async fn camera_gray(
    ws: &mut tokio_tungstenite::WebSocketStream<
        tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>,
    >,
    (x, y): (u32, u32),
    done: impl Fn(u8) -> bool,
) -> anyhow::Result<u8> {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    let mut last = None;
    while tokio::time::Instant::now() < deadline {
        let Ok(Some(Ok(Message::Binary(jpeg)))) =
            tokio::time::timeout(Duration::from_secs(2), ws.next()).await
        else {
            continue;
        };
        let gray = Frame::decode_gray(&jpeg)?
            .gray_at(x, y)
            .ok_or_else(|| anyhow::anyhow!("pixel ({x}, {y}) outside the frame"))?;
        if done(gray) {
            return Ok(gray);
        }
        last = Some(gray);
    }
    anyhow::bail!("no camera frame as expected within 5 s (last gray {last:?})")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_camera_overlay_and_websocket_clients_follow_a_map_change() -> anyhow::Result<()> {
    let config = sim_config();
    let model = convoy::server::camera_model(&config);
    let s = TestServer::start(config).await?;
    let (_, map) = s.get("/map").await?;
    let (c, r) = far_free_cell(&map);
    let (fx, fy) = cell_centre_m(&map, &json!([c, r])).expect("cell centre");
    let px = model
        .image_from_floor(convoy::pose::Point::new(fx, fy))
        .expect("the cell is in view");
    let pixel = (px.x.round() as u32, px.y.round() as u32);
    let (mut camera, _) =
        tokio_tungstenite::connect_async(format!("ws://{}/api/v1/camera", s.server.addr)).await?;
    let (mut telemetry, _) = s.telemetry_snapshot().await?;
    let free = camera_gray(&mut camera, pixel, |_| true).await?;

    let blocked = with_blocked(&map, "blocked-one", c, r);
    let (st, b) = s.put("/map", &blocked).await?;
    assert_eq!(st, 200, "{b}");
    // The overlay blends the blocked-cell colour over the floor there.
    let drawn = camera_gray(&mut camera, pixel, |g| g.abs_diff(free) > 15).await;
    assert!(
        drawn.is_ok(),
        "cell [{c}, {r}] at pixel {pixel:?} stays {free} after it was blocked: {drawn:?}"
    );
    // WebSocket clients get the new map in a fresh snapshot.
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    loop {
        let m = telemetry
            .next_json(Duration::from_secs(2))
            .await
            .ok_or_else(|| anyhow::anyhow!("telemetry closed"))?;
        if m["type"] == "snapshot" {
            assert_eq!(m["map"]["name"], "blocked-one", "{}", m["map"]);
            assert_eq!(m["map"]["rows"], blocked["rows"]);
            break;
        }
        anyhow::ensure!(
            tokio::time::Instant::now() < deadline,
            "no snapshot with the new map within 5 s"
        );
    }
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_runs_paths_plot_draws_the_map_it_was_driven_on() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let (_, old_map) = s.get("/map").await?;
    let (st, route) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5]}))
        .await?;
    assert_eq!(st, 201, "{route}");
    let fid = s
        .start_formation(&json!({"route_id": route["id"], "members": [{"robot_id": 1}]}))
        .await?;
    // Drive long enough for a flushed recording, then end the run.
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    let run = loop {
        let (_, runs) = s.get("/runs").await?;
        let run = runs.as_array().and_then(|a| {
            a.iter()
                .find(|r| r["formation_id"] == fid && r["samples"].as_u64() > Some(20))
                .cloned()
        });
        if let Some(run) = run {
            break run;
        }
        anyhow::ensure!(tokio::time::Instant::now() < deadline, "no run recorded");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    let id = run["id"].as_u64().unwrap_or_default();
    let (st, b) = s.post_empty(&format!("/formations/{fid}/abort")).await?;
    assert_eq!(st, 200, "{b}");
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    let summary: RunSummary = loop {
        let (_, r) = s.get(&format!("/runs/{id}")).await?;
        if r["state"] == "aborted" {
            break serde_json::from_value(r)?;
        }
        anyhow::ensure!(
            tokio::time::Instant::now() < deadline,
            "run not closed: {r}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(summary.map.as_deref(), old_map["name"].as_str());

    // Another map in use now: walls where the run drove.
    let mut new_map = old_map.clone();
    for r in 0..3 {
        new_map = with_blocked(&new_map, "walls", 6, r);
    }
    let (st, b) = s.put("/map", &new_map).await?;
    assert_eq!(st, 200, "{b}");

    let csv = s
        .http
        .get(format!("{}/runs/{id}/telemetry.csv", s.api))
        .send()
        .await?
        .text()
        .await?;
    let served = s
        .http
        .get(format!("{}/runs/{id}/plots/paths.png", s.api))
        .send()
        .await?;
    assert_eq!(served.status(), 200);
    let served = served.bytes().await?.to_vec();
    let (_, summary_now) = s.get(&format!("/runs/{id}")).await?;
    let summary_now: RunSummary = serde_json::from_value(summary_now)?;
    let grid = |m: &Value| -> anyhow::Result<convoy::map::Grid> {
        let view: MapView = serde_json::from_value(m.clone())?;
        view.to_grid().map_err(|e| anyhow::anyhow!(e))
    };
    let on_old = render_plot("paths", &summary_now, &csv, &grid(&old_map)?)?;
    let on_new = render_plot("paths", &summary_now, &csv, &grid(&new_map)?)?;
    assert_ne!(on_old, on_new, "the two maps draw differently");
    assert!(
        served == on_old,
        "the paths plot is not drawn on the run's map{}",
        if served == on_new {
            " (it is drawn on the map in use now)"
        } else {
            ""
        }
    );
    s.server.shutdown().await;
    Ok(())
}

/// Waits until formation `fid` is in `state`.
async fn wait_formation(s: &TestServer, fid: u64, state: &str) -> anyhow::Result<Value> {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    loop {
        let (_, f) = s.get(&format!("/formations/{fid}")).await?;
        if f["state"] == state {
            return Ok(f);
        }
        anyhow::ensure!(
            tokio::time::Instant::now() < deadline,
            "formation {fid} not {state}: {f}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clearing_the_estop_restarts_nothing_until_resume_all() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let (_, route) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5]}))
        .await?;
    let fid = s
        .start_formation(&json!({"route_id": route["id"], "members": [{"robot_id": 1}]}))
        .await?;
    // An operator's pause is not the e-stop's: "resume all" leaves it paused.
    let (st, _) = s.post_empty(&format!("/formations/{fid}/pause")).await?;
    assert_eq!(st, 200);
    let (_, b) = s.post_empty("/estop").await?;
    assert_eq!(b, json!({"engaged": true, "paused_formations": []}));
    let (_, b) = s.post_empty("/estop/clear").await?;
    assert_eq!(b, json!({"engaged": false, "paused_formations": []}));
    let (st, b) = s.post_empty("/resume-all").await?;
    assert_eq!((st, &b), (200, &json!({"formations": [], "tasks": []})));
    wait_formation(&s, fid, "paused").await?;
    let (st, _) = s.post_empty(&format!("/formations/{fid}/resume")).await?;
    assert_eq!(st, 200);

    let (st, b) = s.post_empty("/estop").await?;
    assert_eq!(st, 200);
    assert_eq!(b, json!({"engaged": true, "paused_formations": [fid]}));
    let (_, health) = s.get("/health").await?;
    assert_eq!(health["estop"], true);
    let (st, b) = s.post_empty("/resume-all").await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (409, Some("estop_engaged")),
        "{b}"
    );

    let (st, b) = s.post_empty("/estop/clear").await?;
    assert_eq!(st, 200);
    assert_eq!(b, json!({"engaged": false, "paused_formations": [fid]}));
    let (_, health) = s.get("/health").await?;
    assert_eq!(health["estop"], false);
    // Well past the control loop's reaction time, nothing moves again by itself.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let (_, f) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(f["state"], "paused", "clearing the e-stop restarted {f}");
    let (_, robot) = s.get("/robots/1").await?;
    assert_eq!(
        (robot["v"].as_f64(), robot["omega"].as_f64()),
        (Some(0.0), Some(0.0)),
        "{robot}"
    );

    let (st, b) = s.post_empty("/resume-all").await?;
    assert_eq!(st, 200, "{b}");
    let resumed: Vec<u64> = b["formations"]
        .as_array()
        .map(|a| a.iter().filter_map(|f| f["id"].as_u64()).collect())
        .unwrap_or_default();
    assert_eq!(resumed, vec![fid], "{b}");
    wait_formation(&s, fid, "running").await?;
    let (_, b) = s.post_empty("/resume-all").await?;
    assert_eq!(
        b,
        json!({"formations": [], "tasks": []}),
        "nothing waits any more"
    );

    // Aborting a formation releases its route, as a task cancel does.
    let (st, _) = s.post_empty(&format!("/formations/{fid}/abort")).await?;
    assert_eq!(st, 200);
    let (st, b) = s.get(&format!("/routes/{}", route["id"])).await?;
    assert_eq!(
        st, 404,
        "the aborted formation's route is still reserved: {b}"
    );
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_task_paused_by_the_estop_stays_paused_until_resume_all() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let (st, task) = s
        .post(
            "/tasks",
            &json!({"from": [0, 4], "to": [2, 0], "robots": [1]}),
        )
        .await?;
    assert_eq!(st, 201, "{task}");
    let id = task["id"].as_u64().unwrap_or_default();
    let wait_task = |want: &'static str| {
        let s = &s;
        async move {
            let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
            loop {
                let (_, t) = s.get(&format!("/tasks/{id}")).await?;
                if t["state"] == want {
                    return anyhow::Ok(t);
                }
                anyhow::ensure!(tokio::time::Instant::now() < deadline, "not {want}: {t}");
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    };
    wait_task("running").await?;
    let (st, _) = s.post_empty("/estop").await?;
    assert_eq!(st, 200);
    let paused = wait_task("paused").await?;
    assert_eq!(paused["pause_cause"], "estop");
    let (st, _) = s.post_empty("/estop/clear").await?;
    assert_eq!(st, 200);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let (_, t) = s.get(&format!("/tasks/{id}")).await?;
    assert_eq!(
        (t["state"].as_str(), t["pause_cause"].as_str()),
        (Some("paused"), Some("estop")),
        "{t}"
    );
    let (st, b) = s.post_empty("/resume-all").await?;
    assert_eq!(st, 200, "{b}");
    assert_eq!(b["tasks"][0]["id"], id, "{b}");
    assert_eq!(b["tasks"][0]["state"], "running", "{b}");
    assert_eq!(b["formations"][0]["state"], "running", "{b}");
    s.server.shutdown().await;
    Ok(())
}
