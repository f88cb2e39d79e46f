//! Bad requests get 4xx with a JSON `{"error", "message"}` body — never a 500.

use convoy_tests::{TestServer, sim_config};
use reqwest::Method;
use serde_json::{Value, json};

fn assert_error(status: u16, body: &Value, want_status: u16, want_code: &str, mentions: &str) {
    assert_eq!(status, want_status, "body: {body}");
    assert_eq!(body["error"], want_code, "body: {body}");
    let message = body["message"].as_str().unwrap_or_default();
    assert!(
        message.contains(mentions),
        "message {message:?} should mention {mentions:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_clear_4xx_errors() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;

    // Malformed JSON: 400.
    let (st, b) = s
        .raw(
            Method::POST,
            "/routes",
            "application/json",
            "{\"start\": [0,",
        )
        .await?;
    assert_error(st, &b, 400, "invalid_json", "EOF");
    // Well-formed JSON of the wrong shape: 422 naming the field.
    let (st, b) = s.post("/routes", &json!({"start": [0, 3]})).await?;
    assert_error(st, &b, 422, "invalid_body", "goal");
    let (st, b) = s
        .post(
            "/routes",
            &json!({"start": [0, 3], "goal": [10, 5], "bogus": 1}),
        )
        .await?;
    assert_error(st, &b, 422, "invalid_body", "bogus");
    // A whole number written as a float is that integer (JSON has one number type); a
    // fraction where an integer belongs is refused, naming the element.
    let (st, b) = s
        .raw(
            Method::POST,
            "/routes/preview",
            "application/json",
            r#"{"start": [0.0, 3.0], "goal": [1e1, 5]}"#,
        )
        .await?;
    assert_eq!(st, 200, "{b}");
    assert_eq!(
        (&b["start"], &b["goal"]),
        (&json!([0, 3]), &json!([10, 5])),
        "{b}"
    );
    let (st, b) = s
        .post("/routes", &json!({"start": [0.5, 3], "goal": [10, 5]}))
        .await?;
    assert_error(
        st,
        &b,
        422,
        "invalid_body",
        "start: must be a cell [column, row] of two non-negative integers, or a station name",
    );
    // Stations name cells on /routes as on /tasks: the view gives the cells.
    let (st, b) = s
        .post(
            "/routes/preview",
            &json!({"start": "start", "goal": "goal"}),
        )
        .await?;
    assert_eq!(st, 200, "{b}");
    assert_eq!(
        (&b["start"], &b["goal"]),
        (&json!([0, 2]), &json!([10, 5])),
        "{b}"
    );
    let (st, b) = s
        .post("/routes", &json!({"start": [0, 3], "goal": "dock-z"}))
        .await?;
    assert_error(
        st,
        &b,
        422,
        "unknown_station",
        "unknown station \"dock-z\": the map's stations are goal, park-1, park-2, start",
    );
    // Errors in the user's words, without serde's or Rust's: what a field must be, the
    // stations there are, states by their wire names.
    for (body, field, expected) in [
        (
            json!({"from": "start", "to": "goal", "robots": "two"}),
            "robots: ",
            "must be a number of robots (1 or more) or a list of robot ids",
        ),
        (
            json!({"from": "start", "to": [-1, 2], "robots": 1}),
            "to: ",
            "must be a cell [column, row] of two non-negative integers, or a station name",
        ),
    ] {
        let (st, b) = s.post("/tasks", &body).await?;
        assert_error(st, &b, 422, "invalid_body", &format!("{field}{expected}"));
        let message = b["message"].as_str().unwrap_or_default();
        for internal in ["untagged", "enum", "RobotChoice", "Place", "deserialize"] {
            assert!(!message.contains(internal), "{message}");
        }
    }
    let (st, b) = s
        .post(
            "/tasks",
            &json!({"from": "nowhere", "to": "goal", "robots": 1}),
        )
        .await?;
    assert_error(
        st,
        &b,
        422,
        "unknown_station",
        "the map's stations are goal, park-1, park-2, start",
    );
    // Not JSON at all: 415.
    let (st, b) = s.raw(Method::POST, "/routes", "text/plain", "hi").await?;
    assert_error(st, &b, 415, "unsupported_media_type", "application/json");
    // Too large: 413.
    let big = format!(
        "{{\"start\":[0,3],\"goal\":[10,5],\"x\":\"{}\"}}",
        "a".repeat(2 << 20)
    );
    let (st, b) = s
        .raw(Method::POST, "/routes", "application/json", big)
        .await?;
    assert_error(st, &b, 413, "payload_too_large", "");

    // Blocked, outside and unreachable cells.
    let (st, b) = s
        .post("/routes", &json!({"start": [1, 0], "goal": [10, 5]}))
        .await?;
    assert_error(st, &b, 422, "cell_blocked", "blocked");
    let (st, b) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [99, 5]}))
        .await?;
    assert_error(st, &b, 422, "cell_outside_map", "outside");
    let (st, b) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5], "connectivity": "eight", "heuristic": "manhattan"}))
        .await?;
    assert_error(st, &b, 422, "invalid_heuristic", "manhattan");

    // No path on a map whose two halves a wall separates (then environment 1 comes back).
    let (_, env1) = s.get("/map").await?;
    let wall =
        json!({"name": "wall", "width": 5, "height": 1, "cell_size_m": 0.353, "rows": ["..@.."]});
    let (st, b) = s
        .raw(Method::PUT, "/map", "application/json", wall.to_string())
        .await?;
    assert_eq!(st, 200, "{b}");
    let (st, b) = s
        .post("/routes", &json!({"start": [0, 0], "goal": [4, 0]}))
        .await?;
    assert_error(st, &b, 422, "no_path", "no path from [0, 0] to [4, 0]");
    let (st, b) = s
        .raw(Method::PUT, "/map", "application/json", env1.to_string())
        .await?;
    assert_eq!(st, 200, "{b}");
    // A reserved route is an obstacle: its cells cannot start or end another route, and it
    // cuts column 0 of environment 1 in two.
    let (st, route) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5]}))
        .await?;
    assert_eq!(st, 201, "{route}");
    let (st, b) = s
        .post("/routes", &json!({"start": [0, 1], "goal": [10, 4]}))
        .await?;
    assert_error(
        st,
        &b,
        409,
        "cell_reserved",
        "goal cell [10, 4] is reserved",
    );
    let (st, b) = s
        .post("/routes", &json!({"start": [0, 1], "goal": [0, 0]}))
        .await?;
    assert_eq!(st, 201, "{b}");
    let (st, b) = s
        .post("/routes", &json!({"start": [0, 2], "goal": [2, 0]}))
        .await?;
    assert_error(st, &b, 409, "cell_reserved", "reserved");

    // Unknown and malformed ids.
    let (st, b) = s.get("/routes/999").await?;
    assert_error(st, &b, 404, "not_found", "route 999");
    let (st, b) = s.get("/routes/abc").await?;
    assert_error(
        st,
        &b,
        400,
        "invalid_path",
        "`abc` in the path is not a whole number of 0 or more",
    );
    // Values of the wrong type are named in JSON's words, never Rust's (`u32`, `i32`, `u64`,
    // `f64`, `sequence`).
    for (path, body, expected) in [
        (
            "/tasks",
            json!({"from": "start", "to": "goal", "priority": "high"}),
            "priority: invalid type: string \"high\", expected a whole number",
        ),
        (
            "/formations",
            json!({"route_id": 1, "members": [{"robot_id": "a"}]}),
            "expected a whole number of 0 or more",
        ),
        (
            "/formations",
            json!({"route_id": -1, "members": [{"robot_id": 1}]}),
            "route_id: invalid value: integer `-1`, expected a whole number of 0 or more",
        ),
        (
            "/tasks",
            json!({"from": "start", "to": "goal", "offset_m": "wide"}),
            "expected a number",
        ),
    ] {
        let (st, b) = s.post(path, &body).await?;
        assert_error(st, &b, 422, "invalid_body", expected);
        let message = b["message"].as_str().unwrap_or_default();
        for rust in ["u32", "i32", "u64", "f64", "sequence", "struct "] {
            assert!(!message.contains(rust), "{path} {body}: {message}");
        }
    }
    let (st, b) = s.get("/robots/77").await?;
    assert_error(st, &b, 404, "not_found", "robot 77");
    let (st, b) = s.get("/nope").await?;
    assert_error(st, &b, 404, "not_found", "/api/v1/nope");
    let (st, b) = s
        .raw(Method::DELETE, "/robots", "application/json", "")
        .await?;
    assert_error(st, &b, 405, "method_not_allowed", "/api/v1/robots");

    // Formations: unknown robot, duplicate member, bad gains, bad links, busy route.
    let id = route["id"].as_u64().unwrap_or_default();
    let (st, b) = s
        .post(
            "/formations",
            &json!({"route_id": id, "members": [{"robot_id": 9}]}),
        )
        .await?;
    // The same status and code as a task naming an unknown robot (one vocabulary).
    assert_error(st, &b, 422, "unknown_robot", "unknown robot 9");
    let (st, b) = s
        .post(
            "/formations",
            &json!({"route_id": id, "members": [{"robot_id": 1}, {"robot_id": 1}]}),
        )
        .await?;
    assert_error(st, &b, 422, "invalid_formation", "twice");
    let (st, b) = s
        .post("/formations", &json!({"route_id": id, "members": [{"robot_id": 1, "gains": {"k_x": -1, "k_y": 1, "k_theta": 1}}]}))
        .await?;
    assert_error(st, &b, 422, "invalid_formation", "k_x");
    let (st, b) = s
        .post("/formations", &json!({"route_id": id, "members": [{"robot_id": 1}, {"robot_id": 2}], "links": [[2, 1]]}))
        .await?;
    assert_error(st, &b, 422, "invalid_formation", "reachable");
    let (st, b) = s
        .post(
            "/formations",
            &json!({"route_id": 999, "members": [{"robot_id": 1}]}),
        )
        .await?;
    assert_error(st, &b, 404, "not_found", "route 999");
    let (st, f) = s
        .post(
            "/formations",
            &json!({"route_id": id, "members": [{"robot_id": 1}]}),
        )
        .await?;
    assert_eq!(st, 201, "{f}");
    let (st, b) = s
        .post(
            "/formations",
            &json!({"route_id": id, "members": [{"robot_id": 2}]}),
        )
        .await?;
    assert_error(st, &b, 409, "route_in_use", "formation");
    // Route and map in use; illegal transitions.
    let (st, b) = s
        .raw(
            Method::DELETE,
            &format!("/routes/{id}"),
            "application/json",
            "",
        )
        .await?;
    assert_error(st, &b, 409, "route_in_use", "formation");
    let (_, map) = s.get("/map").await?;
    let (st, b) = s
        .raw(Method::PUT, "/map", "application/json", map.to_string())
        .await?;
    assert_error(st, &b, 409, "map_in_use", "formation");
    let fid = f["id"].as_u64().unwrap_or_default();
    let (st, b) = s.post_empty(&format!("/formations/{fid}/resume")).await?;
    assert_error(st, &b, 409, "invalid_state", "it is created");
    let (st, b) = s.post_empty(&format!("/formations/{fid}/abort")).await?;
    assert_eq!((st, b["state"].as_str()), (200, Some("aborted")), "{b}");
    let (st, b) = s.post_empty(&format!("/formations/{fid}/start")).await?;
    assert_error(st, &b, 409, "invalid_state", "it is aborted");
    // The abort released the route (as a task cancel does); the map can be replaced (with a
    // bad map: 422).
    let (st, _) = s
        .raw(
            Method::DELETE,
            &format!("/routes/{id}"),
            "application/json",
            "",
        )
        .await?;
    assert_eq!(st, 404);
    let mut bad = map.clone();
    bad["rows"][0] = json!("x");
    let (st, b) = s
        .raw(Method::PUT, "/map", "application/json", bad.to_string())
        .await?;
    assert_error(st, &b, 422, "invalid_map", "row 0");
    let (st, b) = s
        .raw(Method::PUT, "/map", "application/json", map.to_string())
        .await?;
    assert_eq!(st, 200, "{b}");

    // E-stop blocks starting; clear allows it again.
    let (st, b) = s.post_empty("/estop").await?;
    assert_eq!((st, b["engaged"].as_bool()), (200, Some(true)));
    let (_, route) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5]}))
        .await?;
    let rid = route["id"].as_u64().unwrap_or_default();
    let (_, f) = s
        .post(
            "/formations",
            &json!({"route_id": rid, "members": [{"robot_id": 1}]}),
        )
        .await?;
    let fid = f["id"].as_u64().unwrap_or_default();
    let (st, b) = s.post_empty(&format!("/formations/{fid}/start")).await?;
    assert_error(st, &b, 409, "estop_engaged", "estop/clear");
    let (st, b) = s.post_empty("/estop/clear").await?;
    assert_eq!((st, b["engaged"].as_bool()), (200, Some(false)));
    let (st, b) = s.post_empty(&format!("/formations/{fid}/start")).await?;
    assert_eq!((st, b["state"].as_str()), (200, Some("running")), "{b}");

    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dashboard_is_served_with_index_fallback_and_api_404s_stay_json() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    std::fs::write(
        dir.path().join("index.html"),
        "<html>convoy dashboard</html>",
    )?;
    std::fs::write(dir.path().join("app.js"), "console.log(1)")?;
    let mut config = sim_config();
    config.web_dir = dir.path().to_path_buf();
    let s = TestServer::start(config).await?;
    let base = format!("http://{}", s.server.addr);
    for (path, want) in [
        ("/", "convoy dashboard"),
        ("/app.js", "console.log(1)"),
        ("/runs/3", "convoy dashboard"),
    ] {
        let r = s.http.get(format!("{base}{path}")).send().await?;
        assert_eq!(r.status().as_u16(), 200, "{path}");
        assert!(r.text().await?.contains(want), "{path}");
    }
    let (st, b) = s.get("/does-not-exist").await?;
    assert_error(st, &b, 404, "not_found", "/api/v1/does-not-exist");
    s.server.shutdown().await;
    Ok(())
}

