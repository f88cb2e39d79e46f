//! Store tests on real SQLite files in temporary directories.

use super::*;
use crate::map::Cell;
use crate::pose::{Point, Pose};
use crate::task::{
    PauseCause, Place, RobotChoice, TaskEvent, TaskSpec, TaskState, Topology, WaitReason,
};
use rusqlite::Connection;
use serde_json::json;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

fn spec(n: u32) -> TaskSpec {
    TaskSpec {
        from: Place::Cell([n % 7, 1]),
        to: Place::Station(format!("dock-{n}")),
        robots: if n.is_multiple_of(2) {
            RobotChoice::Count(2)
        } else {
            RobotChoice::Ids(vec![1, n])
        },
        topology: Topology::Bidirectional,
        offset_m: 0.2,
        return_trip: n.is_multiple_of(3),
        priority: n as i32 - 2,
    }
}

fn route(id: u64, task_id: Option<u64>) -> RouteRecord {
    RouteRecord {
        id,
        cells: vec![Cell::new(1, 1), Cell::new(2, 1), Cell::new(2, 2)],
        waypoints_m: vec![Point::new(0.5, 0.7), Point::new(0.9, 0.3)],
        cost: 2.0,
        reserved: true,
        task_id,
        created_ms: 1_700_000_000_123,
    }
}

fn formation(id: u64, state: &str) -> FormationRecord {
    FormationRecord {
        id,
        route_id: Some(4),
        task_id: Some(1),
        state: state.into(),
        spec: json!({"members": [{"robot_id": 2, "offset_m": 0.0}, {"robot_id": 1, "offset_m": -0.25}],
                     "topology": "bidirectional"}),
        updated_ms: 55,
    }
}

fn bytes(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap()
}

#[test]
fn open_creates_the_directory_and_sets_wal_and_latest_schema() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nested/data/convoy.db");
    let store = Store::open(&path).unwrap();
    assert!(path.exists());
    assert_eq!(store.path(), path);
    assert_eq!(store.schema_version().unwrap(), latest_version());
    assert_eq!(latest_version(), 6);
    drop(store);
    let conn = Connection::open(&path).unwrap();
    let mode: String = conn
        .pragma_query_value(None, "journal_mode", |r| r.get(0))
        .unwrap();
    assert_eq!(mode, "wal");
    let app: i32 = conn
        .pragma_query_value(None, "application_id", |r| r.get(0))
        .unwrap();
    assert_eq!(app, APPLICATION_ID);
    assert_eq!(DEFAULT_PATH, "./data/convoy.db");
}

#[test]
fn store_can_move_to_another_thread() {
    fn send<T: Send>() {}
    send::<Store>();
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("thread.db")).unwrap();
    let t = std::thread::spawn(move || s.insert_task(&spec(1), now_ms()).unwrap())
        .join()
        .unwrap();
    // 2026-01-01 < now < 2100-01-01.
    assert!(t.times.submitted_ms > 1_767_225_600_000 && t.times.submitted_ms < 4_102_444_800_000);
}

#[test]
fn durability_sets_synchronous() {
    let dir = tempfile::tempdir().unwrap();
    for (durability, want) in [(Durability::Full, 2), (Durability::Normal, 1)] {
        let store = Store::open_with(&StoreOptions {
            path: dir.path().join("s.db"),
            durability,
        })
        .unwrap();
        let got: i64 = store
            .conn_for_tests()
            .pragma_query_value(None, "synchronous", |r| r.get(0))
            .unwrap();
        assert_eq!(got, want, "{durability:?}");
    }
}

#[test]
fn reopening_keeps_everything_and_is_idempotent() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.db");
    let mut s = Store::open(&path).unwrap();
    let t = s.insert_task(&spec(3), 10).unwrap();
    drop(s);
    let s = Store::open(&path).unwrap();
    assert_eq!(s.schema_version().unwrap(), latest_version());
    assert_eq!(s.tasks().unwrap(), vec![t]);
}

