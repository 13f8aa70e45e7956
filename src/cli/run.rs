//! `sanding run`, `resume`, `check`, `preset`, `plot`.
use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use sanding::scenario::checkpoint::Which;
use sanding::scenario::presets::{preset, PRESETS};
use sanding::scenario::run::{self, RunOptions};
use sanding::scenario::Scenario;

/// Run a scenario file or a built-in preset.
///
/// Writes into DIR: scenario.toml (resolved, defaults filled in), specimen.log, series.csv,
/// blocks.csv, rings.csv, breaks.csv, produced.csv, breakout.csv, summary.json, vtk/*.pvd
/// for ParaView, figures/*.png|svg and checkpoint.bin. Every file is written atomically.
/// Ctrl-C, SIGTERM or SIGHUP in the flow stage checkpoint at the end of the current flow
/// iteration and stop with exit status 130; `sanding resume DIR` continues bit-identically.
///
/// --seeds N or --seed-list make a seed ensemble, one run per seed, each into DIR/seed=K/
/// (below each KEY=VALUE/ of a sweep), as the scenario's `[run] seeds = [...]` does;
/// `sanding resume DIR` skips finished runs and continues the others.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scenario file (TOML).
    scenario: Option<PathBuf>,
    /// A built-in preset instead of a file (see `sanding preset list`).
    #[arg(long, conflicts_with = "scenario")]
    preset: Option<String>,
    /// Output folder; it must not hold a previous run. Default: runs/NAME.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
    /// Stop with a checkpoint after this many flow iterations (as Ctrl-C would).
    #[arg(long, hide = true)]
    stop_after: Option<u64>,
    /// Folder of prepared specimens: start from the drilled specimen of an earlier run with
    /// the same seed, [material], [specimen] and [loading] (bit-identical to preparing it), or
    /// store this run's there. Delete the folder after upgrading sanding.
    #[arg(long, value_name = "DIR")]
    specimen_cache: Option<PathBuf>,
    /// Start afresh in an --out folder that holds a run stopped before its first checkpoint
    /// (during specimen preparation). A finished run, or one with a checkpoint, is never
    /// cleared.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    seeds: super::SeedArgs,
    /// Run with this material in place of the scenario's [material] table: a named one
    /// (`sanding material list`) or a scenario file's [material] table.
    #[arg(long, value_name = "NAME|FILE")]
    material: Option<String>,
    /// Re-sort the balls in memory at every N-th neighbour-list rebuild of the flow stage
    /// (0: never), for speed; every output is the same for any N.
    #[arg(long, value_name = "N", default_value_t = sanding::scenario::run::REORDER_EVERY)]
    reorder_every: u32,
}

/// Continue a run from its last checkpoint.
///
/// The last two checkpoints are kept (checkpoint.bin, checkpoint.prev.bin), each with a
/// format version and a CRC-32: a truncated or damaged one is refused with "checkpoint
/// damaged: FILE", and --previous continues from the one before.
#[derive(Debug, Args)]
pub struct ResumeArgs {
    /// The run folder.
    dir: PathBuf,
    #[arg(long)]
    threads: Option<usize>,
    #[arg(long)]
    quiet: bool,
    #[arg(long, hide = true)]
    stop_after: Option<u64>,
    /// Continue from the previous checkpoint (checkpoint.prev.bin) instead of the newest,
    /// when the newest is damaged. Both are checked: a damaged one is refused.
    #[arg(long)]
    previous: bool,
    /// Re-sort the balls in memory at every N-th neighbour-list rebuild of the flow stage
    /// (0: never), for speed; every output is the same for any N.
    #[arg(long, value_name = "N", default_value_t = sanding::scenario::run::REORDER_EVERY)]
    reorder_every: u32,
}

/// Validate a scenario file without running it.
#[derive(Debug, Args)]
pub struct CheckArgs {
    scenario: PathBuf,
}

/// List the built-in presets or print one as a commented TOML file to edit.
#[derive(Debug, Args)]
pub struct PresetArgs {
    #[command(subcommand)]
    cmd: PresetCmd,
}

#[derive(Debug, Subcommand)]
enum PresetCmd {
    /// Names and one-line descriptions.
    List,
    /// Print one as TOML.
    Show { name: String },
}

/// Re-draw every figure of a run folder from its written data.
#[derive(Debug, Args)]
pub struct PlotArgs {
    dir: PathBuf,
}

/// `--quiet` silences the preparation stages too, which follow `SANDING_QUIET`.
pub(super) fn quiet_stages(quiet: bool) {
    if quiet {
        std::env::set_var("SANDING_QUIET", "1");
    }
}

pub(super) fn pool(threads: Option<usize>) -> anyhow::Result<rayon::ThreadPool> {
    if threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    Ok(rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()?)
}

fn load(path: &PathBuf) -> anyhow::Result<Scenario> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    Scenario::from_toml(&text)
        .with_context(|| format!("{} is not a valid scenario", path.display()))
}

