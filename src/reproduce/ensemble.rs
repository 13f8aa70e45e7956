//! Seed ensembles of the reproduction (`sanding reproduce --seeds N`): the whole
//! reproduction once per seed, each in `OUT/seed=K/` with its own report, and
//! `OUT/report.md` judging each of the paper's claims on all of them.
//!
//! **The rule** (stated in the report): a claim is judged on the seeds whose runs could
//! judge it (`n`, verdict "agrees" or "disagrees" in that seed's own report). It agrees on
//! the ensemble when it holds in at least two thirds of them (`3k ≥ 2n`), disagrees when it
//! holds in at most a third (`3k ≤ n`), and is undecided in between. A verdict that one
//! seed's other outcome would change "turns on one seed", and the report says so; with a
//! single seed every verdict does.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::agreement::{self, Check, Verdict};
use super::{case_runs, summary, value_at, CASES};
use crate::output::plot::{EnsembleSandFigure, Figure};
use crate::run_folder::{RunFolder, RunSummary};
use crate::scenario::run::RunError;

/// The prefix of a seed's folder under an ensemble's output folder.
pub const SEED_PREFIX: &str = "seed=";

/// The seed folders under `out`, `(seed, folder)` in increasing seed.
pub fn seed_trees(out: &Path) -> Vec<(u64, PathBuf)> {
    let mut v: Vec<(u64, PathBuf)> = std::fs::read_dir(out)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| e.path().is_dir())
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let k = name.strip_prefix(SEED_PREFIX)?.parse().ok()?;
                    Some((k, e.path()))
                })
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// A claim's verdict on the ensemble.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnsembleVerdict {
    Agrees,
    Disagrees,
    /// Holds in more than a third and fewer than two thirds of the seeds.
    Undecided,
    /// No seed's runs could judge it.
    NotJudged,
}

impl EnsembleVerdict {
    pub fn label(self) -> &'static str {
        match self {
            Self::Agrees => "agrees",
            Self::Disagrees => "**disagrees**",
            Self::Undecided => "undecided",
            Self::NotJudged => "not judged",
        }
    }
}

/// The rule of the module's documentation: `holds` of `judged` seeds.
pub fn ensemble_verdict(holds: usize, judged: usize) -> EnsembleVerdict {
    assert!(holds <= judged, "{holds} of {judged}");
    if judged == 0 {
        EnsembleVerdict::NotJudged
    } else if 3 * holds >= 2 * judged {
        EnsembleVerdict::Agrees
    } else if 3 * holds <= judged {
        EnsembleVerdict::Disagrees
    } else {
        EnsembleVerdict::Undecided
    }
}

/// Whether one seed's other outcome would change the ensemble's verdict.
pub fn turns_on_one_seed(holds: usize, judged: usize) -> bool {
    let v = ensemble_verdict(holds, judged);
    judged > 0
        && ((holds > 0 && ensemble_verdict(holds - 1, judged) != v)
            || (holds < judged && ensemble_verdict(holds + 1, judged) != v))
}

/// One claim over the seeds: the seed's verdicts in seed order.
#[derive(Clone, Debug)]
pub struct ClaimTally {
    pub case: &'static str,
    pub paper: &'static str,
    pub per_seed: Vec<Verdict>,
}

impl ClaimTally {
    /// (seeds where it holds, seeds that judged it).
    pub fn counts(&self) -> (usize, usize) {
        let k = self
            .per_seed
            .iter()
            .filter(|v| **v == Verdict::Agrees)
            .count();
        let n = k + self
            .per_seed
            .iter()
            .filter(|v| **v == Verdict::Disagrees)
            .count();
        (k, n)
    }

    pub fn verdict(&self) -> EnsembleVerdict {
        let (k, n) = self.counts();
        ensemble_verdict(k, n)
    }
}

/// Every claim of [`agreement::checks`] over the seed trees, in the report's order.
pub fn tallies(trees: &[(u64, PathBuf)]) -> Vec<ClaimTally> {
    let per_tree: Vec<Vec<Check>> = trees.iter().map(|(_, d)| agreement::checks(d)).collect();
    let Some(first) = per_tree.first() else {
        return Vec::new();
    };
    (0..first.len())
        .map(|i| ClaimTally {
            case: first[i].case,
            paper: first[i].paper,
            per_seed: per_tree.iter().map(|cs| cs[i].verdict).collect(),
        })
        .collect()
}