/// A task that could never run is refused at submission, saying how many robots it needs.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_task_with_no_room_to_stand_aside_is_refused() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    // Every route from start (0,2) to goal (10,5) runs down the same 22 cells of environment
    // 1's one corridor (of 24 cells), which leaves 2 cells for the 3 robots a one-robot task
    // leaves outside. Two fit; the refusal says so and stores nothing.
    let (st, b) = s
        .post(
            "/tasks",
            &json!({"from": "start", "to": "goal", "robots": 1}),
        )
        .await?;
    assert_error(st, &b, 422, "no_room_aside", "no room to stand aside");
    let message = b["message"].as_str().unwrap_or_default();
    for part in [
        "crosses the same 22 cells",
        "2 free cells for the 3 robots",
        "ask for at least 2 robots",
    ] {
        assert!(message.contains(part), "{message:?} should say {part:?}");
    }
    let (st, b) = s
        .post(
            "/tasks",
            &json!({"from": "start", "to": "goal", "robots": [1, 2, 3]}),
        )
        .await?;
    assert_eq!(
        st, 201,
        "three robots leave one outside, with room for two: {b}"
    );
    let (_, tasks) = s.get("/tasks").await?;
    assert_eq!(tasks.as_array().map(Vec::len), Some(1), "{tasks}");
    s.server.shutdown().await;
    Ok(())
}
