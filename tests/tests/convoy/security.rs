//! Security and resource limits: cross-site requests, WebSocket caps, slow clients, the
//! token in any case and on both WebSockets, bounded error echoes, charsets, map size.

use convoy::config::Config;
use convoy_tests::{TestServer, sim_config};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::protocol::frame::Frame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::{Data, OpCode};
use tokio_tungstenite::tungstenite::{Error as WsError, Message};

/// A WebSocket upgrade of `url` with an `Origin` header (or none); the HTTP status the
/// server answered (101 when it upgraded).
async fn ws_status(url: &str, origin: Option<&str>) -> anyhow::Result<u16> {
    let mut req = url.into_client_request()?;
    if let Some(o) = origin {
        req.headers_mut().insert("origin", o.parse()?);
    }
    match tokio_tungstenite::connect_async(req).await {
        Ok((_ws, r)) => Ok(r.status().as_u16()),
        Err(WsError::Http(r)) => Ok(r.status().as_u16()),
        Err(e) => Err(e.into()),
    }
}

fn camera_url(s: &TestServer) -> String {
    format!("ws://{}/api/v1/camera", s.server.addr)
}

async fn estop_engaged(s: &TestServer) -> anyhow::Result<bool> {
    let (_, h) = s.get("/health").await?;
    Ok(h["estop"] == true)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cross_site_posts_and_foreign_websocket_upgrades_are_refused() -> anyhow::Result<()> {
    let mut c = sim_config();
    c.auth.cors_origins = vec!["http://dash.example:5173".into()];
    let s = TestServer::start(c).await?;
    let own = format!("http://{}", s.server.addr);
    let form = |origin: Option<&str>, path: &str| {
        let mut r = s
            .http
            .post(format!("{}{path}", s.api))
            .header("content-type", "application/x-www-form-urlencoded")
            .body("a=1");
        if let Some(o) = origin {
            r = r.header("origin", o);
        }
        r.send()
    };
    // A form on another site's page cannot engage (or clear) the e-stop.
    for path in ["/estop", "/estop/clear", "/resume-all", "/tasks/1/cancel"] {
        let r = form(Some("http://evil.example"), path).await?;
        assert_eq!(r.status(), 403, "{path}");
        let body: Value = r.json().await?;
        assert_eq!(body["error"], "cross_origin", "{body}");
    }
    assert!(!estop_engaged(&s).await?);
    let r = s
        .http
        .post(format!("{}/estop", s.api))
        .header("sec-fetch-site", "cross-site")
        .send()
        .await?;
    assert_eq!(r.status(), 403, "Sec-Fetch-Site cross-site without Origin");
    assert!(!estop_engaged(&s).await?);
    // The dashboard's own origin, a listed origin and clients without Origin (curl) work.
    assert_eq!(form(Some(&own), "/estop").await?.status(), 200);
    assert_eq!(form(None, "/estop/clear").await?.status(), 200);
    assert_eq!(
        form(Some("http://dash.example:5173"), "/estop")
            .await?
            .status(),
        200
    );
    assert!(estop_engaged(&s).await?);
    // WebSocket upgrades: the same rule.
    for url in [s.telemetry_url(), camera_url(&s)] {
        assert_eq!(
            ws_status(&url, Some("http://evil.example")).await?,
            403,
            "{url}"
        );
        assert_eq!(ws_status(&url, Some("null")).await?, 403, "{url}");
        assert_eq!(ws_status(&url, Some(&own)).await?, 101, "{url}");
        assert_eq!(
            ws_status(&url, Some("http://dash.example:5173")).await?,
            101
        );
        assert_eq!(ws_status(&url, None).await?, 101, "{url}");
    }
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn camera_clients_and_messages_are_capped() -> anyhow::Result<()> {
    let c = sim_config();
    let cap = c.limits.max_camera_clients;
    let s = TestServer::start(c).await?;
    let url = camera_url(&s);
    let mut open = Vec::new();
    let mut refused = 0;
    for _ in 0..300 {
        match tokio_tungstenite::connect_async(&url).await {
            Ok((ws, _)) => open.push(ws),
            Err(WsError::Http(r)) => {
                assert_eq!(r.status(), 503);
                refused += 1;
            }
            Err(e) => panic!("camera client neither accepted nor refused with 503: {e}"),
        }
    }
    assert_eq!((open.len(), refused), (cap, 300 - cap));
    assert_eq!(s.server.access().camera_clients(), cap);
    // The accepted ones get frames.
    let first = tokio::time::timeout(Duration::from_secs(10), open[0].next()).await?;
    assert!(matches!(first, Some(Ok(Message::Binary(_)))), "{first:?}");
    open.clear();
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(s.server.access().camera_clients(), 0, "slots freed");

    // A 10 MB message, and an unfinished fragmented one, close that client.
    let closes = |mut ws: tokio_tungstenite::WebSocketStream<_>| async move {
        tokio::time::timeout(Duration::from_secs(5), async {
            loop {
                match ws.next().await {
                    None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return true,
                    Some(Ok(_)) => continue,
                }
            }
        })
        .await
        .unwrap_or(false)
    };
    let (mut ws, _) = tokio_tungstenite::connect_async(&url).await?;
    let _ = ws.send(Message::Binary(vec![7u8; 10 << 20].into())).await;
    assert!(closes(ws).await, "a 10 MB message did not close the socket");
    let (mut ws, _) = tokio_tungstenite::connect_async(&url).await?;
    let chunk = vec![1u8; 3000];
    let _ = ws
        .send(Message::Frame(Frame::message(
            chunk.clone(),
            OpCode::Data(Data::Binary),
            false,
        )))
        .await;
    for _ in 0..50 {
        if ws
            .send(Message::Frame(Frame::message(
                chunk.clone(),
                OpCode::Data(Data::Continue),
                false,
            )))
            .await
            .is_err()
        {
            break;
        }
    }
    assert!(
        closes(ws).await,
        "an endless fragmented message did not close the socket"
    );
    s.server.shutdown().await;
    Ok(())
}

/// Whether the server closes `stream` within `within` (a read returns 0 or fails).
async fn closed_within(stream: &mut TcpStream, within: Duration) -> bool {
    let mut buf = [0u8; 4096];
    tokio::time::timeout(within, async {
        loop {
            match stream.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(_) => continue,
            }
        }
    })
    .await
    .is_ok()
}

async fn health_ms(s: &TestServer) -> anyhow::Result<f64> {
    let t = Instant::now();
    let r = s.http.get(format!("{}/health", s.api)).send().await?;
    anyhow::ensure!(r.status() == 200, "health answered {}", r.status());
    Ok(t.elapsed().as_secs_f64() * 1e3)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_headers_and_bodies_are_closed_within_the_timeouts() -> anyhow::Result<()> {
    let mut c: Config = sim_config();
    c.limits.header_read_timeout_ms = 1000;
    c.limits.body_read_timeout_ms = 1000;
    let s = TestServer::start(c).await?;
    let addr = s.server.addr;
    let started = Instant::now();
    // 50 clients sending their headers at a byte every 200 ms.
    let mut slow = Vec::new();
    for _ in 0..50 {
        let mut t = TcpStream::connect(addr).await?;
        t.write_all(b"GET /api/v1/health HTTP/1.1\r\n").await?;
        slow.push(tokio::spawn(async move {
            let opened = Instant::now();
            for b in b"Host: x\r\nX-Slow: aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa" {
                if t.write_all(&[*b]).await.is_err() {
                    break;
                }
                if closed_within(&mut t, Duration::from_millis(200)).await {
                    return opened.elapsed();
                }
            }
            Duration::MAX
        }));
    }
    // Idle connections that send nothing, a body that stalls after 2 of 1000 bytes, and
    // a body that declares 100 GB.
    let mut idle = TcpStream::connect(addr).await?;
    let mut stalled = TcpStream::connect(addr).await?;
    stalled
        .write_all(b"POST /api/v1/routes HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{\"")
        .await?;
    let mut huge = TcpStream::connect(addr).await?;
    huge.write_all(b"POST /api/v1/routes HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 100000000000\r\n\r\n{\"")
        .await?;
    // Health keeps answering meanwhile.
    let mut worst = 0.0f64;
    for _ in 0..10 {
        worst = worst.max(health_ms(&s).await?);
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(worst < 500.0, "health took {worst:.1} ms");
    for (i, h) in slow.into_iter().enumerate() {
        let held = h.await?;
        assert!(
            held < Duration::from_millis(2500),
            "slow-header client {i} held for {held:?}"
        );
    }
    let limit = Duration::from_millis(3000).saturating_sub(started.elapsed());
    assert!(
        closed_within(&mut idle, limit + Duration::from_millis(500)).await,
        "idle connection kept"
    );
    let mut answer = vec![0u8; 4096];
    let n = tokio::time::timeout(Duration::from_secs(3), stalled.read(&mut answer)).await??;
    let text = String::from_utf8_lossy(&answer[..n]);
    assert!(
        text.starts_with("HTTP/1.1 408"),
        "stalled body answered {text}"
    );
    assert!(
        closed_within(&mut stalled, Duration::from_secs(2)).await,
        "stalled body kept open"
    );
    assert!(
        closed_within(&mut huge, Duration::from_secs(3)).await,
        "100 GB body kept open"
    );
    assert!(started.elapsed() < Duration::from_secs(8));
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_beyond_the_limit_are_closed_and_health_returns() -> anyhow::Result<()> {
    let mut c = sim_config();
    c.limits.max_connections = 8;
    c.limits.header_read_timeout_ms = 1000;
    let s = TestServer::start(c).await?;
    let mut held = Vec::new();
    for _ in 0..8 {
        let mut t = TcpStream::connect(s.server.addr).await?;
        t.write_all(b"GET /api/v1/health HTTP/1.1\r\n").await?;
        held.push(t);
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    let mut extra = TcpStream::connect(s.server.addr).await?;
    assert!(
        closed_within(&mut extra, Duration::from_millis(500)).await,
        "a connection beyond the limit was kept"
    );
    // Once the slow ones time out, the server answers again.
    tokio::time::sleep(Duration::from_millis(1200)).await;
    health_ms(&s).await?;
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bearer_in_any_case_and_the_camera_takes_the_query_token() -> anyhow::Result<()> {
    let mut c = sim_config();
    c.auth.token = Some("s3/cr et".into());
    c.auth.protect_reads = true;
    let s = TestServer::start(c).await?;
    for scheme in ["Bearer", "bearer", "BEARER"] {
        let r = s
            .http
            .post(format!("{}/estop/clear", s.api))
            .header("authorization", format!("{scheme} s3/cr et"))
            .send()
            .await?;
        assert_eq!(r.status(), 200, "{scheme}");
    }
    let url = camera_url(&s);
    assert_eq!(ws_status(&url, None).await?, 401);
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("{url}?token=s3%2Fcr%20et")).await?;
    let first = tokio::time::timeout(Duration::from_secs(10), ws.next()).await?;
    assert!(matches!(first, Some(Ok(Message::Binary(_)))), "{first:?}");
    let (_t, _) =
        tokio_tungstenite::connect_async(format!("{}?token=s3%2Fcr+et", s.telemetry_url())).await?;
    assert_eq!(ws_status(&format!("{url}?token=wrong"), None).await?, 401);
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn short_echoes_utf8_only_and_bounded_maps() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let long = "A".repeat(10_000);
    let (st, body) = s
        .post("/tasks", &json!({"kind": long, "robots": [1]}))
        .await?;
    assert_eq!(st, 422, "{body}");
    let message = body["message"].as_str().unwrap_or_default();
    assert!(
        message.len() < 400,
        "{} bytes echoed: {message}",
        message.len()
    );
    let (st, body) = s.get(&format!("/{long}")).await?;
    assert_eq!(st, 404);
    assert!(
        body["message"].as_str().unwrap_or_default().len() < 200,
        "{body}"
    );

    let (st, body) = s
        .raw(
            reqwest::Method::POST,
            "/routes",
            "application/json; charset=utf-16",
            r#"{"start":[0,3],"goal":[10,5]}"#,
        )
        .await?;
    assert_eq!(
        (st, body["error"].as_str()),
        (415, Some("unsupported_charset")),
        "{body}"
    );
    let (st, body) = s
        .raw(
            reqwest::Method::POST,
            "/routes",
            "application/json; charset=UTF-8",
            r#"{"start":[0,3],"goal":[10,5]}"#,
        )
        .await?;
    assert_eq!(st, 201, "{body}");

    let (_, mut map) = s.get("/map").await?;
    map["width"] = json!(3000);
    map["height"] = json!(300);
    map["rows"] = json!(vec![".".repeat(3000); 300]);
    map["stations"] = json!({});
    map["parking"] = json!([]);
    let (st, body) = s.put("/map", &map).await?;
    assert_eq!(
        (st, body["error"].as_str()),
        (422, Some("map_too_large")),
        "{body}"
    );
    s.server.shutdown().await;
    Ok(())
}
