//! `sanding reproduce`: runs the paper's cases (docs/physics.md §8.1) from the presets,
//! full size or `--quick` (clearly labelled reduced versions), and writes `report.md`
//! putting the paper's claim next to our number for each case. Cases run one at a time may
//! be merged: a case whose folder already holds a `summary.json` is not run again, and an
//! interrupted case (Ctrl-C, which checkpoints) continues from its checkpoint when the same
//! command is run again.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub mod agreement;
pub mod compare;
pub mod ensemble;

use crate::analytical::{AnisotropicInput, KirschInput, OuterStress, RisnesInput};
use crate::run_folder::{RunFolder, RunSummary};
use crate::scenario::presets::preset;
use crate::scenario::run::{resume, run, RunError, RunOptions};
use crate::scenario::{Scenario, ShapeKind, Sweep};

/// The cases of the paper, in the report's order: (preset, figure, the paper's claim).
pub const CASES: &[(&str, &str, &str)] = &[
    ("twc-dry", "Fig. 7", "plastic zone 2.6 mm (Risnes, 60 MPa dry); DEM σθ peak lower and smoother; both → 60 MPa at R0"),
    ("twc-flow", "Fig. 8", "plastic zone grows with flow at P0 = 10 MPa (Risnes ≈ 3.1 mm effective / 2.8 mm total reading)"),
    ("block-iso", "Fig. 14a-b, 16", "uniform circular breakout; plastic thickness 3 mm DEM vs 2.6 mm analytical"),
    ("block-aniso", "Fig. 14c-d, 16", "V-shaped breakout along σh, 8 mm DEM (the paper's 7 mm analytical cannot be reproduced, docs/physics.md §7.3); slightly more sand than isotropic"),
    ("block-pressure-series", "Fig. 17", "produced mass grows with P0, with a jump from 10 to 15 MPa"),
    ("step-rate-58", "Fig. 18, 20", "sanding onset at σ' = 30 MPa; massive sanding at 58/20 MPa"),
    ("step-rate-65", "Fig. 19, 20", "much less sanding at 65/1 MPa than at 58/20"),
    ("sens-dem-steps", "Fig. 12", "sanding curves converge near 10,000 DEM steps per iteration; total mass the same"),
    ("sens-k-sanded", "Fig. 13", "insensitive to the sanded-zone permeability above 50 D"),
    ("sens-sphere-size", "§4.2", "results need ≥ 6 balls per sphere; 1.6 × block length adopted"),
];

/// The seeds of the two specimens a quick breakout case (block-iso, block-aniso) pools when
/// its scenario has seed `k`: 2k − 1 and 2k (1 and 2 for the presets' seed 1). Cracks
/// cluster, so one specimen's split between the σh and σ_H quadrants is noisy; and the
/// ensembles of different seeds share no specimen.
pub fn quick_breakout_seeds(k: u64) -> [i64; 2] {
    let k = k as i64;
    [2 * k - 1, 2 * k]
}

/// The reduced version of a case for `--quick`: smaller specimens (40 × 40 × 10 mm blocks
/// with a 6 mm hole; 50 × 50 × 15 mm with the paper's 8 mm hole and two seeds for the
/// breakout-shape cases block-iso and block-aniso; R 30 × 8 mm cylinders with a 6 mm hole),
/// a coarse grid with ≥ 6 balls per block, the paper's drilling (10 stages × 2,000 steps),
/// 1,500 DEM steps per iteration and at most a few iterations per load step. Same
/// micro-properties.
pub fn quick(mut s: Scenario) -> Scenario {
    let breakout_case = matches!(s.run.name.as_str(), "block-iso" | "block-aniso");
    let sp = &mut s.specimen;
    s.loading.hole_radius_mm = 6.0;
    match sp.shape {
        ShapeKind::Box if breakout_case => {
            sp.size_x_mm = 50.0;
            sp.size_y_mm = 50.0;
            sp.size_z_mm = 15.0;
            s.flow.outer_radius_mm = 22.0;
            s.loading.hole_radius_mm = 8.0;
            s.sweep = Some(Sweep {
                key: "run.seed".into(),
                values: quick_breakout_seeds(s.run.seed)
                    .iter()
                    .map(|&v| v.into())
                    .collect(),
            });
        }
        ShapeKind::Box => {
            sp.size_x_mm = 40.0;
            sp.size_y_mm = 40.0;
            sp.size_z_mm = 10.0;
            s.flow.outer_radius_mm = 18.0;
        }
        ShapeKind::Cylinder => {
            sp.radius_mm = 30.0;
            sp.height_mm = 8.0;
            s.flow.outer_radius_mm = 30.0;
        }
    }
    sp.generation_friction = Some(0.05);
    s.loading.drill_stages = 10;
    s.loading.drill_steps_per_stage = 2000;
    s.loading.max_steps = 40_000;
    s.loading.preflow_steps = 500;
    s.flow.nr = 3;
    s.flow.ntheta = 8;
    s.flow.nz = 1;
    s.flow.dem_steps_per_iteration = match s.sweep.as_ref().map(|w| w.key.as_str()) {
        Some("flow.dem_steps_per_iteration") => s.flow.dem_steps_per_iteration,
        _ => 1500,
    };
    if let Some(w) = &mut s.sweep {
        if w.key == "flow.dem_steps_per_iteration" {
            w.values = vec![500.into(), 1000.into(), 1500.into(), 3000.into()];
        }
    }
    for st in &mut s.schedule {
        st.max_time_s = st.max_time_s.min(4.5e-4);
        st.min_iterations = 1;
    }
    s.output.vtk_every = 0;
    s.run.name = format!("{} (quick)", s.run.name);
    s
}

/// Sub-folder of the output folder that holds the prepared specimens shared by cases at one
/// stress state ([`crate::scenario::cache`]): the block cases at 60/60 MPa and the five runs
/// of the outer-pressure series each prepare their specimen once.
pub const SPECIMEN_CACHE: &str = "specimen-cache";

/// What `sanding reproduce` runs.
#[derive(Debug, Clone, Default)]
pub struct ReproduceOptions {
    /// Reduced versions ([`quick`]).
    pub quick: bool,
    /// Only these cases (comma separated preset names), in the report's order.
    pub only: Option<String>,
    /// Fraction (0, 1] of each load step's physical time (`max_time_s`) to run, for full cases
    /// too long to run whole. The report labels the fraction and says what the
    /// whole length would take at the measured speed. `None` = the paper's full time.
    pub fraction: Option<f64>,
    /// Stop with a checkpoint after this many flow iterations in total of the current run
    /// (as Ctrl-C would); running again without it continues ([`case_state`]).
    pub stop_after_iterations: Option<u64>,
    /// The stop request, handed to each case's run.
    pub cancel: crate::cancel::Cancel,
    /// Every case's `run.seed` (`None`: the presets' own, 1).
    pub seed: Option<u64>,
    /// Every case's `[material]` (`None`: the presets' own, Table 2).
    pub material: Option<crate::scenario::MaterialSection>,
    /// Seeds of an ensemble run at once (0 or 1: one after another), each with its share
    /// of the calling pool's threads. Results do not depend on it.
    pub jobs: usize,
}

