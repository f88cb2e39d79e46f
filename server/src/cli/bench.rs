//! `convoy bench`.

use std::process::ExitCode;

/// Arguments of `convoy bench`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `convoy bench`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`convoy bench` is not available in this build yet")
}
