//! Load test, its own test binary so no other test shares the CPU: the embedded
//! simulated warehouse with a formation driving, 200 telemetry WebSocket clients and four
//! concurrent REST clients (200 requests/s in all) for 10 s on loopback. The control loop's tick period (the fleet's
//! own timing window) stays within 2 ms of nominal at p99, every client keeps receiving, and
//! no request fails. Bounded: 200 clients, 10 s, then everything stops.

use convoy_tests::{TestServer, sim_config};
use futures_util::StreamExt;
use serde_json::json;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

const CLIENTS: usize = 200;
const REST_CLIENTS: usize = 4;
const LOAD: Duration = Duration::from_secs(10);
const BASELINE: Duration = Duration::from_secs(5);
/// Each REST client sends one request per period (4 × 50 = 200 requests/s in all).
const REST_PERIOD: Duration = Duration::from_millis(20);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_hundred_websocket_clients_and_rest_traffic_keep_the_tick_period() -> anyhow::Result<()>
{
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(15)).await?;
    let route = s.create_route([0, 3], [10, 5]).await?;
    let members = json!([{"robot_id": 1, "offset_m": 0.0}, {"robot_id": 2, "offset_m": -0.35}]);
    s.start_formation(
        &json!({"route_id": route["id"], "members": members, "topology": "unidirectional"}),
    )
    .await?;

    // Baseline: the same formation with no client connected, for comparison.
    s.server.fleet().clear_metrics();
    tokio::time::sleep(BASELINE).await;
    let baseline = s.server.fleet().metrics().tick_period_ms;

    let stop = Arc::new(AtomicBool::new(false));
    let received = Arc::new(AtomicU64::new(0));
    let mut clients = Vec::with_capacity(CLIENTS);
    for _ in 0..CLIENTS {
        let (ws, _) = tokio_tungstenite::connect_async(s.telemetry_url()).await?;
        let (stop, received) = (stop.clone(), received.clone());
        clients.push(tokio::spawn(async move {
            let (_tx, mut rx) = ws.split();
            let mut mine = 0u64;
            while !stop.load(Ordering::Relaxed) {
                match tokio::time::timeout(Duration::from_millis(500), rx.next()).await {
                    Ok(Some(Ok(_))) => mine += 1,
                    Ok(_) => break,
                    Err(_) => continue,
                }
            }
            received.fetch_add(mine, Ordering::Relaxed);
            mine
        }));
    }
    s.server.fleet().clear_metrics();

    let requests = Arc::new(AtomicU64::new(0));
    let failures = Arc::new(AtomicU64::new(0));
    let mut rest = Vec::new();
    for k in 0..REST_CLIENTS {
        let (stop, requests, failures) = (stop.clone(), requests.clone(), failures.clone());
        let http = s.http.clone();
        let api = s.api.clone();
        rest.push(tokio::spawn(async move {
            let paths = ["/robots", "/formations", "/routes", "/health", "/map"];
            let mut i = k;
            let mut pace = tokio::time::interval(REST_PERIOD);
            while !stop.load(Ordering::Relaxed) {
                pace.tick().await;
                let path = paths[i % paths.len()];
                i += 1;
                let ok = match http.get(format!("{api}{path}")).send().await {
                    Ok(r) => r.status().is_success() && r.bytes().await.is_ok(),
                    Err(_) => false,
                };
                requests.fetch_add(1, Ordering::Relaxed);
                if !ok {
                    failures.fetch_add(1, Ordering::Relaxed);
                }
            }
        }));
    }
    tokio::time::sleep(LOAD).await;
    let metrics = s.server.fleet().metrics();
    stop.store(true, Ordering::Relaxed);
    for r in rest {
        r.await?;
    }
    let mut starved = 0;
    for c in clients {
        // 10 s at 10 Hz is ~100 frames; a client with fewer than 20 was starved.
        if c.await? < 20 {
            starved += 1;
        }
    }

    let nominal = 1000.0 * s.server.fleet().config().control_period_s();
    let p99 = metrics
        .tick_period_ms
        .quantile(0.99)
        .unwrap_or(f64::INFINITY);
    let p50 = metrics
        .tick_period_ms
        .quantile(0.5)
        .unwrap_or(f64::INFINITY);
    let requests = requests.load(Ordering::Relaxed);
    println!(
        "load: {CLIENTS} ws clients, {requests} REST requests in {LOAD:?}; \
         {} ws messages; tick period p50 {p50:.3} ms, p99 {p99:.3} ms (nominal {nominal} ms, {} ticks); \
         baseline without clients p50 {:.3} ms, p99 {:.3} ms",
        received.load(Ordering::Relaxed),
        metrics.tick_period_ms.len(),
        baseline.quantile(0.5).unwrap_or(f64::NAN),
        baseline.quantile(0.99).unwrap_or(f64::NAN),
    );
    assert!(metrics.tick_period_ms.len() as f64 > 0.9 * LOAD.as_secs_f64() * 1000.0 / nominal);
    assert!(
        (p99 - nominal).abs() <= 2.0,
        "tick period p99 {p99:.3} ms is more than 2 ms from {nominal} ms"
    );
    assert_eq!(failures.load(Ordering::Relaxed), 0, "REST requests failed");
    assert!(requests > 100, "only {requests} REST requests");
    assert_eq!(starved, 0, "{starved} WebSocket clients starved");
    s.server.shutdown().await;
    Ok(())
}
