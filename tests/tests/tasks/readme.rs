//! The README's API examples, run as a user would run them: the request bodies are read from
//! README.md's `curl` lines (so the test and the text cannot drift apart), sent in order to
//! the embedded simulated warehouse, and each must end `completed` — the formation example
//! first, then the task example with the robots where the first left them.

use super::helpers::{Api, SERIAL, start_in_process, state_is};
use serde_json::Value;
use std::time::{Duration, Instant};

/// Every `curl ... -d '{...}'` body of README.md with the path it is posted to, in order.
fn readme_posts() -> Vec<(String, Value)> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md");
    let text = std::fs::read_to_string(&path).expect("README.md");
    // Join continued lines (`\` at the end), then take each curl command.
    let joined = text.replace("\\\n", " ");
    let mut posts = Vec::new();
    for line in joined.lines().filter(|l| l.trim_start().starts_with("curl")) {
        let Some(at) = line.find("localhost:8080/api/v1") else {
            continue;
        };
        let rest = &line[at + "localhost:8080/api/v1".len()..];
        let path: String = rest.chars().take_while(|c| !c.is_whitespace()).collect();
        if !line.contains("-XPOST") {
            continue;
        }
        let body = match line.find("-d '") {
            Some(d) => {
                let b = &line[d + 4..];
                let end = b.find('\'').expect("closing quote");
                serde_json::from_str(&b[..end]).expect("README body is JSON")
            }
            None => Value::Null,
        };
        posts.push((path, body));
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
    let paths: Vec<&str> = posts.iter().map(|(p, _)| p.as_str()).collect();
    assert_eq!(
        paths,
        ["/routes", "/formations", "/formations/1/start", "/tasks"],
        "the README's examples changed: update this test's expectations"
    );
    let (server, api) = start_in_process().await;

    let (status, route) = api.post(&posts[0].0, &posts[0].1).await;
    assert_eq!(status, 201, "README route: {route}");
    let (status, formation) = api.post(&posts[1].0, &posts[1].1).await;
    assert_eq!(status, 201, "README formation: {formation}");
    let (status, started) = api.post_empty(&posts[2].0).await;
    assert_eq!(status, 200, "README start: {started}");
    let done = wait_formation_completed(&api, 1, Duration::from_secs(150)).await;
    assert_eq!(done["progress"], 1.0);

    // The task example, from where the formation left robots 1 and 2.
    let (status, task) = api.post(&posts[3].0, &posts[3].1).await;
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
async fn a_route_through_an_idle_robot_is_refused_naming_it() {
    let _one = SERIAL.lock().await;
    let (_server, api) = start_in_process().await;
    // Robot 1 stands on (0,3), between (0,2) and the rest of environment 1's corridor.
    let (status, err) = api
        .post(
            "/routes",
            &serde_json::json!({"start": [0, 2], "goal": [10, 5]}),
        )
        .await;
    assert_eq!(status, 409, "{err}");
    assert_eq!(err["error"], "robot_in_the_way");
    assert_eq!(
        err["message"],
        "robot 1 at (0,3) stands on the route from [0, 2] to [10, 5]"
    );
    // A follower listed ahead of its leader is refused with where each stands.
    let (status, route) = api
        .post(
            "/routes",
            &serde_json::json!({"start": [0, 3], "goal": [10, 5]}),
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
        message.starts_with("robot 1 at (0,3) stands on route 1 ahead of the leader, robot 2 at (0,2)"),
        "{message}"
    );
}
