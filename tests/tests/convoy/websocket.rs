//! The telemetry WebSocket: every message matches `api-spec/asyncapi.yaml`; telemetry comes
//! at the configured rate; a slow client is told it lagged and never stalls the loop;
//! shutdown closes connected clients.

use convoy_tests::{TestServer, sim_config, spec_path};
use futures_util::StreamExt;
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// A validator of `WsMessage` from the committed AsyncAPI document.
fn ws_message_validator() -> jsonschema::Validator {
    let text = std::fs::read_to_string(spec_path("asyncapi.yaml")).expect("asyncapi.yaml");
    let doc: Value = yaml_serde::from_str(&text).expect("asyncapi.yaml is YAML");
    let schema = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$ref": "#/components/schemas/WsMessage",
        "components": { "schemas": doc["components"]["schemas"].clone() },
    });
    jsonschema::validator_for(&schema).expect("WsMessage schema compiles")
}

fn assert_valid(v: &jsonschema::Validator, m: &Value) {
    let errors: Vec<String> = v.iter_errors(m).map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "{errors:?} in {m}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn messages_match_asyncapi_and_arrive_at_the_configured_rate() -> anyhow::Result<()> {
    let validator = ws_message_validator();
    // A message that is not a WsMessage is rejected (the validator is not vacuous).
    assert!(!validator.is_valid(&json!({"type": "telemetry", "tick": "x"})));
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let mut ws = s.telemetry().await?;
    let snapshot = ws
        .next_json(Duration::from_secs(5))
        .await
        .expect("snapshot");
    assert_eq!(snapshot["type"], "snapshot");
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
    let mut kinds = Vec::new();
    let mut moving = false;
    while t0.elapsed() < Duration::from_secs(2) {
        let m = ws.next_json(Duration::from_secs(2)).await.expect("message");
        assert_valid(&validator, &m);
        match m["type"].as_str() {
            Some("telemetry") => {
                telemetry += 1;
                let robots = m["robots"].as_array().expect("robots");
                assert_eq!(robots.len(), 4);
                moving |= robots.iter().any(|r| r["v"].as_f64().unwrap_or(0.0) != 0.0);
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
    let _ = moving;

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
    let mut config = sim_config();
    // Fast telemetry (~2 MB/s) so a client that stops reading fills the socket buffers
    // (the server's send buffer autotunes up to 4 MB here) within a few seconds.
    config.telemetry.rate_hz = 1000.0;
    let s = TestServer::start(config).await?;
    s.wait_ready(Duration::from_secs(10)).await?;

    // A client with a tiny receive buffer that stops reading.
    let socket = tokio::net::TcpSocket::new_v4()?;
    socket.set_recv_buffer_size(4096)?;
    let stream = socket.connect(s.server.addr).await?;
    let (mut slow, _) = tokio_tungstenite::client_async(s.telemetry_url(), stream).await?;
    let mut fast = s.telemetry().await?;

    let (_, before) = s.get("/health").await?;
    let t0 = Instant::now();
    let mut fast_frames = 0;
    while t0.elapsed() < Duration::from_secs(5) {
        if fast.next_json(Duration::from_secs(1)).await.is_some() {
            fast_frames += 1;
        }
    }
    let (_, after) = s.get("/health").await?;
    // The control loop kept its 50 Hz while the slow client was stuck.
    let ticks = after["ticks"].as_u64().unwrap_or(0) - before["ticks"].as_u64().unwrap_or(0);
    assert!(ticks >= 90, "only {ticks} control ticks in 2 s");
    // The other client kept getting frames.
    assert!(
        fast_frames >= 200,
        "fast client got {fast_frames} messages in 2 s"
    );

    // The slow client now reads: somewhere in what it gets is a `lagged` message.
    let mut lagged = None;
    let t1 = Instant::now();
    while lagged.is_none() && t1.elapsed() < Duration::from_secs(10) {
        let Ok(Some(Ok(Message::Text(t)))) =
            tokio::time::timeout(Duration::from_secs(1), slow.next()).await
        else {
            continue;
        };
        let m: Value = serde_json::from_str(&t)?;
        if m["type"] == "lagged" {
            lagged = Some(m);
        }
    }
    let lagged = lagged.expect("no lagged message");
    assert_eq!(lagged["stream"], "telemetry");
    assert!(lagged["skipped"].as_u64().unwrap_or(0) > 0, "{lagged}");
    s.server.shutdown().await;
    Ok(())
}
