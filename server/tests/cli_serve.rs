//! `convoy serve` end to end: the real binary on a free port, stopped by SIGTERM.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A running `convoy serve` with its output read on background threads.
struct Serve {
    child: Child,
    /// `127.0.0.1:PORT` from the "serving http://ADDR/" line.
    addr: String,
    /// That first line, whole.
    banner: String,
    stdout: JoinHandle<String>,
    stderr: JoinHandle<String>,
}

fn drain(mut r: impl Read + Send + 'static) -> JoinHandle<String> {
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = r.read_to_string(&mut s);
        s
    })
}

/// Starts `convoy serve --bind 127.0.0.1:0 --db DIR/convoy.db EXTRA...` in `dir` and waits
/// for the URL line.
fn serve(dir: &Path, extra: &[&str]) -> Serve {
    let db = dir.join("convoy.db");
    let mut child = Command::new(env!("CARGO_BIN_EXE_convoy"))
        .args(["serve", "--bind", "127.0.0.1:0", "--db"])
        .arg(&db)
        .args(extra)
        .current_dir(dir)
        .env_remove("RUST_LOG")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn convoy serve");
    let stderr = drain(child.stderr.take().unwrap());
    let (tx, rx) = mpsc::channel();
    let mut lines = BufReader::new(child.stdout.take().unwrap());
    let stdout = std::thread::spawn(move || {
        let mut all = String::new();
        let mut line = String::new();
        while lines.read_line(&mut line).unwrap_or(0) > 0 {
            let _ = tx.send(line.clone());
            all.push_str(&line);
            line.clear();
        }
        all
    });
    let first = rx.recv_timeout(Duration::from_secs(30));
    let addr = first.as_deref().ok().and_then(|l| {
        l.strip_prefix("convoy: serving http://")
            .and_then(|rest| rest.split('/').next())
            .map(str::to_string)
    });
    let Some(addr) = addr else {
        let _ = child.kill();
        let _ = child.wait();
        panic!(
            "no URL line: {first:?}; stderr: {}",
            stderr.join().unwrap_or_default()
        );
    };
    Serve {
        child,
        addr,
        banner: first.unwrap_or_default(),
        stdout,
        stderr,
    }
}

impl Serve {
    /// GET `path` over HTTP/1.1, returning the status code and the body as JSON.
    fn get(&self, path: &str) -> (u16, serde_json::Value) {
        self.request("GET", path)
    }

    /// A bodiless `method` request for `path` over HTTP/1.1: status code and JSON body.
    fn request(&self, method: &str, path: &str) -> (u16, serde_json::Value) {
        self.send(method, path, None)
    }

    /// A `method` request for `path` over HTTP/1.1 with an optional JSON body: status code
    /// and JSON body.
    fn send(
        &self,
        method: &str,
        path: &str,
        json: Option<&serde_json::Value>,
    ) -> (u16, serde_json::Value) {
        let mut stream = TcpStream::connect(&self.addr).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        let body = json.map(|j| j.to_string()).unwrap_or_default();
        let content_type = if json.is_some() {
            "Content-Type: application/json\r\n"
        } else {
            ""
        };
        write!(
            stream,
            "{method} {path} HTTP/1.1\r\nHost: {}\r\n{content_type}Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
            self.addr,
            body.len()
        )
        .unwrap();
        let mut response = String::new();
        stream.read_to_string(&mut response).unwrap();
        let (head, body) = response.split_once("\r\n\r\n").expect("HTTP response");
        let status = head
            .split(' ')
            .nth(1)
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("bad status line: {head}"));
        let body = serde_json::from_str(body).unwrap_or(serde_json::Value::Null);
        (status, body)
    }

    /// Sends SIGTERM and waits up to `timeout` for the exit; returns status, stdout, stderr.
    fn terminate(mut self, timeout: Duration) -> (ExitStatus, String, String) {
        let pid = libc::pid_t::try_from(self.child.id()).unwrap();
        // SAFETY: kill(2) with a pid we spawned and still own (not yet waited for).
        assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!(
                    "convoy serve did not exit within {timeout:?} of SIGTERM: {}",
                    self.stderr.join().unwrap_or_default()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        let stdout = self.stdout.join().unwrap();
        let stderr = self.stderr.join().unwrap();
        (status, stdout, stderr)
    }
}

fn map(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../maps")
        .join(name)
}

