//! `GET /api/v1/camera` streaming over a real loopback WebSocket: the newest frame first,
//! newest-only delivery to slow clients, shutdown and the shared viewer count. Here rather
//! than beside `api::camera` so the library's own code needs no WebSocket client.

use axum::Router;
use axum::body::Bytes;
use axum::routing::get;
use convoy::api::camera::{CameraFeed, stream_frames};
use futures_util::StreamExt;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;
use tokio::sync::watch;
use tokio_tungstenite::tungstenite::Message as WsMessage;
use tokio_util::sync::CancellationToken;

/// The producer's side of a feed, as the capture thread holds it: the `watch` sender of
/// `vision::CaptureHandle::jpeg` and the shared viewer count.
struct Producer {
    tx: watch::Sender<Option<Arc<Vec<u8>>>>,
    viewers: Arc<AtomicUsize>,
}

impl Producer {
    fn publish(&self, jpeg: Vec<u8>) {
        self.tx.send_replace(Some(Arc::new(jpeg)));
    }

    fn viewers(&self) -> usize {
        self.viewers.load(Ordering::Relaxed)
    }
}

fn feed() -> (Producer, CameraFeed) {
    let (tx, rx) = watch::channel(None);
    let viewers = Arc::new(AtomicUsize::new(0));
    let feed = CameraFeed::with_viewers(rx, viewers.clone());
    (Producer { tx, viewers }, feed)
}

/// A real HTTP server on a loopback port with only the camera route.
async fn serve(feed: CameraFeed, cancel: CancellationToken) -> std::net::SocketAddr {
    let app = Router::new().route(
        "/api/v1/camera",
        get(move |ws: axum::extract::ws::WebSocketUpgrade| {
            let feed = feed.clone();
            let cancel = cancel.clone();
            async move { ws.on_upgrade(move |s| stream_frames(s, feed, cancel)) }
        }),
    );
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, app).await.unwrap() });
    addr
}

async fn wait_for_viewers(p: &Producer, n: usize) {
    for _ in 0..200 {
        if p.viewers() == n {
            return;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    panic!("expected {n} viewers, have {}", p.viewers());
}

#[tokio::test]
async fn streams_the_newest_frames_as_binary_messages() {
    let (producer, feed) = feed();
    producer.publish(b"first".to_vec());
    assert_eq!(producer.viewers(), 0);
    let cancel = CancellationToken::new();
    let addr = serve(feed, cancel.clone()).await;
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/camera"))
        .await
        .unwrap();
    // The frame already published arrives first.
    let m = ws.next().await.unwrap().unwrap();
    assert_eq!(m, WsMessage::Binary(Bytes::from_static(b"first")));
    wait_for_viewers(&producer, 1).await;
    producer.publish(b"second".to_vec());
    let m = ws.next().await.unwrap().unwrap();
    assert_eq!(m, WsMessage::Binary(Bytes::from_static(b"second")));
    // Shutdown closes the stream.
    cancel.cancel();
    let m = ws.next().await.unwrap().unwrap();
    assert!(matches!(m, WsMessage::Close(_)), "got {m:?}");
    wait_for_viewers(&producer, 0).await;
}

#[tokio::test]
async fn a_slow_client_gets_the_latest_frame_not_a_backlog() {
    let (producer, feed) = feed();
    let cancel = CancellationToken::new();
    let addr = serve(feed, cancel.clone()).await;
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/camera"))
        .await
        .unwrap();
    wait_for_viewers(&producer, 1).await;
    // Publish many frames while the client reads nothing.
    for i in 0..50u8 {
        producer.publish(vec![i; 4]);
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    producer.publish(vec![99; 4]);
    let mut got = Vec::new();
    while let Ok(Some(Ok(WsMessage::Binary(b)))) =
        tokio::time::timeout(Duration::from_millis(300), ws.next()).await
    {
        got.push(b[0]);
        if b[0] == 99 {
            break;
        }
    }
    assert_eq!(got.last(), Some(&99), "the newest frame arrives: {got:?}");
    assert!(
        got.len() < 50,
        "older frames were skipped, got {}",
        got.len()
    );
    cancel.cancel();
}

#[tokio::test]
async fn streams_a_jpeg_published_after_the_client_connected() {
    let (producer, feed) = feed();
    let addr = serve(feed, CancellationToken::new()).await;
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/camera"))
        .await
        .unwrap();
    wait_for_viewers(&producer, 1).await;
    let jpeg = vec![0xFF, 0xD8, 0xFF, 0xE0, 0, 0x10];
    producer.publish(jpeg.clone());
    let m = ws.next().await.unwrap().unwrap();
    assert_eq!(m, WsMessage::Binary(Bytes::from(jpeg)));
}

#[tokio::test]
async fn a_client_leaving_stops_counting_as_viewer() {
    let (producer, feed) = feed();
    let addr = serve(feed, CancellationToken::new()).await;
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/camera"))
        .await
        .unwrap();
    wait_for_viewers(&producer, 1).await;
    ws.close(None).await.unwrap();
    wait_for_viewers(&producer, 0).await;
}