#[test]
fn a_task_keeps_its_idempotency_key_through_updates_and_reopening_and_a_key_is_unique() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("k.db");
    let mut s = Store::open(&path).unwrap();
    let mut t = s.insert_keyed_task(&spec(2), Some("order-17"), 10).unwrap();
    assert_eq!(t.idempotency_key.as_deref(), Some("order-17"));
    t.robots = vec![1, 2];
    s.put_task(&t).unwrap();
    // A second task under the same key is refused, and nothing is written.
    assert!(s.insert_keyed_task(&spec(1), Some("order-17"), 11).is_err());
    let other = s.insert_keyed_task(&spec(1), None, 12).unwrap();
    s.insert_keyed_task(&spec(1), None, 13).unwrap();
    drop(s);
    let mut s = Store::open(&path).unwrap();
    let tasks = s.tasks().unwrap();
    assert_eq!(tasks.len(), 3);
    assert_eq!(tasks[0], t);
    // Pruned tasks are gone, their ids are not reused, and their keys are free again.
    assert_eq!(s.delete_tasks(&[t.id, other.id, 999]).unwrap(), 2);
    assert_eq!(s.tasks().unwrap().len(), 1);
    let again = s.insert_keyed_task(&spec(2), Some("order-17"), 14).unwrap();
    assert!(again.id > other.id + 1, "{} reused", again.id);
}

#[test]
fn map_round_trip_replaces_the_map_in_use() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("m.db")).unwrap();
    assert_eq!(s.map().unwrap(), None);
    let mut m = MapRecord {
        name: "env1".into(),
        movingai: "type octile\nheight 1\nwidth 2\nmap\n.@\n".into(),
        sidecar: "cell_size_m = 0.353\n[stations]\ndock-a = [0, 0]\n".into(),
        updated_ms: 7,
    };
    s.put_map(&m).unwrap();
    assert_eq!(s.map().unwrap(), Some(m.clone()));
    m.name = "env2".into();
    m.updated_ms = 8;
    s.put_map(&m).unwrap();
    assert_eq!(s.map().unwrap(), Some(m));
}

#[test]
fn route_and_formation_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("r.db")).unwrap();
    let r4 = route(4, Some(1));
    let mut r5 = route(5, None);
    r5.reserved = false;
    s.put_route(&r4).unwrap();
    s.put_route(&r5).unwrap();
    assert_eq!(s.route(4).unwrap(), Some(r4.clone()));
    assert_eq!(s.routes().unwrap(), vec![r4.clone(), r5.clone()]);
    assert!(s.delete_route(5).unwrap());
    assert!(!s.delete_route(5).unwrap());
    assert_eq!(s.routes().unwrap(), vec![r4]);

    let f = formation(2, "created");
    s.put_formation(&f).unwrap();
    assert_eq!(s.formation(2).unwrap(), Some(f.clone()));
    let mut g = f.clone();
    g.state = "running".into();
    s.put_formation(&g).unwrap();
    assert_eq!(s.formations().unwrap(), vec![g]);
    assert!(s.delete_formation(2).unwrap());
    assert_eq!(s.formation(2).unwrap(), None);
}

