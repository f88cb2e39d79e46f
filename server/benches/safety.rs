//! Criterion benchmarks of one safety tick (filter, guard) for 50 and 1,000 robots.
//!
//! Robots stand on a 0.24 m lattice with ±3 cm jitter and random headings, every one driving
//! at 0.2 m/s towards the crowd's centre: many pairs within the 0.6 m sensing radius and
//! many active constraints, a worse case than a warehouse floor (the
//! lattice is only 4.5 cm wider than the safety distance).

use convoy::pose::Pose;
use convoy::safety::{Guard, SafetyConfig, SafetyFilter};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// Poses (robot id, pose) and commanded (v, ω), one per robot.
type Crowd = (Vec<(u32, Pose)>, Vec<(f64, f64)>);

fn crowd(n: usize) -> Crowd {
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let side = (n as f64).sqrt().ceil() as usize;
    let centre = side as f64 * 0.24 / 2.0;
    let poses: Vec<(u32, Pose)> = (0..n)
        .map(|k| {
            let x = (k % side) as f64 * 0.24 + rng.random_range(-0.03..0.03);
            let y = (k / side) as f64 * 0.24 + rng.random_range(-0.03..0.03);
            (k as u32, Pose::new(x, y, rng.random_range(-3.1..3.1)))
        })
        .collect();
    let commands = poses
        .iter()
        .map(|(_, p)| {
            let bearing = (centre - p.y).atan2(centre - p.x);
            let e = convoy::pose::wrap_angle(bearing - p.theta);
            (0.2 * e.cos().max(0.0), (2.0 * e).clamp(-3.0, 3.0))
        })
        .collect();
    (poses, commands)
}

fn bench_safety(c: &mut Criterion) {
    let filter = SafetyFilter::new(SafetyConfig::default()).expect("default config is valid");
    let guard = Guard::new(SafetyConfig::default().robot_diameter_m).expect("valid diameter");
    let mut group = c.benchmark_group("safety");
    for n in [50usize, 1000] {
        let (poses, commands) = crowd(n);
        let mut cmds = commands.clone();
        if let Ok(r) = filter.apply(&poses, &mut cmds) {
            eprintln!(
                "safety/filter/{n}: {} pairs, {} active constraints, {} interventions, \
                 {} sweeps, converged {}, max violation {:.2e} m/s",
                r.pairs_considered,
                r.active_constraints,
                r.interventions.len(),
                r.sweeps,
                r.converged,
                r.max_violation_mps
            );
        }
        group.bench_with_input(BenchmarkId::new("filter", n), &n, |b, _| {
            b.iter(|| {
                let mut cmds = commands.clone();
                black_box(filter.apply(black_box(&poses), &mut cmds).ok())
            })
        });
        group.bench_with_input(BenchmarkId::new("guard", n), &n, |b, _| {
            b.iter(|| black_box(guard.check(black_box(&poses)).ok()))
        });
    }
    group.finish();
}

// No plots: criterion's plotters backend finds no font in this workspace (the server's
// plotters build uses ab_glyph with embedded fonts only) and panics with FontUnavailable.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench_safety
}
criterion_main!(benches);
