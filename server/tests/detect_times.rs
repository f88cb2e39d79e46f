//! The embedded simulated warehouse's capture thread reports per-frame detect times: after
//! a second of frames the window holds them, above zero and well below a frame period.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn embedded_warehouse_reports_per_frame_detect_times() {
    let config = convoy::config::Config {
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        ..convoy::config::Config::default()
    };
    let server = convoy::server::start(config).await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    let summary = loop {
        let s = server.detect_times().summary();
        if s.frames >= 30 {
            break s;
        }
        assert!(Instant::now() < deadline, "only {s:?} after 20 s");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    server.shutdown().await;
    let (p50, p99, max) = (
        summary.p50_ms.unwrap(),
        summary.p99_ms.unwrap(),
        summary.max_ms.unwrap(),
    );
    assert!(p50 > 0.0 && p50 <= p99 && p99 <= max, "{summary:?}");
    // Four tracked robots at 1280×720: a fraction of a millisecond per frame on the
    // reference machine; a loaded machine stays far below the 33 ms frame period.
    assert!(p50 < 33.0, "{summary:?}");
    eprintln!("detect times: {summary:?}");
}
