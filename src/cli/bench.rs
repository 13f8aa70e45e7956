//! `sanding bench`
use clap::Args;

/// Time steady DEM stepping on a dense 50,000-ball packing.
#[derive(Debug, Args)]
pub struct BenchArgs {}

pub fn run(_args: BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("not implemented yet")
}
