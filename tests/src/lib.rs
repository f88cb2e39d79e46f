//! Shared helpers for Convoy's integration tests (server start-up on port 0, HTTP and
//! WebSocket clients). The tests themselves live in `tests/tests/`.

use convoy::config::Config;
use convoy::server::{self, RunningServer};
use futures_util::StreamExt;
use serde_json::Value;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

/// A server running in-process on a free loopback port, with an HTTP client.
pub struct TestServer {
    /// The running server.
    pub server: RunningServer,
    /// `http://127.0.0.1:PORT/api/v1`.
    pub api: String,
    /// HTTP client.
    pub http: reqwest::Client,
}

/// The embedded simulated warehouse on `127.0.0.1:0`.
pub fn sim_config() -> Config {
    Config {
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        ..Config::default()
    }
}

/// The tests' HTTP client. It drops a pooled connection after 2 s idle, below the server's
/// keep-alive limit (`limits.header_read_timeout_ms`, 5 s): a request never goes out on a
/// connection the server is closing at that moment (which answers "connection reset").
pub fn http_client() -> reqwest::Client {
    reqwest::Client::builder()
        .pool_idle_timeout(std::time::Duration::from_secs(2))
        .build()
        .unwrap_or_default()
}

impl TestServer {
    /// Starts `config` (use [`sim_config`] for the simulated warehouse).
    pub async fn start(config: Config) -> anyhow::Result<Self> {
        let server = server::start(config).await?;
        let api = format!("http://{}/api/v1", server.addr);
        Ok(Self {
            server,
            api,
            http: http_client(),
        })
    }

    /// `ws://127.0.0.1:PORT/api/v1/telemetry`.
    pub fn telemetry_url(&self) -> String {
        format!("ws://{}/api/v1/telemetry", self.server.addr)
    }

    /// POST JSON, returning status and body (JSON or `Null`).
    pub async fn post(&self, path: &str, body: &Value) -> anyhow::Result<(u16, Value)> {
        let r = self
            .http
            .post(format!("{}{path}", self.api))
            .json(body)
            .send()
            .await?;
        Ok((r.status().as_u16(), r.json().await.unwrap_or(Value::Null)))
    }

    /// PUT JSON, returning status and body (JSON or `Null`).
    pub async fn put(&self, path: &str, body: &Value) -> anyhow::Result<(u16, Value)> {
        let r = self
            .http
            .put(format!("{}{path}", self.api))
            .json(body)
            .send()
            .await?;
        Ok((r.status().as_u16(), r.json().await.unwrap_or(Value::Null)))
    }

    /// DELETE, returning status and body (JSON or `Null`).
    pub async fn delete(&self, path: &str) -> anyhow::Result<(u16, Value)> {
        let r = self
            .http
            .delete(format!("{}{path}", self.api))
            .send()
            .await?;
        Ok((r.status().as_u16(), r.json().await.unwrap_or(Value::Null)))
    }

    /// POST with no body.
    pub async fn post_empty(&self, path: &str) -> anyhow::Result<(u16, Value)> {
        let r = self.http.post(format!("{}{path}", self.api)).send().await?;
        Ok((r.status().as_u16(), r.json().await.unwrap_or(Value::Null)))
    }

    /// GET, returning status and body.
    pub async fn get(&self, path: &str) -> anyhow::Result<(u16, Value)> {
        let r = self.http.get(format!("{}{path}", self.api)).send().await?;
        Ok((r.status().as_u16(), r.json().await.unwrap_or(Value::Null)))
    }

    /// Sends a raw body with a content type and method, on a connection closed afterwards:
    /// the server may answer (413, 400) before reading all of a bad body and then close the
    /// connection, which a pooled client would otherwise reuse for the next request.
    pub async fn raw(
        &self,
        method: reqwest::Method,
        path: &str,
        content_type: &str,
        body: impl Into<reqwest::Body>,
    ) -> anyhow::Result<(u16, Value)> {
        let r = self
            .http
            .request(method, format!("{}{path}", self.api))
            .header("content-type", content_type)
            .header("connection", "close")
            .body(body)
            .send()
            .await?;
        Ok((r.status().as_u16(), r.json().await.unwrap_or(Value::Null)))
    }

