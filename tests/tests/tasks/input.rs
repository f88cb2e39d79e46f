//! Bad task input and illegal commands get a 4xx with a clear JSON error.

use super::helpers::{SERIAL, start_in_process};
use serde_json::json;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_task_input_gets_a_clear_4xx() {
    let _one = SERIAL.lock().await;
    let (server, api) = start_in_process().await;
    let cases = [
        (
            json!({"from": "dock-z", "to": [2, 2], "robots": 1}),
            "unknown_station",
            "dock-z",
        ),
        (
            json!({"from": [1, 0], "to": [2, 2], "robots": 1}),
            "cell_blocked",
            "[1, 0]",
        ),
        (
            json!({"from": [40, 0], "to": [2, 2], "robots": 1}),
            "cell_outside_map",
            "outside",
        ),
        (
            json!({"from": [0, 4], "to": [0, 4], "robots": 1}),
            "same_place",
            "same",
        ),
        (
            json!({"from": [0, 4], "to": [2, 2], "robots": [9]}),
            "unknown_robot",
            "9",
        ),
        (
            json!({"from": [0, 4], "to": [2, 2], "robots": [1, 1]}),
            "duplicate_robot",
            "twice",
        ),
        (
            json!({"from": [0, 4], "to": [2, 2], "robots": 0}),
            "no_robots",
            "at least one",
        ),
        (
            json!({"from": [0, 4], "to": [2, 2], "robots": 7}),
            "count_too_large",
            "7",
        ),
        (
            json!({"from": [0, 4], "to": [2, 2], "robots": 1, "offset_m": 5.0}),
            "offset_out_of_range",
            "offset_m",
        ),
    ];
    for (body, code, needle) in cases {
        let (status, err) = api.post("/tasks", &body).await;
        assert_eq!(status, 422, "{body} -> {err}");
        assert_eq!(err["error"], code, "{body} -> {err}");
        let message = err["message"].as_str().expect("message");
        assert!(
            message.contains(needle),
            "{body}: {message:?} should mention {needle:?}"
        );
    }
    let (status, err) = api
        .post(
            "/tasks",
            &json!({"from": [0, 4], "to": [2, 2], "robots": 1, "speed": 3}),
        )
        .await;
    assert_eq!(status, 422, "unknown field: {err}");
    assert_eq!(err["error"], "invalid_body");
    assert!(err["message"].as_str().expect("message").contains("speed"));
    let (status, err) = api.post_raw("/tasks", "{\"from\": [0, 4],").await;
    assert_eq!(status, 400);
    assert_eq!(err["error"], "invalid_json");
    let (_, tasks) = api.get("/tasks").await;
    assert_eq!(tasks, json!([]), "nothing refused was stored");

    let (status, err) = api.get("/tasks/42").await;
    assert_eq!(status, 404);
    assert_eq!(err["error"], "not_found");
    let (status, err) = api.get("/tasks/abc").await;
    assert_eq!(status, 400);
    assert_eq!(err["error"], "invalid_path");

    // A task that cannot start (robot 2 is held by a formation made over the API) waits;
    // resuming it is refused, cancelling it works.
    let (status, route) = api
        .post("/routes", &json!({"start": [2, 0], "goal": [6, 0]}))
        .await;
    assert_eq!(status, 201, "{route}");
    let (status, f) = api
        .post(
            "/formations",
            &json!({"route_id": route["id"], "members": [{"robot_id": 2}]}),
        )
        .await;
    assert_eq!(status, 201, "{f}");
    let id = api
        .submit(json!({"from": [0, 4], "to": [2, 2], "robots": [2]}))
        .await;
    let t = api
        .wait_task(id, std::time::Duration::from_secs(10), |t| {
            !t["wait_message"].is_null()
        })
        .await;
    assert_eq!(t["wait_message"], "robot 2 busy");
    let (status, err) = api.post_empty(&format!("/tasks/{id}/resume")).await;
    assert_eq!(status, 409);
    assert_eq!(err["error"], "invalid_state");
    assert_eq!(err["message"], "cannot resume a task that is queued");
    let (status, t) = api.post_empty(&format!("/tasks/{id}/cancel")).await;
    assert_eq!(status, 200);
    assert_eq!(t["state"], "aborted");
    server.shutdown().await;
}
