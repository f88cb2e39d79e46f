//! The `convoy` command: serve, plan, experiment, camera, bench.

mod cli;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Convoy: fleet control for overhead-camera-tracked warehouse robots.
#[derive(Parser)]
#[command(name = "convoy", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Start the fleet server (default: the embedded simulated warehouse).
    Serve(cli::serve::Args),
    /// Plan a route (or every query of a .scen file) on a map.
    Plan(cli::plan::Args),
    /// Reproduce the thesis's experiments in simulation.
    Experiment(cli::experiment::Args),
    /// Camera tools: render a simulated frame with overlay.
    Camera(cli::camera::Args),
    /// Printable ArUco marker sheets at an exact size (PDF, PNG).
    Markers(cli::markers::Args),
    /// Benchmarks: vision, latency.
    Bench(cli::bench::Args),
    /// Run the whole fleet on random tasks in lockstep simulated time and report.
    Soak(cli::soak::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Serve(args) => cli::serve::run(args),
        Command::Plan(args) => cli::plan::run(args),
        Command::Experiment(args) => cli::experiment::run(args),
        Command::Camera(args) => cli::camera::run(args),
        Command::Markers(args) => cli::markers::run(args),
        Command::Bench(args) => cli::bench::run(args),
        Command::Soak(args) => cli::soak::run(args),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("convoy: {err:#}");
            ExitCode::from(2)
        }
    }
}
