//! Lists that scale: `GET /tasks` and `GET /runs` filtered and paged, finished tasks pruned,
//! and `Idempotency-Key` on `POST /tasks`, kept across a SIGKILL and restart.

use super::helpers::{Api, SERIAL, spawn_serve, start_in_process, state_is};
use serde_json::{Value, json};
use std::collections::BTreeSet;
use std::time::Duration;

/// GET with the response's `Link` and `Next-Cursor` headers.
async fn get_page(api: &Api, path: &str) -> (u16, Value, Option<String>, Option<String>) {
    let r = api
        .http
        .get(format!("{}{path}", api.base))
        .send()
        .await
        .expect("GET");
    let header = |name: &str| {
        r.headers()
            .get(name)
            .and_then(|v| v.to_str().ok())
            .map(str::to_string)
    };
    let (link, cursor) = (header("link"), header("next-cursor"));
    (
        r.status().as_u16(),
        r.json().await.unwrap_or(Value::Null),
        link,
        cursor,
    )
}

fn ids(list: &Value) -> Vec<u64> {
    list.as_array()
        .expect("a JSON array")
        .iter()
        .filter_map(|t| t["id"].as_u64())
        .collect()
}

/// Follows `rel="next"` links from `first` (a path under `/api/v1`) to the last page;
/// returns the ids seen and the number of pages.
async fn follow(api: &Api, first: &str) -> (Vec<u64>, usize) {
    let (mut seen, mut pages, mut path) = (Vec::new(), 0, first.to_string());
    loop {
        let (status, page, link, cursor) = get_page(api, &path).await;
        assert_eq!(status, 200, "{path}: {page}");
        pages += 1;
        let page_ids = ids(&page);
        assert!(!page_ids.is_empty(), "{path}: an empty page was linked to");
        seen.extend(&page_ids);
        let Some(link) = link else {
            assert_eq!(cursor, None, "a cursor without a link");
            break;
        };
        assert_eq!(cursor, page_ids.last().map(u64::to_string), "{link}");
        let target = link
            .strip_prefix("</api/v1")
            .and_then(|l| l.strip_suffix(">; rel=\"next\""))
            .unwrap_or_else(|| panic!("not a next link: {link}"));
        path = target.to_string();
    }
    (seen, pages)
}

/// POST /tasks with an `Idempotency-Key`: status, body, and whether it was a replay.
async fn submit_keyed(api: &Api, key: &str, body: &Value) -> (u16, Value, bool) {
    let r = api
        .http
        .post(format!("{}/tasks", api.base))
        .header("idempotency-key", key)
        .json(body)
        .send()
        .await
        .expect("POST");
    let replayed = r
        .headers()
        .get("idempotent-replayed")
        .is_some_and(|v| v == "true");
    (
        r.status().as_u16(),
        r.json().await.unwrap_or(Value::Null),
        replayed,
    )
}

/// The error body says `code` with a message holding `words`, under `status`.
fn assert_error(what: &str, status: u16, body: &Value, want: (u16, &str, &str)) {
    assert_eq!(
        (status, body["error"].as_str()),
        (want.0, Some(want.1)),
        "{what}: {body}"
    );
    let message = body["message"].as_str().unwrap_or_default();
    assert!(
        message.contains(want.2),
        "{what}: {message:?} should say {:?}",
        want.2
    );
}

