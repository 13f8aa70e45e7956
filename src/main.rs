//! The `sanding` command line. It parses arguments, calls the library and prints.
use clap::{Parser, Subcommand};

mod cli;

/// sanding: bonded-particle DEM coupled to Darcy flow, for sand production around boreholes.
#[derive(Debug, Parser)]
#[command(name = "sanding", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Time DEM stepping on a dense packing (linear and bonded cases).
    Bench(cli::bench::BenchArgs),
    /// Analytical solutions: Risnes et al. (1982) borehole with flow, Kirsch.
    #[command(subcommand_required = false)]
    Analytical(cli::analytical::AnalyticalArgs),
    /// Virtual laboratory: UCS, triaxial, envelope, calibration of micro-properties.
    Lab(Box<cli::lab::LabArgs>),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bench(a) => cli::bench::run(a),
        Command::Analytical(a) => cli::analytical::run(a),
        Command::Lab(a) => cli::lab::run(*a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