#[test]
fn task_round_trips_with_every_field() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("t.db")).unwrap();
    let a = s.insert_task(&spec(1), 100).unwrap();
    let b = s.insert_task(&spec(2), 101).unwrap();
    assert_eq!((a.id, b.id), (1, 2));
    assert_eq!(a.state, TaskState::Queued);
    assert_eq!(s.task(1).unwrap(), Some(a.clone()));

    let b = s
        .write(|w| {
            w.modify_task(2, 150, |t| {
                t.wait_reason = Some(WaitReason::RobotsBusy { robots: vec![2, 3] });
            })?;
            w.update_task(2, &TaskEvent::Plan, 160)?;
            w.modify_task(2, 170, |t| {
                t.robots = vec![3, 1];
                t.route_ids = vec![4, 9];
                t.progress.set_waypoints(1, 5).unwrap();
            })?;
            w.update_task(2, &TaskEvent::Start, 180)?;
            w.update_task(
                2,
                &TaskEvent::Pause {
                    cause: PauseCause::Estop,
                },
                190,
            )
        })
        .unwrap();
    assert_eq!(b.state, TaskState::Paused);
    assert_eq!(b.times.started_ms, Some(180));
    assert_eq!(b.wait_reason, None, "planning clears the wait reason");
    assert_eq!(s.task(2).unwrap(), Some(b.clone()));

    let failed = s
        .update_task(
            1,
            &TaskEvent::Fail {
                reason: "no route".into(),
            },
            200,
        )
        .unwrap();
    assert_eq!(s.tasks().unwrap(), vec![failed.clone(), b.clone()]);
    assert_eq!(s.tasks_in(TaskState::Paused).unwrap(), vec![b]);
    assert_eq!(s.tasks_in(TaskState::Failed).unwrap(), vec![failed]);
    let w = s.task(2).unwrap().unwrap();
    assert_eq!(w.robots, vec![3, 1]);
    assert_eq!(w.progress.waypoints(), (1, 5));
}

#[test]
fn wait_reason_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("w.db")).unwrap();
    s.insert_task(&spec(4), 1).unwrap();
    let reason = WaitReason::CellsReserved {
        route: 4,
        cells: vec![[1, 2]],
    };
    let r = reason.clone();
    s.write(|w| w.modify_task(1, 2, move |t| t.wait_reason = Some(r)))
        .unwrap();
    assert_eq!(s.task(1).unwrap().unwrap().wait_reason, Some(reason));
}

#[test]
fn illegal_event_is_a_typed_error_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("i.db")).unwrap();
    let t = s.insert_task(&spec(1), 1).unwrap();
    let err = s.update_task(1, &TaskEvent::Resume, 2).unwrap_err();
    assert!(matches!(err, StoreError::Transition(_)), "{err:?}");
    assert_eq!(err.to_string(), "cannot resume a task that is queued");
    assert_eq!(s.task(1).unwrap(), Some(t));
    let err = s.update_task(99, &TaskEvent::Cancel, 2).unwrap_err();
    assert!(matches!(
        err,
        StoreError::NotFound {
            entity: "task",
            id: 99
        }
    ));
}

#[test]
fn a_failed_write_rolls_back_every_change() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("rb.db")).unwrap();
    s.insert_task(&spec(1), 1).unwrap();
    let err = s
        .write(|w| {
            w.put_route(&route(4, Some(1)))?;
            w.update_task(1, &TaskEvent::Plan, 2)?;
            // Illegal: planning → completed.
            w.update_task(1, &TaskEvent::Complete, 3)
        })
        .unwrap_err();
    assert!(matches!(err, StoreError::Transition(_)));
    assert_eq!(s.routes().unwrap(), vec![]);
    assert_eq!(s.task(1).unwrap().unwrap().state, TaskState::Queued);
}

#[test]
fn out_of_range_ids_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("o.db")).unwrap();
    let err = s.put_route(&route(u64::MAX, None)).unwrap_err();
    assert!(matches!(
        err,
        StoreError::OutOfRange {
            what: "route id",
            ..
        }
    ));
}

#[test]
fn a_run_keeps_the_map_it_was_driven_on() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("run-map.db")).unwrap();
    let run = RunRecord {
        id: 4,
        formation_id: Some(1),
        task_id: None,
        started_ms: 10,
        finished_ms: None,
        summary: json!({}),
    };
    let map = MapRecord {
        name: "old".into(),
        movingai: "type octile\nheight 1\nwidth 2\nmap\n.@\n".into(),
        sidecar: "cell_size_m = 0.5\n".into(),
        updated_ms: 10,
    };
    s.write(|w| {
        w.put_run(&run)?;
        w.put_run_map(run.id, &map)
    })
    .unwrap();
    s.put_map(&MapRecord {
        name: "new".into(),
        ..map.clone()
    })
    .unwrap();
    // Updating the run (an upsert) keeps its map.
    s.put_run(&run).unwrap();
    assert_eq!(s.run_map(4).unwrap(), Some(map));
    assert_eq!(s.run_map(5).unwrap(), None);
}

