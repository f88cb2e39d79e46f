//! `GET /api/v1/camera` (WebSocket): the dashboard's camera view — JPEG frames of the
//! camera image with the virtual-environment overlay (grid, obstacles, route points,
//! detected markers), one binary message per frame.
//!
//! Frames travel through a `watch` that holds only the newest JPEG — the
//! `watch::Receiver<Option<Arc<Vec<u8>>>>` the vision capture thread publishes
//! (`vision::CaptureHandle::jpeg`), wrapped by [`CameraFeed::with_viewers`] — so a slow client
//! skips frames and can never stall capture, detection or other clients. The viewer count is
//! shared with the capture thread, which encodes only while someone is watching.

use crate::api::ApiState;
use crate::api::upgrade::Upgrade;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::ws::{Message, WebSocket};
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use tokio::sync::watch;
use tokio_util::sync::CancellationToken;

/// The newest encoded frame (JPEG bytes), as the vision capture thread publishes it.
pub type JpegWatch = watch::Receiver<Option<Arc<Vec<u8>>>>;

/// The receiving side: what the WebSocket handler streams from. Cheap to clone.
#[derive(Debug, Clone)]
pub struct CameraFeed {
    frames: JpegWatch,
    viewers: Arc<AtomicUsize>,
}

impl CameraFeed {
    /// A feed of the JPEGs published on `frames` (e.g. `vision::CaptureHandle::jpeg`) whose
    /// viewer count is shared with the producer (the capture thread encodes only while it is
    /// above zero).
    pub fn with_viewers(frames: JpegWatch, viewers: Arc<AtomicUsize>) -> Self {
        Self { frames, viewers }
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
#[utoipa::path(get, path = "/camera", tag = "camera",
    responses((status = 101, description = "Switching to the WebSocket protocol; each binary message is one JPEG frame of the overlaid camera image"),
              (status = 400, description = "Not a WebSocket upgrade request", body = crate::api::error::ErrorBody),
              (status = 503, description = "Too many camera clients (`[limits] max_camera_clients`)", body = crate::api::error::ErrorBody)))]
pub async fn camera(
    State(s): State<ApiState>,
    slot: Option<axum::Extension<crate::api::access::WsSlot>>,
    Upgrade(ws): Upgrade,
) -> Response {
    // The feed only sends: a client's messages are read (pings, close) but may not be
    // larger than telemetry's limit; the client slot comes from `api::access`.
    let limit = s.fleet.config().telemetry.max_message_bytes;
    let ws = ws.max_message_size(limit).max_frame_size(limit);
    let feed = s.camera.clone();
    let cancel = s.cancel.clone();
    let tracker = s.tracker.clone();
    ws.on_upgrade(move |socket| async move {
        let _slot = slot;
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