/// "a agree, b disagree, c undecided, d not judged".
pub fn tally_line(ts: &[ClaimTally]) -> String {
    let n = |v: EnsembleVerdict| ts.iter().filter(|t| t.verdict() == v).count();
    format!(
        "{} agree, {} disagree, {} undecided, {} not judged",
        n(EnsembleVerdict::Agrees),
        n(EnsembleVerdict::Disagrees),
        n(EnsembleVerdict::Undecided),
        n(EnsembleVerdict::NotJudged)
    )
}

/// The README's short results table for an ensemble: each claim, in how many seeds it
/// holds and the ensemble's verdict, linked to the case's section of the report at
/// `report` (a path as the README links it).
pub fn results_table(out: &Path, report: &str) -> String {
    let trees = seed_trees(out);
    let ts = tallies(&trees);
    let mut r = format!(
        "**On {} seeds: {}.**\n\n| case | the paper's claim | holds in | verdict |\n|---|---|---|---|\n",
        trees.len(),
        tally_line(&ts)
    );
    for t in &ts {
        let (k, n) = t.counts();
        let one = if turns_on_one_seed(k, n) {
            " (turns on one seed)"
        } else {
            ""
        };
        let _ = writeln!(
            r,
            "| [{}]({report}#{}) | {} | {k} of {n} | {}{one} |",
            t.case,
            t.case,
            t.paper,
            t.verdict().label()
        );
    }
    r
}

/// A figure of a run's summary, as the per-case tables give it.
struct SummaryFigure {
    name: &'static str,
    of: fn(&RunSummary) -> f64,
}

const FIGURES: &[SummaryFigure] = &[
    SummaryFigure {
        name: "produced sand in the flow (g)",
        of: |s| s.produced_mass_g,
    },
    SummaryFigure {
        name: "bonds broken (tension + shear)",
        of: |s| (s.bonds_broken_tension + s.bonds_broken_shear) as f64,
    },
    SummaryFigure {
        name: "bonds broken before the flow",
        of: |s| (s.bonds_broken_tension_preflow + s.bonds_broken_shear_preflow) as f64,
    },
    SummaryFigure {
        name: "deepest failed zone (mm)",
        of: |s| s.metrics.failed_zone_depth_max_mm,
    },
    SummaryFigure {
        name: "flow iterations",
        of: |s| s.flow_iterations as f64,
    },
];

/// (mean, min, max) of finite values.
fn stats(v: &[f64]) -> Option<(f64, f64, f64)> {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        return None;
    }
    let mean = f.iter().sum::<f64>() / f.len() as f64;
    let lo = f.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = f.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some((mean, lo, hi))
}

fn number(x: f64) -> String {
    if !x.is_finite() {
        "—".into()
    } else if x.abs() >= 100.0 || x == x.round() {
        format!("{x:.0}")
    } else {
        format!("{x:.3}")
    }
}

/// A run's produced-sand curve from the start of its flow, if it finished.
fn sand_curve(dir: &Path) -> Option<Vec<(f64, f64)>> {
    let f = RunFolder::open(dir).ok().filter(|f| f.finished())?;
    let t0 = f.flow_start_time_s()?;
    Some(
        f.series()
            .ok()?
            .iter()
            .map(|r| (r.time_s - t0, r.produced_mass_g))
            .collect(),
    )
}

/// The mean of several curves at 200 times up to the shortest curve's end.
fn mean_curve(curves: &[Vec<(f64, f64)>]) -> Vec<(f64, f64)> {
    let end = curves
        .iter()
        .map(|c| c.last().map_or(0.0, |p| p.0))
        .fold(f64::INFINITY, f64::min);
    if curves.is_empty() || end.is_nan() || end <= 0.0 {
        return Vec::new();
    }
    (1..=200)
        .map(|i| {
            let t = end * i as f64 / 200.0;
            let m = curves.iter().map(|c| value_at(c, t)).sum::<f64>() / curves.len() as f64;
            (t, m)
        })
        .collect()
}

