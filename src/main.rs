//! The `sanding` command line. It parses arguments, calls the library and prints.
use clap::{Parser, Subcommand};

mod cli;

/// sanding: bonded-particle DEM coupled to Darcy flow, for sand production around boreholes.
#[derive(Debug, Parser)]
#[command(name = "sanding", version = concat!(env!("CARGO_PKG_VERSION"), " (", env!("SANDING_BUILD"), ")"), about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a scenario file or a built-in preset (the README's main job: --preset demo).
    Run(cli::run::RunArgs),
    /// Run a batch: a base scenario, overrides and seeds, restartable, with batch.csv.
    Batch(cli::batch::BatchArgs),
    /// Continue a run from its last checkpoint.
    Resume(cli::run::ResumeArgs),
    /// Validate a scenario file without running it.
    Check(cli::run::CheckArgs),
    /// List the built-in presets or print one as TOML.
    Preset(cli::run::PresetArgs),
    /// List the named materials or print one as TOML.
    Material(cli::run::MaterialArgs),
    /// Run the paper's cases and write a report (--quick for reduced versions).
    Reproduce(cli::reproduce::ReproduceArgs),
    /// Re-draw every figure of a run folder from its data.
    Plot(cli::run::PlotArgs),
    // The about and long help (with the JSON keys) are the doc comment of `BenchArgs`.
    Bench(cli::bench::BenchArgs),
    /// Analytical solutions: Risnes et al. (1982) borehole with flow, Kirsch.
    #[command(subcommand_required = false)]
    Analytical(cli::analytical::AnalyticalArgs),
    /// Virtual laboratory: UCS, triaxial, envelope, calibration of micro-properties.
    Lab(Box<cli::lab::LabArgs>),
}

/// Exit status of a run stopped by Ctrl-C, SIGTERM, SIGHUP or `--stop-after` with its
/// checkpoint written (`sanding resume DIR` continues it); 1 is any error.
const STOPPED_EXIT: i32 = 130;

fn main() {
    let cli = Cli::parse();
    #[cfg(feature = "mpi")]
    if sanding::domain::mpi::launched_by_mpirun()
        && !matches!(
            cli.command,
            Command::Run(_) | Command::Resume(_) | Command::Batch(_) | Command::Bench(_)
        )
    {
        eprintln!(
            "error: under mpirun only `run`, `resume`, `batch` and `bench` share their work \
             between ranks; run this command without mpirun"
        );
        std::process::exit(1);
    }
    let result = match cli.command {
        Command::Run(a) => cli::run::run(a),
        Command::Batch(a) => cli::batch::run(a),
        Command::Resume(a) => cli::run::resume(a),
        Command::Check(a) => cli::run::check(a),
        Command::Preset(a) => cli::run::preset_cmd(a),
        Command::Material(a) => cli::run::material_cmd(a),
        Command::Plot(a) => cli::run::plot(a),
        Command::Reproduce(a) => cli::reproduce::run(a),
        Command::Bench(a) => cli::bench::run(a),
        Command::Analytical(a) => cli::analytical::run(a),
        Command::Lab(a) => cli::lab::run(*a),
    };
    if let Err(e) = result {
        eprintln!("error: {}", chain(&e));
        // A run stopped on request with its state saved is not a failure of the input.
        std::process::exit(if cli::is_stop(&e) { STOPPED_EXIT } else { 1 });
    }
}

/// The error and its causes, joined by ": ", leaving out a cause whose text the message
/// before it already holds (several errors quote their OS error in their own text).
fn chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if !out.contains(&text) {
            if !out.is_empty() {
                out.push_str(": ");
            }
            out.push_str(&text);
        }
    }
    out
}
