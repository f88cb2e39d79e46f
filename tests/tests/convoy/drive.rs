//! The product's main path: plan a route and create a formation over HTTP, start it, follow
//! the WebSocket until it completes; every robot reaches the goal in formation, no collision.

use convoy_tests::{
    FollowedRun, TestServer, assert_valid, follow_to_completion, sim_config, ws_message_validator,
};
use serde_json::json;
use std::time::Duration;

/// Robot diameter of the simulated robots (the world's default), metres.
const ROBOT_DIAMETER_M: f64 = 0.15;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn four_robot_formation_drives_env1_to_goal_in_formation() -> anyhow::Result<()> {
    let validator = ws_message_validator()?;
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let (mut ws, first) = s.telemetry_snapshot().await?;
    assert_eq!(first["robots"].as_array().map(Vec::len), Some(4));

    // Environment 1's only corridor, from robot 1's cell to the goal station.
    let (st, route) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5]}))
        .await?;
    assert_eq!(st, 201, "{route}");
    assert_eq!(route["cost"], 20.0);
    let offsets = [0.0, -0.25, -0.5, -0.75];
    let members: Vec<_> = (1..=4)
        .map(|i| json!({"robot_id": i, "offset_m": offsets[i - 1]}))
        .collect();
    let fid = s
        .start_formation(
            &json!({"route_id": route["id"], "members": members, "topology": "unidirectional"}),
        )
        .await?;

    // Follow the WebSocket until the formation completes; every message (snapshot,
    // telemetry, events) must match the AsyncAPI document.
    assert_valid(&validator, &first);
    let run = follow_to_completion(&mut ws, &validator, fid, Duration::from_secs(120)).await?;
    let FollowedRun {
        saw_started,
        reached,
        telemetry_frames,
        duration_s: duration,
        messages,
    } = run;
    // Every kind of message the run produces was seen (and so validated).
    for kind in ["telemetry", "event"] {
        assert!(
            messages.iter().any(|m| m["type"] == kind),
            "no {kind} message"
        );
    }
    for kind in ["started", "waypoint_reached", "completed"] {
        assert!(
            messages.iter().any(|m| m["event"]["kind"] == kind),
            "no {kind} event"
        );
    }
    assert!(saw_started, "no started event");
    let count = route["waypoints_m"].as_array().map(Vec::len).unwrap_or(0) as u64;
    assert_eq!(
        reached,
        (0..count).map(Some).collect::<Vec<_>>(),
        "waypoints in order"
    );
    assert!(
        telemetry_frames as f64 >= duration * 5.0,
        "{telemetry_frames} frames in {duration} s"
    );
    // The thesis's 2-4 robot runs in environment 1 took 44-55 s.
    assert!((20.0..90.0).contains(&duration), "took {duration} s");

    let (_, f) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(f["state"], "completed");
    assert_eq!(f["progress"], 1.0);

    // Ground truth from the simulated world.
    let warehouse = s.server.warehouse().expect("simulated");
    let world = warehouse.world();
    let (poses, contacts, min_distance) = {
        let w = world.lock().expect("world");
        (w.poses(), w.contact_events(), w.min_distance_m())
    };
    assert_eq!(contacts, 0, "robots touched");
    assert!(
        min_distance > ROBOT_DIAMETER_M,
        "closest approach {min_distance} m"
    );
    let goal = route["waypoints_m"][count as usize - 1].clone();
    let (gx, gy) = (
        goal[0].as_f64().unwrap_or(0.0),
        goal[1].as_f64().unwrap_or(0.0),
    );
    let pose = |id: u32| {
        poses
            .iter()
            .find(|(i, _)| *i == id)
            .map(|(_, p)| *p)
            .expect("pose")
    };
    let leader = pose(1);
    let to_goal = (leader.x - gx).hypot(leader.y - gy);
    assert!(to_goal < 0.12, "leader {to_goal} m from the goal");
    for id in 2..=4u32 {
        let (me, ahead) = (pose(id), pose(id - 1));
        let gap = (me.x - ahead.x).hypot(me.y - ahead.y);
        assert!(
            (0.13..0.40).contains(&gap),
            "robot {id} is {gap} m behind robot {}",
            id - 1
        );
        // Each link's spacing error is within the 10 cm tolerance, so errors add up along
        // the chain: robot k sits within k·(0.25 ± 0.1) m (+ 2 cm) of the goal.
        let behind_goal = (me.x - gx).hypot(me.y - gy);
        let links = (id - 1) as f64;
        assert!(
            behind_goal < links * 0.35 + 0.02 + 0.12,
            "robot {id} is {behind_goal} m from the goal"
        );
    }
    // Completed: every robot commanded to zero (as applied by the simulated robots).
    tokio::time::sleep(Duration::from_millis(200)).await;
    for id in 1..=4 {
        let c = warehouse.robot(id).expect("sim robot").wheel_command();
        assert_eq!((c.left, c.right), (0.0, 0.0), "robot {id} still driving");
    }
    s.server.shutdown().await;
    Ok(())
}
