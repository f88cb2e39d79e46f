//! `convoy experiment`.

use std::process::ExitCode;

/// Arguments of `convoy experiment`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `convoy experiment`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`convoy experiment` is not available in this build yet")
}