/// The section of one case: its ensemble figure and the table of its figures.
fn case_section(out: &Path, trees: &[(u64, PathBuf)], name: &str, fig: &str) -> Option<String> {
    // Each seed's runs of the case (one, or one per sweep value), matched by position: a
    // sweep over the seed itself (the quick blocks' two specimens, seeds 2K − 1 and 2K)
    // names its runs differently in every seed.
    let per_seed: Vec<(u64, Vec<(String, PathBuf)>)> = trees
        .iter()
        .filter_map(|(k, d)| Some((*k, case_runs(d, name)?.1)))
        .collect();
    let n_runs = per_seed.first()?.1.len();
    let mut r = format!("### {name}\n\n{fig}. ");
    let mut groups = Vec::new();
    let mut table =
        String::from("| run | figure | mean | min – max | each seed |\n|---|---|---|---|---|\n");
    for i in 0..n_runs {
        let dirs: Vec<(u64, PathBuf)> = per_seed
            .iter()
            .filter_map(|(k, runs)| Some((*k, runs.get(i)?.1.clone())))
            .collect();
        let label = &per_seed[0].1[i].0;
        let same = per_seed
            .iter()
            .all(|(_, runs)| runs.get(i).is_some_and(|(l, _)| l == label));
        let shown = if label.is_empty() {
            name.to_string()
        } else if same {
            label.clone()
        } else {
            format!("run {} of {n_runs}", i + 1)
        };
        let sums: Vec<(u64, RunSummary)> = dirs
            .iter()
            .filter_map(|(k, d)| Some((*k, summary(d)?)))
            .collect();
        if sums.is_empty() {
            continue;
        }
        for f in FIGURES {
            let v: Vec<f64> = sums.iter().map(|(_, s)| (f.of)(s)).collect();
            let Some((m, lo, hi)) = stats(&v) else {
                continue;
            };
            let each = sums
                .iter()
                .map(|(k, s)| format!("{k}: {}", number((f.of)(s))))
                .collect::<Vec<_>>()
                .join(", ");
            let _ = writeln!(
                table,
                "| {shown} | {} | {} | {} – {} | {each} |",
                f.name,
                number(m),
                number(lo),
                number(hi)
            );
        }
        let curves: Vec<Vec<(f64, f64)>> = dirs.iter().filter_map(|(_, d)| sand_curve(d)).collect();
        if !curves.is_empty() {
            let mean = mean_curve(&curves);
            groups.push((shown, curves, mean));
        }
    }
    let n_seeds = trees.len();
    let _ = write!(r, "Over the {n_seeds} seeds");
    let figure = EnsembleSandFigure {
        groups,
        title: format!("{name} ({fig}): produced sand, {n_seeds} seeds"),
    };
    let drawn = !figure.groups.is_empty()
        && match figure.save(&out.join(format!("{name}-ensemble"))) {
            Ok(_) => true,
            Err(e) => {
                eprintln!("[reproduce] {name}: the ensemble figure was not written: {e}");
                false
            }
        };
    if drawn {
        let _ = write!(
            r,
            " (figure: each seed thin, the mean thick):\n\n![{name}]({name}-ensemble.png)\n\n"
        );
    } else {
        r.push_str(":\n\n");
    }
    r.push_str(&table);
    r.push('\n');
    Some(r)
}

