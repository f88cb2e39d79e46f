//! `convoy experiment`: the thesis's experiments in simulation.

use anyhow::Context;
use convoy::control::formation::{CouplingLaw, FollowerFeedforward, FollowerReference};
use convoy::control::trajectory::ControlMode;
use convoy::experiment::{ExperimentRun, RunOptions, StartOrderPolicy, run_named};
use convoy::plot::{plot_paths, plot_signals, thesis_panels};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `convoy experiment`.
#[derive(clap::Args)]
pub struct Args {
    /// Which: 1..6, all (the six), benchmark (the six in both modes as a Markdown table,
    /// `docs/benchmark.md`), 4-original (experiment 4 with the thesis's original start
    /// order: refused unless --start-order ignore|reorder), regulation or single.
    pub which: String,
    /// Print JSON (one object; an array for `all`) instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write signals.csv and PNG plots per experiment under this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Seed of the simulator's random stream.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Standard deviation of observed position noise, metres.
    #[arg(long, default_value_t = 0.0)]
    pub noise_m: f64,
    /// What to do when a formation's robots stand out of offset order along the route.
    #[arg(long, value_enum, default_value_t = OrderPolicy::Refuse)]
    pub start_order: OrderPolicy,
    /// Coupling law of the formations (default: the library's default law).
    #[arg(long, value_enum)]
    pub law: Option<Law>,
    /// Followers' feedforward in regulation mode: `parent` (default, the parent is a moving
    /// reference) or `none` (the law as written: the parent treated as a fixed point).
    #[arg(long, value_enum, default_value_t = Feedforward::Parent)]
    pub feedforward: Feedforward,
    /// What followers steer to in regulation mode: `parent` (default) or `trail`.
    #[arg(long, value_enum, default_value_t = Reference::Parent)]
    pub reference: Reference,
    /// Control mode: `regulation` (the thesis's point regulation, default) or `trajectory`
    /// (consensus tracking of a virtual leader along the smoothed route).
    #[arg(long, value_enum, default_value_t = Mode::Regulation)]
    pub mode: Mode,
}

/// `--mode` values.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Mode {
    /// `ControlMode::Regulation`.
    Regulation,
    /// `ControlMode::Trajectory`.
    Trajectory,
}

/// `--reference` values.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Reference {
    /// The parent's position (`FollowerReference::Parent`).
    Parent,
    /// The parent's trail along the route (`FollowerReference::Trail`).
    Trail,
}

/// `--feedforward` values.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Feedforward {
    /// No feedforward (`FollowerFeedforward::None`).
    None,
    /// The parent's velocity (`FollowerFeedforward::ParentVelocity`).
    Parent,
}

/// `--law` values.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Law {
    /// `ε_ij` = neighbour's position in the robot's frame (`CouplingLaw::RelativePosition`).
    Relative,
    /// The literal (4.1), `ε_ij = e_i − e_ji` (`CouplingLaw::ErrorDifference`).
    Literal,
}

/// `--start-order` values.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum OrderPolicy {
    /// Refuse to start with a clear message.
    Refuse,
    /// Reassign roles by position along the route.
    Reorder,
    /// Start anyway.
    Ignore,
}

