//! The telemetry WebSocket: every message matches `api-spec/asyncapi.yaml`; telemetry comes
//! at the configured rate; a slow client is told it lagged (telemetry and events) and never
//! stalls the loop; injected faults arrive as schema-valid `fault`/`recovered` events;
//! shutdown closes connected clients.

use convoy_tests::{TestServer, assert_valid, sim_config, ws_message_validator};
use futures_util::StreamExt;
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn messages_match_asyncapi_and_arrive_at_the_configured_rate() -> anyhow::Result<()> {
    let validator = ws_message_validator()?;
    // A message that is not a WsMessage is rejected (the validator is not vacuous).
    assert!(!validator.is_valid(&json!({"type": "telemetry", "tick": "x"})));
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let (mut ws, snapshot) = s.telemetry_snapshot().await?;
    assert_valid(&validator, &snapshot);

    // Events: e-stop, a route, a formation started, paused by the e-stop.
    let (_, route) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5]}))
        .await?;
    let (_, f) = s
        .post("/formations", &json!({"route_id": route["id"], "members": [{"robot_id": 1}, {"robot_id": 2, "offset_m": -0.25}], "topology": "bidirectional"}))
        .await?;
    let fid = f["id"].as_u64().unwrap_or_default();
    s.post_empty(&format!("/formations/{fid}/start")).await?;
    tokio::time::sleep(Duration::from_millis(300)).await;
    s.post_empty("/estop").await?;

    let t0 = Instant::now();
    let mut telemetry = 0;
    let mut kinds: Vec<String> = Vec::new();
    // Whether a frame between the `started` and `estop_engaged` events commanded motion,
    // and the commanded (v, ω) of the last frame of the window (long after the e-stop).
    let mut moving_before_estop = false;
    let mut last_commands = Vec::new();
    while t0.elapsed() < Duration::from_secs(2) {
        let m = ws.next_json(Duration::from_secs(2)).await.expect("message");
        assert_valid(&validator, &m);
        match m["type"].as_str() {
            Some("telemetry") => {
                telemetry += 1;
                let robots = m["robots"].as_array().expect("robots");
                assert_eq!(robots.len(), 4);
                let commands: Vec<(f64, f64)> = robots
                    .iter()
                    .map(|r| {
                        (
                            r["v"].as_f64().unwrap_or(f64::NAN),
                            r["omega"].as_f64().unwrap_or(f64::NAN),
                        )
                    })
                    .collect();
                let driving = kinds.iter().any(|k| k == "started")
                    && !kinds.iter().any(|k| k == "estop_engaged");
                if driving && commands.iter().any(|(v, _)| *v != 0.0) {
                    moving_before_estop = true;
                }
                last_commands = commands;
                assert!(
                    robots
                        .iter()
                        .all(|r| r["pose"].is_object() && r["pose_age_ms"].is_number())
                );
            }
            Some("event") => kinds.push(m["event"]["kind"].as_str().unwrap_or("").to_string()),
            _ => {}
        }
    }
    // 10 Hz for 2 s (allow for start-up jitter).
    assert!(
        (15..=25).contains(&telemetry),
        "{telemetry} telemetry frames in 2 s"
    );
    for k in ["started", "estop_engaged", "paused"] {
        assert!(kinds.iter().any(|x| x == k), "no {k} event in {kinds:?}");
    }
    // After the e-stop every robot is commanded to zero.
    let (_, robots) = s.get("/robots").await?;
    for r in robots.as_array().expect("robots") {
        assert_eq!(r["wheels"], json!({"left": 0.0, "right": 0.0}), "{r}");
    }
    // The formation really drove before the e-stop, and the telemetry shows it stopped.
    assert!(
        moving_before_estop,
        "no frame commanded motion before the e-stop"
    );
    assert_eq!(last_commands.len(), 4);
    assert!(
        last_commands.iter().all(|c| *c == (0.0, 0.0)),
        "last frame, 2 s after the e-stop, still commands {last_commands:?}"
    );

    // Shutdown closes the connected client and completes.
    let t = Instant::now();
    s.server.shutdown().await;
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "shutdown took {:?}",
        t.elapsed()
    );
    let mut closed = false;
    for _ in 0..50 {
        if ws.next_json(Duration::from_secs(1)).await.is_none() {
            closed = true;
            break;
        }
    }
    assert!(closed, "client not closed by shutdown");
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_client_is_told_it_lagged_and_never_stalls_the_loop() -> anyhow::Result<()> {
    let validator = ws_message_validator()?;
    let mut config = sim_config();
    // Fast telemetry (~2 MB/s) so a client that stops reading fills the socket buffers
    // (the server's send buffer autotunes up to 4 MB here) within a few seconds.
    config.telemetry.rate_hz = 1000.0;
    let control_hz = config.control.rate_hz;
    let telemetry_hz = config.telemetry.rate_hz;
    let s = TestServer::start(config).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let fleet = s.server.fleet().clone();

    // A client with a tiny receive buffer that stops reading.
    let socket = tokio::net::TcpSocket::new_v4()?;
    socket.set_recv_buffer_size(4096)?;
    let stream = socket.connect(s.server.addr).await?;
    let (mut slow, _) = tokio_tungstenite::client_async(s.telemetry_url(), stream).await?;
    let mut fast = s.telemetry().await?;

    let t0 = Instant::now();
    let (_, before) = s.get("/health").await?;
    fleet.clear_metrics();
    let mut fast_frames = 0;
    while t0.elapsed() < Duration::from_secs(5) {
        if fast.next_json(Duration::from_secs(1)).await.is_some() {
            fast_frames += 1;
        }
    }
    let (_, after) = s.get("/health").await?;
    let elapsed = t0.elapsed().as_secs_f64();
    let tick_periods = fleet.metrics().tick_period_ms;
    // The control loop kept its rate while the slow client was stuck: at least 90 % of the
    // nominal ticks of the measured window (which the two /health reads lie inside), and
    // no more than the nominal count (a loop that bursts to catch up would exceed it).
    let ticks = after["ticks"].as_u64().unwrap_or(0) - before["ticks"].as_u64().unwrap_or(0);
    let nominal = elapsed * control_hz;
    assert!(
        ticks as f64 >= 0.9 * nominal,
        "only {ticks} control ticks in {elapsed:.2} s (nominal {nominal:.0})"
    );
    assert!(
        ticks as f64 <= nominal + 2.0,
        "{ticks} control ticks in {elapsed:.2} s (nominal {nominal:.0})"
    );
    // No tick waited on the stuck client: the longest period stays under five nominal
    // periods. (The p99-within-2-ms target is measured by `tests/load.rs`, which runs alone;
    // here the other tests' servers share the two cores.)
    let nominal_ms = 1000.0 / control_hz;
    let longest = tick_periods.quantile(1.0).expect("tick period samples");
    assert!(
        tick_periods.len() as f64 >= 0.9 * nominal,
        "{} tick period samples",
        tick_periods.len()
    );
    assert!(
        longest < 5.0 * nominal_ms,
        "a tick period of {longest:.2} ms (nominal {nominal_ms} ms): the loop stalled"
    );
    // The other client kept getting frames: a quarter of the nominal telemetry at least.
    let nominal_frames = elapsed * telemetry_hz;
    assert!(
        fast_frames as f64 >= 0.25 * nominal_frames,
        "fast client got {fast_frames} messages in {elapsed:.2} s (nominal {nominal_frames:.0})"
    );

    // While the slow client's sender is stuck, more events than the channel holds happen:
    // each e-stop engage and clear is one event.
    let bursts = 1000;
    for _ in 0..bursts {
        fleet.estop();
        fleet.estop_clear();
    }

    // The slow client now reads: what it gets matches the AsyncAPI document, and among it
    // are a `lagged` telemetry message and a `lagged` events message.
    let mut lagged_telemetry = None;
    let mut lagged_events = None;
    let t1 = Instant::now();
    while (lagged_telemetry.is_none() || lagged_events.is_none())
        && t1.elapsed() < Duration::from_secs(15)
    {
        let Ok(Some(Ok(Message::Text(t)))) =
            tokio::time::timeout(Duration::from_secs(1), slow.next()).await
        else {
            continue;
        };
        let m: Value = serde_json::from_str(&t)?;
        assert_valid(&validator, &m);
        if m["type"] == "lagged" {
            match m["stream"].as_str() {
                Some("telemetry") => lagged_telemetry = Some(m),
                Some("events") => lagged_events = Some(m),
                other => panic!("lagged message for stream {other:?}: {m}"),
            }
        }
    }
    let lagged = lagged_telemetry.expect("no lagged telemetry message");
    assert!(lagged["skipped"].as_u64().unwrap_or(0) > 0, "{lagged}");
    // 2000 events into a channel of EVENT_CAPACITY while the sender is stalled: all but
    // the channel's capacity were skipped (less the few it may have taken before it stalled).
    let lagged = lagged_events.expect("no lagged events message");
    let skipped = lagged["skipped"].as_u64().unwrap_or(0);
    let overflow = 2 * bursts - convoy::fleet::runtime::EVENT_CAPACITY as u64;
    assert!(
        (overflow - 64..=overflow).contains(&skipped),
        "{skipped} events skipped, expected about {overflow}: {lagged}"
    );
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fault_and_recovered_events_match_asyncapi() -> anyhow::Result<()> {
    let validator = ws_message_validator()?;
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let (mut ws, _) = s.telemetry_snapshot().await?;

    // Hide robot 3's marker from the camera: its pose goes stale (a `fault` event), then it
    // is seen again (a `recovered` event). Robot 3 is idle, so no formation is named.
    let (st, ack) = s
        .post(
            "/sim/faults",
            &json!({"kind": "hide_marker", "robot_id": 3, "duration_s": 0.6}),
        )
        .await?;
    assert_eq!(
        (st, ack["kind"].as_str()),
        (200, Some("hide_marker")),
        "{ack}"
    );
    let mut fault = None;
    let mut recovered = None;
    let t0 = Instant::now();
    while recovered.is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "fault {fault:?}, recovered {recovered:?} after 10 s"
        );
        let m = ws.next_json(Duration::from_secs(2)).await.expect("message");
        assert_valid(&validator, &m);
        if m["type"] != "event" {
            continue;
        }
        match m["event"]["kind"].as_str() {
            Some("fault") => {
                assert!(fault.is_none(), "a second fault: {m}");
                fault = Some(m);
            }
            Some("recovered") => {
                assert!(fault.is_some(), "recovered before the fault: {m}");
                recovered = Some(m);
            }
            _ => {}
        }
    }
    let fault = fault.expect("fault");
    let e = &fault["event"];
    assert_eq!(e["code"], "pose_stale", "{fault}");
    assert_eq!(e["robot_id"], 3, "{fault}");
    assert_eq!(e["formation_id"], Value::Null, "{fault}");
    assert!(
        e["message"].as_str().is_some_and(|m| m.contains("robot 3")),
        "{fault}"
    );
    let recovered = recovered.expect("recovered");
    assert_eq!(recovered["event"]["code"], "pose_stale", "{recovered}");
    assert_eq!(recovered["event"]["robot_id"], 3, "{recovered}");
    assert!(
        recovered["seq"].as_u64() > fault["seq"].as_u64(),
        "{fault} then {recovered}"
    );
    // The schema really checks fault events: a wrong field type or a missing field fails.
    let mut bad = fault.clone();
    bad["event"]["robot_id"] = json!("three");
    assert!(!validator.is_valid(&bad), "{bad}");
    let mut bad = fault.clone();
    bad["event"]
        .as_object_mut()
        .expect("event object")
        .remove("code");
    assert!(!validator.is_valid(&bad), "{bad}");
    s.server.shutdown().await;
    Ok(())
}