/// Runs the chosen cases into `out/CASE/` and writes `out/report.md`.
pub fn reproduce(out: &Path, o: &ReproduceOptions) -> Result<PathBuf, RunError> {
    let chosen: Option<Vec<&str>> = o
        .only
        .as_deref()
        .map(|c| c.split(',').map(str::trim).collect());
    for c in chosen.iter().flatten() {
        if !CASES.iter().any(|k| k.0 == *c) {
            return Err(RunError::Refused(format!(
                "--case: no case {c:?}; cases: {}",
                CASES.iter().map(|k| k.0).collect::<Vec<_>>().join(", ")
            )));
        }
    }
    if let Some(f) = o.fraction {
        if !(f > 0.0 && f <= 1.0) {
            return Err(RunError::Refused(format!(
                "--fraction {f}: must be in (0, 1]"
            )));
        }
    }
    std::fs::create_dir_all(out)
        .map_err(|e| RunError::Refused(format!("{}: {e}", out.display())))?;
    for (name, _, _) in CASES {
        if chosen.as_ref().is_some_and(|c| !c.contains(name)) {
            continue;
        }
        let dir = out.join(name);
        let mut s = Scenario::from_toml(preset(name).expect("every case has a preset"))?;
        if let Some(k) = o.seed {
            s.run.seed = k;
        }
        if let Some(m) = &o.material {
            s.material = m.clone();
        }
        if o.quick {
            s = quick(s);
        }
        let full_time: f64 = s.schedule.iter().map(|st| st.max_time_s).sum();
        if let Some(f) = o.fraction.filter(|&f| f < 1.0) {
            for st in &mut s.schedule {
                st.max_time_s *= f;
            }
            s.run.name = format!("{} (fraction {f})", s.run.name);
        }
        let state = case_state(&dir, &s);
        if state == CaseState::Done {
            // Its runs finished before this call (`sanding run` or `resume`, one at a time):
            // the time is theirs.
            if !dir.join("run_time_s.txt").exists() {
                let seconds = runs_wall_time(&dir);
                write_case_file(&dir.join("run_time_s.txt"), &format!("{seconds:.1}\n"))?;
            }
            continue;
        }
        if state == CaseState::Foreign {
            let d = dir.display();
            return Err(RunError::Refused(format!(
                "{name}: {d} holds an unfinished run of another scenario (its scenario.toml is \
                 not this case's: another --fraction, --quick, --material or seed, or another \
                 build); continue it with `sanding resume {d}`, or move it away, and run again"
            )));
        }
        if state == CaseState::Other && dir.exists() {
            // A run that stopped before its first checkpoint: cleared under its lock, so a
            // process still preparing it is not cut short.
            crate::scenario::run::clear_unstarted(&dir)?;
        }
        let t = Instant::now();
        let opts = RunOptions {
            specimen_cache: Some(out.join(SPECIMEN_CACHE)),
            stop_after_iterations: o.stop_after_iterations,
            cancel: o.cancel.clone(),
            ..RunOptions::default()
        };
        let result = if state == CaseState::Interrupted {
            if std::env::var_os("SANDING_QUIET").is_none() {
                eprintln!("[reproduce] {name}: continuing from its checkpoint");
            }
            // Only the previous checkpoint is left after a stop between a save's renames.
            let (newest, previous) = crate::scenario::checkpoint::paths(&dir);
            let checkpoint = if !newest.exists() && previous.exists() {
                crate::scenario::checkpoint::Which::Previous
            } else {
                crate::scenario::checkpoint::Which::Newest
            };
            resume(&dir, &RunOptions { checkpoint, ..opts })
        } else {
            run(&s, &dir, &opts)
        };
        match result {
            Err(RunError::Interrupted { iteration, .. }) => {
                return Err(RunError::Refused(format!(
                    "{name}: interrupted at flow iteration {iteration}; the state is saved in {}: \
                     run the same `sanding reproduce` command again to continue",
                    dir.display()
                )))
            }
            r => r?,
        };
        // The run's own wall time (kept across an interruption by the checkpoint) when the
        // case was resumed; otherwise this call's, which includes writing its outputs.
        let seconds = if state == CaseState::Interrupted {
            runs_wall_time(&dir)
        } else {
            t.elapsed().as_secs_f64()
        };
        write_case_file(&dir.join("run_time_s.txt"), &format!("{seconds:.1}\n"))?;
        if let Some(f) = o.fraction.filter(|&f| f < 1.0) {
            write_case_file(
                &dir.join("fraction.json"),
                &format!("{{\"fraction\": {f}, \"full_time_s\": {full_time}}}\n"),
            )?;
        }
    }
    write_report(out, o.quick)
}

/// The reproduction once per seed, each into `out/seed=K/` (a finished case is not run
/// again, an interrupted one continues), then `out/report.md` judging the claims on the
/// ensemble ([`ensemble`]).
pub fn reproduce_ensemble(
    out: &Path,
    o: &ReproduceOptions,
    seeds: &[u64],
) -> Result<PathBuf, RunError> {
    if seeds.is_empty() {
        return Err(RunError::Refused("--seeds: give at least one seed".into()));
    }
    let mut seen = std::collections::BTreeSet::new();
    if let Some(d) = seeds.iter().find(|k| !seen.insert(**k)) {
        return Err(RunError::Refused(format!(
            "--seed-list: seed {d} is given twice"
        )));
    }
    if let Some(z) = seeds.iter().find(|k| **k == 0) {
        return Err(RunError::Refused(format!(
            "--seed-list: seeds are at least 1 (got {z})"
        )));
    }
    let one = |k: u64| {
        let tree = out.join(format!("{}{k}", ensemble::SEED_PREFIX));
        if std::env::var_os("SANDING_QUIET").is_none() {
            eprintln!("[reproduce] seed {k} into {}", tree.display());
        }
        let ok = ReproduceOptions {
            seed: Some(k),
            ..o.clone()
        };
        reproduce(&tree, &ok).map(|_| ())
    };
    // Seeds share one queue (`batch::run_queue`), each with its share of the threads; the
    // first error stops the others from taking a new seed.
    let first_error = std::sync::Mutex::new(None);
    crate::batch::run_queue(
        seeds.len(),
        o.jobs,
        rayon::current_num_threads(),
        || o.cancel.is_requested() || first_error.lock().expect("not poisoned").is_some(),
        |i| {
            if let Err(e) = one(seeds[i]) {
                first_error.lock().expect("not poisoned").get_or_insert(e);
            }
        },
    )
    .map_err(|e| RunError::Refused(e.to_string()))?;
    if let Some(e) = first_error.into_inner().expect("not poisoned") {
        return Err(e);
    }
    ensemble::write_report(out, o.quick)
}

/// Writes one of a case's small record files (`run_time_s.txt`, `fraction.json`) atomically.
fn write_case_file(path: &Path, text: &str) -> Result<(), RunError> {
    crate::fsutil::write_atomic(path, text.as_bytes())
        .map_err(|e| RunError::Refused(format!("{}: {e}", path.display())))
}

/// What `sanding reproduce` finds in a case's folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaseState {
    /// Finished: `summary.json` (every run of a sweep).
    Done,
    /// A run of this very scenario (same `scenario.toml`) stopped with a checkpoint, or a
    /// sweep of it with some runs finished or checkpointed: `sanding resume` continues it.
    Interrupted,
    /// A checkpoint or a finished sweep run of another scenario: refused, never removed.
    Foreign,
    /// Absent, or a run that stopped before its first checkpoint: cleared and run afresh.
    Other,
}

