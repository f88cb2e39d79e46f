//! One status per robot, end to end: `GET /robots`, `GET /robots/{id}` and the telemetry
//! stream say `idle`, `lost` (a marker hidden through the fault-injection API), `estopped`,
//! `driving`, and `blocked` for the member of a formation held by a lost one.

use convoy_tests::{TestServer, Ws, assert_valid, sim_config, ws_message_validator};
use serde_json::{Value, json};
use std::time::Duration;

/// Polls `GET /robots/{id}` until `pred` holds for it; returns that view.
async fn robot_until(
    s: &TestServer,
    id: u32,
    timeout: Duration,
    what: &str,
    pred: impl Fn(&Value) -> bool,
) -> anyhow::Result<Value> {
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let (st, r) = s.get(&format!("/robots/{id}")).await?;
        anyhow::ensure!(st == 200, "GET /robots/{id} answered {st}: {r}");
        if pred(&r) {
            return Ok(r);
        }
        if tokio::time::Instant::now() > deadline {
            anyhow::bail!("robot {id} not {what} after {timeout:?}: {r}");
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Reads telemetry frames until robot `id` has `status` in one; returns its entry. Every
/// message is checked against the AsyncAPI document.
async fn telemetry_until(
    ws: &mut Ws,
    validator: &jsonschema::Validator,
    id: u32,
    status: &str,
    timeout: Duration,
) -> anyhow::Result<Value> {
    let deadline = tokio::time::Instant::now() + timeout;
    while tokio::time::Instant::now() < deadline {
        let Some(m) = ws.next_json(Duration::from_secs(2)).await else {
            anyhow::bail!("telemetry socket closed or silent");
        };
        assert_valid(validator, &m);
        if m["type"] != "telemetry" {
            continue;
        }
        let robots = m["robots"].as_array().cloned().unwrap_or_default();
        if let Some(r) = robots.into_iter().find(|r| r["id"] == id)
            && r["status"] == status
        {
            return Ok(r);
        }
    }
    anyhow::bail!("no telemetry frame with robot {id} {status} within {timeout:?}")
}

fn status(r: &Value) -> &str {
    r["status"].as_str().unwrap_or("")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hidden_marker_reads_lost_then_idle_and_the_estop_reads_estopped() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(15)).await?;
    let validator = ws_message_validator()?;
    let mut ws = s.telemetry().await?;
    let idle = robot_until(&s, 3, Duration::from_secs(5), "idle", |r| {
        status(r) == "idle"
    })
    .await?;
    assert!(
        idle["status_reason"].is_null(),
        "idle has no reason: {idle}"
    );

    let (st, ack) = s
        .post(
            "/sim/faults",
            &json!({"kind": "hide_marker", "robot_id": 3, "duration_s": 1.5}),
        )
        .await?;
    assert_eq!(st, 200, "{ack}");
    let lost = robot_until(&s, 3, Duration::from_secs(3), "lost", |r| {
        status(r) == "lost"
    })
    .await?;
    let reason = lost["status_reason"].as_str().unwrap_or_default();
    let age: f64 = reason
        .strip_prefix("pose ")
        .and_then(|r| r.strip_suffix(" s old"))
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("reason {reason:?} is not \"pose N.N s old\""));
    let pose_age_s = lost["pose_age_ms"].as_f64().unwrap_or_default() / 1000.0;
    assert!(
        (age - pose_age_s).abs() <= 0.05 + 1e-9 && pose_age_s > 0.25,
        "reason {reason:?} against pose age {pose_age_s} s"
    );
    // The others are still idle: the status is per robot.
    let (_, all) = s.get("/robots").await?;
    for r in all.as_array().into_iter().flatten() {
        if r["id"] != 3 {
            assert_eq!(status(r), "idle", "{r}");
        }
    }
    let streamed = telemetry_until(&mut ws, &validator, 3, "lost", Duration::from_secs(3)).await?;
    assert!(
        streamed["status_reason"]
            .as_str()
            .is_some_and(|r| r.starts_with("pose ") && r.ends_with(" s old")),
        "{streamed}"
    );

    // Seen again: idle, with no reason.
    let back = robot_until(&s, 3, Duration::from_secs(5), "idle again", |r| {
        status(r) == "idle"
    })
    .await?;
    assert!(back["status_reason"].is_null(), "{back}");
    telemetry_until(&mut ws, &validator, 3, "idle", Duration::from_secs(3)).await?;

    // The e-stop holds every robot, whatever else holds.
    let (st, _) = s.post_empty("/estop").await?;
    assert_eq!(st, 200);
    let (_, all) = s.get("/robots").await?;
    let all = all.as_array().cloned().unwrap_or_default();
    assert_eq!(all.len(), 4);
    for r in &all {
        assert_eq!(status(r), "estopped", "{r}");
        assert_eq!(r["status_reason"], "emergency stop engaged", "{r}");
    }
    telemetry_until(&mut ws, &validator, 1, "estopped", Duration::from_secs(3)).await?;
    let (st, _) = s.post_empty("/estop/clear").await?;
    assert_eq!(st, 200);
    robot_until(&s, 1, Duration::from_secs(3), "idle after the clear", |r| {
        status(r) == "idle"
    })
    .await?;
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lost_member_is_lost_and_the_member_it_holds_is_blocked() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(15)).await?;
    let route = s.create_route([0, 3], [10, 5]).await?;
    let members = json!([{"robot_id": 1, "offset_m": 0.0}, {"robot_id": 2, "offset_m": -0.35}]);
    let created = s
        .create_formation(&json!({"route_id": route["id"], "members": members}))
        .await?;
    let fid = created["id"].as_u64().unwrap_or_default();
    let r1 = robot_until(&s, 1, Duration::from_secs(2), "assigned", |r| {
        status(r) == "assigned"
    })
    .await?;
    assert_eq!(
        r1["status_reason"],
        format!("in formation {fid} (not started)"),
        "{r1}"
    );
    let (st, started) = s.post_empty(&format!("/formations/{fid}/start")).await?;
    assert_eq!(st, 200, "{started}");
    let r1 = robot_until(&s, 1, Duration::from_secs(2), "driving", |r| {
        status(r) == "driving"
    })
    .await?;
    assert_eq!(
        r1["status_reason"],
        format!("driving in formation {fid}"),
        "{r1}"
    );

    let (st, ack) = s
        .post(
            "/sim/faults",
            &json!({"kind": "hide_marker", "robot_id": 2, "duration_s": 1.5}),
        )
        .await?;
    assert_eq!(st, 200, "{ack}");
    let r1 = robot_until(&s, 1, Duration::from_secs(3), "blocked", |r| {
        status(r) == "blocked"
    })
    .await?;
    assert_eq!(
        r1["status_reason"],
        format!("formation {fid} held: robot 2 is lost"),
        "{r1}"
    );
    let (_, r2) = s.get("/robots/2").await?;
    assert_eq!(status(&r2), "lost", "{r2}");
    // Seen again, the formation drives on by itself (`control.resume_when_seen`).
    robot_until(&s, 1, Duration::from_secs(5), "driving again", |r| {
        status(r) == "driving"
    })
    .await?;
    robot_until(&s, 2, Duration::from_secs(1), "driving again", |r| {
        status(r) == "driving"
    })
    .await?;
    let (st, _) = s.post_empty(&format!("/formations/{fid}/abort")).await?;
    assert_eq!(st, 200);
    s.server.shutdown().await;
    Ok(())
}
