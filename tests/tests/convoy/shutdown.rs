//! Shutdown ordering: robots are stopped first, by an explicit zero command (not by their
//! 500 ms watchdog), before the HTTP and WebSocket side goes away.

use convoy::link::WatchdogState;
use convoy::sim::robot::WheelCommand;
use convoy_tests::{TestServer, sim_config};
use serde_json::json;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Every wheel change a simulated robot applies, with the time it was seen.
type History = Arc<Mutex<Vec<(Instant, WheelCommand)>>>;

fn driving(c: &WheelCommand) -> bool {
    c.watchdog == WatchdogState::Running && (c.left != 0.0 || c.right != 0.0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_commands_zero_to_every_robot_before_closing_clients() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    s.wait_ready(Duration::from_secs(10)).await?;
    let warehouse = s.server.warehouse().expect("simulated");
    let ids = [1u32, 2, 3, 4];

    // Record every applied wheel command until the simulated robot goes away.
    let mut recorders = Vec::new();
    let mut histories = Vec::new();
    for id in ids {
        let mut rx = warehouse.robot(id).expect("sim robot").subscribe();
        let history: History = Arc::default();
        histories.push(history.clone());
        recorders.push(tokio::spawn(async move {
            while rx.changed().await.is_ok() {
                let c = *rx.borrow_and_update();
                history.lock().unwrap().push((Instant::now(), c));
            }
        }));
    }
    // When the telemetry socket closes.
    let mut ws = s.telemetry().await?;
    let ws_closed = tokio::spawn(async move {
        while ws.next_json(Duration::from_secs(5)).await.is_some() {}
        Instant::now()
    });

    let (st, route) = s
        .post("/routes", &json!({"start": [0, 3], "goal": [10, 5]}))
        .await?;
    assert_eq!(st, 201, "{route}");
    let offsets = [0.0, -0.25, -0.5, -0.75];
    let members: Vec<_> = ids
        .iter()
        .zip(offsets)
        .map(|(id, o)| json!({"robot_id": id, "offset_m": o}))
        .collect();
    s.start_formation(
        &json!({"route_id": route["id"], "members": members, "topology": "unidirectional"}),
    )
    .await?;

    // Wait until every robot is driving.
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        let all = ids
            .iter()
            .all(|id| driving(&warehouse.robot(*id).expect("sim robot").wheel_command()));
        if all {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "robots not all driving after 15 s"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }

    let shutdown_at = Instant::now();
    s.server.shutdown().await;
    for r in recorders {
        tokio::time::timeout(Duration::from_secs(5), r)
            .await
            .expect("the simulated robots stop with the server")?;
    }
    let ws_closed_at = tokio::time::timeout(Duration::from_secs(10), ws_closed)
        .await
        .expect("the telemetry socket closes on shutdown")?;

    for (id, history) in ids.iter().zip(&histories) {
        let history = history.lock().unwrap();
        let (before, after): (Vec<_>, Vec<_>) =
            history.iter().partition(|(at, _)| *at < shutdown_at);
        assert!(
            before.iter().any(|(_, c)| driving(c)),
            "robot {id} never drove"
        );
        // The first stopped wheels after shutdown began come from a received command.
        let (stopped_at, stop) = after
            .iter()
            .find(|(_, c)| c.left == 0.0 && c.right == 0.0)
            .unwrap_or_else(|| panic!("robot {id} never stopped: {after:?}"));
        assert_eq!(
            stop.watchdog,
            WatchdogState::Running,
            "robot {id} was stopped by its watchdog, not a zero command"
        );
        let delay = *stopped_at - shutdown_at;
        assert!(
            delay < Duration::from_millis(400),
            "robot {id} stopped {delay:?} after shutdown began"
        );
        // Robots first: stopped before the clients are disconnected.
        assert!(
            *stopped_at < ws_closed_at,
            "robot {id} stopped after the telemetry socket closed"
        );
        // Nothing drives it again, and its last received command is zero.
        let later: Vec<_> = after.iter().filter(|(at, _)| at >= stopped_at).collect();
        assert!(
            later.iter().all(|(_, c)| c.left == 0.0 && c.right == 0.0),
            "robot {id} driven after the stop: {later:?}"
        );
        let last_command = history
            .iter()
            .rev()
            .find(|(_, c)| c.watchdog == WatchdogState::Running)
            .map(|(_, c)| (c.left, c.right));
        assert_eq!(last_command, Some((0.0, 0.0)), "robot {id}");
    }
    Ok(())
}