#[test]
fn refused_writes_change_nothing_and_reads_still_work() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("refuse.db")).unwrap();
    s.put_route(&route(1, None)).unwrap();
    s.set_refuse_writes(true);
    assert!(matches!(
        s.put_route(&route(2, None)).unwrap_err(),
        StoreError::Refused
    ));
    assert!(matches!(
        s.delete_route(1).unwrap_err(),
        StoreError::Refused
    ));
    assert_eq!(s.routes().unwrap(), vec![route(1, None)]);
    s.set_refuse_writes(false);
    s.put_route(&route(2, None)).unwrap();
    assert_eq!(s.routes().unwrap().len(), 2);
}

#[test]
fn run_and_recording_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("run.db")).unwrap();
    let mut run = RunRecord {
        id: 3,
        formation_id: Some(2),
        task_id: None,
        started_ms: 1000,
        finished_ms: None,
        summary: json!({}),
    };
    s.put_run(&run).unwrap();
    assert_eq!(s.recording(3).unwrap(), Some(String::new()));
    let header = "t,robot,x,y,theta,v,omega,e_x,e_y,e_theta,omega_l,omega_r\n";
    assert_eq!(
        s.append_recording(3, &format!("{header}0.0,1,0,0,0,0,0,0,0,0,0,0\n"))
            .unwrap(),
        0
    );
    assert_eq!(
        s.append_recording(3, "0.1,1,0.01,0,0,0.1,0,0,0,0,0.5,0.5\n")
            .unwrap(),
        1
    );
    assert_eq!(
        s.recording(3).unwrap().unwrap(),
        format!("{header}0.0,1,0,0,0,0,0,0,0,0,0,0\n0.1,1,0.01,0,0,0.1,0,0,0,0,0.5,0.5\n")
    );
    run.finished_ms = Some(46_630);
    run.summary = json!({"completion_s": 45.63, "rms_e_x": [0.01, 0.02], "faults": []});
    s.put_run(&run).unwrap();
    assert_eq!(s.run(3).unwrap(), Some(run.clone()));
    assert_eq!(s.runs().unwrap(), vec![run]);
    assert_eq!(s.recording(8).unwrap(), None);
    assert!(matches!(
        s.append_recording(8, "x\n").unwrap_err(),
        StoreError::NotFound {
            entity: "run",
            id: 8
        }
    ));
}

#[test]
fn migrates_from_version_1_keeping_its_data() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v1.db");
    {
        let mut conn = Connection::open(&path).unwrap();
        assert_eq!(migrate_to(&mut conn, 1).unwrap(), 1);
        // A task and a route as version 1 wrote them (no wait_reason column yet).
        let t = crate::task::Task::new(1, spec(5), 42);
        conn.execute(
            "INSERT INTO tasks (id, spec, state, progress, robots, route_ids, submitted_ms, \
             updated_ms) VALUES (1, ?1, 'queued', ?2, '[]', '[]', 42, 42)",
            rusqlite::params![
                serde_json::to_string(&t.spec).unwrap(),
                serde_json::to_string(&t.progress).unwrap()
            ],
        )
        .unwrap();
        conn.execute(
            "INSERT INTO routes VALUES (4, '[{\"x\":1,\"y\":1}]', '[]', 0.0, 1, 1, 5)",
            [],
        )
        .unwrap();
        let has_runs: i64 = conn
            .query_row(
                "SELECT count(*) FROM sqlite_schema WHERE name = 'runs'",
                [],
                |r| r.get(0),
            )
            .unwrap();
        assert_eq!(has_runs, 0);
    }
    let mut s = Store::open(&path).unwrap();
    assert_eq!(s.schema_version().unwrap(), latest_version());
    let t = s.task(1).unwrap().unwrap();
    assert_eq!(t.spec, spec(5));
    assert_eq!(t.wait_reason, None);
    assert_eq!(s.route(4).unwrap().unwrap().cells, vec![Cell::new(1, 1)]);
    s.put_run(&RunRecord {
        id: 1,
        formation_id: None,
        task_id: Some(1),
        started_ms: 1,
        finished_ms: None,
        summary: json!(null),
    })
    .unwrap();
    assert_eq!(s.runs().unwrap().len(), 1);
}

