//! `convoy bench`: measurements printed as text or JSON. The harnesses live here, on the
//! binary's side, not in the library: [`latency`] opens WebSocket clients against a running
//! server and [`vision`] drives the tracker with the simulator's camera.

pub mod latency;
pub mod vision;

use anyhow::Context;
use std::process::ExitCode;

/// Arguments of `convoy bench`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    bench: Bench,
}

/// The benchmarks.
#[derive(clap::Subcommand)]
enum Bench {
    /// ArUco tracking on rendered 1280×720 frames of four moving robots: full-frame vs
    /// tracked detection time, and tracked pose accuracy.
    Vision(VisionArgs),
    /// End-to-end latency of the simulated warehouse (4 robots, camera at 30 fps, a
    /// formation driving) with WebSocket clients connected.
    Latency(LatencyArgs),
}

/// Arguments of `convoy bench latency`.
#[derive(clap::Args)]
struct LatencyArgs {
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// WebSocket clients connected to the telemetry stream.
    #[arg(long, default_value_t = 50)]
    clients: usize,
    /// Measurement window, seconds (after a 2 s warm-up).
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
}

/// Arguments of `convoy bench vision`.
#[derive(clap::Args)]
struct VisionArgs {
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Number of rendered frames.
    #[arg(long, default_value_t = 300)]
    frames: usize,
}

/// Runs `convoy bench`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.bench {
        Bench::Vision(a) => vision(a),
        Bench::Latency(a) => latency(a),
    }
}

fn latency(args: LatencyArgs) -> anyhow::Result<ExitCode> {
    use latency::{LatencyOptions, run};
    anyhow::ensure!(
        args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 600.0,
        "--seconds must be in (0, 600]"
    );
    let options = LatencyOptions {
        clients: args.clients,
        duration: std::time::Duration::from_secs_f64(args.seconds),
        ..LatencyOptions::default()
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the tokio runtime")?;
    let d = runtime
        .block_on(run(&options))
        .context("latency benchmark failed")?;
    if args.json {
        println!("{}", serde_json::to_string(&d.report)?);
    } else {
        let r = &d.report;
        println!(
            "{} WebSocket clients ({} messages), {} control ticks, {} frames",
            d.clients, d.ws_messages, d.ticks, d.frames
        );
        println!(
            "detect (capture -> poses published): p50 {:.3} ms, p99 {:.3} ms (detector alone p99 {:.3} ms)",
            d.detect_p50_ms, r.detect_p99_ms, d.detect_only_p99_ms
        );
        println!(
            "  windowed frames p99 {:.3} ms; full-search frames ({:.1} %) p99 {}",
            d.detect_windowed_p99_ms,
            100.0 * d.full_search_fraction,
            d.detect_full_search_p99_ms
                .map_or("-".to_string(), |v| format!("{v:.3} ms"))
        );
        println!(
            "tick -> last byte written:           p50 {:.3} ms, p99 {:.3} ms",
            d.tick_to_write_p50_ms, r.tick_to_write_p99_ms
        );
        println!(
            "pose age at use:                     p50 {:.3} ms, p99 {:.3} ms (frame period {:.1} ms)",
            d.pose_age_at_use_p50_ms, r.pose_age_at_use_p99_ms, d.frame_period_ms
        );
        println!(
            "tick period:                         p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms (nominal {:.1} ms)",
            d.tick_period_p50_ms,
            r.tick_period_p99_ms,
            d.tick_period_max_ms,
            d.tick_period_nominal_ms
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn vision(args: VisionArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.frames > 0, "--frames must be at least 1");
    let report = vision::run_vision_bench(args.frames).context("vision benchmark failed")?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "frame {} with {} robots over {} frames",
            report.frame, report.robots, args.frames
        );
        println!(
            "full-frame detect (OpenCV defaults): median {:.3} ms",
            report.full_frame_ms_median
        );
        println!(
            "tracked (search windows):             median {:.3} ms, p99 {:.3} ms",
            report.tracked_ms_median, report.tracked_ms_p99
        );
        println!(
            "tracked, a 5th robot out of view:     median {:.3} ms, p99 {:.3} ms (sweep every frame)",
            report.tracked_one_absent_ms_median, report.tracked_one_absent_ms_p99
        );
        println!(
            "full-frame detect (tuned parameters): median {:.3} ms",
            report.full_frame_tuned_ms_median
        );
        println!(
            "tracked mean {:.3} ms, {:.1} % of frames searched in full",
            report.tracked_ms_mean,
            100.0 * report.full_search_fraction
        );
        println!(
            "tracked accuracy: position error max {:.4} m, heading error max {:.3} deg",
            report.position_error_m_max, report.heading_error_deg_max
        );
    }
    Ok(ExitCode::SUCCESS)
}
