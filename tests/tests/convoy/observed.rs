//! Issue 17 item 6: robots that are only observed. A `[[robots]]` entry without `serial` on
//! a real camera source (here a recorded video: the real capture thread and ArUco tracker
//! read it) is tracked and shown as `observed`, and every way of driving it is refused.

use convoy::config::CameraSource;
use convoy::vision::CameraModel;
use convoy::vision::aruco::VideoWriter;
use convoy_tests::{TestServer, sim_config};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// Frames of the recorded clip (30 fps): long enough for the checks below.
const FRAMES: usize = 240;

fn robot(robots: &Value, id: u64) -> &Value {
    robots
        .as_array()
        .and_then(|rs| rs.iter().find(|r| r["id"] == id))
        .unwrap_or(&Value::Null)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robots_without_a_serial_port_are_tracked_shown_observed_and_never_driven()
-> anyhow::Result<()> {
    // Four robots driving loops (markers 0-3), rendered as the simulated camera would and
    // written to a video the server replays as its camera.
    let dir = tempfile::tempdir()?;
    let video = dir.path().join("observed.avi");
    let frames = convoy::sim::camera::render_moving_frames(FRAMES, CameraModel::default())?;
    let mut writer = VideoWriter::create(&video, 1280, 720, 30.0)?;
    for (frame, _) in &frames {
        writer.write(frame)?;
    }
    drop(writer);

    let mut config = sim_config();
    config.camera.source = CameraSource::File { path: video };
    // The recorded scene's markers are 0-3; the default robots wear 1-4.
    for r in &mut config.robots {
        r.marker_id = r.id - 1;
    }
    assert!(
        config.robots.iter().all(|r| r.serial.is_none()),
        "the default robots have no serial port"
    );
    let s = TestServer::start(config).await?;

    // Every robot is seen by the camera and shown as observed, with its reason.
    let deadline = Instant::now() + Duration::from_secs(6);
    let robots = loop {
        let (st, robots) = s.get("/robots").await?;
        assert_eq!(st, 200, "{robots}");
        let all = robots.as_array().is_some_and(|rs| {
            rs.len() == 4
                && rs
                    .iter()
                    .all(|r| r["status"] == "observed" && !r["pose"].is_null())
        });
        if all {
            break robots;
        }
        assert!(
            Instant::now() < deadline,
            "not every robot observed with a pose: {robots}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let one = robot(&robots, 1);
    assert!(
        one["status_reason"]
            .as_str()
            .is_some_and(|w| w.contains("no serial port")),
        "{one}"
    );
    assert!(one["serial"].is_null(), "{one}");

    // A formation with an observed robot is refused, naming it. (Column 0 of environment 1
    // is off the recorded robots' loops, so the route itself is free.)
    let route = s.create_route([0, 0], [0, 4]).await?;
    let (st, b) = s
        .post(
            "/formations",
            &json!({"route_id": route["id"], "members": [{"robot_id": 2}]}),
        )
        .await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (422, Some("robot_observed_only")),
        "{b}"
    );
    let message = b["message"].as_str().unwrap_or_default();
    assert!(
        message.contains("robot 2") && message.contains("no serial port"),
        "{message}"
    );

    // So is a task naming one, and a task asking for a count the fleet cannot drive.
    let (st, b) = s
        .post(
            "/tasks",
            &json!({"from": "start", "to": "goal", "robots": [3]}),
        )
        .await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (422, Some("robot_observed_only")),
        "{b}"
    );
    let (st, b) = s
        .post(
            "/tasks",
            &json!({"from": "start", "to": "goal", "robots": 1}),
        )
        .await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (422, Some("count_too_large")),
        "{b}"
    );
    assert!(
        b["message"]
            .as_str()
            .is_some_and(|m| m.contains("0 robots that can be driven")),
        "{b}"
    );
    let (_, tasks) = s.get("/tasks").await?;
    assert_eq!(tasks.as_array().map(Vec::len), Some(0), "{tasks}");

    // Still tracked: the poses follow the recorded robots (they move along their loops).
    let first = robot(&robots, 1)["pose"].clone();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (_, later) = s.get("/robots").await?;
    let moved = (robot(&later, 1)["pose"]["x"].as_f64().unwrap_or_default()
        - first["x"].as_f64().unwrap_or_default())
    .hypot(
        robot(&later, 1)["pose"]["y"].as_f64().unwrap_or_default()
            - first["y"].as_f64().unwrap_or_default(),
    );
    assert!(moved > 0.05, "robot 1's pose did not follow it: {moved} m");
    s.server.shutdown().await;
    Ok(())
}