#[test]
fn a_future_schema_is_refused_and_left_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("future.db");
    let mut s = Store::open(&path).unwrap();
    s.insert_task(&spec(1), 1).unwrap();
    drop(s);
    let future = latest_version() + 1;
    {
        let conn = Connection::open(&path).unwrap();
        conn.pragma_update(None, "user_version", future).unwrap();
    }
    let before = bytes(&path);
    let err = Store::open(&path).unwrap_err();
    match &err {
        StoreError::FutureSchema {
            found, supported, ..
        } => assert_eq!((*found, *supported), (future, latest_version())),
        other => panic!("expected FutureSchema, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains(&format!("schema version {future}"))
            && msg.contains("supports")
            && msg.contains("untouched"),
        "{msg}"
    );
    assert_eq!(bytes(&path), before);
}

#[test]
fn a_file_that_is_not_sqlite_is_refused_and_left_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notes.db");
    let text: Vec<u8> = (0..5000u32)
        .flat_map(|i| format!("line {i} of someone's notes\n").into_bytes())
        .collect();
    std::fs::write(&path, &text).unwrap();
    let err = Store::open(&path).unwrap_err();
    assert!(matches!(err, StoreError::NotADatabase { .. }), "{err:?}");
    assert!(err.to_string().contains("not an SQLite database"), "{err}");
    assert_eq!(bytes(&path), text);
}

#[test]
fn a_corrupt_database_is_refused_and_left_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("corrupt.db");
    let mut s = Store::open(&path).unwrap();
    s.write(|w| {
        for n in 0..300 {
            w.insert_task(&spec(n), n as u64)?;
        }
        Ok(())
    })
    .unwrap();
    drop(s);
    let mut data = bytes(&path);
    assert!(data.len() > 8 * 4096, "{} bytes", data.len());
    // Scribble over pages 3..6 (page 1 keeps a valid header, so SQLite opens the file).
    for b in &mut data[2 * 4096..6 * 4096] {
        *b = 0xA5;
    }
    std::fs::write(&path, &data).unwrap();
    let err = Store::open(&path).unwrap_err();
    assert!(matches!(err, StoreError::Corrupt { .. }), "{err:?}");
    assert!(err.to_string().contains("is corrupt"), "{err}");
    assert_eq!(bytes(&path), data);
}

#[test]
fn another_applications_database_is_refused_and_left_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("other.db");
    {
        let conn = Connection::open(&path).unwrap();
        conn.execute_batch("CREATE TABLE invoices (id INTEGER PRIMARY KEY, total REAL);")
            .unwrap();
    }
    let before = bytes(&path);
    let err = Store::open(&path).unwrap_err();
    assert!(matches!(err, StoreError::Foreign { .. }), "{err:?}");
    assert_eq!(bytes(&path), before);
}

#[test]
fn a_second_store_on_the_same_file_is_refused_while_the_first_is_open() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("locked.db");
    let mut first = Store::open(&path).unwrap();
    let err = Store::open(&path).unwrap_err();
    assert!(matches!(err, StoreError::InUse { .. }), "{err:?}");
    assert!(err.to_string().contains("in use"), "{err}");
    // The first store is unaffected; once it is closed the file opens again.
    let t = first.insert_task(&spec(1), 1).unwrap();
    drop(first);
    assert_eq!(Store::open(&path).unwrap().tasks().unwrap(), vec![t]);
}

