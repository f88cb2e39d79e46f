//! The README's API examples, run as a user would run them: the request bodies are read from
//! README.md's `curl` lines (so the test and the text cannot drift apart), sent in order to
//! the embedded simulated warehouse, and each must end `completed` — the formation example
//! first, then the task example with the robots where the first left them.

use super::helpers::{Api, SERIAL, start_in_process, state_is};
use serde_json::Value;
use std::time::{Duration, Instant};

/// Every `curl -XPOST ... [-d '{...}']` and `curl -XDELETE ...` of README.md: method, path
/// and body, in order.
fn readme_posts() -> Vec<(String, String, Value)> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md");
    let text = std::fs::read_to_string(&path).expect("README.md");
    // Join continued lines (`\` at the end), then take each curl command.
    let joined = text.replace("\\\n", " ");
    let mut posts = Vec::new();
    for line in joined
        .lines()
        .filter(|l| l.trim_start().starts_with("curl"))
    {
        let Some(at) = line.find("localhost:8080/api/v1") else {
            continue;
        };
        let rest = &line[at + "localhost:8080/api/v1".len()..];
        let path: String = rest.chars().take_while(|c| !c.is_whitespace()).collect();
        let method = if line.contains("-XPOST") {
            "POST"
        } else if line.contains("-XDELETE") {
            "DELETE"
        } else {
            continue;
        };
        let body = match line.find("-d '") {
            Some(d) => {
                let b = &line[d + 4..];
                let end = b.find('\'').expect("closing quote");
                serde_json::from_str(&b[..end]).expect("README body is JSON")
            }
            None => Value::Null,
        };
        posts.push((method.to_string(), path, body));
    }
    posts
}

async fn wait_formation_completed(api: &Api, id: u64, timeout: Duration) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        let (_, f) = api.get(&format!("/formations/{id}")).await;
        if f["state"] == "completed" {
            return f;
        }
        assert!(
            f["state"] != "aborted",
            "README formation example was aborted: {f}"
        );
        assert!(
            Instant::now() < deadline,
            "README formation example did not complete in {timeout:?}: {f}"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_readme_examples_complete_one_after_the_other() {
    let _one = SERIAL.lock().await;
    let posts = readme_posts();
    let calls: Vec<(&str, &str)> = posts
        .iter()
        .map(|(m, p, _)| (m.as_str(), p.as_str()))
        .collect();
    assert_eq!(
        calls,
        [
            ("POST", "/routes"),
            ("POST", "/formations"),
            ("POST", "/formations/1/start"),
            ("DELETE", "/routes/1"),
            ("POST", "/tasks")
        ],
        "the README's examples changed: update this test's expectations"
    );
    let (server, api) = start_in_process().await;

    let (status, route) = api.post(&posts[0].1, &posts[0].2).await;
    assert_eq!(status, 201, "README route: {route}");
    let (status, formation) = api.post(&posts[1].1, &posts[1].2).await;
    assert_eq!(status, 201, "README formation: {formation}");
    let (status, started) = api.post_empty(&posts[2].1).await;
    assert_eq!(status, 200, "README start: {started}");
    let done = wait_formation_completed(&api, 1, Duration::from_secs(150)).await;
    assert_eq!(done["progress"], 1.0);
    let status = api
        .http
        .delete(format!("{}{}", api.base, posts[3].1))
        .send()
        .await
        .expect("DELETE route")
        .status()
        .as_u16();
    assert_eq!(status, 204, "README route release");

    // The task example, from where the formation left robots 1 and 2.
    let (status, task) = api.post(&posts[4].1, &posts[4].2).await;
    assert_eq!(status, 201, "README task: {task}");
    let id = task["id"].as_u64().expect("task id");
    let t = api
        .wait_task(id, Duration::from_secs(300), state_is("completed"))
        .await;
    assert_eq!(t["robots"].as_array().map(Vec::len), Some(2), "{t}");
    let world = server.warehouse().expect("simulated").world();
    let contacts = world.lock().expect("world").contact_events();
    assert_eq!(contacts, 0, "no contact between robots");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn members_listed_out_of_order_along_the_route_are_refused_naming_where_they_stand() {
    let _one = SERIAL.lock().await;
    let (_server, api) = start_in_process().await;
    // Robot 1 stands on (0,3), robot 2 behind it on (0,2): along a route from (0,3) onwards,
    // robot 2 cannot lead.
    let (status, route) = api
        .post(
            "/routes",
            &serde_json::json!({"start": [0, 2], "goal": [10, 5]}),
        )
        .await;
    assert_eq!(status, 201, "{route}");
    let (status, err) = api
        .post(
            "/formations",
            &serde_json::json!({"route_id": route["id"], "members": [
                {"robot_id": 2, "offset_m": 0.0}, {"robot_id": 1, "offset_m": -0.25}]}),
        )
        .await;
    assert_eq!(status, 422, "{err}");
    assert_eq!(err["error"], "member_order");
    let message = err["message"].as_str().unwrap_or_default();
    assert!(
        message.starts_with(
            "robot 1 at (0,3) stands on route 1 ahead of the leader, robot 2 at (0,2)"
        ),
        "{message}"
    );
    // Listed front to back, the same robots are accepted.
    let (status, ok) = api
        .post(
            "/formations",
            &serde_json::json!({"route_id": route["id"], "members": [
                {"robot_id": 1, "offset_m": 0.0}, {"robot_id": 2, "offset_m": -0.25}]}),
        )
        .await;
    assert_eq!(status, 201, "{ok}");
}
