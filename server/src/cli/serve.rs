//! `convoy serve`: the fleet server. With no config, the embedded simulated warehouse.

use anyhow::Context;
use convoy::config::Config;
use convoy::server;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `convoy serve`.
#[derive(clap::Args)]
pub struct Args {
    /// TOML configuration (default: the embedded simulated warehouse: environment 1, four
    /// simulated robots on pseudo-terminals, simulated camera at 30 fps).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Address to listen on (overrides the config), e.g. 0.0.0.0:8080 for other machines.
    #[arg(long, value_name = "ADDR:PORT")]
    pub bind: Option<SocketAddr>,
    /// SQLite database path (default: the config's `db`, else ./data/convoy.db).
    #[arg(long, value_name = "PATH")]
    pub db: Option<PathBuf>,
    /// Bearer token required by every mutating endpoint (overrides CONVOY_TOKEN and the
    /// config file's auth.token).
    #[arg(long, value_name = "TOKEN")]
    pub token: Option<String>,
}

/// Logs structured `tracing` events to standard error: task lifecycle, formations, faults
/// and recoveries at info and warn (`RUST_LOG` overrides the level, e.g. `RUST_LOG=warn`).
fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // A second call (a test that runs `serve` twice in one process) keeps the first.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
}

/// Runs `convoy serve` until Ctrl-C or SIGTERM.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    init_logging();
    let mut config = match &args.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    if let Some(bind) = args.bind {
        config.bind = bind;
    }
    if let Some(token) = args
        .token
        .clone()
        .or_else(|| std::env::var("CONVOY_TOKEN").ok().filter(|t| !t.is_empty()))
    {
        config.auth.token = Some(token);
        config.validate()?;
    }
    config.db = Some(
        args.db
            .or(config.db.take())
            .unwrap_or_else(|| PathBuf::from(convoy::store::DEFAULT_PATH)),
    );
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the tokio runtime")?;
    runtime.block_on(async move {
        // Watch the signals before anything starts: a SIGTERM sent as soon as the URL is
        // printed must stop the robots, not kill the process with the default action.
        let stop = StopSignals::watch()?;
        let simulated = config.is_simulated();
        let db = config
            .db
            .as_ref()
            .map_or_else(String::new, |p| p.display().to_string());
        let source = args.config.as_ref().map_or_else(
            || "embedded defaults".to_string(),
            |p| p.display().to_string(),
        );
        let running = server::start(config).await?;
        let fleet = running.fleet();
        let mode = format!(
            "{}: map {}, {} robots",
            if simulated {
                "simulated warehouse"
            } else {
                "hardware"
            },
            fleet.grid().name(),
            fleet.robots().len()
        );
        println!("convoy: serving {} ({mode})", running.url());
        println!("convoy: configuration {source}; database {db}");
        println!(
            "convoy: API {}api/v1 (OpenAPI document at {}api/v1/openapi.json)",
            running.url(),
            running.url()
        );
        tracing::info!(url = %running.url(), config = %source, database = %db, "serving");
        stop.wait().await;
        eprintln!("convoy: stopping robots, shutting down");
        running.shutdown().await;
        Ok(ExitCode::SUCCESS)
    })
}

/// SIGTERM and SIGINT (Ctrl-C), registered up front.
struct StopSignals {
    term: tokio::signal::unix::Signal,
    int: tokio::signal::unix::Signal,
}

impl StopSignals {
    fn watch() -> anyhow::Result<Self> {
        use tokio::signal::unix::{SignalKind, signal};
        Ok(Self {
            term: signal(SignalKind::terminate()).context("cannot watch SIGTERM")?,
            int: signal(SignalKind::interrupt()).context("cannot watch Ctrl-C")?,
        })
    }

    /// Returns when either signal arrives.
    async fn wait(mut self) {
        tokio::select! {
            _ = self.term.recv() => {}
            _ = self.int.recv() => {}
        }
    }
}
