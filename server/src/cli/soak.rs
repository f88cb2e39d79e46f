//! `convoy soak`: the whole fleet on random tasks in lockstep simulated time
//! ([`convoy::soak`]), reported as text or JSON.

use anyhow::Context;
use convoy::soak::{PoseSource, SoakConfig, SoakReport};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `convoy soak`.
#[derive(clap::Args)]
pub struct Args {
    /// The map (`.map`, with its `.toml` sidecar); default: environment 1.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Number of robots.
    #[arg(long, default_value_t = 4)]
    robots: usize,
    /// Number of random tasks.
    #[arg(long, default_value_t = 40)]
    tasks: usize,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Pose source: the simulator's poses, or rendered frames read by the real tracker.
    #[arg(long, value_enum, default_value_t = Poses::Truth)]
    poses: Poses,
    /// Simulated-time limit, seconds (default: 120 s per task).
    #[arg(long)]
    time_limit_s: Option<f64>,
    /// Standard deviation of the observed position noise with truth poses, metres.
    #[arg(long, default_value_t = 0.002)]
    noise_m: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Print every fleet event (simulated seconds, JSON) on standard error.
    #[arg(long)]
    trace: bool,
    /// Inject random faults (marker hidden, camera frozen, link cut and restored, robot
    /// pushed) on the simulated clock, drawn from the seed.
    #[arg(long)]
    faults: bool,
    /// Mean simulated time between two faults with `--faults`, seconds.
    #[arg(long, default_value_t = convoy::soak::FAULT_MEAN_INTERVAL_S)]
    fault_interval_s: f64,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Poses {
    Truth,
    Camera,
}

/// Runs `convoy soak`: exit 0 when it ran (whatever the figures), 2 on bad input.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let map = match &args.map {
        Some(path) => convoy::map::load(path)
            .with_context(|| format!("cannot load the map {}", path.display()))?,
        None => convoy::fleet::maps::embedded_map("env1.map").context("the embedded map")?,
    };
    anyhow::ensure!(
        args.noise_m.is_finite() && args.noise_m >= 0.0,
        "--noise-m must be a non-negative number"
    );
    anyhow::ensure!(
        args.fault_interval_s.is_finite() && args.fault_interval_s >= 1.0,
        "--fault-interval-s must be at least 1 second"
    );
    let cfg = SoakConfig {
        map,
        robots: args.robots,
        tasks: args.tasks,
        seed: args.seed,
        poses: match args.poses {
            Poses::Truth => PoseSource::Truth,
            Poses::Camera => PoseSource::Camera,
        },
        time_limit_s: args
            .time_limit_s
            .unwrap_or(120.0 * args.tasks.max(1) as f64),
        pose_noise_m: args.noise_m,
        trace: args.trace,
        faults: args.faults,
        fault_interval_s: args.fault_interval_s,
    };
    let report = convoy::soak::run(&cfg)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_text(r: &SoakReport) {
    println!(
        "soak: {} robots on {}, seed {}, {:?} poses",
        r.robots, r.map, r.seed, r.poses
    );
    println!(
        "tasks: {} submitted ({} refused), {} completed, {} failed, {} stuck",
        r.tasks_submitted, r.rejected, r.completed, r.failed, r.stuck
    );
    for (reason, n) in &r.rejection_reasons {
        println!("  refused ×{n}: {reason}");
    }
    for (reason, n) in &r.failure_reasons {
        println!("  failed ×{n}: {reason}");
    }
    for t in &r.stuck_tasks {
        println!(
            "  stuck: task {} {:?} at {:.0} %: {}",
            t.id,
            t.state,
            t.progress * 100.0,
            t.message.as_deref().unwrap_or("-")
        );
    }
    println!(
        "safety: {} collisions, min pair distance {:.3} m, {} robots outside free cells, {} wall overlaps",
        r.collisions, r.min_pair_distance_m, r.robots_outside_free_cells, r.wall_overlaps
    );
    let f = &r.faults_injected;
    if f != &convoy::soak::FaultsInjected::default() {
        println!(
            "faults: {} markers hidden, {} camera freezes, {} links cut, {} pushes ({} skipped)",
            f.marker_hidden, f.camera_frozen, f.link_cut, f.pushed, f.pushes_skipped
        );
    }
    println!(
        "waits: at most {:.0} s queued, {:.0} s blocked at a stretch",
        r.max_queue_wait_s, r.max_blocked_s
    );
    println!(
        "time: {:.0} s simulated in {:.1} s ({:.0}× real time), {:.1} tasks per hour",
        r.sim_seconds, r.wall_seconds, r.speedup, r.tasks_per_hour
    );
}
