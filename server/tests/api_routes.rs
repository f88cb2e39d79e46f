//! The router and the OpenAPI document come from one registry: every documented operation
//! reaches a handler (never the JSON 404 for unknown paths, nor 405), and every other method
//! on a documented path is 405. A route added to the router alone, or an operation added to
//! the document alone, fails here.

use convoy::api::openapi::openapi;
use convoy::config::Config;
use std::net::SocketAddr;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// Sends `method path` with an empty body; the status and the body text.
async fn request(addr: SocketAddr, method: &str, path: &str) -> (u16, String) {
    let mut stream = TcpStream::connect(addr).await.expect("connect");
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
    );
    stream.write_all(head.as_bytes()).await.expect("send");
    let mut answer = Vec::new();
    stream.read_to_end(&mut answer).await.expect("read");
    let text = String::from_utf8_lossy(&answer).into_owned();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (status, body)
}

/// `path` with every `{parameter}` replaced by `1` (`{name}.png` → `1.png`).
fn concrete(path: &str) -> String {
    let mut out = String::new();
    let mut rest = path;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        out.push('1');
        rest = rest[open..]
            .find('}')
            .map_or("", |close| &rest[open + close + 1..]);
    }
    out.push_str(rest);
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_documented_operation_is_routed_and_nothing_else_on_its_path() {
    let server = convoy::server::start(Config {
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        web_dir: "no-web-dir-here".into(),
        ..Config::default()
    })
    .await
    .expect("server starts");
    let doc = openapi();
    assert!(
        doc.paths.paths.len() >= 20,
        "{} paths",
        doc.paths.paths.len()
    );
    let mut failures = Vec::new();
    for (path, item) in &doc.paths.paths {
        let url = concrete(path);
        let documented: Vec<&str> = [
            ("GET", item.get.is_some()),
            ("POST", item.post.is_some()),
            ("PUT", item.put.is_some()),
            ("DELETE", item.delete.is_some()),
            ("PATCH", item.patch.is_some()),
        ]
        .iter()
        .filter(|(_, on)| *on)
        .map(|(m, _)| *m)
        .collect();
        assert!(!documented.is_empty(), "{path} documents no operation");
        for method in ["GET", "POST", "PUT", "DELETE", "PATCH"] {
            let (status, body) = request(server.addr, method, &url).await;
            let unrouted = status == 405 || body.contains("no endpoint at");
            if documented.contains(&method) && unrouted {
                failures.push(format!(
                    "{method} {path} is documented but not routed ({status} {body})"
                ));
            }
            if !documented.contains(&method) && status != 405 {
                failures.push(format!(
                    "{method} {path} is routed ({status}) but not documented"
                ));
            }
        }
    }
    server.shutdown().await;
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn concrete_paths_fill_every_parameter() {
    assert_eq!(
        concrete("/api/v1/runs/{id}/plots/{name}.png"),
        "/api/v1/runs/1/plots/1.png"
    );
    assert_eq!(concrete("/api/v1/health"), "/api/v1/health");
}
