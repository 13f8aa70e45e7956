//! `sanding analytical ...`
use clap::Args;

/// Analytical solutions: Risnes et al. (1982) and Kirsch.
#[derive(Debug, Args)]
pub struct AnalyticalArgs {}

pub fn run(_args: AnalyticalArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