fn write_outputs(run: &ExperimentRun, dir: &Path) -> anyhow::Result<()> {
    let dir = dir.join(format!("experiment-{}", run.result.experiment));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let csv = dir.join("signals.csv");
    let file =
        std::fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?;
    run.recording
        .write_csv(std::io::BufWriter::new(file))
        .with_context(|| format!("writing {}", csv.display()))?;
    let title = format!(
        "Experiment {}: {}",
        run.result.experiment, run.result.description
    );
    // Routes first, then (trajectory mode) the smoothed reference paths.
    let lines: Vec<_> = run
        .routes
        .iter()
        .chain(&run.reference_paths)
        .cloned()
        .collect();
    plot_paths(
        &run.recording,
        &run.grid,
        &lines,
        &title,
        &dir.join("paths.png"),
    )?;
    for (stem, panel_title, signals) in thesis_panels() {
        let t = format!("Experiment {} - {panel_title}", run.result.experiment);
        plot_signals(
            &run.recording,
            &signals,
            &t,
            &dir.join(format!("{stem}.png")),
        )?;
    }
    Ok(())
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

fn print_table(runs: &[ExperimentRun]) {
    if let Some(law) = runs.first().and_then(|r| r.result.coupling_law) {
        println!("coupling law: {law:?}");
    }
    println!(
        "{:<11} {:>9} {:>9} {:>9} {:>8} {:>5} {:>9} {:>10} {:>10}  description",
        "experiment",
        "completed",
        "time_s",
        "thesis_s",
        "min_d_m",
        "coll",
        "spacing",
        "lead_e_y",
        "lead_dev"
    );
    for r in runs.iter().map(|r| &r.result) {
        let lead = r.robots.first();
        println!(
            "{:<11} {:>9} {:>9} {:>9} {:>8} {:>5} {:>9} {:>10} {:>10}  {}",
            r.experiment,
            r.completed,
            fmt_opt(r.completion_time_s, 2),
            fmt_opt(r.thesis_time_s, 2),
            fmt_opt(r.min_pair_distance_m, 3),
            r.collisions,
            fmt_opt(r.formation_spacing_rms_m, 3),
            fmt_opt(lead.map(|l| l.rms_e_y_m), 3),
            fmt_opt(lead.map(|l| l.rms_route_deviation_m), 3),
            r.description
        );
    }
    if runs.len() == 1 {
        let r = &runs[0].result;
        println!();
        println!(
            "{:<8} {:<9} {:>9} {:>9} {:>11} {:>9} {:>9} {:>9} {:>8}",
            "robot",
            "role",
            "rms_e_x",
            "rms_e_y",
            "rms_e_theta",
            "route_dev",
            "max_wheel",
            "goal_d_m",
            "reached"
        );
        for x in &r.robots {
            println!(
                "{:<8} {:<9} {:>9.3} {:>9.3} {:>11.3} {:>9.3} {:>9.2} {:>9.3} {:>8}",
                x.id,
                x.role,
                x.rms_e_x_m,
                x.rms_e_y_m,
                x.rms_e_theta_rad,
                x.rms_route_deviation_m,
                x.max_wheel_rad_s,
                x.goal_distance_m,
                x.reached_goal
            );
        }
        if r.start_order != "ok" {
            println!("start order: {}", r.start_order);
        }
    }
}

/// Runs `convoy experiment`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let mut options = RunOptions::default();
    options.world.seed = args.seed;
    options.world.pose_noise_m = args.noise_m;
    options.start_order = match args.start_order {
        OrderPolicy::Refuse => StartOrderPolicy::Refuse,
        OrderPolicy::Reorder => StartOrderPolicy::Reorder,
        OrderPolicy::Ignore => StartOrderPolicy::Ignore,
    };
    options.law = match args.law {
        None => CouplingLaw::default(),
        Some(Law::Relative) => CouplingLaw::RelativePosition,
        Some(Law::Literal) => CouplingLaw::ErrorDifference,
    };
    options.feedforward = match args.feedforward {
        Feedforward::None => FollowerFeedforward::None,
        Feedforward::Parent => FollowerFeedforward::ParentVelocity,
    };
    options.follower_reference = match args.reference {
        Reference::Parent => FollowerReference::Parent,
        Reference::Trail => FollowerReference::Trail,
    };
    options.mode = match args.mode {
        Mode::Regulation => ControlMode::Regulation,
        Mode::Trajectory => ControlMode::Trajectory,
    };
    if args.which == "benchmark" {
        return benchmark(options);
    }
    let names: Vec<String> = if args.which == "all" {
        (1..=6).map(|n| n.to_string()).collect()
    } else {
        vec![args.which.clone()]
    };
    let mut runs = Vec::new();
    for name in &names {
        let run = run_named(name, &options).with_context(|| format!("experiment {name}"))?;
        if let Some(dir) = &args.out {
            write_outputs(&run, dir)?;
        }
        runs.push(run);
    }
    if args.json {
        let results: Vec<_> = runs.iter().map(|r| &r.result).collect();
        let text = if args.which == "all" {
            serde_json::to_string_pretty(&results)?
        } else {
            serde_json::to_string_pretty(&results[0])?
        };
        println!("{text}");
    } else {
        print_table(&runs);
    }
    Ok(if runs.iter().all(|r| r.result.completed) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `convoy experiment benchmark`: experiments 1–6 in regulation and trajectory mode with
/// the other settings as given, one Markdown row per experiment and mode.
fn benchmark(options: RunOptions) -> anyhow::Result<ExitCode> {
    println!(
        "| exp | mode | completed | time s | thesis s | drive-time bound s | time / bound | \
         spacing RMS m | leader route dev RMS / max m | peak wheel rad/s | time saturated s \
         (most saturated robot) | min pair distance m | contacts | arrived |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut all = true;
    for n in 1..=6 {
        for mode in [ControlMode::Regulation, ControlMode::Trajectory] {
            let name = n.to_string();
            let opts = RunOptions { mode, ..options };
            let r = run_named(&name, &opts)
                .with_context(|| format!("experiment {name} ({mode:?})"))?
                .result;
            all &= r.completed;
            let lead = r.robots.first();
            let peak = r
                .robots
                .iter()
                .map(|x| x.max_wheel_rad_s)
                .fold(0.0, f64::max);
            let sat = r
                .robots
                .iter()
                .map(|x| x.time_saturated_s)
                .fold(0.0, f64::max);
            let ratio = r
                .completion_time_s
                .zip(r.drive_time_bound_s)
                .map(|(t, b)| t / b);
            println!(
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} / {} | {:.2} | {:.1} | {} | {} | {}/{} |",
                r.experiment,
                match mode {
                    ControlMode::Regulation => "regulation",
                    ControlMode::Trajectory => "trajectory",
                },
                r.completed,
                fmt_opt(r.completion_time_s, 2),
                fmt_opt(r.thesis_time_s, 2),
                fmt_opt(r.drive_time_bound_s, 2),
                fmt_opt(ratio, 2),
                fmt_opt(r.formation_spacing_rms_m, 4),
                fmt_opt(lead.map(|l| l.rms_route_deviation_m), 3),
                fmt_opt(lead.map(|l| l.max_route_deviation_m), 3),
                peak,
                sat,
                fmt_opt(r.min_pair_distance_m, 3),
                r.collisions,
                r.robots.iter().filter(|x| x.reached_goal).count(),
                r.robots.len(),
            );
        }
    }
    Ok(if all {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
