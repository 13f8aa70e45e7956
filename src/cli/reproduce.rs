//! `sanding reproduce`.
use std::path::PathBuf;

use clap::Args;

/// Run the paper's cases and write a report putting the paper's claims next to ours.
///
/// Each case runs into OUT/CASE/ from its preset; a case already finished there is not run
/// again, so cases run at different times merge into one OUT/report.md. A case stopped by
/// Ctrl-C (or --stop-after) keeps its checkpoint, and the same command continues it where it
/// stopped. Full runs use the paper's specimens and times and take hours; --quick runs
/// reduced, clearly labelled versions in minutes.
///
/// --seeds N or --seed-list make a seed ensemble: the whole reproduction once per seed,
/// each into OUT/seed=K/ with its own report, and OUT/report.md judging each claim on all
/// of them ("holds in k of N seeds"; the rule is stated in the report). With --report-only,
/// the seed folders found under OUT are reported on. --compare OTHER puts two
/// reproductions (two rocks) side by side in OUT/comparison.md.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Reduced versions (small specimens, few iterations).
    #[arg(long)]
    quick: bool,
    /// Output folder.
    #[arg(long, default_value = "reproduction")]
    out: PathBuf,
    /// Only these cases, comma separated (preset names, e.g. twc-dry or
    /// sens-k-sanded,sens-sphere-size); they run in the report's order.
    #[arg(long, value_name = "NAME[,NAME...]")]
    case: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Run only this fraction (0, 1] of each load step's physical time: for cases too long to run
    /// whole. The report labels it and estimates the whole length's run time.
    #[arg(long)]
    fraction: Option<f64>,
    /// Stop the running case with a checkpoint after N flow iterations of its current run,
    /// as Ctrl-C would; the same command without it continues the case.
    #[arg(long, value_name = "N")]
    stop_after: Option<u64>,
    /// Only re-write report.md (and the sweep figures) from the finished cases, after
    /// re-computing their break-derived metrics (failed-zone depth, breakout axis, width,
    /// depth ratio, crack counts) from breaks.csv with this build's definitions.
    #[arg(long)]
    report_only: bool,
    /// Only print the short results table (each checked claim of the paper and its verdict
    /// on the finished cases under OUT, linked to OUT/report.md) that the README shows; for
    /// a seed ensemble under OUT, the seeds each claim holds in and the ensemble's verdict.
    #[arg(long)]
    results_table: bool,
    #[command(flatten)]
    seeds: super::SeedArgs,
    /// Run every case with this material in place of its preset's [material] table: a
    /// named one (`sanding material list`) or a scenario file's [material] table. The report
    /// names it; give it its own --out to keep it beside the Table 2 one.
    #[arg(long, value_name = "NAME|FILE")]
    material: Option<String>,
    /// With --seeds: run this many seeds at once, splitting the threads between them;
    /// results do not depend on it.
    #[arg(long, value_name = "N", default_value_t = 1)]
    jobs: usize,
    /// Runs nothing: writes OUT/comparison.md, each of the paper's claims judged on OUT's
    /// reproduction and on OTHER's (two rocks, say), with what each claim's two verdicts
    /// point to (the rock, the seed, or neither; the rule is stated in the file). With
    /// --results-table, prints its table instead.
    #[arg(long, value_name = "OTHER")]
    compare: Option<PathBuf>,
}

pub fn run(a: ReproduceArgs) -> anyhow::Result<()> {
    if let Some(other) = &a.compare {
        use sanding::reproduce::compare;
        let runs_something = a.quick
            || a.case.is_some()
            || a.fraction.is_some()
            || a.stop_after.is_some()
            || a.report_only
            || a.material.is_some()
            || a.seeds.get()?.is_some();
        anyhow::ensure!(
            !runs_something,
            "--compare runs nothing: it takes --out, the other folder and --results-table only"
        );
        if a.results_table {
            let report = a.out.join("report.md");
            print!(
                "{}",
                compare::comparison_table(&a.out, other, &report.to_string_lossy())?
            );
        } else {
            println!("{}", compare::write_comparison(&a.out, other)?.display());
        }
        return Ok(());
    }
    if a.results_table || a.report_only {
        anyhow::ensure!(
            a.out.is_dir(),
            "--out {}: no such folder; --results-table and --report-only read a reproduction's \
             folder",
            a.out.display()
        );
        // Its report would replace a `report.md` that is not a reproduction's.
        let has_case = sanding::reproduce::CASES
            .iter()
            .any(|c| a.out.join(c.0).is_dir())
            || !sanding::reproduce::ensemble::seed_trees(&a.out).is_empty();
        anyhow::ensure!(
            has_case,
            "--out {}: holds no case of the reproduction (nor seed-K/ folders of one)",
            a.out.display()
        );
    }
    if a.results_table {
        let report = a.out.join("report.md");
        let report = report.to_string_lossy();
        if sanding::reproduce::ensemble::seed_trees(&a.out).is_empty() {
            print!(
                "{}",
                sanding::reproduce::agreement::results_table(&a.out, &report)
            );
        } else {
            print!(
                "{}",
                sanding::reproduce::ensemble::results_table(&a.out, &report)
            );
        }
        return Ok(());
    }
    let seeds = a.seeds.get()?;
    anyhow::ensure!(a.jobs >= 1, "--jobs must be at least 1");
    anyhow::ensure!(a.threads != Some(0), "--threads must be at least 1");
    let ensemble = seeds.is_some() || !sanding::reproduce::ensemble::seed_trees(&a.out).is_empty();
    if a.report_only {
        let p = if ensemble {
            sanding::reproduce::ensemble::write_report(&a.out, a.quick)?
        } else {
            sanding::reproduce::write_report(&a.out, a.quick)?
        };
        println!("{}", p.display());
        agreement_line(&a.out, ensemble);
        return Ok(());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()?;
    let opts = sanding::reproduce::ReproduceOptions {
        quick: a.quick,
        only: a.case,
        fraction: a.fraction,
        stop_after_iterations: a.stop_after,
        cancel: super::stop_token(),
        seed: None,
        jobs: a.jobs,
        material: a
            .material
            .as_deref()
            .map(sanding::scenario::materials::load)
            .transpose()?,
    };
    let report = match &seeds {
        Some(k) => pool.install(|| sanding::reproduce::reproduce_ensemble(&a.out, &opts, k))?,
        None => pool.install(|| sanding::reproduce::reproduce(&a.out, &opts))?,
    };
    println!("{}", report.display());
    agreement_line(&a.out, seeds.is_some());
    Ok(())
}

/// The report's agreement counts, on stderr (stdout carries the report's path).
fn agreement_line(out: &std::path::Path, ensemble: bool) {
    if ensemble {
        let trees = sanding::reproduce::ensemble::seed_trees(out);
        let ts = sanding::reproduce::ensemble::tallies(&trees);
        eprintln!(
            "agreement with the paper on {} seeds: {} (table at the top of the report)",
            trees.len(),
            sanding::reproduce::ensemble::tally_line(&ts)
        );
        return;
    }
    let cs = sanding::reproduce::agreement::checks(out);
    eprintln!(
        "agreement with the paper: {} (table at the top of the report)",
        sanding::reproduce::agreement::tally(&cs)
    );
}
