//! `convoy bench`: measurements printed as text or JSON.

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
    }
}

fn vision(args: VisionArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.frames > 0, "--frames must be at least 1");
    let report = convoy::vision::benchmark::run_vision_bench(args.frames)
        .context("vision benchmark failed")?;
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
            "tracked (windows + periodic full):    median {:.3} ms",
            report.tracked_ms_median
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
