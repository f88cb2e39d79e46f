//! Store commit costs: what one persisted command costs with `synchronous=FULL` (the default)
//! and `NORMAL`, a progress update, a one-second recording chunk, and recovery of 1000 tasks.
//!
//! Run: `cargo bench -p convoy --bench store`. The database lives in a temporary directory
//! (`/tmp` — on this machine the same ext4 disk as the working tree).

use convoy::store::{Durability, RunRecord, Store, StoreOptions};
use convoy::task::{PauseCause, Place, RobotChoice, TaskEvent, TaskSpec, Topology};
use criterion::{Criterion, criterion_group, criterion_main};
use std::fmt::Write;

fn spec() -> TaskSpec {
    TaskSpec {
        from: Place::Station("dock-a".into()),
        to: Place::Cell([40, 12]),
        robots: RobotChoice::Count(3),
        topology: Topology::Bidirectional,
        offset_m: 0.25,
        return_trip: true,
        priority: 0,
    }
}

fn open(dir: &tempfile::TempDir, name: &str, durability: Durability) -> Store {
    Store::open_with(&StoreOptions {
        path: dir.path().join(name),
        durability,
    })
    .expect("bench store opens")
}

fn commits(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    for (label, durability) in [("full", Durability::Full), ("normal", Durability::Normal)] {
        let mut s = open(&dir, &format!("insert-{label}.db"), durability);
        let mut t = 0u64;
        c.bench_function(&format!("store_insert_task_commit_{label}"), |b| {
            b.iter(|| {
                t += 1;
                s.insert_task(&spec(), t).expect("insert")
            })
        });
    }

    // A running task paused and resumed: one state-change commit per iteration.
    let mut s = open(&dir, "update.db", Durability::Full);
    let task = s.insert_task(&spec(), 1).expect("insert");
    s.update_task(task.id, &TaskEvent::Plan, 2).expect("plan");
    s.update_task(task.id, &TaskEvent::Start, 3).expect("start");
    let mut running = true;
    c.bench_function("store_update_task_commit_full", |b| {
        b.iter(|| {
            let event = if running {
                TaskEvent::Pause {
                    cause: PauseCause::Operator,
                }
            } else {
                TaskEvent::Resume
            };
            running = !running;
            s.update_task(task.id, &event, 4).expect("update")
        })
    });

    // One second of recording at 50 Hz for 4 robots: 200 CSV rows per commit.
    let mut chunk = String::new();
    for k in 0..50 {
        for robot in 1..=4 {
            let t = k as f64 * 0.02;
            writeln!(
                chunk,
                "{t:.3},{robot},1.234567,2.345678,-1.570796,0.081234,0.012345,0.001234,\
                 -0.000456,0.012345,5.123456,5.234567"
            )
            .expect("format");
        }
    }
    s.put_run(&RunRecord {
        id: 1,
        formation_id: Some(1),
        task_id: Some(task.id),
        started_ms: 0,
        finished_ms: None,
        summary: serde_json::json!({}),
    })
    .expect("run");
    c.bench_function("store_append_recording_1s_4robots_full", |b| {
        b.iter(|| s.append_recording(1, &chunk).expect("append"))
    });
}

fn recovery(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut s = open(&dir, "recover.db", Durability::Full);
    s.write(|w| {
        for n in 0..1000u64 {
            let t = w.insert_task(&spec(), n)?;
            if n % 2 == 0 {
                w.update_task(t.id, &TaskEvent::Plan, n)?;
                w.update_task(t.id, &TaskEvent::Start, n)?;
            }
        }
        Ok(())
    })
    .expect("fill");
    drop(s);
    c.bench_function("store_open_and_recover_1000_tasks", |b| {
        b.iter(|| {
            let mut s = open(&dir, "recover.db", Durability::Full);
            let r = s.recover(2).expect("recover");
            assert_eq!(r.tasks.len(), 1000);
            r
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(50).without_plots();
    targets = commits, recovery
}
criterion_main!(benches);