/// The state of case folder `dir` for scenario `s`.
pub fn case_state(dir: &Path, s: &Scenario) -> CaseState {
    if dir.join("summary.json").exists() || sweep_done(dir) {
        return CaseState::Done;
    }
    let same = std::fs::read_to_string(dir.join("scenario.toml")).is_ok_and(|t| t == s.to_toml());
    let checkpointed = |d: &Path| {
        let (newest, previous) = crate::scenario::checkpoint::paths(d);
        newest.exists() || previous.exists()
    };
    let started = |d: &Path| checkpointed(d) || d.join("summary.json").exists();
    let resumable = checkpointed(dir) || sub_runs(dir).iter().any(|d| started(d));
    match (resumable, same) {
        (true, true) => CaseState::Interrupted,
        (true, false) => CaseState::Foreign,
        (false, _) => CaseState::Other,
    }
}

/// Draws the sweep figures ([`sweep_figures`]) and writes `out/report.md` from the finished
/// cases (`sanding reproduce` and `--report-only`).
pub fn write_report(out: &Path, quick_mode: bool) -> Result<PathBuf, RunError> {
    reanalyse_all(out)?;
    sweep_figures(out)?;
    let report = out.join("report.md");
    crate::fsutil::write_atomic(&report, report_text(out, quick_mode).as_bytes())
        .map_err(|e| RunError::Refused(format!("{}: {e}", report.display())))?;
    Ok(report)
}

/// Brings the break-derived metrics of every finished run under `out` (a case folder, or a
/// run of a sweep) up to this build's definitions ([`crate::scenario::reanalyse::reanalyse`]), so
/// that cases run by different builds are compared on one footing. Returns how many runs
/// changed.
pub fn reanalyse_all(out: &Path) -> Result<usize, RunError> {
    let mut changed = 0;
    for case in sub_runs(out) {
        let runs = if case.join("summary.json").exists() {
            vec![case]
        } else {
            sub_runs(&case)
        };
        for d in runs {
            if !d.join("summary.json").exists()
                || !crate::output::table::csv_exists(&d.join("breaks.csv"))
                || !d.join("scenario.toml").exists()
            {
                continue;
            }
            let scn = RunFolder::open(&d)?.scenario()?;
            changed += crate::scenario::reanalyse::reanalyse(&scn, &d)? as usize;
        }
    }
    Ok(changed)
}

/// The run folders of a sweep case (its sub-folders, sorted).
fn sub_runs(dir: &Path) -> Vec<PathBuf> {
    let mut subs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_dir())
                .collect()
        })
        .unwrap_or_default();
    subs.sort();
    subs
}

/// The wall time of case folder `dir` from its runs' own `summary.json` (`wall_time_s`,
/// which a checkpoint carries across an interruption): the run's, or the sum over a
/// sweep's runs.
fn runs_wall_time(dir: &Path) -> f64 {
    sub_runs(dir)
        .iter()
        .chain(std::iter::once(&dir.to_path_buf()))
        .filter_map(|d| Some(summary(d)?.wall_time_s))
        .sum()
}

fn sweep_done(dir: &Path) -> bool {
    let subs = sub_runs(dir);
    !subs.is_empty() && subs.iter().all(|d| d.join("summary.json").exists())
}

/// The V-shape counts of a case pooled over its runs (a seed sweep, or one run):
/// (cracks in the σh quadrants, cracks in the σ_H quadrants, (n_h + 1)/(n_H + 1)), see
/// [`crate::output::breakout::v_shape_ratio`]. `None` until every run has finished.
pub fn pooled_v_shape(dir: &Path) -> Option<(usize, usize, f64)> {
    let dirs = if dir.join("summary.json").exists() {
        vec![dir.to_path_buf()]
    } else {
        sub_runs(dir)
    };
    let (mut h, mut big) = (0, 0);
    for d in &dirs {
        let m = summary(d)?.metrics;
        h += m.breaks_near_sigma_h;
        big += m.breaks_near_sigma_big_h;
    }
    (!dirs.is_empty()).then(|| (h, big, crate::output::breakout::v_shape_ratio(h, big)))
}

/// Fig. 17: whether the produced mass rises with P0, and the step from 10 to 15 MPa against
/// the one before it.
fn p0_series_line(runs: &[(String, PathBuf)]) -> Option<String> {
    let pts = p0_masses(runs)?;
    let rising = pts.windows(2).all(|w| w[1].1 > w[0].1);
    let mass = |p: f64| pts.iter().find(|x| x.0 == p).map(|x| x.1);
    let jump = match (mass(5.0), mass(10.0), mass(15.0)) {
        (Some(a), Some(b), Some(c)) => format!(
            " From 10 to 15 MPa the mass grows × {:.2} ({:+.3} g), from 5 to 10 MPa × {:.2} ({:+.3} g).",
            c / b,
            c - b,
            b / a,
            b - a
        ),
        _ => String::new(),
    };
    // Whether sanding has stopped: the mass produced in the second half of each run.
    let late: Vec<String> = sweep_curves(runs)
        .iter()
        .filter_map(|c| {
            let (t_end, m_end) = *c.points.last()?;
            let m_half = c
                .points
                .iter()
                .take_while(|p| p.0 <= 0.5 * t_end)
                .last()
                .map_or(0.0, |p| p.1);
            Some(format!("{} MPa: {:.3} g", c.value, m_end - m_half))
        })
        .collect();
    let late = if late.is_empty() {
        String::new()
    } else {
        format!(
            " Produced in the second half of the flow time (from the last record at or before \
             its midpoint to the end): {}.",
            late.join(", ")
        )
    };
    // How long each run took to settle (the paper: the steady-state time grows above 10 MPa).
    let mut rule = (0, 0.0);
    let mut settle: Vec<(f64, String)> = runs
        .iter()
        .filter_map(|(label, d)| {
            let p0 = label.strip_prefix("p0_mpa=")?;
            let key: f64 = p0.parse().ok()?;
            let f = RunFolder::open(d).ok()?;
            let s = f.scenario().ok()?;
            let limit: f64 = s.schedule.iter().map(|st| st.max_time_s).sum();
            let v = f.summary().ok()?;
            let its = v.flow_iterations;
            let t0 = f.flow_start_time_s()?;
            let t = v.simulated_time_s - t0;
            let dt_it = v.dt_s * s.flow.dem_steps_per_iteration as f64;
            rule = (s.flow.steady_iterations, s.flow.steady_mass_tolerance);
            let text = if t < limit - 0.5 * dt_it {
                format!(
                    "{p0} MPa: steady after {its} iterations ({:.1} ms)",
                    1e3 * t
                )
            } else {
                format!(
                    "{p0} MPa: not steady in its {:.0} ms ({its} iterations)",
                    1e3 * limit
                )
            };
            Some((key, text))
        })
        .collect();
    settle.sort_by(|a, b| a.0.total_cmp(&b.0));
    let settle: Vec<String> = settle.into_iter().map(|x| x.1).collect();
    let settle = if settle.is_empty() {
        String::new()
    } else {
        format!(
            " Length of each run (steady: {} iterations in a row each adding at most {} % to \
             the produced mass, with the blocks unchanged within tolerance): {}.",
            rule.0,
            100.0 * rule.1,
            settle.join(", ")
        )
    };
    Some(format!(
        "Produced mass against P0: {} ({}).{jump}{late}{settle}",
        if rising {
            "rises at every step"
        } else {
            "does **not** rise at every step"
        },
        pts.iter()
            .map(|(p, m)| format!("{p} MPa: {m:.3} g"))
            .collect::<Vec<_>>()
            .join(", ")
    ))
}

