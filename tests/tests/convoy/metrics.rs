//! `GET /metrics`: the control loop's and the camera's timing, measured on the embedded
//! warehouse (the real tracker reading rendered frames).

use convoy_tests::{TestServer, sim_config};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_report_the_tick_period_and_the_per_frame_detect_time() -> anyhow::Result<()> {
    let config = sim_config();
    let period_ms = 1000.0 / config.control.rate_hz;
    let s = TestServer::start(config).await?;
    let mut m = serde_json::Value::Null;
    // Frames and ticks accumulate from the start; wait for a few of each.
    for _ in 0..50 {
        let (st, body) = s.get("/metrics").await?;
        assert_eq!(st, 200, "{body}");
        m = body;
        if m["detect"]["count"].as_u64() >= Some(10)
            && m["tick_period"]["count"].as_u64() >= Some(20)
        {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }
    let timing = |k: &str, q: &str| {
        m[k][q]
            .as_f64()
            .unwrap_or_else(|| panic!("{k}.{q} missing: {m}"))
    };
    // The loop runs at its configured rate: the median period within half a period of it
    // (late ticks are skipped, so a loaded machine shows whole multiples, not a drift).
    let p50 = timing("tick_period", "p50_ms");
    assert!(
        (p50 - period_ms).abs() < 0.5 * period_ms,
        "tick period p50 {p50} ms, configured {period_ms} ms: {m}"
    );
    // The tracker took a positive, bounded time per rendered frame, and the quantiles order.
    let (d50, d99, dmax) = (
        timing("detect", "p50_ms"),
        timing("detect", "p99_ms"),
        timing("detect", "max_ms"),
    );
    assert!(d50 > 0.0 && d50 <= d99 && d99 <= dmax, "{m}");
    assert!(dmax < 1000.0, "a detection took {dmax} ms: {m}");
    // The other two windows are reported in the same shape.
    for k in ["pose_age_at_use", "tick_to_write"] {
        assert!(m[k]["count"].as_u64().is_some(), "{k}: {m}");
    }
    eprintln!("metrics: {m}");
    s.server.shutdown().await;
    Ok(())
}
