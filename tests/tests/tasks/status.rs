//! Robot status under the task runner: an idle robot in a task's way reads `yielding` (naming
//! the task) while it moves aside, the task's robot `driving` (naming formation and task),
//! and both `idle` once the task is over.

use super::helpers::{Api, SERIAL, start_in_process, state_is};
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// Polls `GET /robots/{id}` until `pred` holds; panics with the last view after `timeout`.
async fn robot_until(
    api: &Api,
    id: u32,
    timeout: Duration,
    pred: impl Fn(&Value) -> bool,
) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        let (st, r) = api.get(&format!("/robots/{id}")).await;
        assert_eq!(st, 200, "GET /robots/{id}: {r}");
        if pred(&r) {
            return r;
        }
        assert!(
            Instant::now() < deadline,
            "robot {id} after {timeout:?}: {r}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_in_a_tasks_way_reads_yielding_and_the_tasks_robot_driving() {
    let _one = SERIAL.lock().await;
    let (server, api) = start_in_process().await;
    // Robot 2 (column 0, row 2) must pass robot 1 (row 3) to reach the pickup at row 4.
    let id = api
        .submit(json!({"from": [0, 4], "to": [2, 2], "robots": [2]}))
        .await;
    let yielding = robot_until(&api, 1, Duration::from_secs(10), |r| {
        r["status"] == "yielding"
    })
    .await;
    assert_eq!(
        yielding["status_reason"],
        format!("moving out of the way of task {id}"),
        "{yielding}"
    );
    api.wait_task(id, Duration::from_secs(30), state_is("running"))
        .await;
    robot_until(&api, 2, Duration::from_secs(10), |r| {
        r["status"] == "driving"
    })
    .await;
    // The runner's duties reach the fleet every pass period (100 ms): within a second of
    // driving, the reason names the task too.
    let driving = robot_until(&api, 2, Duration::from_secs(1), |r| {
        r["status"] == "driving"
            && r["status_reason"]
                .as_str()
                .is_some_and(|s| s.ends_with(&format!(" for task {id}")))
    })
    .await;
    let fid = driving["formation_id"].as_u64().expect("in a formation");
    assert_eq!(
        driving["status_reason"],
        format!("driving in formation {fid} for task {id}"),
        "{driving}"
    );
    api.wait_task(id, Duration::from_secs(120), state_is("completed"))
        .await;
    for r in [1, 2] {
        let idle = robot_until(&api, r, Duration::from_secs(30), |v| v["status"] == "idle").await;
        assert!(idle["status_reason"].is_null(), "{idle}");
    }
    server.shutdown().await;
}