#[test]
fn sigterm_stops_robots_and_exits_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), &[]);
    let (status, health) = s.get("/api/v1/health");
    assert_eq!(status, 200, "{health}");
    assert_eq!(health["status"], "ok");
    assert_eq!(health["simulated"], true);
    assert!(
        s.banner
            .contains("(simulated warehouse: map env1, 4 robots)"),
        "{}",
        s.banner
    );
    // Fleet events are logged (structured, on standard error): a task's lifecycle at info,
    // a fault at warn and its recovery at info, the e-stop at warn.
    let task = serde_json::json!({"from": "start", "to": "goal", "robots": 2});
    let (status, created) = s.send("POST", "/api/v1/tasks", Some(&task));
    assert_eq!(status, 201, "{created}");
    let fault = serde_json::json!({"kind": "hide_marker", "robot_id": 4, "duration_s": 0.6});
    let (status, ack) = s.send("POST", "/api/v1/sim/faults", Some(&fault));
    assert_eq!(status, 200, "{ack}");
    std::thread::sleep(Duration::from_millis(1500));
    let (status, estop) = s.request("POST", "/api/v1/estop");
    assert_eq!((status, &estop["engaged"]), (200, &serde_json::json!(true)));
    std::thread::sleep(Duration::from_millis(300));
    let (exit, stdout, stderr) = s.terminate(Duration::from_secs(10));
    assert_eq!(exit.code(), Some(0), "{exit:?}\n{stdout}\n{stderr}");
    assert!(
        stderr.contains("convoy: stopping robots, shutting down"),
        "{stderr}"
    );
    // Start-up says where the database, the configuration and the API document are.
    assert!(
        stdout.contains("convoy: configuration embedded defaults; database ")
            && stdout.contains("convoy.db"),
        "{stdout}"
    );
    assert!(stdout.contains("/api/v1/openapi.json"), "{stdout}");
    assert!(
        stderr.contains("WARN") && stderr.contains("emergency stop engaged"),
        "{stderr}"
    );
    let lines: Vec<&str> = stderr.lines().collect();
    let logged = |level: &str, words: &[&str]| {
        lines
            .iter()
            .any(|l| l.contains(level) && words.iter().all(|w| l.contains(w)))
    };
    assert!(
        logged("INFO", &["task changed", "task=1", "state=\"queued\""]),
        "{stderr}"
    );
    assert!(
        logged("INFO", &["task changed", "task=1", "state=\"running\""]),
        "{stderr}"
    );
    assert!(
        logged("WARN", &["code=\"pose_stale\"", "robot=4"]),
        "{stderr}"
    );
    assert!(
        logged("INFO", &["recovered", "code=\"pose_stale\"", "robot=4"]),
        "{stderr}"
    );
    assert!(dir.path().join("convoy.db").exists(), "--db not used");
}

#[test]
fn config_file_takes_effect() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("convoy.toml");
    std::fs::write(
        &config,
        format!(
            "map = {:?}\n\n[control]\nrate_hz = 25.0\n",
            map("thesis-5x5.map").to_string_lossy()
        ),
    )
    .unwrap();
    let s = serve(dir.path(), &["--config", config.to_str().unwrap()]);
    let (status, m) = s.get("/api/v1/map");
    assert_eq!(status, 200, "{m}");
    assert_eq!(m["name"], "thesis-5x5", "{m}");
    assert_eq!(
        (m["width"].as_u64(), m["height"].as_u64()),
        (Some(5), Some(5))
    );
    assert_eq!(m["rows"][0], ".@@.@", "{m}");
    assert!(
        s.banner.contains("map thesis-5x5, 4 robots"),
        "{}",
        s.banner
    );
    // Let the control loop run a while, then check it ticks at 25 Hz, not the default 50.
    std::thread::sleep(Duration::from_millis(1500));
    let (status, health) = s.get("/api/v1/health");
    assert_eq!(status, 200, "{health}");
    let ticks = health["ticks"].as_f64().unwrap();
    let uptime = health["uptime_s"].as_f64().unwrap();
    assert!(ticks > 0.0 && uptime >= 1.0, "{health}");
    let rate = ticks / uptime;
    assert!(
        rate < 37.5,
        "control rate {rate} Hz, configured 25: {health}"
    );
    let (exit, stdout, stderr) = s.terminate(Duration::from_secs(10));
    assert_eq!(exit.code(), Some(0), "{exit:?}\n{stdout}\n{stderr}");
}

#[test]
fn bad_config_file_is_refused_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let run = |text: &str| {
        let config = dir.path().join("bad.toml");
        std::fs::write(&config, text).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_convoy"))
            .args(["serve", "--bind", "127.0.0.1:0", "--config"])
            .arg(&config)
            .arg("--db")
            .arg(dir.path().join("convoy.db"))
            .current_dir(dir.path())
            .stdin(Stdio::null())
            .output()
            .expect("run convoy");
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(
            out.status.code().is_some_and(|c| c != 0),
            "{:?}: {stderr}",
            out.status
        );
        assert!(
            !String::from_utf8_lossy(&out.stdout).contains("serving"),
            "it started anyway"
        );
        stderr
    };
    let stderr = run("[control]\nrate_hz = -1.0\n");
    assert!(
        stderr.contains("control.rate_hz = -1 must be > 0"),
        "{stderr}"
    );
    let stderr = run("[control]\nrate_hx = 25.0\n");
    assert!(
        stderr.contains("bad.toml") && stderr.contains("rate_hx"),
        "{stderr}"
    );
    let missing = dir.path().join("missing.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_convoy"))
        .args(["serve", "--bind", "127.0.0.1:0", "--config"])
        .arg(&missing)
        .current_dir(dir.path())
        .output()
        .expect("run convoy");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("cannot read config file") && stderr.contains("missing.toml"),
        "{stderr}"
    );
}
