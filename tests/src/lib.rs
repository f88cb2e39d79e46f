//! Shared helpers for Convoy's integration tests (server start-up on port 0, HTTP and
//! WebSocket clients). The tests themselves live in `tests/tests/`.

use convoy::config::Config;
use convoy::fleet::server::{self, RunningServer};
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

impl TestServer {
    /// Starts `config` (use [`sim_config`] for the simulated warehouse).
    pub async fn start(config: Config) -> anyhow::Result<Self> {
        let server = server::start(config).await?;
        let api = format!("http://{}/api/v1", server.addr);
        Ok(Self {
            server,
            api,
            http: reqwest::Client::new(),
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

    /// Sends a raw body with a content type and method.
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
            .body(body)
            .send()
            .await?;
        Ok((r.status().as_u16(), r.json().await.unwrap_or(Value::Null)))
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