fn report(s: &sanding::run_folder::RunSummary) {
    println!(
        "produced {:.4} g of sand ({} grains; {:.4} g before the flow), bonds broken {} tension / {} shear, {:.1} s",
        s.produced_mass_g, s.produced_count, s.produced_mass_preflow_g, s.bonds_broken_tension, s.bonds_broken_shear, s.wall_time_s
    );
}

/// The scenario of a scenario file or of a preset, and its name (the file's stem or the
/// preset's name).
pub(super) fn scenario_of(
    file: Option<&PathBuf>,
    preset_name: Option<&str>,
) -> anyhow::Result<(Scenario, String)> {
    Ok(match (file, preset_name) {
        (Some(p), None) => (
            load(p)?,
            p.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
        ),
        (None, Some(n)) => {
            let text = preset(n).with_context(|| {
                format!(
                    "no preset named {n:?}; presets: {}",
                    PRESETS.iter().map(|p| p.0).collect::<Vec<_>>().join(", ")
                )
            })?;
            (Scenario::from_toml(text)?, n.to_string())
        }
        _ => bail!("give a scenario file or --preset NAME (see `sanding preset list`)"),
    })
}

pub fn run(a: RunArgs) -> anyhow::Result<()> {
    let (mut scn, name) = scenario_of(a.scenario.as_ref(), a.preset.as_deref())?;
    if let Some(seeds) = a.seeds.get()? {
        scn.run.seeds = seeds;
    }
    if let Some(m) = &a.material {
        scn.material = sanding::scenario::materials::load(m)?;
    }
    scn.validate()?;
    let out = a.out.unwrap_or_else(|| PathBuf::from("runs").join(&name));
    if let Some(c) = &a.specimen_cache {
        // Stored into after the preparation: a path that cannot be a folder is refused now.
        std::fs::create_dir_all(c)
            .with_context(|| format!("--specimen-cache {}: cannot be a folder", c.display()))?;
    }
    quiet_stages(a.quiet);
    let opts = RunOptions {
        stop_after_iterations: a.stop_after,
        quiet: a.quiet,
        specimen_cache: a.specimen_cache,
        cancel: super::stop_token(),
        force: a.force,
        reorder_every: a.reorder_every,
        ..RunOptions::default()
    };
    let s = super::on_ranks(a.threads, |comm| Ok(run::run_on(&scn, &out, &opts, &comm)?))?;
    report(&s);
    Ok(())
}

pub fn resume(a: ResumeArgs) -> anyhow::Result<()> {
    quiet_stages(a.quiet);
    let opts = RunOptions {
        stop_after_iterations: a.stop_after,
        quiet: a.quiet,
        cancel: super::stop_token(),
        checkpoint: if a.previous {
            Which::Previous
        } else {
            Which::Newest
        },
        reorder_every: a.reorder_every,
        ..RunOptions::default()
    };
    let s = super::on_ranks(a.threads, |comm| Ok(run::resume_on(&a.dir, &opts, &comm)?))?;
    report(&s);
    Ok(())
}

pub fn check(a: CheckArgs) -> anyhow::Result<()> {
    let s = load(&a.scenario)?;
    println!(
        "{}: valid; {} balls, about {:.2} GiB, {} load step(s)",
        a.scenario.display(),
        s.ball_count(),
        s.memory_estimate() as f64 / 1073741824.0,
        s.schedule.len()
    );
    Ok(())
}

pub fn preset_cmd(a: PresetArgs) -> anyhow::Result<()> {
    list_or_show(&a.cmd, PRESETS, "preset")
}

/// `list`: every (name, description, TOML) entry's name and description; `show NAME`: its
/// TOML. `what` names the kind in the error.
fn list_or_show(cmd: &PresetCmd, entries: &[(&str, &str, &str)], what: &str) -> anyhow::Result<()> {
    match cmd {
        PresetCmd::List => {
            for (n, d, _) in entries {
                println!("{n:<24} {d}");
            }
        }
        PresetCmd::Show { name } => match entries.iter().find(|e| e.0 == name) {
            Some(e) => print!("{}", e.2),
            None => bail!("no {what} named {name:?}; see `sanding {what} list`"),
        },
    }
    Ok(())
}

/// List the named materials or print one as TOML (its [material] table, and for a
/// calibrated material the record of its calibration).
#[derive(Debug, Args)]
pub struct MaterialArgs {
    #[command(subcommand)]
    cmd: PresetCmd,
}

pub fn material_cmd(a: MaterialArgs) -> anyhow::Result<()> {
    list_or_show(&a.cmd, sanding::scenario::materials::MATERIALS, "material")
}

pub fn plot(a: PlotArgs) -> anyhow::Result<()> {
    let scn = load(&a.dir.join("scenario.toml"))?;
    let files = sanding::scenario::figures::figures(&scn, &a.dir)?;
    for f in files {
        println!("{}", f.display());
    }
    Ok(())
}