    /// Reserves a route from `start` to `goal` (`POST /routes`, which must answer 201);
    /// returns its view.
    pub async fn create_route(&self, start: [u32; 2], goal: [u32; 2]) -> anyhow::Result<Value> {
        let body = serde_json::json!({"start": start, "goal": goal});
        let (st, route) = self.post("/routes", &body).await?;
        anyhow::ensure!(st == 201, "POST /routes {body} answered {st}: {route}");
        Ok(route)
    }

    /// Creates a formation from `body` (`POST /formations`, which must answer 201); returns
    /// its view.
    pub async fn create_formation(&self, body: &Value) -> anyhow::Result<Value> {
        let (st, f) = self.post("/formations", body).await?;
        anyhow::ensure!(st == 201, "POST /formations {body} answered {st}: {f}");
        Ok(f)
    }

    /// Creates a formation from `body` ([`Self::create_formation`]) and starts it (which must
    /// answer 200 `running`); returns its id.
    pub async fn start_formation(&self, body: &Value) -> anyhow::Result<u64> {
        let f = self.create_formation(body).await?;
        let fid = f["id"]
            .as_u64()
            .ok_or_else(|| anyhow::anyhow!("no formation id in {f}"))?;
        let (st, started) = self.post_empty(&format!("/formations/{fid}/start")).await?;
        anyhow::ensure!(
            (st, started["state"].as_str()) == (200, Some("running")),
            "start answered {st}: {started}"
        );
        Ok(fid)
    }

    /// Waits until every robot has been seen by the camera and its link is online.
    pub async fn wait_ready(&self, timeout: Duration) -> anyhow::Result<()> {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            let (_, robots) = self.get("/robots").await?;
            let ready = robots.as_array().is_some_and(|rs| {
                !rs.is_empty()
                    && rs.iter().all(|r| {
                        r["link"] == "online"
                            && r["pose_age_ms"].as_f64().is_some_and(|a| a < 250.0)
                    })
            });
            if ready {
                return Ok(());
            }
            if tokio::time::Instant::now() > deadline {
                anyhow::bail!("robots not ready after {timeout:?}: {robots}");
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Opens the telemetry WebSocket.
    pub async fn telemetry(&self) -> anyhow::Result<Ws> {
        let (ws, _) = tokio_tungstenite::connect_async(self.telemetry_url()).await?;
        Ok(Ws { ws })
    }

    /// Opens the telemetry WebSocket and reads its first message, which must be the
    /// `snapshot`; returns both.
    pub async fn telemetry_snapshot(&self) -> anyhow::Result<(Ws, Value)> {
        let mut ws = self.telemetry().await?;
        let snapshot = ws
            .next_json(Duration::from_secs(5))
            .await
            .ok_or_else(|| anyhow::anyhow!("no snapshot within 5 s"))?;
        anyhow::ensure!(
            snapshot["type"] == "snapshot",
            "the first message is not the snapshot: {snapshot}"
        );
        Ok((ws, snapshot))
    }

    /// Contacts between robots so far in the simulated world (panics outside simulated mode).
    pub fn contact_events(&self) -> u64 {
        let world = self.server.warehouse().expect("simulated").world();
        let w = world.lock().expect("world");
        w.contact_events()
    }
}

/// A telemetry WebSocket client.
pub struct Ws {
    ws: WebSocketStream<MaybeTlsStream<TcpStream>>,
}

impl Ws {
    /// The next text message as JSON, or `None` on close or after `timeout`.
    pub async fn next_json(&mut self, timeout: Duration) -> Option<Value> {
        loop {
            let msg = tokio::time::timeout(timeout, self.ws.next())
                .await
                .ok()??
                .ok()?;
            match msg {
                Message::Text(t) => return serde_json::from_str(&t).ok(),
                Message::Close(_) => return None,
                _ => continue,
            }
        }
    }
}

/// The path of a committed spec file (`api-spec/NAME`).
pub fn spec_path(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("api-spec")
        .join(name)
}

/// A validator of `WsMessage` (every message of the telemetry WebSocket) built from the
/// committed `api-spec/asyncapi.yaml`.
pub fn ws_message_validator() -> anyhow::Result<jsonschema::Validator> {
    let text = std::fs::read_to_string(spec_path("asyncapi.yaml"))?;
    let doc: Value = yaml_serde::from_str(&text)?;
    let schema = serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$ref": "#/components/schemas/WsMessage",
        "components": { "schemas": doc["components"]["schemas"].clone() },
    });
    jsonschema::validator_for(&schema).map_err(|e| anyhow::anyhow!("WsMessage schema: {e}"))
}

