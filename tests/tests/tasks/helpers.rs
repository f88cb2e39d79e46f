//! Helpers: an in-process server on port 0, the real binary as a child process, and HTTP.

use convoy::config::Config;
use convoy::server::{self, RunningServer};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One server at a time in this binary.
pub static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// A JSON HTTP client on `http://ADDR/api/v1`.
#[derive(Clone)]
pub struct Api {
    /// `http://ADDR/api/v1`.
    pub base: String,
    /// The client.
    pub http: reqwest::Client,
}

impl Api {
    /// A client for the server at `addr`.
    pub fn new(addr: SocketAddr) -> Self {
        Self {
            base: format!("http://{addr}/api/v1"),
            http: convoy_tests::http_client(),
        }
    }

    /// GET, returning status and JSON body (`Null` if not JSON).
    pub async fn get(&self, path: &str) -> (u16, Value) {
        let r = self
            .http
            .get(format!("{}{path}", self.base))
            .send()
            .await
            .expect("GET");
        (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
    }

    /// GET, returning status, content type and raw bytes.
    pub async fn get_bytes(&self, path: &str) -> (u16, String, Vec<u8>) {
        let r = self
            .http
            .get(format!("{}{path}", self.base))
            .send()
            .await
            .expect("GET");
        let status = r.status().as_u16();
        let ct = r
            .headers()
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string();
        (status, ct, r.bytes().await.expect("body").to_vec())
    }

    /// POST JSON, returning status and JSON body.
    pub async fn post(&self, path: &str, body: &Value) -> (u16, Value) {
        let r = self
            .http
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .await
            .expect("POST");
        (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
    }

    /// POST a raw body with a JSON content type.
    pub async fn post_raw(&self, path: &str, body: &str) -> (u16, Value) {
        let r = self
            .http
            .post(format!("{}{path}", self.base))
            .header("content-type", "application/json")
            .body(body.to_string())
            .send()
            .await
            .expect("POST");
        (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
    }

    /// POST with no body.
    pub async fn post_empty(&self, path: &str) -> (u16, Value) {
        let r = self
            .http
            .post(format!("{}{path}", self.base))
            .send()
            .await
            .expect("POST");
        (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
    }

    /// Submits a task; panics unless 201.
    pub async fn submit(&self, body: Value) -> u64 {
        let (status, task) = self.post("/tasks", &body).await;
        assert_eq!(status, 201, "task refused: {task}");
        assert_eq!(task["state"], "queued");
        task["id"].as_u64().expect("task id")
    }

    /// A task's JSON.
    pub async fn task(&self, id: u64) -> Value {
        let (status, t) = self.get(&format!("/tasks/{id}")).await;
        assert_eq!(status, 200, "GET task {id}: {t}");
        t
    }

    /// Polls a task until `pred` holds; panics with the last state after `timeout`.
    pub async fn wait_task(
        &self,
        id: u64,
        timeout: Duration,
        pred: impl Fn(&Value) -> bool,
    ) -> Value {
        let deadline = Instant::now() + timeout;
        loop {
            let t = self.task(id).await;
            if pred(&t) {
                return t;
            }
            assert!(
                Instant::now() < deadline,
                "task {id} did not reach the expected state in {timeout:?}: {t}"
            );
            assert!(t["state"] != "failed", "task {id} failed: {}", t["failure"]);
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }

    /// Ids of the reserved routes.
    pub async fn route_ids(&self) -> Vec<u64> {
        let (status, routes) = self.get("/routes").await;
        assert_eq!(status, 200);
        routes
            .as_array()
            .expect("routes array")
            .iter()
            .filter_map(|r| r["id"].as_u64())
            .collect()
    }
}

/// State is `s`.
pub fn state_is(s: &'static str) -> impl Fn(&Value) -> bool {
    move |t: &Value| t["state"] == s
}

/// The embedded simulated warehouse in-process on `127.0.0.1:0` (temporary database).
pub async fn start_in_process() -> (RunningServer, Api) {
    let config = Config {
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        ..Config::default()
    };
    let server = server::start(config).await.expect("server starts");
    let api = Api::new(server.addr);
    wait_robots_seen(&api).await;
    (server, api)
}

/// Waits until every robot has a fresh pose (the camera and detector are up).
pub async fn wait_robots_seen(api: &Api) {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let (_, robots) = api.get("/robots").await;
        let ok = robots.as_array().is_some_and(|rs| {
            !rs.is_empty()
                && rs.iter().all(|r| {
                    r["link"] == "online" && r["pose_age_ms"].as_f64().is_some_and(|a| a < 500.0)
                })
        });
        if ok {
            return;
        }
        assert!(Instant::now() < deadline, "robots never seen: {robots}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// `target/release/convoy`, next to the directory of this test binary (`.../deps/`).
pub fn convoy_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target profile directory");
    let bin = dir.join("convoy");
    assert!(
        bin.is_file(),
        "{} missing: build it first (cargo build --release)",
        bin.display()
    );
    bin
}

/// A free loopback port (bound, then released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("free port")
}

/// The real `convoy serve` as a child process.
pub struct ServeProcess {
    /// The process.
    pub child: Child,
    /// Its API.
    pub api: Api,
}

/// Starts `convoy serve --bind 127.0.0.1:PORT --db DB` and waits for its "serving" line.
pub async fn spawn_serve(db: &Path) -> ServeProcess {
    let port = free_port();
    let mut child = Command::new(convoy_binary())
        .args(["serve", "--bind", &format!("127.0.0.1:{port}"), "--db"])
        .arg(db)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn convoy serve");
    let stdout = child.stdout.take().expect("stdout");
    let line = tokio::task::spawn_blocking(move || {
        let mut reader = BufReader::new(stdout);
        let mut line = String::new();
        let _ = reader.read_line(&mut line);
        // Keep draining so the child never blocks on a full pipe.
        std::thread::spawn(move || {
            let mut sink = String::new();
            while reader.read_line(&mut sink).is_ok_and(|n| n > 0) {
                sink.clear();
            }
        });
        line
    })
    .await
    .expect("read stdout");
    assert!(
        line.contains("serving"),
        "convoy serve did not start: {line:?}"
    );
    let api = Api::new(SocketAddr::from(([127, 0, 0, 1], port)));
    wait_robots_seen(&api).await;
    ServeProcess { child, api }
}

/// Runs `convoy serve --db DB` expecting it to refuse to start: returns exit code and stderr.
pub fn serve_refused(db: &Path) -> (Option<i32>, String) {
    let port = free_port();
    let mut child = Command::new(convoy_binary())
        .args(["serve", "--bind", &format!("127.0.0.1:{port}"), "--db"])
        .arg(db)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn convoy serve");
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            return (status.code(), err);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("convoy serve kept running on a database it should refuse");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
