//! The event log (`GET /events`): what the telemetry WebSocket sent is kept in the database,
//! read back after a restart, and filtered by cursor, kind and task; a bad query is refused
//! with a message naming what is wrong.

use convoy_tests::TestServer;
use serde_json::{Value, json};
use std::time::{Duration, Instant};

use super::consistency::start_on;

/// `GET /events{query}`, which must answer 200 with a list.
async fn events(s: &TestServer, query: &str) -> anyhow::Result<Vec<Value>> {
    let (st, b) = s.get(&format!("/events{query}")).await?;
    anyhow::ensure!(st == 200, "GET /events{query} answered {st}: {b}");
    b.as_array()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("GET /events{query} is not a list: {b}"))
}

/// Polls `GET /events{query}` until `done` holds for its entries.
async fn wait_events(
    s: &TestServer,
    query: &str,
    done: impl Fn(&[Value]) -> bool,
) -> anyhow::Result<Vec<Value>> {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let es = events(s, query).await?;
        if done(&es) {
            return Ok(es);
        }
        anyhow::ensure!(
            Instant::now() < deadline,
            "GET /events{query} never showed what was waited for: {es:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

fn kind(e: &Value) -> &str {
    e["event"]["kind"].as_str().unwrap_or_default()
}

fn ids(es: &[Value]) -> Vec<u64> {
    es.iter().filter_map(|e| e["id"].as_u64()).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn events_survive_a_restart_and_filter_by_cursor_kind_and_task() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let db = dir.path().join("convoy.db");
    let s = start_on(&db).await?;
    s.wait_ready(Duration::from_secs(15)).await?;

    // A task that starts driving, then is cancelled; an e-stop engaged and cleared.
    let (st, t) = s
        .post(
            "/tasks",
            &json!({"from": [6, 0], "to": [10, 4], "robots": [1]}),
        )
        .await?;
    assert_eq!(st, 201, "{t}");
    let task = t["id"].as_u64().unwrap_or_default();
    let task_q = format!("?task={task}");
    wait_events(&s, &task_q, |es| es.iter().any(|e| kind(e) == "started")).await?;
    let (st, b) = s.post_empty(&format!("/tasks/{task}/cancel")).await?;
    assert_eq!(st, 200, "{b}");
    let (st, b) = s.post_empty("/estop").await?;
    assert_eq!(st, 200, "{b}");
    let (st, b) = s.post_empty("/estop/clear").await?;
    assert_eq!(st, 200, "{b}");
    let before = wait_events(&s, "?limit=1000", |es| {
        es.iter().any(|e| kind(e) == "estop_cleared")
    })
    .await?;
    let before_ids = ids(&before);
    assert!(
        before_ids.windows(2).all(|w| w[0] < w[1]),
        "ids increase: {before_ids:?}"
    );
    s.server.shutdown().await;

    // After a restart every entry is still there, unchanged.
    let s = start_on(&db).await?;
    let after = events(&s, "?limit=1000").await?;
    for e in &before {
        assert!(
            after.contains(e),
            "entry {e} missing after the restart: {after:?}"
        );
    }
    // The shutdown's own e-stop is logged too; new entries continue the ids.
    let newest_before = *before_ids.last().unwrap_or(&0);
    let engaged = events(&s, "?kind=estop_engaged").await?;
    assert!(engaged.len() >= 2, "{engaged:?}");
    assert!(engaged.iter().all(|e| kind(e) == "estop_engaged"));
    assert!(
        ids(&engaged).iter().any(|&id| id > newest_before),
        "{engaged:?}"
    );

    // By task: its state changes and its formation's events, nothing else.
    let of_task = events(&s, &task_q).await?;
    assert!(
        of_task.iter().all(|e| e["task_id"].as_u64() == Some(task)),
        "{of_task:?}"
    );
    let kinds: Vec<&str> = of_task.iter().map(kind).collect();
    for k in ["task_changed", "started", "aborted"] {
        assert!(kinds.contains(&k), "no {k} for task {task}: {kinds:?}");
    }
    assert!(
        of_task
            .iter()
            .any(|e| e["event"]["kind"] == "task_changed" && e["event"]["state"] == "aborted")
    );
    // Several kinds at once, and with a task.
    let some = events(&s, "?kind=estop_engaged,estop_cleared").await?;
    assert!(!some.is_empty());
    assert!(
        some.iter()
            .all(|e| matches!(kind(e), "estop_engaged" | "estop_cleared"))
    );
    assert!(
        events(&s, &format!("?task={task}&kind=estop_engaged"))
            .await?
            .is_empty()
    );
    // A cursor pages forward, oldest first; without one the newest come back.
    let first = before_ids[0];
    let page = events(&s, &format!("?since={first}&limit=2")).await?;
    assert_eq!(ids(&page), before_ids[1..3].to_vec());
    let newest = events(&s, "?limit=1").await?;
    assert_eq!(ids(&newest), vec![*ids(&after).last().unwrap_or(&0)]);
    assert!(
        events(&s, &format!("?since={}", u64::MAX / 2))
            .await?
            .is_empty()
    );

    // Bad queries say what is wrong.
    for (query, status, code, says) in [
        ("?limit=ten", 400, "invalid_query", "limit"),
        ("?since=-1", 400, "invalid_query", "since"),
        ("?colour=red", 400, "invalid_query", "colour"),
        ("?kind=explosion", 422, "unknown_kind", "waypoint_reached"),
        ("?limit=0", 422, "invalid_limit", "between 1 and 1000"),
        ("?limit=5000", 422, "invalid_limit", "5000"),
        // Ids beyond what the store holds (2^63 and up): a 422, not a 5xx.
        (
            "?task=9223372036854775808",
            422,
            "invalid_id",
            "task must be at most",
        ),
        (
            "?since=18446744073709551615",
            422,
            "invalid_id",
            "since must be at most",
        ),
    ] {
        let (st, b) = s.get(&format!("/events{query}")).await?;
        assert_eq!(
            (st, b["error"].as_str()),
            (status, Some(code)),
            "{query}: {b}"
        );
        let message = b["message"].as_str().unwrap_or_default();
        assert!(message.contains(says), "{query}: {message}");
        assert!(!message.contains("Failed to deserialize"), "{message}");
    }
    s.server.shutdown().await;
    Ok(())
}
