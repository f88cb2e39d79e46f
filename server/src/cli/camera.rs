//! `convoy camera`.

use std::process::ExitCode;

/// Arguments of `convoy camera`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `convoy camera`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`convoy camera` is not available in this build yet")
}
