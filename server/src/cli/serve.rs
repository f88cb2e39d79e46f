//! `convoy serve`.

use std::process::ExitCode;

/// Arguments of `convoy serve`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `convoy serve`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`convoy serve` is not available in this build yet")
}