async fn delete(api: &Api, path: &str) -> (u16, Value) {
    let r = api
        .http
        .delete(format!("{}{path}", api.base))
        .send()
        .await
        .expect("DELETE");
    (r.status().as_u16(), r.json().await.unwrap_or(Value::Null))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tasks_and_runs_list_by_state_and_robot_in_pages_and_ended_tasks_are_pruned() {
    let _one = SERIAL.lock().await;
    let (server, api) = start_in_process().await;

    // Robot 1 drives a short task to the end (a recorded run), then seven more are queued
    // behind the robots that stand in column 0.
    let first = api
        .submit(json!({"from": [0, 4], "to": [2, 2], "robots": [1]}))
        .await;
    api.wait_task(first, Duration::from_secs(120), state_is("completed"))
        .await;
    let mut submitted = vec![first];
    for robot in [2, 3, 4, 2, 3, 4, 2] {
        let body = json!({"from": [2, 0], "to": [6, 1], "robots": [robot]});
        submitted.push(api.submit(body).await);
    }

    // Pages of 3 follow each other over every task, in id order, without an empty page.
    let (status, all) = api.get("/tasks").await;
    assert_eq!(status, 200, "{all}");
    assert_eq!(ids(&all), submitted);
    let (paged, pages) = follow(&api, "/tasks?limit=3").await;
    assert_eq!((paged, pages), (submitted.clone(), 3));

    // By robot: the tasks that name it; with a page size the filter is kept across pages.
    let robot_2: Vec<u64> = vec![submitted[1], submitted[4], submitted[7]];
    let (status, by_robot) = api.get("/tasks?robot=2").await;
    assert_eq!(
        (status, ids(&by_robot)),
        (200, robot_2.clone()),
        "{by_robot}"
    );
    assert_eq!(follow(&api, "/tasks?robot=2&limit=2").await, (robot_2, 2));

    // By state: two cancelled tasks are the aborted ones; a listing of several states holds
    // only tasks in those states.
    for &id in &submitted[5..7] {
        let (status, t) = api.post_empty(&format!("/tasks/{id}/cancel")).await;
        assert_eq!(status, 200, "{t}");
    }
    let (_, aborted) = api.get("/tasks?state=aborted").await;
    assert_eq!(ids(&aborted), submitted[5..7].to_vec());
    let (_, ended) = api.get("/tasks?state=completed,%20aborted").await;
    assert_eq!(ids(&ended), [&[first][..], &submitted[5..7]].concat());
    let (_, live) = api
        .get("/tasks?state=queued,planning,running,blocked")
        .await;
    for t in live.as_array().expect("array") {
        assert!(
            ["queued", "planning", "running", "blocked"]
                .contains(&t["state"].as_str().unwrap_or("")),
            "{t}"
        );
    }

    // The runs of robot 1's task, and filters that refuse what they do not know.
    let (status, runs) = api
        .get(&format!("/runs?task={first}&state=completed"))
        .await;
    assert_eq!(status, 200, "{runs}");
    let runs = runs.as_array().expect("runs array").clone();
    assert!(!runs.is_empty(), "task {first} recorded no completed run");
    for run in &runs {
        assert_eq!(run["task_id"], first, "{run}");
        assert_eq!(run["robots"], json!([1]), "{run}");
    }
    let (_, by_robot) = api.get("/runs?robot=1").await;
    let by_robot = by_robot.as_array().expect("runs array").clone();
    assert!(by_robot.iter().all(|r| {
        r["robots"]
            .as_array()
            .is_some_and(|rs| rs.contains(&json!(1)))
    }));
    // Runs page as tasks do: pages of one, followed by their cursor, give every run once.
    let (_, all_runs) = api.get("/runs").await;
    let all_runs = ids(&all_runs);
    assert!(all_runs.len() >= 2, "two legs, two runs: {all_runs:?}");
    assert_eq!(
        follow(&api, "/runs?limit=1").await,
        (all_runs.clone(), all_runs.len())
    );
    let robot_1_runs: BTreeSet<u64> = ids(&Value::Array(by_robot)).into_iter().collect();
    assert!(
        ids(&Value::Array(runs))
            .iter()
            .all(|id| robot_1_runs.contains(id))
    );
    for (path, status, code, words) in [
        (
            "/tasks?state=done",
            422,
            "unknown_state",
            "unknown task state \"done\": the states are queued, planning, running, paused, blocked, completed, failed, aborted",
        ),
        (
            "/tasks?limit=0",
            422,
            "invalid_limit",
            "limit 0 must be 1 to 1000",
        ),
        ("/tasks?cursor=last", 400, "invalid_query", "cursor"),
        (
            "/tasks?cursor=9223372036854775808",
            422,
            "invalid_id",
            "cursor 9223372036854775808",
        ),
        (
            "/runs?task=9223372036854775808",
            422,
            "invalid_id",
            "task 9223372036854775808",
        ),
        ("/tasks?robots=2", 400, "invalid_query", "robots"),
        (
            "/runs?state=finished",
            422,
            "unknown_state",
            "the states are recording, completed, aborted, interrupted",
        ),
        ("/runs?limit=5000", 422, "invalid_limit", "limit 5000"),
    ] {
        let (st, body) = api.get(path).await;
        assert_error(path, st, &body, (status, code, words));
    }
    let (st, body) = delete(&api, "/tasks").await;
    assert_error(
        "DELETE /tasks",
        st,
        &body,
        (400, "invalid_query", "ended_before_s"),
    );

    // Pruning: nothing has ended an hour ago; with 0 s the ended tasks go (robot 1's and
    // the two cancelled ones, and any that failed meanwhile), and only they; their ids are
    // not found any more, and their runs stay.
    let (status, none) = delete(&api, "/tasks?ended_before_s=3600").await;
    assert_eq!((status, &none), (200, &json!({"pruned": []})));
    let (_, ended) = api.get("/tasks?state=completed,failed,aborted").await;
    let ended: BTreeSet<u64> = ids(&ended).into_iter().collect();
    assert!(ended.is_superset(&BTreeSet::from([first, submitted[5], submitted[6]])));
    let (status, pruned) = delete(&api, "/tasks?ended_before_s=0").await;
    assert_eq!(status, 200, "{pruned}");
    let pruned: BTreeSet<u64> = pruned["pruned"]
        .as_array()
        .expect("pruned ids")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    assert_eq!(pruned, ended);
    let (status, gone) = api.get(&format!("/tasks/{first}")).await;
    assert_eq!(status, 404, "{gone}");
    let (_, left) = api.get("/tasks").await;
    let left = ids(&left);
    assert!(left.iter().all(|id| !pruned.contains(id)), "{left:?}");
    assert_eq!(left.len(), submitted.len() - pruned.len());
    let (_, runs_after) = api.get(&format!("/runs?task={first}")).await;
    assert!(
        !ids(&runs_after).is_empty(),
        "the pruned task's runs were deleted"
    );

    for id in left {
        api.post_empty(&format!("/tasks/{id}/cancel")).await;
    }
    server.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_retried_submission_with_its_idempotency_key_gets_the_same_task_also_after_a_restart() {
    let _one = SERIAL.lock().await;
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("convoy.db");
    let body = json!({"from": [2, 0], "to": [6, 1], "robots": [2]});
    let key = "order-7f3a9c1e-retry";

    let mut first = spawn_serve(&db).await;
    let api = first.api.clone();
    let (status, task, replayed) = submit_keyed(&api, key, &body).await;
    assert_eq!((status, replayed), (201, false), "{task}");
    let id = task["id"].as_u64().expect("id");
    assert_eq!(task["idempotency_key"], key);
    let (status, again, replayed) = submit_keyed(&api, key, &body).await;
    assert_eq!(
        (status, replayed, &again["id"]),
        (200, true, &task["id"]),
        "{again}"
    );
    // The same key with another request: refused, naming the task.
    let other = json!({"from": [2, 0], "to": [6, 1], "robots": [3]});
    let (status, refused, _) = submit_keyed(&api, key, &other).await;
    assert_eq!(
        (status, refused["error"].as_str()),
        (422, Some("idempotency_key_reused")),
        "{refused}"
    );
    let message = refused["message"].as_str().unwrap_or_default();
    assert!(message.contains(&format!("task {id}")), "{message}");
    // Malformed keys.
    for bad in ["", &"k".repeat(256)] {
        let (status, refused, _) = submit_keyed(&api, bad, &body).await;
        assert_eq!(
            (status, refused["error"].as_str()),
            (400, Some("invalid_idempotency_key")),
            "{refused}"
        );
    }
    let (_, all) = api.get("/tasks").await;
    assert_eq!(ids(&all), vec![id], "a retry created a task");

    // Killed and restarted on the same database: the key still names the task.
    first.child.kill().expect("kill -9");
    first.child.wait().expect("reap");
    let mut second = spawn_serve(&db).await;
    let api = second.api.clone();
    let (status, after, replayed) = submit_keyed(&api, key, &body).await;
    assert_eq!(
        (status, replayed, &after["id"]),
        (200, true, &json!(id)),
        "{after}"
    );
    // Once the task has ended and is pruned, the key makes a new task.
    let (status, _) = api.post_empty(&format!("/tasks/{id}/cancel")).await;
    assert_eq!(status, 200);
    let (status, pruned) = delete(&api, "/tasks?ended_before_s=0").await;
    assert_eq!((status, &pruned["pruned"]), (200, &json!([id])));
    let (status, fresh, replayed) = submit_keyed(&api, key, &body).await;
    assert_eq!((status, replayed), (201, false), "{fresh}");
    assert!(fresh["id"].as_u64() > Some(id), "{fresh}");
    second.child.kill().expect("kill -9");
    second.child.wait().expect("reap");
}
