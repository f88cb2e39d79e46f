//! `convoy plan`.

use std::process::ExitCode;

/// Arguments of `convoy plan`.
#[derive(clap::Args)]
pub struct Args {}

/// Runs `convoy plan`.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`convoy plan` is not available in this build yet")
}
