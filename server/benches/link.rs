//! Benchmarks of the robot link: protocol encode/decode, and the control tick → last serial
//! byte written latency through the real link task to a simulated robot on a pseudo-terminal.
//!
//! Run: `cargo bench -p convoy --bench link`. The latency bench also prints p50/p99 over every
//! command it timed (target: tick-to-write p99 ≤ 1 ms).

use std::hint::black_box;
use std::time::{Duration, Instant};

use convoy::link::protocol::{self, Decoder, Frame, Message, WireWheelSpeeds};
use convoy::link::{LinkConfig, LinkState, spawn_link};
use convoy::sim::robot::SimRobot;
use convoy::stats::quantile;
use criterion::{Criterion, criterion_group, criterion_main};
use tokio_util::sync::CancellationToken;

fn protocol_benches(c: &mut Criterion) {
    let frame = Frame {
        seq: 0x1234,
        message: Message::Command(WireWheelSpeeds::from_rad_s(1.5, -0.25)),
    };
    let mut out = Vec::with_capacity(protocol::MAX_FRAME_LEN);
    c.bench_function("link_encode_command", |b| {
        b.iter(|| {
            out.clear();
            protocol::encode_into(black_box(&frame), &mut out);
            black_box(out.len())
        })
    });
    let wire = protocol::encode(&frame);
    let mut decoder = Decoder::new();
    c.bench_function("link_decode_command", |b| {
        b.iter(|| {
            let mut n = 0;
            decoder.push(black_box(&wire), |r| n += usize::from(r.is_ok()));
            black_box(n)
        })
    });
}

fn tick_to_write(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    let _guard = rt.enter();
    let robot = SimRobot::spawn(1).expect("simulated robot");
    let cancel = CancellationToken::new();
    let link = spawn_link(
        LinkConfig::with_default_baud(1, robot.port_path()),
        cancel.clone(),
    );
    rt.block_on(async {
        while link.state().state != LinkState::Online {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    });
    let mut writes = link.subscribe_writes();
    let mut all = Vec::new();
    c.bench_function("link_tick_to_last_byte_written", |b| {
        b.iter_custom(|iters| {
            rt.block_on(async {
                let mut total = Duration::ZERO;
                for i in 0..iters {
                    let tick = Instant::now();
                    link.send(1.0, (i % 1000) as f64 / 1000.0, tick);
                    let record = writes.recv().await.expect("write record");
                    total += record.latency();
                    all.push(record.latency());
                }
                total
            })
        })
    });
    let ms: Vec<f64> = all.iter().map(|d| d.as_secs_f64() * 1000.0).collect();
    if let (Some(p50), Some(p99), Some(max)) = (
        quantile(ms.iter().copied(), 0.5),
        quantile(ms.iter().copied(), 0.99),
        quantile(ms.iter().copied(), 1.0),
    ) {
        println!(
            "link_tick_to_last_byte_written: n={} p50={p50:.3} ms p99={p99:.3} ms max={max:.3} ms",
            ms.len()
        );
    }
    cancel.cancel();
    rt.block_on(link.stopped());
}

criterion_group!(benches, protocol_benches, tick_to_write);
criterion_main!(benches);