/// Panics with every schema error when `m` is not a valid `WsMessage`.
pub fn assert_valid(v: &jsonschema::Validator, m: &Value) {
    let errors: Vec<String> = v.iter_errors(m).map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "{errors:?} in {m}");
}

/// What [`follow_to_completion`] saw of one formation on the telemetry WebSocket.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowedRun {
    /// Whether a `started` event of the formation arrived.
    pub saw_started: bool,
    /// The `index` of every `waypoint_reached` event of the formation, in arrival order.
    pub reached: Vec<Option<u64>>,
    /// Telemetry frames received.
    pub telemetry_frames: usize,
    /// `duration_s` of the `completed` event.
    pub duration_s: f64,
    /// Every message received, in order.
    pub messages: Vec<Value>,
}

/// Follows the telemetry WebSocket until formation `fid` completes, validating every
/// message against the AsyncAPI `WsMessage` schema. Fails on a closed socket, a `fault` or
/// `aborted` event of the formation, or no completion within `timeout`.
pub async fn follow_to_completion(
    ws: &mut Ws,
    validator: &jsonschema::Validator,
    fid: u64,
    timeout: Duration,
) -> anyhow::Result<FollowedRun> {
    let t0 = tokio::time::Instant::now();
    let mut run = FollowedRun {
        saw_started: false,
        reached: Vec::new(),
        telemetry_frames: 0,
        duration_s: 0.0,
        messages: Vec::new(),
    };
    loop {
        if t0.elapsed() > timeout {
            anyhow::bail!("formation {fid} did not complete in {timeout:?}");
        }
        let Some(m) = ws.next_json(Duration::from_secs(5)).await else {
            anyhow::bail!("telemetry socket closed or silent for 5 s");
        };
        assert_valid(validator, &m);
        run.messages.push(m.clone());
        match m["type"].as_str() {
            Some("telemetry") => run.telemetry_frames += 1,
            Some("event") => {
                let e = &m["event"];
                let mine = e["formation_id"].as_u64() == Some(fid);
                match e["kind"].as_str() {
                    Some("started") if mine => run.saw_started = true,
                    Some("waypoint_reached") if mine => run.reached.push(e["index"].as_u64()),
                    Some("completed") if mine => {
                        run.duration_s = e["duration_s"].as_f64().unwrap_or_default();
                        return Ok(run);
                    }
                    Some("fault") => anyhow::bail!("fault during the run: {m}"),
                    Some("aborted") if mine => anyhow::bail!("formation aborted: {m}"),
                    _ => {}
                }
            }
            _ => {}
        }
    }
}

/// The centre of `cell` (`[column, row]`, row 0 at the top) in world metres, for a map as
/// `GET /map` returns it.
pub fn cell_centre_m(map: &Value, cell: &Value) -> Option<(f64, f64)> {
    let size = map["cell_size_m"].as_f64()?;
    let height = map["height"].as_f64()?;
    let (ox, oy) = (map["origin_m"][0].as_f64()?, map["origin_m"][1].as_f64()?);
    let (col, row) = (cell[0].as_f64()?, cell[1].as_f64()?);
    Some((ox + (col + 0.5) * size, oy + (height - row - 0.5) * size))
}

/// Ground truth: the simulated world's pose of robot `id` (`None` outside simulated mode).
pub fn true_pose(s: &TestServer, id: u32) -> Option<convoy::pose::Pose> {
    let world = s.server.warehouse()?.world();
    let w = world.lock().ok()?;
    w.poses()
        .into_iter()
        .find(|(i, _)| *i == id)
        .map(|(_, p)| p)
}
