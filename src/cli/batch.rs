//! `sanding batch MANIFEST.toml`: a batch of runs from a base scenario, overrides and seeds.
use std::path::PathBuf;

use anyhow::bail;
use clap::Args;
use sanding::batch::{write_status, Batch, BatchOptions, Status};

/// Run a batch: a base scenario (a preset or a file), a table of overrides (rows, or the
/// product of value lists, keys by their TOML path) and seeds, each run into OUT/run-KKK/.
///
/// A manifest:
///
///     [base]
///     preset = "demo"            # or: file = "scenario.toml" (relative to the manifest)
///     seeds = [1, 2, 3]          # optional: every row once per seed
///     [product]
///     "flow.k_sanded_darcy" = [50.0, 100.0]
///     [[runs]]
///     "loading.sigma_x_mpa" = 40.0
///
/// Runs are numbered from 0: rows first, then the product's combinations, each times the
/// seeds. A finished run (its folder holds summary.json) is never run again; an interrupted
/// one resumes from its checkpoint; so running the same command again continues the batch.
/// Results do not depend on --jobs or --threads. OUT/batch.csv has one row per run: index,
/// folder, each override, seed, status, wall time, produced mass and count, bonds broken,
/// failed-zone depth and breakout azimuth.
///
/// Under mpirun, rank 0 serves the runs to the other ranks, one run per rank or, with
/// --ranks-per-run K, per group of K ranks (docs/mpi.md).
///
/// On a cluster, one run per task of a Slurm job array (docs/batch.md):
/// `sbatch --array=0-N ... sanding batch MANIFEST --out OUT --only $SLURM_ARRAY_TASK_ID`,
/// then `sanding batch MANIFEST --out OUT --status` writes batch.csv.
#[derive(Debug, Args)]
pub struct BatchArgs {
    /// The manifest (TOML).
    manifest: PathBuf,
    /// Output folder. Default: runs/MANIFEST-NAME.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Runs at once on this machine; the threads are split between them.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Worker threads in all (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Run only run K (from 0), as one task of a job array; batch.csv is not written.
    #[arg(long, value_name = "K")]
    only: Option<usize>,
    /// Write batch.csv from the run folders as they stand, without running anything.
    #[arg(long, conflicts_with = "only")]
    status: bool,
    /// List the runs and their overrides without running them.
    #[arg(long, conflicts_with_all = ["only", "status"])]
    list: bool,
    /// No progress output from the runs.
    #[arg(long)]
    quiet: bool,
    /// Under mpirun: ranks per run. Ranks 1 to N-1 form groups of K consecutive ranks (K
    /// must divide N-1), and each group runs its runs split over its ranks (docs/mpi.md).
    /// Default: each run on one rank.
    #[arg(long, value_name = "K", default_value_t = 1)]
    ranks_per_run: usize,
}

pub fn run(a: BatchArgs) -> anyhow::Result<()> {
    if a.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    if a.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    if a.ranks_per_run == 0 {
        bail!("--ranks-per-run must be at least 1");
    }
    let batch = Batch::from_file(&a.manifest)?;
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = a
            .manifest
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "batch".into());
        PathBuf::from("runs").join(stem)
    });
    if a.list {
        for r in &batch.runs {
            let o: Vec<String> = r
                .overrides
                .iter()
                .map(|(k, v)| format!("{k} = {v}"))
                .collect();
            println!("{} {} seed {} {}", r.index, r.folder, r.seed, o.join(", "));
        }
        return Ok(());
    }
    if a.quiet {
        std::env::set_var("SANDING_QUIET", "1");
    }
    let status = if a.status {
        write_status(&batch, &out)?
    } else {
        let opts = BatchOptions {
            jobs: a.jobs,
            threads: a.threads.unwrap_or(0),
            only: a.only,
            cancel: super::stop_token(),
            quiet: a.quiet,
            ranks_per_run: a.ranks_per_run,
        };
        // Under mpirun, rank 0 serves the runs to the other ranks (docs/batch.md).
        super::on_ranks(a.threads, |comm| {
            Ok(sanding::batch::run_batch_on(&batch, &out, &opts, &*comm)?)
        })?
    };
    let count = |f: fn(&Status) -> bool| status.iter().filter(|s| f(s)).count();
    let done = count(|s| *s == Status::Finished);
    let stopped = count(|s| *s == Status::Interrupted);
    let failed = count(|s| matches!(s, Status::Failed(_)));
    println!(
        "{}: {done} of {} runs finished, {stopped} interrupted, {failed} failed{}",
        out.display(),
        status.len(),
        if a.only.is_none() {
            format!("; {}", out.join("batch.csv").display())
        } else {
            String::new()
        }
    );
    for (r, s) in batch.runs.iter().zip(&status) {
        if let Status::Failed(m) = s {
            eprintln!("run {} ({}): {m}", r.index, r.folder);
        }
    }
    if failed > 0 {
        bail!("{failed} run(s) failed");
    }
    if stopped > 0 && a.only.is_none() {
        bail!("stopped with {stopped} run(s) interrupted; run the same command again to continue");
    }
    Ok(())
}
