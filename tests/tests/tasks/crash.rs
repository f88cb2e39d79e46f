//! Crash safety with the real binary: `convoy serve` killed with SIGKILL mid-task and started
//! again on the same database; refused databases stop start-up with a clear error.

use super::helpers::{SERIAL, serve_refused, spawn_serve, state_is};
use serde_json::{Value, json};
use std::time::Duration;

fn ids(v: &Value) -> Vec<u64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_u64).collect())
        .unwrap_or_default()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_mid_task_the_server_comes_back_with_every_task_and_reservation() {
    let _one = SERIAL.lock().await;
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("data").join("convoy.db");
    let mut first = spawn_serve(&db).await;
    let api = first.api.clone();
    let driving = api
        .submit(json!({"from": [0, 4], "to": [2, 0], "robots": [1], "return_trip": true}))
        .await;
    let waiting = api
        .submit(json!({"from": [0, 4], "to": [2, 1], "robots": [3]}))
        .await;
    let cancelled = api
        .submit(json!({"from": [6, 3], "to": [10, 5], "robots": [4], "priority": -1}))
        .await;
    let (status, _) = api.post_empty(&format!("/tasks/{cancelled}/cancel")).await;
    assert_eq!(status, 200);
    let before = api
        .wait_task(driving, Duration::from_secs(15), |t| {
            t["state"] == "running" && t["progress"]["fraction"].as_f64() > Some(0.0)
        })
        .await;
    let waited = api
        .wait_task(waiting, Duration::from_secs(10), |t| {
            !t["wait_message"].is_null()
        })
        .await;
    let (_, routes_before) = api.get("/routes").await;
    let routes = ids(&before["route_ids"]);
    assert_eq!(
        routes.len(),
        1,
        "the leg being driven is reserved: {before}"
    );

    // SIGKILL (std's Child::kill): no shutdown code runs.
    first.child.kill().expect("kill -9");
    first.child.wait().expect("reap");

    let mut second = spawn_serve(&db).await;
    let api = second.api.clone();
    let after = api.task(driving).await;
    assert_eq!(after["state"], "paused", "{after}");
    assert_eq!(after["pause_cause"], "restart");
    assert_eq!(after["robots"], json!([1]));
    assert_eq!(ids(&after["route_ids"]), routes, "same reservation");
    assert_eq!(
        after["times"]["submitted_ms"],
        before["times"]["submitted_ms"]
    );
    let (_, routes_after) = api.get("/routes").await;
    for id in &routes {
        let find = |all: &Value| {
            all.as_array()
                .and_then(|a| a.iter().find(|r| r["id"] == json!(id)).cloned())
        };
        let (b, a) = (find(&routes_before), find(&routes_after));
        let a = a.unwrap_or_else(|| panic!("route {id} not reserved after restart"));
        let b = b.expect("route before");
        assert_eq!(a["cells"], b["cells"], "route {id} cells");
        assert_eq!(a["waypoints_m"], b["waypoints_m"]);
    }
    let fid = after["formation_id"].as_u64().expect("formation kept");
    let (_, formation) = api.get(&format!("/formations/{fid}")).await;
    assert_eq!(formation["state"], "paused", "{formation}");
    let w = api.task(waiting).await;
    assert_eq!(w["state"], "queued");
    assert_eq!(w["spec"], waited["spec"]);
    assert!(!w["wait_message"].is_null(), "still says why it waits: {w}");
    let c = api.task(cancelled).await;
    assert_eq!(c["state"], "aborted");
    let (_, runs) = api.get("/runs").await;
    assert!(
        runs.as_array()
            .is_some_and(|r| r.iter().any(|r| r["state"] == "interrupted")),
        "the run cut by the kill is kept, marked interrupted: {runs}"
    );
    let (_, robot) = api.get("/robots/1").await;
    assert_eq!(robot["v"], 0.0, "a paused task does not move");

    // Resume: replanned from where the robot stands, then completes and releases.
    let (status, resumed) = api.post_empty(&format!("/tasks/{driving}/resume")).await;
    assert_eq!(status, 200, "{resumed}");
    assert_eq!(resumed["state"], "running");
    let done = api
        .wait_task(driving, Duration::from_secs(150), state_is("completed"))
        .await;
    let reserved = api.route_ids().await;
    for r in ids(&done["route_ids"]).iter().chain(&routes) {
        assert!(!reserved.contains(r), "route {r} still reserved");
    }
    // The waiting task's robot 3 stands behind robots 2 and 1 in environment 1's one
    // corridor: it cannot reach the pickup past them, and says so while it waits.
    let w = api
        .wait_task(waiting, Duration::from_secs(15), |t| {
            t["state"] == "queued"
                && t["wait_message"]
                    .as_str()
                    .is_some_and(|m| m.contains("stands on the route"))
        })
        .await;
    assert!(w["robots"].as_array().is_some_and(Vec::is_empty), "{w}");
    let (status, _) = api.post_empty(&format!("/tasks/{waiting}/cancel")).await;
    assert_eq!(status, 200);
    second.child.kill().expect("kill");
    second.child.wait().expect("reap");
}

#[test]
fn corrupt_and_future_version_databases_stop_start_up_untouched() {
    let dir = tempfile::tempdir().expect("tempdir");

    let corrupt = dir.path().join("corrupt.db");
    let junk = b"this is not a database, but somebody's notes\n".repeat(100);
    std::fs::write(&corrupt, &junk).expect("write");
    let (code, err) = serve_refused(&corrupt);
    assert_ne!(code, Some(0), "must exit non-zero");
    assert!(code.is_some(), "exited, not killed");
    assert!(err.contains("is not an SQLite database"), "stderr: {err}");
    assert!(err.contains("left untouched"), "stderr: {err}");
    assert_eq!(
        std::fs::read(&corrupt).expect("read"),
        junk,
        "file untouched"
    );

    // A database from a newer Convoy: a real one with its schema version bumped.
    let future = dir.path().join("future.db");
    drop(convoy::store::Store::open(&future).expect("create"));
    assert!(
        !dir.path().join("future.db-wal").exists(),
        "closed cleanly (WAL checkpointed)"
    );
    let mut bytes = std::fs::read(&future).expect("read");
    let newer = convoy::store::latest_version() + 7;
    // SQLite's header keeps user_version big-endian at offset 60.
    bytes[60..64].copy_from_slice(&newer.to_be_bytes());
    std::fs::write(&future, &bytes).expect("write");
    let (code, err) = serve_refused(&future);
    assert_ne!(code, Some(0));
    assert!(code.is_some());
    assert!(
        err.contains(&format!("schema version {newer}")) && err.contains("newer"),
        "stderr: {err}"
    );
    assert_eq!(
        std::fs::read(&future).expect("read"),
        bytes,
        "file untouched"
    );
}