/// The ensemble report's text.
pub fn report_text(out: &Path, quick_mode: bool) -> String {
    let trees = seed_trees(out);
    let seeds: Vec<String> = trees.iter().map(|(k, _)| k.to_string()).collect();
    let ts = tallies(&trees);
    let mut r = format!(
        "# The paper's claims on a seed ensemble{}\n\n{} seeds: {}. Every case ran once per \
         seed K with `run.seed = K`{}; `sanding reproduce --report-only` writes each seed's own report, with its figures, as `seed=K/report.md`.\n\n",
        if quick_mode { " (quick versions)" } else { "" },
        trees.len(),
        seeds.join(", "),
        if quick_mode {
            " (the quick block-iso and block-aniso pool their two specimens, seeds 2K − 1 and 2K)"
        } else {
            ""
        }
    );
    if let Some(m) = trees.iter().find_map(|(_, d)| super::named_material(d)) {
        r.push_str(&super::material_line(&m));
    }
    r.push_str(
        "## Agreement on the ensemble\n\nThe rule: a claim is judged on the seeds whose runs \
         could judge it (n). It **agrees** when it holds in at least two thirds of them \
         (3k ≥ 2n), **disagrees** when it holds in at most a third (3k ≤ n), and is \
         **undecided** in between. Where one seed's other outcome would change the verdict, \
         the note says that it turns on one seed.\n\n",
    );
    let _ = writeln!(r, "**{}** (of {} claims).\n", tally_line(&ts), ts.len());
    r.push_str("| case | the paper's claim | holds in | each seed | verdict | note |\n|---|---|---|---|---|---|\n");
    for t in &ts {
        let (k, n) = t.counts();
        let each = t
            .per_seed
            .iter()
            .zip(&trees)
            .map(|(v, (s, _))| {
                let m = match v {
                    Verdict::Agrees => "✓",
                    Verdict::Disagrees => "✗",
                    Verdict::NotRun => "not run",
                    Verdict::NoData => "no data",
                };
                format!("{s}: {m}")
            })
            .collect::<Vec<_>>()
            .join(", ");
        let note = if turns_on_one_seed(k, n) {
            "turns on one seed"
        } else {
            ""
        };
        let _ = writeln!(
            r,
            "| {} | {} | {k} of {n} | {each} | {} | {note} |",
            t.case,
            t.paper,
            t.verdict().label()
        );
    }
    r.push_str("\n## Each case over the seeds\n\n");
    for (name, fig, _) in CASES {
        if let Some(s) = case_section(out, &trees, name, fig) {
            r.push_str(&s);
        }
    }
    r
}

/// Writes `out/report.md` for the seed trees under `out` (each seed's own report first).
pub fn write_report(out: &Path, quick_mode: bool) -> Result<PathBuf, RunError> {
    for (_, d) in seed_trees(out) {
        super::write_report(&d, quick_mode)?;
    }
    let report = out.join("report.md");
    crate::fsutil::write_atomic(&report, report_text(out, quick_mode).as_bytes())
        .map_err(|e| RunError::Refused(format!("{}: {e}", report.display())))?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_at_small_ensembles() {
        use EnsembleVerdict::*;
        // (holds, judged) → verdict, turns on one seed
        let cases = [
            ((0, 0), NotJudged, false),
            ((1, 1), Agrees, true),
            ((0, 1), Disagrees, true),
            ((2, 2), Agrees, true),
            ((1, 2), Undecided, true),
            ((0, 2), Disagrees, true),
            ((3, 3), Agrees, false),
            ((2, 3), Agrees, true),
            ((1, 3), Disagrees, true),
            ((0, 3), Disagrees, false),
            ((5, 5), Agrees, false),
            ((4, 5), Agrees, true),
            ((3, 5), Undecided, true),
            ((2, 5), Undecided, true),
            ((1, 5), Disagrees, true),
            ((0, 5), Disagrees, false),
        ];
        for ((k, n), v, one) in cases {
            assert_eq!(ensemble_verdict(k, n), v, "{k} of {n}");
            assert_eq!(turns_on_one_seed(k, n), one, "{k} of {n}");
        }
    }

    #[test]
    fn seed_folders_are_found_in_seed_order() {
        let out = std::env::temp_dir().join(format!("sanding-ens-{}", std::process::id()));
        for d in ["seed=10", "seed=2", "seed=x", "other"] {
            std::fs::create_dir_all(out.join(d)).unwrap();
        }
        let t: Vec<u64> = seed_trees(&out).into_iter().map(|x| x.0).collect();
        assert_eq!(t, vec![2, 10]);
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn the_mean_curve_interpolates_each_seed() {
        let a = vec![(1.0, 1.0), (2.0, 2.0)];
        let b = vec![(1.0, 3.0), (4.0, 6.0)];
        let m = mean_curve(&[a, b]);
        assert_eq!(m.len(), 200);
        let (t, v) = m[199];
        assert_eq!(t, 2.0);
        // a: 2 at t = 2; b: 3 + (2 − 1)/(4 − 1)·3 = 4 → mean 3.
        assert!((v - 3.0).abs() < 1e-12);
    }
}
