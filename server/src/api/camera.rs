//! `GET /api/v1/camera` (WebSocket): the dashboard's camera view — JPEG frames of the
//! camera image with the virtual-environment overlay (grid, obstacles, route points,
//! detected markers), one binary message per frame.
//!
//! Frames travel through a `watch` that holds only the newest JPEG — the same
//! `watch::Receiver<Option<Arc<Vec<u8>>>>` the vision capture thread publishes
//! (`vision::CaptureHandle::jpeg`), wrapped by [`CameraFeed::new`] — so a slow client skips
//! frames and can never stall capture, detection or other clients. Other producers use a
//! [`CameraPublisher`] ([`camera_channel`]), which also says when a frame is wanted at all
//! ([`CameraPublisher::due`]: someone is watching and the frame-rate cap allows it), since
//! encoding a JPEG costs CPU.

use crate::api::ApiState;
use crate::api::upgrade::Upgrade;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::ws::{Message, WebSocket};
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::watch;
use tokio_util::sync::CancellationToken;

/// Default cap on a [`CameraPublisher`]'s frame rate, frames per second.
pub const DEFAULT_MAX_FPS: f64 = 15.0;

/// The newest encoded frame (JPEG bytes), as the vision capture thread publishes it.
pub type JpegWatch = watch::Receiver<Option<Arc<Vec<u8>>>>;

/// The receiving side: what the WebSocket handler streams from. Cheap to clone.
#[derive(Debug, Clone)]
pub struct CameraFeed {
    frames: JpegWatch,
    viewers: Arc<AtomicUsize>,
}

impl CameraFeed {
    /// A feed of the JPEGs published on `frames` (e.g. `vision::CaptureHandle::jpeg`).
    pub fn new(frames: JpegWatch) -> Self {
        Self::with_viewers(frames, Arc::new(AtomicUsize::new(0)))
    }

    /// A feed whose viewer count is shared with the producer (the capture thread encodes
    /// only while it is above zero).
    pub fn with_viewers(frames: JpegWatch, viewers: Arc<AtomicUsize>) -> Self {
        Self { frames, viewers }
    }

    /// A feed nobody publishes to (a server without a camera): clients connect and wait.
    pub fn none() -> Self {
        camera_channel(DEFAULT_MAX_FPS).1
    }

    /// The newest frame, if any was published.
    pub fn latest(&self) -> Option<Arc<Vec<u8>>> {
        self.frames.borrow().clone()
    }

    /// Clients streaming right now.
    pub fn viewers(&self) -> usize {
        self.viewers.load(Ordering::Relaxed)
    }
}

/// A publishing side for producers other than the capture thread.
#[derive(Debug)]
pub struct CameraPublisher {
    tx: watch::Sender<Option<Arc<Vec<u8>>>>,
    viewers: Arc<AtomicUsize>,
    min_interval: Duration,
    last: Option<Instant>,
}

/// A connected publisher/feed pair; frames are wanted at most `max_fps` times a second
/// (a non-positive or non-finite `max_fps` falls back to [`DEFAULT_MAX_FPS`]).
pub fn camera_channel(max_fps: f64) -> (CameraPublisher, CameraFeed) {
    let fps = if max_fps.is_finite() && max_fps > 0.0 {
        max_fps
    } else {
        DEFAULT_MAX_FPS
    };
    let (tx, rx) = watch::channel(None);
    let feed = CameraFeed::new(rx);
    (
        CameraPublisher {
            tx,
            viewers: feed.viewers.clone(),
            min_interval: Duration::from_secs_f64(1.0 / fps),
            last: None,
        },
        feed,
    )
}

impl CameraPublisher {
    /// Clients streaming right now.
    pub fn viewers(&self) -> usize {
        self.viewers.load(Ordering::Relaxed)
    }

    /// Whether a frame captured at `now` should be encoded and published: someone is
    /// watching and at least `1 / max_fps` passed since the last published frame.
    pub fn due(&self, now: Instant) -> bool {
        self.viewers() > 0
            && self
                .last
                .is_none_or(|last| now.saturating_duration_since(last) >= self.min_interval)
    }

    /// Publishes an encoded frame captured at `now`.
    pub fn publish(&mut self, jpeg: Vec<u8>, now: Instant) {
        self.last = Some(now);
        self.tx.send_replace(Some(Arc::new(jpeg)));
    }
}

/// Counts a client as a viewer for as long as it lives.
struct ViewerGuard(Arc<AtomicUsize>);

impl ViewerGuard {
    fn new(viewers: &Arc<AtomicUsize>) -> Self {
        viewers.fetch_add(1, Ordering::Relaxed);
        Self(viewers.clone())
    }
}

impl Drop for ViewerGuard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

/// Upgrades to the camera WebSocket.
#[utoipa::path(get, path = "/api/v1/camera", tag = "camera",
    responses((status = 101, description = "Switching to the WebSocket protocol; each binary message is one JPEG frame of the overlaid camera image"),
              (status = 400, description = "Not a WebSocket upgrade request", body = crate::api::error::ErrorBody)))]
pub async fn camera(State(s): State<ApiState>, Upgrade(ws): Upgrade) -> Response {
    let feed = s.camera.clone();
    let cancel = s.cancel.clone();
    let tracker = s.tracker.clone();
    ws.on_upgrade(move |socket| async move {
        tracker
            .track_future(stream_frames(socket, feed, cancel))
            .await;
    })
}

