//! `POST /formations` success paths beyond the default chain (reverse direction, explicit
//! links, coupling and tolerances), and the planning inputs they build on: the shipped maps
//! (`GET /maps`) and route options (`connectivity`, `heuristic`).

use convoy_tests::{
    TestServer, cell_centre_m, follow_to_completion, sim_config, spec_path, true_pose,
    ws_message_validator,
};
use serde_json::{Value, json};
use std::time::Duration;

/// Distance from robot `id`'s true pose to `(x, y)`, metres.
fn distance_to(s: &TestServer, id: u32, (x, y): (f64, f64)) -> f64 {
    let p = true_pose(s, id).expect("simulated robot");
    (p.x - x).hypot(p.y - y)
}

/// Distance between two robots' true poses, metres.
fn gap(s: &TestServer, a: u32, b: u32) -> f64 {
    let (pa, pb) = (
        true_pose(s, a).expect("pose"),
        true_pose(s, b).expect("pose"),
    );
    (pa.x - pb.x).hypot(pa.y - pb.y)
}

/// Plans a route, asserting 201.
async fn route(s: &TestServer, body: Value) -> anyhow::Result<Value> {
    let (st, r) = s.post("/routes", &body).await?;
    assert_eq!(st, 201, "{body} -> {r}");
    Ok(r)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reverse_formation_drives_the_route_from_goal_to_start() -> anyhow::Result<()> {
    let validator = ws_message_validator()?;
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let (_, map) = s.get("/map").await?;
    let (mut ws, _) = s.telemetry_snapshot().await?;

    // A short route whose goal is robot 1's cell [0, 3]: driven in reverse, the robots
    // (robot 2 queued behind in [0, 2]) go down, right along row 4 and up column 2 to the
    // route's start [2, 2].
    let r = route(&s, json!({"start": [2, 2], "goal": [0, 3]})).await?;
    assert_eq!(
        r["cells"],
        json!([[2, 2], [2, 3], [2, 4], [1, 4], [0, 4], [0, 3]]),
        "{r}"
    );
    let start_centre = cell_centre_m(&map, &r["cells"][0]).expect("start centre");
    let goal_centre = cell_centre_m(&map, &r["cells"][5]).expect("goal centre");
    assert!(
        distance_to(&s, 1, goal_centre) < 0.05,
        "robot 1 not at the route's goal"
    );
    let f = s
        .create_formation(&json!({"route_id": r["id"], "direction": "reverse",
               "members": [{"robot_id": 1}, {"robot_id": 2, "offset_m": -0.25}]}))
        .await?;
    assert_eq!(f["direction"], "reverse", "{f}");
    let fid = f["id"].as_u64().expect("id");
    let (_, got) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(got["direction"], "reverse", "{got}");
    let (st, started) = s.post_empty(&format!("/formations/{fid}/start")).await?;
    assert_eq!(
        (st, started["state"].as_str()),
        (200, Some("running")),
        "{started}"
    );

    let run = follow_to_completion(&mut ws, &validator, fid, Duration::from_secs(60)).await?;
    assert!(run.saw_started);
    let count = r["waypoints_m"].as_array().map(Vec::len).unwrap_or(0) as u64;
    assert!(count >= 2, "{r}");
    assert_eq!(
        run.reached,
        (0..count).map(Some).collect::<Vec<_>>(),
        "waypoints in order"
    );
    assert!(
        (3.0..40.0).contains(&run.duration_s),
        "took {} s",
        run.duration_s
    );
    let (_, got) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(
        (got["state"].as_str(), got["progress"].as_f64()),
        (Some("completed"), Some(1.0)),
        "{got}"
    );

    // Ground truth: the leader ends at the route's START cell, the follower behind it.
    let to_start = distance_to(&s, 1, start_centre);
    assert!(
        to_start < 0.12,
        "leader {to_start} m from the route's start cell centre"
    );
    let from_goal = distance_to(&s, 1, goal_centre);
    assert!(
        from_goal > 0.5,
        "leader only {from_goal} m from where it began"
    );
    let g = gap(&s, 1, 2);
    assert!((0.13..0.40).contains(&g), "robot 2 is {g} m behind robot 1");
    assert_eq!(s.contact_events(), 0, "robots touched");
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn explicit_links_are_echoed_and_the_formation_completes() -> anyhow::Result<()> {
    let validator = ws_message_validator()?;
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let (_, map) = s.get("/map").await?;
    let mut ws = s.telemetry().await?;
    ws.next_json(Duration::from_secs(5))
        .await
        .expect("snapshot");

    // Robot 1's cell [0, 3] down, along row 4 and up to [2, 2]; three robots where robot 3
    // listens to both robots ahead of it (not one of the chain topologies).
    let r = route(&s, json!({"start": [0, 3], "goal": [2, 2]})).await?;
    let links = json!([[1, 2], [1, 3], [2, 3]]);
    let f = s
        .create_formation(&json!({"route_id": r["id"], "links": links,
               "members": [{"robot_id": 1}, {"robot_id": 2, "offset_m": -0.25},
                           {"robot_id": 3, "offset_m": -0.5}]}))
        .await?;
    assert_eq!(f["links"], links, "{f}");
    let fid = f["id"].as_u64().expect("id");
    let (st, got) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(st, 200, "{got}");
    assert_eq!(got["links"], links, "{got}");
    assert_eq!(got["state"], "created", "{got}");
    let ids: Vec<_> = got["members"]
        .as_array()
        .expect("members")
        .iter()
        .map(|m| m["robot_id"].as_u64())
        .collect();
    assert_eq!(ids, [Some(1), Some(2), Some(3)], "{got}");
    // Topology and links together are refused (so links are not silently dropped).
    let other = route(&s, json!({"start": [10, 3], "goal": [10, 5]})).await?;
    let (st, b) = s
        .post(
            "/formations",
            &json!({"route_id": other["id"], "links": [[4, 4]], "topology": "unidirectional",
                    "members": [{"robot_id": 4}]}),
        )
        .await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (422, Some("invalid_formation")),
        "{b}"
    );
    assert!(
        b["message"]
            .as_str()
            .is_some_and(|m| m.contains("either topology or links")),
        "{b}"
    );

    let (st, started) = s.post_empty(&format!("/formations/{fid}/start")).await?;
    assert_eq!(
        (st, started["state"].as_str()),
        (200, Some("running")),
        "{started}"
    );
    let run = follow_to_completion(&mut ws, &validator, fid, Duration::from_secs(60)).await?;
    let count = r["waypoints_m"].as_array().map(Vec::len).unwrap_or(0) as u64;
    assert_eq!(run.reached, (0..count).map(Some).collect::<Vec<_>>());
    let (_, got) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(
        (got["state"].as_str(), got["progress"].as_f64()),
        (Some("completed"), Some(1.0)),
        "{got}"
    );
    assert_eq!(got["links"], links, "{got}");

    let goal = cell_centre_m(&map, &json!([2, 2])).expect("goal centre");
    let to_goal = distance_to(&s, 1, goal);
    assert!(to_goal < 0.12, "leader {to_goal} m from the goal");
    // Followers keep their spacing to their parent, the nearest member towards the leader
    // along the links (breadth first): robot 2 → robot 1 at 0.25 m, and robot 3, linked
    // to robot 1 directly, → robot 1 at 0.5 m; within the 10 cm tolerance (+ lateral slack).
    for (id, spacing) in [(2, 0.25), (3, 0.5)] {
        let g = gap(&s, 1, id);
        assert!(
            (spacing - 0.12..spacing + 0.18).contains(&g),
            "robot {id} is {g} m from robot 1, spacing {spacing} m"
        );
    }
    assert_eq!(s.contact_events(), 0, "robots touched");
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn coupling_tolerances_and_gains_are_echoed() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let r = route(&s, json!({"start": [0, 3], "goal": [10, 5]})).await?;
    let coupling = json!({"c_x": 0.8, "c_y": 0.002});
    let tolerances = json!({"xy_m": 0.08, "theta_m": 0.12});
    let gains = json!({"k_x": 0.9, "k_y": 6.0, "k_theta": 1.5});
    let f = s
        .create_formation(&json!({"route_id": r["id"], "topology": "bidirectional",
               "coupling": coupling, "tolerances": tolerances,
               "members": [{"robot_id": 1, "gains": gains}, {"robot_id": 2, "offset_m": -0.25}]}))
        .await?;
    let fid = f["id"].as_u64().expect("id");
    let (st, got) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(st, 200, "{got}");
    for view in [&f, &got] {
        assert_eq!(view["coupling"], coupling, "{view}");
        assert_eq!(view["tolerances"], tolerances, "{view}");
        assert_eq!(view["members"][0]["gains"], gains, "{view}");
        assert_eq!(view["members"][1]["offset_m"], -0.25, "{view}");
        // The bidirectional chain of two: each listens to the other.
        assert_eq!(view["links"], json!([[1, 2], [2, 1]]), "{view}");
        assert_eq!(view["direction"], "forward", "{view}");
    }
    // Robot 2 took the default gains, which differ from robot 1's.
    assert_ne!(got["members"][1]["gains"], gains, "{got}");

    // Without them, the defaults (thesis experiment 1: C = (1.2, 1e-5), 0.10 m / 0.10 m).
    // The abort released the route: plan it again.
    let (st, _) = s.post_empty(&format!("/formations/{fid}/abort")).await?;
    assert_eq!(st, 200);
    let r = route(&s, json!({"start": [0, 3], "goal": [10, 5]})).await?;
    let f = s
        .create_formation(&json!({"route_id": r["id"], "members": [{"robot_id": 1}]}))
        .await?;
    assert_eq!(f["coupling"], json!({"c_x": 1.2, "c_y": 0.00001}), "{f}");
    assert_eq!(f["tolerances"], json!({"xy_m": 0.1, "theta_m": 0.1}), "{f}");
    assert_eq!(f["links"], json!([]), "{f}");
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shipped_maps_are_listed_including_env1() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let (st, maps) = s.get("/maps").await?;
    assert_eq!(st, 200, "{maps}");
    let maps = maps.as_array().expect("an array of maps");
    let files: Vec<_> = maps.iter().map(|m| m["file"].as_str()).collect();
    assert!(files.contains(&Some("env1.map")), "{files:?}");
    assert!(files.contains(&Some("env2.map")), "{files:?}");
    let env1 = maps.iter().find(|m| m["file"] == "env1.map").expect("env1");
    let m = &env1["map"];
    assert_eq!(
        (
            m["name"].as_str(),
            m["width"].as_u64(),
            m["height"].as_u64()
        ),
        (Some("env1"), Some(11), Some(6)),
        "{m}"
    );
    assert_eq!(m["cell_size_m"], 0.353, "{m}");
    assert_eq!(
        m["stations"],
        json!({"start": [0, 2], "goal": [10, 5], "park-1": [0, 0], "park-2": [0, 1]}),
        "{m}"
    );
    assert_eq!(m["parking"], json!(["park-1", "park-2"]), "{m}");
    assert_eq!(m["stations"]["start"], json!([0, 2]), "{m}");
    // Its rows are those of maps/env1.map, and it is the map in use by default.
    let text = std::fs::read_to_string(spec_path("../maps/env1.map"))?;
    let rows: Vec<&str> = text.lines().skip_while(|l| *l != "map").skip(1).collect();
    assert_eq!(m["rows"], json!(rows), "{m}");
    let (_, current) = s.get("/map").await?;
    assert_eq!(&current, m);
    let env2 = &maps.iter().find(|m| m["file"] == "env2.map").expect("env2")["map"];
    assert_ne!(env2["rows"], m["rows"]);
    s.server.shutdown().await;
    Ok(())
}

/// Plans `start` → `goal` with `options`, returns (cells, cost) and releases the route.
async fn plan(
    s: &TestServer,
    start: [u32; 2],
    goal: [u32; 2],
    options: Value,
) -> anyhow::Result<(Value, f64)> {
    let mut body = json!({"start": start, "goal": goal});
    for (k, v) in options.as_object().expect("options") {
        body[k] = v.clone();
    }
    let r = route(s, body).await?;
    let (st, _) = s
        .raw(
            reqwest::Method::DELETE,
            &format!("/routes/{}", r["id"]),
            "application/json",
            "",
        )
        .await?;
    assert_eq!(st, 204);
    Ok((r["cells"].clone(), r["cost"].as_f64().expect("cost")))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn eight_connected_routes_cost_the_octile_optimum() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    // The last plan below goes round robot 1, which only counts once the camera has seen it:
    // planning before the first frame is detected (slow on a loaded machine) would not.
    s.wait_ready(Duration::from_secs(15)).await?;
    let eight = |h: &str| json!({"connectivity": "eight", "heuristic": h});

    // Environment 1 has no free 2×2 block, so without corner cutting no diagonal is ever
    // allowed: 8-connected optima equal the 4-connected ones. [0, 3] → [1, 4] would cost √2
    // cutting the corner of the blocked [1, 3]; it costs 2 (down, then right).
    for h in ["octile", "euclidean"] {
        let (cells, cost) = plan(&s, [0, 3], [1, 4], eight(h)).await?;
        assert_eq!(cells, json!([[0, 3], [0, 4], [1, 4]]), "{h}");
        assert_eq!(cost, 2.0, "{h}");
        // The one corridor from robot 1's cell to the goal station: 20 cells moved.
        let (_, cost) = plan(&s, [0, 3], [10, 5], eight(h)).await?;
        assert_eq!(cost, 20.0, "{h}");
    }
    // An inadmissible combination is refused with a message that says why.
    let (st, b) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5], "connectivity": "eight", "heuristic": "manhattan"}))
        .await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (422, Some("invalid_heuristic")),
        "{b}"
    );
    let msg = b["message"].as_str().unwrap_or_default();
    for word in ["manhattan", "overestimates", "octile"] {
        assert!(msg.contains(word), "{msg:?} should mention {word:?}");
    }
    let (_, routes) = s.get("/routes").await?;
    assert_eq!(routes, json!([]), "a refused route reserved cells");

    // Environment 2 (from GET /maps) has free 2×2 blocks in its side bays: [1, 0] → [0, 3]
    // goes down column 1 and takes one diagonal, 2 + √2 (octile distance: the optimum);
    // 4-connected it costs 4.
    let (_, maps) = s.get("/maps").await?;
    let env2 = maps
        .as_array()
        .and_then(|ms| ms.iter().find(|m| m["file"] == "env2.map"))
        .expect("env2")["map"]
        .clone();
    let (st, b) = s
        .raw(
            reqwest::Method::PUT,
            "/map",
            "application/json",
            env2.to_string(),
        )
        .await?;
    assert_eq!(st, 200, "{b}");
    let optimum = 2.0 + std::f64::consts::SQRT_2;
    for h in ["octile", "euclidean"] {
        let (cells, cost) = plan(&s, [1, 0], [0, 3], eight(h)).await?;
        assert!(
            (cost - optimum).abs() < 1e-9,
            "{h}: cost {cost}, optimum {optimum}"
        );
        assert_eq!(cells, json!([[1, 0], [1, 1], [1, 2], [0, 3]]), "{h}");
    }
    let (_, cost) = plan(
        &s,
        [1, 0],
        [0, 3],
        json!({"connectivity": "four", "heuristic": "manhattan"}),
    )
    .await?;
    assert_eq!(cost, 4.0);
    // [0, 2] → [1, 3] is one diagonal (√2) on the empty map, but robot 1 still stands on
    // [0, 3] (where the map change left it): no corner cutting past a robot, so the route goes
    // round it, [0, 2] → [1, 2] → [1, 3], cost 2.
    let (cells, cost) = plan(&s, [0, 2], [1, 3], eight("octile")).await?;
    assert_eq!(cost, 2.0, "{cells}");
    assert_eq!(cells, json!([[0, 2], [1, 2], [1, 3]]));
    s.server.shutdown().await;
    Ok(())
}
