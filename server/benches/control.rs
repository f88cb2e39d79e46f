//! One control tick for 1,000 robots in 250 formations of 4 (bidirectional chains, the
//! costliest graph of the thesis), allocation-free via `Formation::step_into`.
//! Target: ≤ 200 µs per tick.

use convoy::control::{
    Coupling, Formation, FormationSpec, Gains, MemberCommand, MemberSpec, Tolerances, WheelParams,
};
use convoy::pose::{Point, Pose};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

const FORMATIONS: usize = 250;
const MEMBERS: usize = 4;

fn setup() -> (Vec<Formation>, Vec<Pose>) {
    let mut formations = Vec::with_capacity(FORMATIONS);
    let mut poses = Vec::with_capacity(FORMATIONS * MEMBERS);
    for f in 0..FORMATIONS {
        let y0 = f as f64 * 0.5;
        let route: Vec<Point> = (0..40).map(|k| Point::new(0.353 * k as f64, y0)).collect();
        let members = (0..MEMBERS)
            .map(|m| MemberSpec {
                gains: Gains::new(0.3, 0.0001, if m == 0 { 1.0 } else { 0.5 }).unwrap(),
                offset_m: -0.2 * m as f64,
                wheel: WheelParams::default(),
            })
            .collect();
        let spec = FormationSpec {
            members,
            links: FormationSpec::bidirectional_chain_links(MEMBERS),
            coupling: Coupling {
                c_x: 0.24,
                c_y: 0.00001,
            },
            tolerances: Tolerances::default(),
        };
        formations.push(Formation::new(spec, route).unwrap());
        for m in 0..MEMBERS {
            poses.push(Pose::new(-0.23 * m as f64, y0 + 0.01 * m as f64, 0.05));
        }
    }
    (formations, poses)
}

fn tick(c: &mut Criterion) {
    let (mut formations, poses) = setup();
    let mut out = vec![MemberCommand::default(); FORMATIONS * MEMBERS];
    c.bench_function("control_tick_1000_robots_250x4", |b| {
        b.iter(|| {
            for (k, f) in formations.iter_mut().enumerate() {
                let r = k * MEMBERS..(k + 1) * MEMBERS;
                f.step_into(black_box(&poses[r.clone()]), &mut out[r])
                    .unwrap();
            }
            black_box(&out);
        })
    });
}

criterion_group! {
    name = benches;
    // Criterion's own plots need a font plotters cannot find here (ab_glyph registers none).
    config = Criterion::default().without_plots();
    targets = tick
}
criterion_main!(benches);