/// Sends the newest frame of `feed` to `socket` each time one is published, until the
/// client leaves or `cancel` fires. The current frame (if any) goes out first.
pub async fn stream_frames(socket: WebSocket, mut feed: CameraFeed, cancel: CancellationToken) {
    let _viewer = ViewerGuard::new(&feed.viewers);
    let (mut tx, mut rx) = socket.split();
    let mut pending = feed.frames.borrow_and_update().clone();
    loop {
        if let Some(frame) = pending.take()
            && tx
                .send(Message::Binary(Bytes::copy_from_slice(&frame)))
                .await
                .is_err()
        {
            break;
        }
        tokio::select! {
            _ = cancel.cancelled() => {
                let _ = tx.send(Message::Close(None)).await;
                break;
            }
            changed = feed.frames.changed() => {
                if changed.is_err() {
                    break; // the publisher is gone: no more frames will come
                }
                pending = feed.frames.borrow_and_update().clone();
            }
            incoming = rx.next() => match incoming {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                Some(Ok(_)) => {}
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::Router;
    use axum::routing::get;
    use futures_util::StreamExt;
    use tokio_tungstenite::tungstenite::Message as WsMessage;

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

    async fn wait_for_viewers(p: &CameraPublisher, n: usize) {
        for _ in 0..200 {
            if p.viewers() == n {
                return;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        panic!("expected {n} viewers, have {}", p.viewers());
    }

    #[test]
    fn due_only_with_viewers_and_at_the_capped_rate() {
        let (mut p, feed) = camera_channel(10.0);
        let t0 = Instant::now();
        assert!(!p.due(t0), "nobody watching: nothing to encode");
        let guard = ViewerGuard::new(&feed.viewers);
        assert!(p.due(t0));
        p.publish(vec![1, 2, 3], t0);
        assert!(
            !p.due(t0 + Duration::from_millis(50)),
            "10 fps cap: 100 ms between frames"
        );
        assert!(p.due(t0 + Duration::from_millis(100)));
        assert_eq!(feed.latest().map(|f| f.to_vec()), Some(vec![1, 2, 3]));
        drop(guard);
        assert_eq!(p.viewers(), 0);
        assert!(!p.due(t0 + Duration::from_secs(1)));
    }

    #[test]
    fn bad_rate_falls_back_to_default() {
        for fps in [0.0, -3.0, f64::NAN, f64::INFINITY] {
            let (p, _feed) = camera_channel(fps);
            assert_eq!(
                p.min_interval,
                Duration::from_secs_f64(1.0 / DEFAULT_MAX_FPS)
            );
        }
    }

    #[tokio::test]
    async fn streams_the_newest_frames_as_binary_messages() {
        let (mut publisher, feed) = camera_channel(1000.0);
        publisher.publish(b"first".to_vec(), Instant::now());
        assert_eq!(publisher.viewers(), 0);
        let cancel = CancellationToken::new();
        let addr = serve(feed, cancel.clone()).await;
        let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/camera"))
            .await
            .unwrap();
        // The frame already published arrives first.
        let m = ws.next().await.unwrap().unwrap();
        assert_eq!(m, WsMessage::Binary(Bytes::from_static(b"first")));
        wait_for_viewers(&publisher, 1).await;
        publisher.publish(b"second".to_vec(), Instant::now());
        let m = ws.next().await.unwrap().unwrap();
        assert_eq!(m, WsMessage::Binary(Bytes::from_static(b"second")));
        // Shutdown closes the stream.
        cancel.cancel();
        let m = ws.next().await.unwrap().unwrap();
        assert!(matches!(m, WsMessage::Close(_)), "got {m:?}");
        wait_for_viewers(&publisher, 0).await;
    }

    #[tokio::test]
    async fn a_slow_client_gets_the_latest_frame_not_a_backlog() {
        let (mut publisher, feed) = camera_channel(1000.0);
        let cancel = CancellationToken::new();
        let addr = serve(feed, cancel.clone()).await;
        let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/camera"))
            .await
            .unwrap();
        wait_for_viewers(&publisher, 1).await;
        // Publish many frames while the client reads nothing.
        for i in 0..50u8 {
            publisher.publish(vec![i; 4], Instant::now());
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        publisher.publish(vec![99; 4], Instant::now());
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
    async fn streams_a_capture_threads_jpeg_watch() {
        // The shape `vision::CaptureHandle::jpeg` has.
        let (tx, rx) = watch::channel::<Option<Arc<Vec<u8>>>>(None);
        let feed = CameraFeed::new(rx);
        let addr = serve(feed.clone(), CancellationToken::new()).await;
        let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/camera"))
            .await
            .unwrap();
        for _ in 0..200 {
            if feed.viewers() == 1 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        assert_eq!(feed.viewers(), 1);
        let jpeg = vec![0xFF, 0xD8, 0xFF, 0xE0, 0, 0x10];
        tx.send_replace(Some(Arc::new(jpeg.clone())));
        let m = ws.next().await.unwrap().unwrap();
        assert_eq!(m, WsMessage::Binary(Bytes::from(jpeg)));
    }

    #[tokio::test]
    async fn a_client_leaving_stops_counting_as_viewer() {
        let (publisher, feed) = camera_channel(10.0);
        let addr = serve(feed, CancellationToken::new()).await;
        let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/camera"))
            .await
            .unwrap();
        wait_for_viewers(&publisher, 1).await;
        ws.close(None).await.unwrap();
        wait_for_viewers(&publisher, 0).await;
        assert!(!publisher.due(Instant::now()));
    }
}