/// (P0 MPa, produced mass g) of each run of the outer-pressure series, by P0; `None` until
/// every run has finished.
fn p0_masses(runs: &[(String, PathBuf)]) -> Option<Vec<(f64, f64)>> {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for (label, d) in runs {
        let p0: f64 = label.strip_prefix("p0_mpa=")?.parse().ok()?;
        pts.push((p0, summary(d)?.produced_mass_g));
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    Some(pts)
}

/// The spread of a set of values: (max − min)/((max + min)/2), 0 for one value.
fn spread(m: &[f64]) -> f64 {
    let lo = m.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = m.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (hi - lo) / (0.5 * (hi + lo)).max(1e-12)
}

/// Fig. 18: the produced mass during each stress level of a step-rate schedule, and within
/// it during each P0 step, from `series.csv` (the mass at a step's last record less the
/// mass at the step before's), so that where sanding takes off can be read against the
/// paper's onset at σ' = 30 MPa. The first grain's load step is given too.
fn onset_line(s: &Scenario, dir: &Path) -> Option<String> {
    let v = summary(dir)?;
    let spans = agreement::spans(&agreement::records(dir)?);
    /// (σ'H/σ'h label, level mass g, [(P0 MPa, step mass g)]).
    type Level = (String, f64, Vec<(f64, f64)>);
    let mut levels: Vec<Level> = Vec::new();
    for sp in &spans {
        let st = &s.schedule[sp.k];
        let f = |x: Option<f64>| x.map_or("—".to_string(), |x| format!("{x}"));
        let key = format!("{}/{}", f(st.sigma_h_max_mpa), f(st.sigma_h_min_mpa));
        match levels.last_mut() {
            Some(l) if l.0 == key => {
                l.1 += sp.mass;
                l.2.push((st.p0_mpa, sp.mass));
            }
            _ => levels.push((key, sp.mass, vec![(st.p0_mpa, sp.mass)])),
        }
    }
    let first = v
        .metrics
        .onset_load_step
        .map_or("none".to_string(), |k| format!("load step {k}"));
    let lo = spans.iter().map(|x| x.iterations).min().unwrap_or(0);
    let hi = spans.iter().map(|x| x.iterations).max().unwrap_or(0);
    Some(format!(
        "Produced mass per stress level σ'H/σ'h MPa, and in it per P0 step (MPa: g) (paper: onset \
         at σ' = 30 MPa, massive at the last): {}. First produced grain: {first} of {}. Coupling \
         iterations per load step: {} (a load step ends when steady, {} consecutive iterations \
         within tolerance, or at its time limit).",
        levels
            .iter()
            .map(|(k, m, steps)| format!(
                "{k}: {m:.3} g ({})",
                steps
                    .iter()
                    .map(|(p, x)| format!("{p}: {x:.3}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
            .collect::<Vec<_>>()
            .join("; "),
        s.schedule.len(),
        if lo == hi {
            format!("{lo}")
        } else {
            format!("{lo}–{hi}")
        },
        s.flow.steady_iterations
    ))
}

/// One finished run of a sweep: its cumulative produced sand against flow time.
pub(crate) struct SweepCurve {
    /// The swept value as in the run's folder name (`k_sanded_darcy=50.0` → `50.0`).
    pub value: String,
    /// The legend label, `key = value`.
    pub label: String,
    /// The run's folder.
    pub dir: PathBuf,
    /// (flow time s, produced mass g) per record of `series.csv`.
    pub points: Vec<(f64, f64)>,
}

/// Cumulative produced sand against flow time for each finished run of a sweep. Flow time
/// starts at the first iteration's start (its end time less `dem_steps_per_iteration` × its
/// Δt), so runs with different Δt line up.
pub(crate) fn sweep_curves(runs: &[(String, PathBuf)]) -> Vec<SweepCurve> {
    let mut out = Vec::new();
    for (label, d) in runs {
        let Some(f) = RunFolder::open(d).ok().filter(|f| f.finished()) else {
            continue;
        };
        let Ok(rows) = f.series() else {
            continue;
        };
        // Each run's own scenario: the swept value may be the steps per iteration.
        let Some(t0) = f.flow_start_time_s() else {
            continue;
        };
        out.push(SweepCurve {
            value: label
                .split_once('=')
                .map_or(label.as_str(), |x| x.1)
                .to_string(),
            label: label.replace('=', " = "),
            dir: d.clone(),
            points: rows
                .iter()
                .map(|r| (r.time_s - t0, r.produced_mass_g))
                .collect(),
        });
    }
    out
}

/// Draws `CASE/sand-sweep.png` (and `.svg`) for every sweep case with two or more finished
/// runs: the paper's Fig. 12, 13 and 17 (produced sand against time, one curve per value).
pub fn sweep_figures(out: &Path) -> Result<Vec<PathBuf>, RunError> {
    use crate::output::plot::{Figure, SweepSandFigure};
    let mut made = Vec::new();
    for (name, fig, _) in CASES {
        let dir = out.join(name);
        let Some(s) = RunFolder::open(&dir).and_then(|f| f.scenario()).ok() else {
            continue;
        };
        let Some(w) = &s.sweep else { continue };
        let runs: Vec<(String, PathBuf)> = s
            .expand()?
            .into_iter()
            .map(|(sub, _)| (sub.clone(), dir.join(sub)))
            .collect();
        let curves = sweep_curves(&runs);
        if curves.len() < 2 {
            continue;
        }
        let f = SweepSandFigure {
            runs: curves.into_iter().map(|c| (c.label, c.points)).collect(),
            title: format!(
                "{name} ({fig}): sand per {}",
                w.key.rsplit('.').next().unwrap_or(&w.key)
            ),
        };
        made.extend(f.save(&dir.join("sand-sweep"))?);
    }
    Ok(made)
}

/// The sensitivity studies (Fig. 12, 13, §4.2): produced mass per value and its spread,
/// and for the sphere-size study the balls per measurement sphere.
fn sensitivity_line(key: &str, runs: &[(String, PathBuf)]) -> Option<String> {
    let mut pts: Vec<(String, f64, RunSummary)> = Vec::new();
    for (label, d) in runs {
        let v = summary(d)?;
        let value = label
            .split_once('=')
            .map_or(label.as_str(), |x| x.1)
            .to_string();
        pts.push((value, v.produced_mass_g, v));
    }
    let all: Vec<f64> = pts.iter().map(|x| x.1).collect();
    let masses = pts
        .iter()
        .map(|(k, m, _)| format!("{k}: {m:.3} g"))
        .collect::<Vec<_>>()
        .join(", ");
    let mut line = format!(
        "Produced mass per value of `{key}`: {masses}; spread (max − min)/((max + min)/2) {:.1} %.",
        100.0 * spread(&all)
    );
    // The runs end at different flow times (whole iterations): compare them at the shortest.
    let curves = sweep_curves(runs);
    if let Some(t) = curves
        .iter()
        .filter_map(|c| c.points.last().map(|p| p.0))
        .reduce(f64::min)
    {
        let _ = write!(
            line,
            " At the common flow time {t:.5} s (the shortest run's end; linear between records): {}.",
            curves
                .iter()
                .map(|c| format!("{}: {:.3} g", c.value, value_at(&c.points, t)))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    match key {
        "flow.k_sanded_darcy" => {
            let above: Vec<f64> = pts
                .iter()
                .filter(|p| p.0.parse::<f64>().is_ok_and(|k| k >= 50.0))
                .map(|p| p.1)
                .collect();
            if above.len() >= 2 {
                let _ = write!(
                    line,
                    " For k ≥ 50 D (the paper: insensitive there) the spread is {:.1} %.",
                    100.0 * spread(&above)
                );
            }
        }
        "flow.sphere_sizing" => {
            let counts = pts
                .iter()
                .map(|(k, _, v)| {
                    format!(
                        "{k}: min {}, median {}",
                        int(v.sphere_balls_min),
                        v.sphere_balls_median
                            .map_or("—".into(), |x| format!("{x:.0}"))
                    )
                })
                .collect::<Vec<_>>()
                .join("; ");
            let _ = write!(
                line,
                " Balls per measurement sphere at the end of the run (the paper asks for ≥ 6; spheres at the hole lose balls to production): {counts}."
            );
        }
        _ => {}
    }
    Some(line)
}

/// The value at `t` of a curve of (time, value) points in increasing time that starts from
/// (0, 0): linear between points, the last value after the last point.
fn value_at(pts: &[(f64, f64)], t: f64) -> f64 {
    let mut prev = (0.0, 0.0);
    for &p in pts {
        if p.0 >= t {
            let f = if p.0 > prev.0 {
                (t - prev.0) / (p.0 - prev.0)
            } else {
                1.0
            };
            return prev.1 + f * (p.1 - prev.1);
        }
        prev = p;
    }
    prev.1
}

/// (fraction run, the paper's flow time per run s) of a case folder run with `--fraction`.
fn fraction(dir: &Path) -> Option<(f64, f64)> {
    #[derive(serde::Deserialize)]
    struct Fraction {
        fraction: f64,
        full_time_s: f64,
    }
    let f: Fraction =
        serde_json::from_str(&std::fs::read_to_string(dir.join("fraction.json")).ok()?).ok()?;
    Some((f.fraction, f.full_time_s))
}

/// A case's scenario (its `scenario.toml` under `out`) and its run folders: one, or one per
/// value of its sweep, labelled `key=value`.
fn case_runs(out: &Path, name: &str) -> Option<(Scenario, Vec<(String, PathBuf)>)> {
    let dir = out.join(name);
    let s = RunFolder::open(&dir).ok()?.scenario().ok()?;
    let runs = match s.expand() {
        Ok(v) if s.sweep.is_some() => v
            .into_iter()
            .map(|(sub, _)| (sub.clone(), dir.join(sub)))
            .collect(),
        _ => vec![(String::new(), dir)],
    };
    Some((s, runs))
}

/// The named material (`--material NAME`) the cases under `out` ran with, if any.
fn named_material(out: &Path) -> Option<String> {
    CASES
        .iter()
        .find_map(|(name, _, _)| case_runs(out, name))
        .and_then(|(s, _)| s.material.preset)
}

/// The reports' line naming the material that replaced the presets' own.
fn material_line(m: &str) -> String {
    format!(
        "**Material: `{m}`** (`sanding material show {m}`), in place of the presets' own \
         `[material]` tables.\n\n"
    )
}

/// For a case run for a fraction of its physical time: the label and what the whole length
/// would take at the flow phase's measured speed (steps per wall-clock second).
fn fraction_line(dir: &Path, runs: &[(String, PathBuf)]) -> Option<String> {
    let (frac, full) = fraction(dir)?;
    let (mut wall, mut steps, mut dt) = (0.0, 0.0, 0.0);
    for (_, d) in runs {
        let v = summary(d)?;
        wall += v.flow_wall_time_s?;
        steps += v.flow_steps? as f64;
        dt = v.dt_s;
    }
    let n = runs.len() as f64;
    let sps = steps / wall.max(1e-9);
    let full_steps = n * full / dt.max(1e-30);
    Some(format!(
        "**Fraction run: {frac}** of the paper's {} s of flow per run ({:.4} s). At the measured \
         {sps:.0} DEM steps/s of the coupled phase (Δt {dt:.2e} s), the whole length would take \
         {:.1} h of flow ({:.2e} steps) for this case.",
        (full * 1e9).round() / 1e9,
        frac * full,
        full_steps / sps / 3600.0,
        full_steps
    ))
}

/// A run folder's `summary.json`, `None` if absent or unreadable.
fn summary(dir: &Path) -> Option<RunSummary> {
    RunFolder::open(dir).ok()?.summary().ok()
}

fn int<T: std::fmt::Display>(x: Option<T>) -> String {
    x.map_or("—".into(), |x| x.to_string())
}

fn num(x: impl Into<Option<f64>>) -> String {
    match x.into() {
        Some(x) => format!("{x:.3}"),
        None => "—".into(),
    }
}

/// The macro-properties Table 2's micro-properties actually give: the Mohr–Coulomb fit of the
/// full-size virtual triaxial envelope (Ø 25 × 50 mm, σ3 = 0/5/10/20 MPa) committed in
/// `docs/lab/envelope.json` (`sanding lab envelope --out docs/lab` regenerates it). Risnes
/// with these is the like-for-like check of the DEM (same material); Risnes with Table 1's
/// c = 4.3 MPa, φ = 46.5° is the paper's comparison.
const TABLE2_ENVELOPE: &str = include_str!("../../docs/lab/envelope.json");

/// `TABLE2_ENVELOPE` read as the lab's own type.
fn table2_envelope() -> crate::lab::EnvelopeResult {
    serde_json::from_str(TABLE2_ENVELOPE).expect("docs/lab/envelope.json is an envelope")
}

/// (cohesion MPa, friction angle °) of `TABLE2_ENVELOPE`.
pub fn table2_strength() -> (f64, f64) {
    let f = table2_envelope()
        .fit
        .expect("docs/lab/envelope.json has a Mohr–Coulomb fit");
    (f.cohesion_mpa, f.friction_angle_deg)
}

/// The unconfined compressive strength (MPa) of the rock Table 2's micro-properties make: the
/// σ3 = 0 test of `TABLE2_ENVELOPE`.
pub fn table2_ucs() -> Option<f64> {
    table2_envelope()
        .tests
        .iter()
        .find(|t| t.confining_mpa == 0.0)
        .map(|t| t.peak_stress_mpa)
}

/// The record of the calibrated Castlegate material (`src/scenario/materials/castlegate.toml`):
/// `sanding lab calibrate` on three full-size seeds, committed in
/// `docs/lab/castlegate/calibration.json` (docs/lab.md).
const CASTLEGATE_CALIBRATION: &str = include_str!("../../docs/lab/castlegate/calibration.json");

/// (cohesion MPa, friction angle °) of the calibrated Castlegate: the seed means of the
/// evaluation of `CASTLEGATE_CALIBRATION` whose material was kept.
pub fn castlegate_strength() -> (f64, f64) {
    let cal: crate::lab::Calibration = serde_json::from_str(CASTLEGATE_CALIBRATION)
        .expect("docs/lab/castlegate/calibration.json is a calibration record");
    let m = cal
        .evaluations
        .iter()
        .find(|e| e.material == cal.material)
        .expect("the record holds the kept material's evaluation")
        .measured;
    (m[3], m[4])
}

/// The strength `(c MPa, φ °)` of the material a case ran with, as its lab record gives it,
/// and how the report names it: the calibrated Castlegate's for `--material castlegate`,
/// else Table 2's (the presets' own material; a material given as a file has no record,
/// and is compared with Table 2's, so named).
pub fn run_material_strength(s: &Scenario) -> (&'static str, (f64, f64)) {
    match s.material.preset.as_deref() {
        Some("castlegate") => ("the calibrated Castlegate's", castlegate_strength()),
        _ => ("Table 2's DEM material's", table2_strength()),
    }
}

/// The strengths the report's analytical lines use, labelled: Table 1's, the envelope fit
/// of the DEM material (Table 2 as read), and the calibrated Castlegate's.
fn report_strengths() -> Vec<(&'static str, (f64, f64))> {
    vec![
        ("Table 1's", TABLE1_STRENGTH),
        ("Table 2's DEM material's", table2_strength()),
        ("the calibrated Castlegate's", castlegate_strength()),
    ]
}

/// Mohr–Coulomb unconfined strength (MPa) of `(c MPa, φ °)`: [`MohrCoulomb::ucs`].
///
/// [`MohrCoulomb::ucs`]: crate::analytical::MohrCoulomb::ucs
pub fn mohr_coulomb_ucs((c, phi): (f64, f64)) -> f64 {
    crate::analytical::MohrCoulomb {
        cohesion: c * 1e6,
        friction_angle: phi.to_radians(),
    }
    .ucs()
        / 1e6
}

/// Risnes plastic thickness (mm) for a TWC scenario, with both readings of the outer stress
/// (effective, total), for the strength `(c MPa, φ °)`.
pub fn risnes_thickness(s: &Scenario, p0: f64, strength: (f64, f64)) -> (f64, f64) {
    let th = |outer| {
        RisnesInput {
            sigma: s.loading.sigma_r_mpa * 1e6,
            outer_stress: outer,
            p0: p0 * 1e6,
            ri: s.loading.hole_radius_mm * 1e-3,
            ro: s.specimen.radius_mm * 1e-3,
            height: s.specimen.height_mm * 1e-3,
            cohesion: strength.0 * 1e6,
            friction_angle: strength.1.to_radians(),
            ..Default::default()
        }
        .solve()
        .map(|x| x.plastic_thickness() * 1e3)
        .unwrap_or(f64::NAN)
    };
    (th(OuterStress::Effective), th(OuterStress::Total))
}

/// The Kirsch (elastic) over-stress depth of a block case (docs/physics.md §7.2–7.3), with Table 1's
/// strength and with the DEM material's, for the case's σ'H, σ'h of the last load step.
fn kirsch_line(s: &Scenario) -> String {
    let last = s.schedule.last();
    let sx = last
        .and_then(|st| st.sigma_h_max_mpa)
        .unwrap_or(s.loading.sigma_x_mpa);
    let sy = last
        .and_then(|st| st.sigma_h_min_mpa)
        .unwrap_or(s.loading.sigma_y_mpa);
    let (big, small) = (sx.max(sy), sx.min(sy));
    let depth = |(c, phi): (f64, f64)| {
        let k = KirschInput {
            sigma_h_max: big * 1e6,
            sigma_h_min: small * 1e6,
            pw: 0.0,
            a: s.loading.hole_radius_mm * 1e-3,
            cohesion: c * 1e6,
            friction_angle: phi.to_radians(),
        };
        let (theta, d) = k.max_overstressed_depth();
        (d * 1e3, theta.to_degrees())
    };
    let (d1, t1) = depth(TABLE1_STRENGTH);
    let (own, (c2, phi2)) = run_material_strength(s);
    let (d2, t2) = depth((c2, phi2));
    let note = if big > small {
        " The paper's \"7 mm analytical\" for 60/30 MPa cannot be obtained from the data it gives \
         (docs/physics.md §7.3); Table 1's α = 61.5° is not used."
    } else {
        ""
    };
    format!(
        "Kirsch over-stress depth (elastic, σ'H {big} / σ'h {small} MPa, dry; docs/physics.md §7.2–7.3): {d1:.2} mm at \
         θ = {t1:.0}° from σ'H with Table 1's strength, {d2:.2} mm at θ = {t2:.0}° with {own} \
         c = {c2:.2} MPa, φ = {phi2:.1}°.{note} {}",
        anisotropic_line(big, small, s.loading.hole_radius_mm, &report_strengths())
    )
}

/// The elasto-plastic zone of Detournay & Fairhurst (docs/physics.md §7.3), dry, for each
/// of `strengths` (label, (c MPa, φ °)), beside the paper's 8 mm (DEM) and 7 mm
/// (analytical) at 60/30 MPa. The first strength's zone is the one drawn on the crack map.
fn anisotropic_line(
    big: f64,
    small: f64,
    hole_radius_mm: f64,
    strengths: &[(&str, (f64, f64))],
) -> String {
    // The paper gives dry depths for its two blocks only.
    let paper = match (big, small) {
        (b, s) if b == 60.0 && s == 30.0 => "; paper at 60/30 MPa: 8 mm (DEM), 7 mm (analytical)",
        (b, s) if b == 60.0 && s == 60.0 => "; paper at 60/60 MPa: 3 mm (DEM), 2.6 mm (Risnes)",
        _ => "",
    };
    let zone = |(label, (c, phi)): &(&str, (f64, f64))| {
        let input = AnisotropicInput {
            sigma_h_max: big * 1e6,
            sigma_h_min: small * 1e6,
            pw: 0.0,
            a: hole_radius_mm * 1e-3,
            cohesion: c * 1e6,
            friction_angle: phi.to_radians(),
        };
        let strength = format!("{label} c = {c:.2} MPa, φ = {phi:.1}°");
        match input.solve_formal() {
            Ok(sol) => {
                let status = match sol.violations().first() {
                    None => "valid".to_string(),
                    Some(v) => format!("formal, outside the solution's validity: {v}"),
                };
                format!(
                    "{:.2} mm along σ'h, {:.2} mm along σ'H with {strength} ({status})",
                    sol.depth_along_sigma_h_min() * 1e3,
                    sol.depth_along_sigma_h_max() * 1e3
                )
            }
            Err(e) => format!("none with {strength} ({e})"),
        }
    };
    let zones: Vec<String> = strengths.iter().map(zone).collect();
    let drawn = strengths.first().map_or("", |s| s.0);
    format!(
        "Elasto-plastic zone (Detournay & Fairhurst 1987, dry; docs/physics.md §7.3): {}{paper}; \
         the outline with {drawn} strength is drawn on the crack map.",
        zones.join("; ")
    )
}

/// The dry state of a single-run case (or of each seed of the quick breakouts), from the
/// cracks made before the flow began: what the paper's "dry plastic thickness" measures.
/// Sweeps over flow parameters share their dry state with the case's first run, so only
/// single runs and seed sweeps with flow and one load step get the line (a step-rate test
/// starts its flow at its lowest stress).
fn preflow_line(s: &Scenario, runs: &[(String, PathBuf)]) -> Option<String> {
    let seeds = s.sweep.as_ref().is_none_or(|w| w.key == "run.seed");
    if !seeds || !s.flow.enabled || s.schedule.len() > 1 || s.loading.hole_radius_mm <= 0.0 {
        return None;
    }
    let parts: Vec<String> = runs
        .iter()
        .filter(|(_, d)| d.join("summary.json").exists())
        .filter_map(|(label, d)| {
            let m = RunFolder::open(d).ok()?.preflow_metrics().ok()?;
            let (d_h, d_big) = crate::output::breakout::axis_depths(
                &m.failed_zone_depth_mm,
                &crate::scenario::record::file_hole_frame(s),
            );
            Some(format!(
                "{}cracks {}, failed-zone depth {:.2} mm deepest, {:.2} mm mean over the sectors, \
                 {d_h:.2} mm along σ'h and {d_big:.2} mm along σ'H (sectors within ±20°), \
                 depth ratio h/H {:.2}, V-shape ratio {:.2}",
                if label.is_empty() {
                    String::new()
                } else {
                    format!("{label}: ")
                },
                m.n_breaks,
                m.failed_zone_depth_max_mm,
                m.failed_zone_depth_mean_mm,
                m.depth_ratio_h_big_h,
                m.v_shape_ratio
            ))
        })
        .collect();
    (!parts.is_empty()).then(|| {
        format!(
            "Before the flow (cracks of drilling and equilibrium, the paper's dry figures): {}.",
            parts.join("; ")
        )
    })
}

pub use crate::analytical::TABLE1_STRENGTH;

/// The report: for each case, the paper's claim, our numbers and figures, the run time.
pub fn report_text(out: &Path, quick_mode: bool) -> String {
    let mut r = String::new();
    let _ = writeln!(
        r,
        "# Reproduction of the paper: {}\n",
        if quick_mode {
            "QUICK (reduced) runs"
        } else {
            "full runs"
        }
    );
    if quick_mode {
        let _ = writeln!(
            r,
            "These are **reduced** versions (`sanding reproduce --quick`): 40 × 40 × 10 mm blocks with a 6 mm hole \
             (50 × 50 × 15 mm with the paper's 8 mm hole and two seeds, pooled, for block-iso and block-aniso) or \
             R 30 × 8 mm cylinders with a 6 mm hole, the paper's drilling (10 × 2,000 steps), a 3 × 8 × 1 grid, \
             1,500 DEM steps per iteration and at most 0.45 ms of flow per load step. They check the chain and the \
             direction of the effects, not the paper's numbers.\n"
        );
    } else {
        let _ = writeln!(
            r,
            "The paper's specimens (120 × 120 × 15 mm blocks, R 80 × 15 mm cylinders, 8 mm hole, r = 0.4–1.3 mm, \
             Table 2's micro-properties, 9 × 18 × 2 grid, 10,000 DEM steps per iteration). A case marked \
             **Fraction run** ran that fraction of the paper's physical time (`--fraction`); its estimate of the \
             whole length's run time is given under it. Cases marked _Not run_ have not been run at this size yet.\n"
        );
    }
    if let Some(m) = named_material(out) {
        r.push_str(&material_line(&m));
    }
    r.push_str(&agreement::section(out));
    for (name, fig, claim) in CASES {
        let dir = out.join(name);
        let _ = writeln!(
            r,
            "<a id=\"{name}\"></a>\n\n## {name} ({fig})\n\n**Paper:** {claim}\n"
        );
        let t = std::fs::read_to_string(dir.join("run_time_s.txt")).unwrap_or_default();
        let Some((s, runs)) = case_runs(out, name) else {
            let _ = writeln!(r, "_Not run._\n");
            continue;
        };
        let _ = writeln!(r, "| run | produced g | pre-flow g | breaks T/S (flow) | cracks σh/σH quadrants (V ratio) | failed-zone depth max mm (end) | depth ratio h/H (end) | plastic width mm | onset s |");
        let _ = writeln!(r, "|---|---|---|---|---|---|---|---|---|");
        for (label, d) in &runs {
            match summary(d) {
                Some(v) => {
                    let _ = writeln!(
                        r,
                        "| {} | {} | {} | {}/{} | {}/{} ({}) | {} | {} | {} | {} |",
                        if label.is_empty() {
                            name.to_string()
                        } else {
                            label.clone()
                        },
                        num(v.produced_mass_g),
                        num(v.produced_mass_preflow_g),
                        v.bonds_broken_tension,
                        v.bonds_broken_shear,
                        v.metrics.breaks_near_sigma_h,
                        v.metrics.breaks_near_sigma_big_h,
                        num(v.metrics.v_shape_ratio),
                        num(v.metrics.failed_zone_depth_max_mm),
                        num(v.metrics.depth_ratio_h_big_h),
                        num(v.metrics.plastic_width_mm),
                        num(v.metrics.onset_time_s),
                    );
                }
                None => {
                    let _ = writeln!(r, "| {label} | not finished | | | | | | | |");
                }
            }
        }
        if let Some(line) = preflow_line(&s, &runs) {
            let _ = writeln!(r, "\n{line}");
        }
        if s.specimen.shape == ShapeKind::Box && s.loading.hole_radius_mm > 0.0 {
            let _ = writeln!(
                r,
                "\n{}\n\nThe plastic width column is the radius of the σθ peak of the rings' \
                 average over all azimuths: around a block's failed zone that average has no \
                 clear peak (a width at the rings' outer end means none was found), so the \
                 failed-zone depth is the block's measure.",
                kirsch_line(&s)
            );
        }
        if s.sweep.as_ref().is_some_and(|w| w.key == "schedule.p0_mpa") {
            if let Some(line) = p0_series_line(&runs) {
                let _ = writeln!(r, "\n{line}");
            }
        }
        if let Some(w) = s.sweep.as_ref().filter(|w| w.key.starts_with("flow.")) {
            if let Some(line) = sensitivity_line(&w.key, &runs) {
                let _ = writeln!(r, "\n{line}");
            }
        }
        if s.schedule.len() > 1 {
            if let Some(line) = onset_line(&s, &dir) {
                let _ = writeln!(r, "\n{line}");
            }
        }
        if s.sweep.as_ref().is_some_and(|w| w.key == "run.seed") {
            if let Some((h, big, ratio)) = pooled_v_shape(&dir) {
                let _ = writeln!(
                    r,
                    "\nPooled over the {} seeds: {h} cracks in the σh quadrants, {big} in the σ_H quadrants, \
                     V-shape ratio {ratio:.2} (1 = uniform ring; > 1 = breakout along σh).",
                    runs.len()
                );
            }
        }
        if s.specimen.shape == ShapeKind::Cylinder {
            let p0 = s.schedule.first().map_or(0.0, |x| x.p0_mpa);
            let p0 = if s.flow.enabled { p0 } else { 0.0 };
            let (e, t) = risnes_thickness(&s, p0, TABLE1_STRENGTH);
            let (own, (c2, phi2)) = run_material_strength(&s);
            let (e2, t2) = risnes_thickness(&s, p0, (c2, phi2));
            let dem = summary(&dir).and_then(|v| v.metrics.plastic_width_mm);
            let ratio = |x: f64| dem.map_or("—".to_string(), |d| format!("{:.2}", d / x));
            let _ = writeln!(
                r,
                "\nRisnes for this geometry, plastic thickness (outer stress effective / total reading): \
                 **{e:.2} / {t:.2} mm** with Table 1's c = 4.3 MPa, φ = 46.5° (the paper's comparison; \
                 DEM/Risnes {}); **{e2:.2} / {t2:.2} mm** with {own} c = {c2:.2} MPa, φ = {phi2:.1}° \
                 from the virtual triaxial tests (docs/lab.md; the like-for-like check, DEM/Risnes {}). \
                 DEM plastic width = radius of peak σθ on the \
                 rings − Ri (table above); the rings are measurement spheres of radius {} mm every {} mm \
                 of radius.{}",
                ratio(e),
                ratio(e2),
                s.output.ring_sphere_radius_mm,
                s.output.ring_spacing_mm,
                if p0 > 0.0 {
                    " The rings figure shows total stress (σ' + P at each ring) against Risnes with P0 \
                     and Table 1's strength, with both readings of the outer stress: effective (dashed; \
                     what the servo wall applies) and total (dotted)."
                } else {
                    ""
                }
            );
        }
        // The figures of the run, or of each run of a sweep.
        let links = |d: &Path| {
            let rel = |f: &str| {
                d.join("figures")
                    .join(f)
                    .strip_prefix(out)
                    .map(|p| p.display().to_string())
                    .unwrap_or_default()
            };
            format!(
                "[sand]({}) · [cracks]({}) · [rings]({})",
                rel("sand.png"),
                rel("cracks.png"),
                rel("rings.png")
            )
        };
        if runs.len() == 1 {
            let _ = writeln!(r, "\nFigures: {}", links(&dir));
        } else {
            let _ = writeln!(r, "\nFigures of each run:\n");
            for (label, d) in runs.iter().filter(|(_, d)| d.join("summary.json").exists()) {
                let _ = writeln!(r, "- {label}: {}", links(d));
            }
        }
        if dir.join("sand-sweep.png").exists() {
            let _ = writeln!(
                r,
                "\nAll runs: [produced sand against flow time, one curve per value]({name}/sand-sweep.png)"
            );
        }
        if !t.is_empty() {
            let cached = runs.iter().filter(|(_, d)| {
                std::fs::read_to_string(d.join("specimen.log"))
                    .is_ok_and(|l| l.contains("\ncache\t"))
            });
            let n = cached.count();
            let _ = writeln!(
                r,
                "\nRun time: {} s.{}",
                t.trim(),
                if n > 0 {
                    format!(
                        " {n} of {} runs started from the cached specimen of an earlier run with the same \
                         seed, material, specimen and loading (`{SPECIMEN_CACHE}/`; bit-identical to preparing \
                         it), so their preparation is not in this time.",
                        runs.len()
                    )
                } else {
                    String::new()
                }
            );
        }
        if let Some(line) = fraction_line(&dir, &runs) {
            let _ = writeln!(r, "\n{line}");
        }
        let _ = writeln!(r);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The block cases' analytical line: at 60/60 MPa Risnes's dry depth for Ro → ∞
    /// (10.550 mm − 8 mm, docs/physics.md §7.1), valid; at 60/30 MPa labelled as formal.
    #[test]
    fn anisotropic_line_states_depths_and_validity() {
        let table1 = [("Table 1's", TABLE1_STRENGTH)];
        let iso = anisotropic_line(60.0, 60.0, 8.0, &table1);
        assert!(
            iso.contains("2.55 mm along σ'h, 2.55 mm along σ'H with Table 1's c = 4.30 MPa, φ = 46.5° (valid)"),
            "{iso}"
        );
        let aniso = anisotropic_line(60.0, 30.0, 8.0, &report_strengths());
        assert!(
            aniso.contains("formal, outside the solution's validity"),
            "{aniso}"
        );
        assert!(aniso.contains("7 mm (analytical)"), "{aniso}");
    }

    /// A wrong name in a `--case` list is refused before anything runs or is written.
    #[test]
    fn unknown_case_in_a_list_is_refused_and_writes_nothing() {
        let out = std::env::temp_dir().join(format!("sanding-repro-bad-{}", std::process::id()));
        let o = ReproduceOptions {
            only: Some("twc-dry, nope".into()),
            ..ReproduceOptions::default()
        };
        let e = reproduce(&out, &o).unwrap_err().to_string();
        assert!(e.contains("\"nope\"") && e.contains("sens-k-sanded"), "{e}");
        assert!(!out.exists());
    }

    /// A case folder is continued only when it holds a checkpoint (a sweep: a started run)
    /// of the very scenario that would run; one of another scenario is left alone; anything
    /// else is run afresh.
    #[test]
    fn case_state_continues_only_the_same_interrupted_scenario() {
        let root = std::env::temp_dir().join(format!("sanding-repro-state-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let single = quick(Scenario::from_toml(preset("twc-flow").unwrap()).unwrap());
        let sweep = quick(Scenario::from_toml(preset("block-pressure-series").unwrap()).unwrap());
        let write = |p: PathBuf, t: &str| {
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, t).unwrap();
        };
        let d = root.join("single");
        assert_eq!(case_state(&d, &single), CaseState::Other);
        write(d.join("scenario.toml"), &single.to_toml());
        assert_eq!(
            case_state(&d, &single),
            CaseState::Other,
            "no checkpoint yet"
        );
        write(d.join("checkpoint.prev.bin"), "x");
        assert_eq!(
            case_state(&d, &single),
            CaseState::Interrupted,
            "a stop between the renames of a checkpoint's save"
        );
        write(d.join("checkpoint.bin"), "x");
        assert_eq!(case_state(&d, &single), CaseState::Interrupted);
        let mut other = single.clone();
        other.run.seed += 1;
        assert_eq!(
            case_state(&d, &other),
            CaseState::Foreign,
            "another scenario"
        );
        write(d.join("summary.json"), "{}");
        assert_eq!(case_state(&d, &single), CaseState::Done);

        let d = root.join("sweep");
        write(d.join("scenario.toml"), &sweep.to_toml());
        assert_eq!(case_state(&d, &sweep), CaseState::Other, "no run started");
        write(d.join("p0_mpa=0.1").join("checkpoint.bin"), "x");
        assert_eq!(case_state(&d, &sweep), CaseState::Interrupted);
        let mut other = sweep.clone();
        other.run.seed += 1;
        assert_eq!(case_state(&d, &other), CaseState::Foreign, "another sweep");
        let _ = std::fs::remove_dir_all(&root);
    }

    /// A case's run time from its runs' own summaries: a single run's, a sweep's sum, and
    /// nothing counted from a run that has not finished.
    #[test]
    fn run_time_is_the_runs_own_wall_time() {
        let root = std::env::temp_dir().join(format!("sanding-repro-time-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let write = |p: PathBuf, t: &str| {
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, t).unwrap();
        };
        // A committed run's summary with the wall time under test.
        let summary = |t: f64| {
            let mut s: RunSummary =
                serde_json::from_str(include_str!("../../docs/reproduction/twc-dry/summary.json"))
                    .unwrap();
            s.wall_time_s = t;
            s.to_json()
        };
        let single = root.join("single");
        write(single.join("summary.json"), &summary(12.5));
        assert_eq!(runs_wall_time(&single), 12.5);
        let sweep = root.join("sweep");
        write(sweep.join("a").join("summary.json"), &summary(100.25));
        write(sweep.join("b").join("summary.json"), &summary(3.5));
        write(sweep.join("c").join("checkpoint.bin"), "x");
        assert_eq!(runs_wall_time(&sweep), 103.75);
        let _ = std::fs::remove_dir_all(&root);
    }
}