#[test]
fn an_empty_file_is_initialised() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.db");
    std::fs::write(&path, b"").unwrap();
    let s = Store::open(&path).unwrap();
    assert_eq!(s.schema_version().unwrap(), latest_version());
}

#[test]
fn recover_pauses_running_work_and_requeues_planning() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rec.db");
    let mut s = Store::open(&path).unwrap();
    s.write(|w| {
        for n in 1..=4 {
            w.insert_task(&spec(n), n as u64)?;
        }
        // 1 queued; 2 planning; 3 running with a reserved route and formation; 4 completed.
        w.update_task(2, &TaskEvent::Plan, 10)?;
        w.update_task(3, &TaskEvent::Plan, 10)?;
        w.put_route(&route(4, Some(3)))?;
        w.modify_task(3, 11, |t| {
            t.robots = vec![2, 1];
            t.route_ids = vec![4];
        })?;
        w.update_task(3, &TaskEvent::Start, 12)?;
        w.put_formation(&formation(1, FORMATION_RUNNING))?;
        w.put_formation(&formation(2, "completed"))?;
        w.update_task(4, &TaskEvent::Plan, 10)?;
        w.update_task(4, &TaskEvent::Start, 11)?;
        w.update_task(4, &TaskEvent::Complete, 12)?;
        Ok(())
    })
    .unwrap();
    drop(s);

    let mut s = Store::open(&path).unwrap();
    let r = s.recover(500).unwrap();
    assert_eq!(r.paused_tasks, vec![3]);
    assert_eq!(r.requeued_tasks, vec![2]);
    assert_eq!(r.paused_formations, vec![1]);
    let states: Vec<TaskState> = r.tasks.iter().map(|t| t.state).collect();
    assert_eq!(
        states,
        vec![
            TaskState::Queued,
            TaskState::Queued,
            TaskState::Paused,
            TaskState::Completed
        ]
    );
    assert_eq!(r.tasks[2].pause_cause, Some(PauseCause::Restart));
    assert_eq!(r.tasks[2].robots, vec![2, 1]);
    assert_eq!(r.tasks[2].times.updated_ms, 500);
    assert_eq!(r.routes, vec![route(4, Some(3))]);
    assert_eq!(r.formations[0].state, FORMATION_PAUSED);
    assert_eq!(r.formations[1].state, "completed");
    // The recovery itself is persisted, and a second one finds nothing to change.
    drop(s);
    let mut s = Store::open(&path).unwrap();
    assert_eq!(s.task(3).unwrap().unwrap().state, TaskState::Paused);
    let again = s.recover(600).unwrap();
    assert!(again.paused_tasks.is_empty() && again.requeued_tasks.is_empty());
    assert_eq!(again.tasks, r.tasks);
    // The paused task resumes.
    assert_eq!(
        s.update_task(3, &TaskEvent::Resume, 700).unwrap().state,
        TaskState::Running
    );
}

const CRASH_CHILD_ENV: &str = "CONVOY_STORE_CRASH_CHILD_DB";

/// The writer side of the crash test: commits tasks in a loop and reports each commit on
/// stdout after it returns, until killed (bounded so an orphan ends by itself).
fn crash_child(path: &Path) {
    use std::io::Write;
    let mut s = Store::open(path).expect("child opens the store");
    let mut out = std::io::stdout().lock();
    for n in 0..20_000u32 {
        let (task, route) = s
            .write(|w| {
                let t = w.insert_task(&spec(n), u64::from(n))?;
                let mut route = None;
                match n % 3 {
                    0 => {}
                    1 => {
                        w.update_task(t.id, &TaskEvent::Plan, u64::from(n))?;
                        let r = crate::store::tests::route(t.id + 1000, Some(t.id));
                        w.put_route(&r)?;
                        w.modify_task(t.id, u64::from(n), |t| t.route_ids = vec![r.id])?;
                        w.update_task(t.id, &TaskEvent::Start, u64::from(n))?;
                        route = Some(r.id);
                    }
                    _ => {
                        w.update_task(t.id, &TaskEvent::Plan, u64::from(n))?;
                    }
                }
                Ok((w.task(t.id)?.expect("just written"), route))
            })
            .expect("child commit");
        writeln!(
            out,
            "committed {} {} {}",
            task.id,
            task.state,
            route.map_or(0, |r| r)
        )
        .expect("child stdout");
        out.flush().expect("child flush");
    }
}

