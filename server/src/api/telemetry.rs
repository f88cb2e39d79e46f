//! `GET /telemetry` (WebSocket): a snapshot on connect, then telemetry frames at the
//! configured rate and discrete events as they happen.
//!
//! One hub task serializes the latest telemetry frame at the telemetry rate into a `watch`;
//! every client task forwards the newest text it finds there. A slow client therefore skips
//! frames (and is told with a `lagged` message) and can never stall the control loop or
//! other clients. Events come from the fleet's `broadcast`; a client that falls more than
//! the channel's capacity behind gets `lagged` for the events it missed.

use crate::api::ApiState;
use crate::api::upgrade::Upgrade;
use crate::fleet::Fleet;
use crate::fleet::model::Snapshot;
use crate::fleet::telemetry::{Event, TelemetryFrame};
use axum::extract::State;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket};
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{broadcast, watch};
use tokio::time::MissedTickBehavior;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;
use utoipa::ToSchema;

/// Which stream a `lagged` message is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LaggedStream {
    /// Periodic telemetry frames were skipped (only the newest is ever sent).
    Telemetry,
    /// Discrete events were dropped because the client fell too far behind.
    Events,
}

/// Every message the server sends on the telemetry WebSocket, tagged by `type`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum WsMessage {
    /// The full state: the first message of every connection, and again whenever a new map
    /// is put in use (its routes were released with the old map).
    Snapshot(Box<Snapshot>),
    /// Periodic telemetry (default 10 Hz).
    Telemetry(TelemetryFrame),
    /// A discrete event (started, waypoint reached, completed, fault …).
    Event(Event),
    /// The client was too slow: `skipped` messages of `stream` were not sent to it.
    Lagged {
        /// Which stream skipped.
        stream: LaggedStream,
        /// How many messages were skipped.
        skipped: u64,
    },
}

/// A serialized telemetry message and its number (consecutive numbers = nothing skipped).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TelemetryText {
    /// Hub frame number, increasing by one per telemetry period.
    pub number: u64,
    /// The JSON text of a [`WsMessage::Telemetry`].
    pub text: Utf8Bytes,
}

/// Starts the hub: every `1 / rate_hz` seconds, serialize the fleet's latest telemetry once
/// for all clients. Runs until `cancel`.
pub fn spawn_hub(
    fleet: &Arc<Fleet>,
    rate_hz: f64,
    cancel: CancellationToken,
    tracker: &TaskTracker,
) -> watch::Receiver<Arc<TelemetryText>> {
    let source = fleet.subscribe_telemetry();
    let initial = Arc::new(TelemetryText {
        number: 0,
        text: telemetry_text(&source.borrow()),
    });
    let (tx, rx) = watch::channel(initial);
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    tracker.spawn(async move {
        let mut interval = tokio::time::interval(period);
        interval.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut number = 0;
        loop {
            tokio::select! {
                _ = cancel.cancelled() => break,
                _ = interval.tick() => {}
            }
            number += 1;
            let text = telemetry_text(&source.borrow());
            tx.send_replace(Arc::new(TelemetryText { number, text }));
        }
    });
    rx
}

fn telemetry_text(frame: &Arc<TelemetryFrame>) -> Utf8Bytes {
    to_text(&WsMessage::Telemetry(frame.as_ref().clone()))
}

fn to_text(message: &WsMessage) -> Utf8Bytes {
    // Serializing these plain data types cannot fail (no maps with non-string keys).
    serde_json::to_string(message)
        .unwrap_or_else(|e| format!("{{\"type\":\"error\",\"message\":\"{e}\"}}"))
        .into()
}

/// Upgrades to the telemetry WebSocket.
#[utoipa::path(get, path = "/telemetry", tag = "telemetry",
    responses((status = 101, description = "Switching to the WebSocket protocol; messages are described in api-spec/asyncapi.yaml"),
              (status = 400, description = "Not a WebSocket upgrade request", body = crate::api::error::ErrorBody)))]
pub async fn telemetry(
    State(s): State<ApiState>,
    slot: Option<axum::Extension<crate::api::access::WsSlot>>,
    Upgrade(ws): Upgrade,
) -> Response {
    // Client message limits and the client slot (`api::access`).
    let limit = s.fleet.config().telemetry.max_message_bytes;
    let ws = ws.max_message_size(limit).max_frame_size(limit);
    let fleet = s.fleet.clone();
    let frames = s.telemetry.clone();
    let cancel = s.cancel.clone();
    let tracker = s.tracker.clone();
    let map = s.service.subscribe_map();
    ws.on_upgrade(move |socket| async move {
        let _slot = slot;
        tracker
            .track_future(client(socket, fleet, frames, map, cancel))
            .await;
    })
}

async fn client(
    socket: WebSocket,
    fleet: Arc<Fleet>,
    mut frames: watch::Receiver<Arc<TelemetryText>>,
    mut map: watch::Receiver<crate::map::Grid>,
    cancel: CancellationToken,
) {
    let (mut tx, mut rx) = socket.split();
    let mut events = fleet.subscribe_events();
    // The snapshot below carries the map in use now.
    map.borrow_and_update();
    let mut map_open = true;
    let snapshot = to_text(&WsMessage::Snapshot(Box::new(fleet.snapshot())));
    if tx.send(Message::Text(snapshot)).await.is_err() {
        return;
    }
    let mut last = frames.borrow_and_update().number;
    loop {
        let outgoing = tokio::select! {
            _ = cancel.cancelled() => {
                let _ = tx.send(Message::Close(None)).await;
                break;
            }
            changed = frames.changed() => {
                if changed.is_err() {
                    break;
                }
                let frame = frames.borrow_and_update().clone();
                let skipped = frame.number.saturating_sub(last + 1);
                last = frame.number;
                if skipped > 0 {
                    let lagged = to_text(&WsMessage::Lagged { stream: LaggedStream::Telemetry, skipped });
                    if tx.send(Message::Text(lagged)).await.is_err() {
                        break;
                    }
                }
                frame.text.clone()
            }
            changed = map.changed(), if map_open => {
                if changed.is_err() {
                    map_open = false;
                    continue;
                }
                map.borrow_and_update();
                to_text(&WsMessage::Snapshot(Box::new(fleet.snapshot())))
            }
            event = events.recv() => match event {
                Ok(e) => to_text(&WsMessage::Event(e)),
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    to_text(&WsMessage::Lagged { stream: LaggedStream::Events, skipped: n })
                }
                Err(broadcast::error::RecvError::Closed) => break,
            },
            incoming = rx.next() => match incoming {
                None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                // Clients have nothing to say yet; pings are answered by axum.
                Some(Ok(_)) => continue,
            },
        };
        if tx.send(Message::Text(outgoing)).await.is_err() {
            break;
        }
    }
}
