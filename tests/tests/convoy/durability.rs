//! Memory and database agree: a cancel the store refuses changes nothing, formations that
//! ended are listed after a restart, a read-only database directory is named at start-up.

use convoy_tests::TestServer;
use serde_json::{Value, json};
use std::path::Path;
use std::time::{Duration, Instant};

use super::consistency::{config_on, start_on};

async fn wait_task(s: &TestServer, id: u64, state: &str) -> anyhow::Result<Value> {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let (_, t) = s.get(&format!("/tasks/{id}")).await?;
        if t["state"] == state && t["formation_id"].is_u64() {
            return Ok(t);
        }
        anyhow::ensure!(Instant::now() < deadline, "task {id} never {state}: {t}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_cancel_leaves_memory_equal_to_the_database() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let db = dir.path().join("convoy.db");
    let s = start_on(&db).await?;
    s.wait_ready(Duration::from_secs(15)).await?;
    let (st, t) = s
        .post(
            "/tasks",
            &json!({"from": [6, 0], "to": [10, 4], "robots": [1]}),
        )
        .await?;
    assert_eq!(st, 201, "{t}");
    let id = t["id"].as_u64().unwrap_or_default();
    let t = wait_task(&s, id, "running").await?;
    let fid = t["formation_id"].as_u64().unwrap_or_default();
    let routes = t["route_ids"].clone();

    // The disk refuses the cancel: nothing changes, in memory either.
    s.server.persist().refuse_writes(true).await?;
    let (st, b) = s.post_empty(&format!("/tasks/{id}/cancel")).await?;
    assert_eq!(
        (st, b["error"].as_str()),
        (503, Some("store_unavailable")),
        "{b}"
    );
    let (_, t) = s.get(&format!("/tasks/{id}")).await?;
    assert_eq!(t["state"], "running", "task after a refused cancel: {t}");
    let (_, f) = s.get(&format!("/formations/{fid}")).await?;
    assert_ne!(
        f["state"], "aborted",
        "formation after a refused cancel: {f}"
    );
    for r in routes.as_array().cloned().unwrap_or_default() {
        let (st, _) = s.get(&format!("/routes/{r}")).await?;
        assert_eq!(st, 200, "route {r} still reserved");
    }
    s.server.persist().refuse_writes(false).await?;
    s.server.shutdown().await;

    // The database holds the same: after a restart the task is paused by the restart (it was
    // running), not aborted or failed.
    let s = start_on(&db).await?;
    let (_, t) = s.get(&format!("/tasks/{id}")).await?;
    assert_eq!(t["state"], "paused", "{t}");
    let (_, f) = s.get(&format!("/formations/{fid}")).await?;
    assert_eq!(f["state"], "paused", "{f}");
    // And a cancel the store takes works.
    let (st, t) = s.post_empty(&format!("/tasks/{id}/cancel")).await?;
    assert_eq!((st, t["state"].as_str()), (200, Some("aborted")), "{t}");
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ended_formations_are_listed_after_a_restart() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let db = dir.path().join("convoy.db");
    let s = start_on(&db).await?;
    let mut ended = Vec::new();
    for (start, goal, robot) in [([6, 0], [6, 2], 1), ([8, 3], [10, 5], 2)] {
        let (st, r) = s
            .post("/routes", &json!({"start": start, "goal": goal}))
            .await?;
        assert_eq!(st, 201, "{r}");
        let f = s
            .create_formation(&json!({"route_id": r["id"], "members": [{"robot_id": robot}]}))
            .await?;
        let fid = f["id"].as_u64().unwrap_or_default();
        let (st, b) = s.post_empty(&format!("/formations/{fid}/abort")).await?;
        assert_eq!(st, 200, "{b}");
        ended.push((fid, b["members"].clone()));
    }
    let (_, before) = s.get("/formations").await?;
    s.server.shutdown().await;

    let s = start_on(&db).await?;
    let (st, after) = s.get("/formations").await?;
    assert_eq!(st, 200);
    let ids = |v: &Value| -> Vec<(u64, String)> {
        v.as_array()
            .cloned()
            .unwrap_or_default()
            .iter()
            .map(|f| {
                (
                    f["id"].as_u64().unwrap_or_default(),
                    f["state"].as_str().unwrap_or_default().to_string(),
                )
            })
            .collect()
    };
    assert_eq!(
        ids(&after),
        ids(&before),
        "formations before and after the restart"
    );
    for (fid, members) in &ended {
        let (st, f) = s.get(&format!("/formations/{fid}")).await?;
        assert_eq!((st, f["state"].as_str()), (200, Some("aborted")), "{f}");
        let robot = |m: &Value| m[0]["robot_id"].clone();
        assert_eq!(robot(&f["members"]), robot(members), "{f}");
    }
    // A new formation after the restart gets a fresh id.
    let (_, r) = s
        .post("/routes", &json!({"start": [6, 0], "goal": [6, 2]}))
        .await?;
    let f = s
        .create_formation(&json!({"route_id": r["id"], "members": [{"robot_id": 1}]}))
        .await?;
    assert!(
        ended.iter().all(|(id, _)| f["id"].as_u64() != Some(*id)),
        "{f}"
    );
    s.server.shutdown().await;
    Ok(())
}

/// A directory that cannot be written: a read-only tmpfs mounted on `dir` when running as
/// root (who may write anywhere else), the directory's write bits removed otherwise. `None`
/// when neither is possible here.
fn read_only(dir: &Path) -> Option<impl Drop> {
    struct Unmount(std::path::PathBuf, bool);
    impl Drop for Unmount {
        fn drop(&mut self) {
            if self.1 {
                let _ = std::process::Command::new("umount").arg(&self.0).status();
            } else {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&self.0, std::fs::Permissions::from_mode(0o755));
            }
        }
    }
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc_geteuid() } == 0;
    if root {
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", "ro,size=64k", "tmpfs"])
            .arg(dir)
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Unmount(dir.to_path_buf(), true))
    } else {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o555)).ok()?;
        Some(Unmount(dir.to_path_buf(), false))
    }
}

unsafe extern "C" {
    #[link_name = "geteuid"]
    fn libc_geteuid() -> u32;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_only_database_directory_is_named() -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let ro = dir.path().join("ro");
    std::fs::create_dir(&ro)?;
    let Some(_guard) = read_only(&ro) else {
        eprintln!("skipped: cannot make a read-only directory here");
        return Ok(());
    };
    let err = match TestServer::start(config_on(&ro.join("convoy.db"))).await {
        Ok(s) => {
            s.server.shutdown().await;
            anyhow::bail!("started on a read-only directory");
        }
        Err(e) => e.to_string(),
    };
    assert_eq!(
        err,
        format!("database directory is read-only: {}", ro.display())
    );
    Ok(())
}