#[test]
fn kill_9_mid_write_loses_no_committed_task() {
    if let Some(path) = std::env::var_os(CRASH_CHILD_ENV) {
        crash_child(Path::new(&path));
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crash.db");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "store::tests::kill_9_mid_write_loses_no_committed_task",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CRASH_CHILD_ENV, &path)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut reader = BufReader::new(child.stdout.take().unwrap());
    let mut committed: Vec<(u64, String, u64)> = Vec::new();
    let mut line = String::new();
    let mut killed = false;
    loop {
        line.clear();
        if reader.read_line(&mut line).unwrap() == 0 {
            break;
        }
        if let Some(rest) = line.trim().strip_prefix("committed ") {
            let f: Vec<&str> = rest.split(' ').collect();
            committed.push((
                f[0].parse().unwrap(),
                f[1].to_string(),
                f[2].parse().unwrap(),
            ));
            if committed.len() == 150 && !killed {
                child.kill().unwrap(); // SIGKILL on Unix: no clean shutdown.
                killed = true;
            }
        }
    }
    let status = child.wait().unwrap();
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(
        status.signal(),
        Some(9),
        "child must die by SIGKILL: {status:?}"
    );
    assert!(
        committed.len() >= 150,
        "{} commits reported",
        committed.len()
    );

    let mut s = Store::open(&path).unwrap();
    let tasks = s.tasks().unwrap();
    assert!(tasks.len() >= committed.len());
    for (id, state, route_id) in &committed {
        let t = s
            .task(*id)
            .unwrap()
            .unwrap_or_else(|| panic!("task {id} lost"));
        assert_eq!(t.state.as_str(), state, "task {id}");
        assert_eq!(t.spec, spec((*id - 1) as u32), "task {id}");
        if *route_id != 0 {
            let r = s.route(*route_id).unwrap().expect("reservation kept");
            assert!(r.reserved && r.task_id == Some(*id));
            assert_eq!(t.route_ids, vec![*route_id]);
        }
    }
    let running: Vec<u64> = committed
        .iter()
        .filter(|c| c.1 == "running")
        .map(|c| c.0)
        .collect();
    assert!(!running.is_empty());
    let r = s.recover(1).unwrap();
    for id in &running {
        let t = r.tasks.iter().find(|t| t.id == *id).unwrap();
        assert_eq!(t.state, TaskState::Paused, "task {id}");
        assert_eq!(t.pause_cause, Some(PauseCause::Restart));
    }
    assert!(
        r.tasks
            .iter()
            .all(|t| t.state != TaskState::Running && t.state != TaskState::Planning)
    );
}

#[test]
fn simulated_robot_poses_are_replaced_per_robot_and_survive_reopening() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("convoy.db");
    let mut s = Store::open(&path).unwrap();
    assert!(s.sim_poses().unwrap().is_empty());
    s.put_sim_poses(
        &[
            (2, Pose::new(1.0, 0.5, 0.25)),
            (1, Pose::new(0.1, 0.2, -1.0)),
        ],
        10,
    )
    .unwrap();
    s.put_sim_poses(&[(2, Pose::new(1.5, 0.75, 3.0))], 20)
        .unwrap();
    assert!(
        s.put_sim_poses(&[(3, Pose::new(f64::NAN, 0.0, 0.0))], 30)
            .is_err()
    );
    drop(s);
    let s = Store::open(&path).unwrap();
    assert_eq!(
        s.sim_poses().unwrap(),
        vec![
            (1, Pose::new(0.1, 0.2, -1.0)),
            (2, Pose::new(1.5, 0.75, 3.0))
        ]
    );
}

fn event(seq: u64, kind: &str, formation_id: Option<u64>, task_id: Option<u64>) -> EventRecord {
    EventRecord {
        id: 0,
        at_ms: 1_700_000_000_000 + seq,
        seq,
        t_s: seq as f64 * 0.5,
        kind: kind.into(),
        task_id,
        formation_id,
        robot_id: (kind == "fault").then_some(3),
        event: json!({"kind": kind, "n": seq}),
    }
}

#[test]
fn the_event_log_filters_pages_and_survives_reopening() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("convoy.db");
    let mut s = Store::open(&path).unwrap();
    // Formation 7 serves task 1 (see `formation`).
    s.put_formation(&formation(7, "running")).unwrap();
    let batch = [
        event(1, "started", Some(7), None),
        event(2, "waypoint_reached", Some(7), None),
        event(3, "fault", None, None),
        event(4, "task_changed", None, Some(2)),
        event(5, "waypoint_reached", Some(9), None),
    ];
    assert_eq!(s.append_events(&batch, 100).unwrap(), 5);
    drop(s);
    let s = Store::open(&path).unwrap();
    let all = s
        .events(&EventQuery {
            limit: 10,
            ..EventQuery::default()
        })
        .unwrap();
    assert_eq!(
        all.iter().map(|e| e.id).collect::<Vec<_>>(),
        [1, 2, 3, 4, 5]
    );
    assert_eq!(all[2].robot_id, Some(3));
    assert_eq!(all[2].event, json!({"kind": "fault", "n": 3}));
    // The formation's task is filled in; an explicit task is kept; no task stays none.
    let tasks: Vec<Option<u64>> = all.iter().map(|e| e.task_id).collect();
    assert_eq!(tasks, [Some(1), Some(1), None, Some(2), None]);
    let ids = |q: EventQuery| -> Vec<u64> { s.events(&q).unwrap().iter().map(|e| e.id).collect() };
    // Newest first page without a cursor (oldest first within it), forward after one.
    let q = |since, limit| EventQuery {
        since,
        limit,
        ..EventQuery::default()
    };
    assert_eq!(ids(q(None, 2)), [4, 5]);
    assert_eq!(ids(q(Some(1), 2)), [2, 3]);
    assert_eq!(ids(q(Some(5), 2)), Vec::<u64>::new());
    let by_kind = EventQuery {
        kinds: vec!["waypoint_reached".into(), "fault".into()],
        limit: 10,
        ..EventQuery::default()
    };
    assert_eq!(ids(by_kind), [2, 3, 5]);
    let by_task = EventQuery {
        task_id: Some(1),
        limit: 10,
        ..EventQuery::default()
    };
    assert_eq!(ids(by_task), [1, 2]);
}

#[test]
fn the_event_log_keeps_the_newest_entries_and_never_reuses_an_id() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Store::open(dir.path().join("convoy.db")).unwrap();
    for seq in 1..=25 {
        s.append_events(&[event(seq, "started", None, None)], 10)
            .unwrap();
    }
    let kept = s
        .events(&EventQuery {
            limit: 100,
            ..EventQuery::default()
        })
        .unwrap();
    assert_eq!(
        kept.iter().map(|e| e.id).collect::<Vec<_>>(),
        (16..=25).collect::<Vec<_>>()
    );
    // Even with every entry gone, the next id continues.
    s.append_events(&[], 0).unwrap();
    assert!(
        s.events(&EventQuery {
            limit: 100,
            ..EventQuery::default()
        })
        .unwrap()
        .is_empty()
    );
    assert_eq!(
        s.append_events(&[event(26, "paused", None, None)], 10)
            .unwrap(),
        26
    );
}
