//! The report's opening section (where we disagree with the paper, the report
//! says so, and why if known): each checked claim of the paper, the paper's number,
//! ours, the criterion, and whether they agree. Every figure is computed here from the case
//! folders; the criteria are the constants below, stated in the report beside each verdict.
//! A reason is printed only when the numbers it rests on hold; otherwise "not known".
//!
//! Two comparisons are made on the paper's own footing rather than on the end-of-run table:
//! - the block breakouts' depths are the paper's *dry* plastic thickness (§4.3: before flow),
//!   so they are taken from the cracks made before the flow began
//!   ([`crate::run_folder::RunFolder::preflow_metrics`]);
//! - the step-rate tests' final steps (σ' 58 MPa at P0 20 MPa against σ' 65 MPa at P0 1 MPa,
//!   Fig. 18–20) are compared over the same length of time from the start of each step: the
//!   65 MPa case's last step runs for the rest of its flow time (0.52–0.6 s in the paper)
//!   while the 58 MPa case's last step has the per-step limit.

use std::path::{Path, PathBuf};

use super::{
    fraction, mohr_coulomb_ucs, p0_masses, pooled_v_shape, risnes_thickness, spread, summary,
    sweep_curves, table2_ucs, value_at, TABLE1_STRENGTH,
};
use crate::run_folder::{RunFolder, RunSummary};
use crate::scenario::Scenario;

/// Two figures agree when their ratio lies within [1/FACTOR, FACTOR]: the margin
/// for the DEM plastic width against Risnes, used for every depth and width.
pub const FACTOR: f64 = 2.0;
/// A V-shape ratio "clearly above 1" (anisotropic breakout along σh): at least this.
pub const V_CLEAR: f64 = 1.8;
/// A V-shape ratio "near 1" (uniform ring): within this range.
pub const V_NEAR: (f64, f64) = (0.67, 1.5);
/// "Insensitive", "converged", "the same", "slightly more": a spread
/// (max − min)/((max + min)/2) of at most this.
pub const SPREAD_SAME: f64 = 0.2;
/// "Much less": at most this fraction of the other.
pub const MUCH_LESS: f64 = 2.0 / 3.0;
/// A "jump" of produced mass from P0 = 10 to 15 MPa: an increase at least this many times
/// the (positive) increase from 5 to 10 MPa (both steps are 5 MPa).
pub const JUMP: f64 = 2.0;
/// The paper's onset of sanding in the step-rate test (Fig. 18), σ' in MPa.
pub const PAPER_ONSET_MPA: f64 = 30.0;
/// Below this many iterations (pressure updates) by the common time, a comparison of runs
/// with different steps per iteration rests on too few to judge convergence.
pub const FEW_ITERATIONS: usize = 5;
/// Two runs whose bonds broken in the flow differ by at least this factor failed
/// differently (one failed zone grew, the other stopped), whatever their sand.
pub const FAILED_ZONE_RATIO: f64 = 2.0;

/// Whether our figure agrees with the paper's claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Agrees,
    Disagrees,
    /// A case it needs has not finished.
    NotRun,
    /// The cases have finished, but their folders lack what the check reads (the quick
    /// report's folders keep no `breaks.csv`, older runs no sphere counts).
    NoData,
}

/// One row of the agreement table.
#[derive(Clone, Debug)]
pub struct Check {
    /// The case whose section has the details.
    pub case: &'static str,
    /// Every case the check reads.
    pub needs: Vec<&'static str>,
    /// The paper's claim and its number.
    pub paper: &'static str,
    /// Our figures.
    pub ours: String,
    /// How agreement is decided.
    pub criterion: String,
    pub verdict: Verdict,
    /// For a disagreement: the reason, if known (else says so).
    pub why: String,
}

fn check(case: &'static str, paper: &'static str) -> Check {
    Check {
        case,
        needs: vec![case],
        paper,
        ours: "—".into(),
        criterion: String::new(),
        verdict: Verdict::NotRun,
        why: String::new(),
    }
}

impl Check {
    /// Sets the verdict; a disagreement gets `why` (or "not known" when it is `None`).
    fn decide(&mut self, ok: bool, why: impl FnOnce() -> Option<String>) {
        self.verdict = if ok {
            Verdict::Agrees
        } else {
            Verdict::Disagrees
        };
        if !ok {
            self.why = why().unwrap_or_else(|| "not known".into());
        }
    }
}

fn within_factor(a: f64, b: f64) -> bool {
    let r = a / b;
    r.is_finite() && (1.0 / FACTOR..=FACTOR).contains(&r)
}

/// A case's scenario and its run folders (one, or one per sweep value), when every run has
/// finished.
fn finished(out: &Path, name: &str) -> Option<(Scenario, Vec<(String, PathBuf)>)> {
    let (s, runs) = super::case_runs(out, name)?;
    runs.iter()
        .all(|(_, d)| d.join("summary.json").exists())
        .then_some((s, runs))
}

/// The mean over a case's runs (seeds in the quick version) of a summary figure.
fn mean_of(runs: &[(String, PathBuf)], key: impl Fn(&RunSummary) -> Option<f64>) -> Option<f64> {
    let v: Option<Vec<f64>> = runs.iter().map(|(_, d)| key(&summary(d)?)).collect();
    let v = v?;
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// A note for a verdict made on a fraction run.
fn fraction_note(out: &Path, name: &str) -> String {
    fraction(&out.join(name))
        .map(|(f, _)| format!(" (fraction run: {f} of the paper's time)"))
        .unwrap_or_default()
}

/// The dry (before-flow) metrics of a block case: the mean over its runs of the deepest
/// and of the mean failed-zone depth (mm), and the V-shape ratio of the pooled counts.
/// Single runs and seed sweeps only: every run has its own dry state.
fn dry_state(runs: &[(String, PathBuf)]) -> Option<(f64, f64, f64)> {
    let mut m = Vec::new();
    for (_, d) in runs {
        m.push(RunFolder::open(d).ok()?.preflow_metrics().ok()?);
    }
    let n = m.len().max(1) as f64;
    let (h, big) = m.iter().fold((0, 0), |a, x| {
        (a.0 + x.breaks_near_sigma_h, a.1 + x.breaks_near_sigma_big_h)
    });
    Some((
        m.iter().map(|x| x.failed_zone_depth_max_mm).sum::<f64>() / n,
        m.iter().map(|x| x.failed_zone_depth_mean_mm).sum::<f64>() / n,
        crate::output::breakout::v_shape_ratio(h, big),
    ))
}

/// Every check, in the report's order.
pub fn checks(out: &Path) -> Vec<Check> {
    let mut v = vec![twc_dry(out), twc_flow(out)];
    v.extend(block_depths(out));
    v.extend(block_shapes(out));
    v.push(iso_against_aniso_sand(out));
    v.extend(pressure_series(out));
    v.extend(step_rate(out));
    v.extend(sensitivities(out));
    for c in v.iter_mut().filter(|c| c.verdict == Verdict::NotRun) {
        if c.needs.iter().all(|n| finished(out, n).is_some()) {
            c.verdict = Verdict::NoData;
        }
    }
    v
}

fn twc_dry(out: &Path) -> Check {
    let mut c = check(
        "twc-dry",
        "Fig. 7: plastic zone 2.6 mm (Risnes, 60 MPa dry)",
    );
    let Some((s, runs)) = finished(out, "twc-dry") else {
        return c;
    };
    let Some(dem) = mean_of(&runs, |s| s.metrics.plastic_width_mm) else {
        return c;
    };
    let (t1, _) = risnes_thickness(&s, 0.0, TABLE1_STRENGTH);
    let (own, strength) = super::run_material_strength(&s);
    let (t2, _) = risnes_thickness(&s, 0.0, strength);
    c.ours = format!(
        "DEM {dem:.2} mm; Risnes {t1:.2} mm with Table 1's strength (×{:.2}), {t2:.2} mm with \
         {own} (×{:.2})",
        dem / t1,
        dem / t2
    );
    c.criterion = format!("DEM within ×{FACTOR} of both");
    c.decide(within_factor(dem, t1) && within_factor(dem, t2), || None);
    c
}

fn twc_flow(out: &Path) -> Check {
    let mut c = check(
        "twc-flow",
        "Fig. 8: plastic zone grows with flow at P0 = 10 MPa (Risnes 3.1 mm)",
    );
    c.needs.push("twc-dry");
    let (Some((s, runs)), Some((_, dry))) = (finished(out, "twc-flow"), finished(out, "twc-dry"))
    else {
        return c;
    };
    let (Some(w), Some(w0)) = (
        mean_of(&runs, |s| s.metrics.plastic_width_mm),
        mean_of(&dry, |s| s.metrics.plastic_width_mm),
    ) else {
        return c;
    };
    let p0 = s.schedule.first().map_or(0.0, |x| x.p0_mpa);
    let (t1, _) = risnes_thickness(&s, p0, TABLE1_STRENGTH);
    let step = s.output.ring_spacing_mm;
    // The cracks tell the growth too (not the criterion: the paper's Fig. 8 is in stresses).
    let end_mean = mean_of(&runs, |s| Some(s.metrics.failed_zone_depth_mean_mm));
    let cracks = match (dry_state(&runs), end_mean) {
        (Some((_, before, _)), Some(end)) => format!(
            "; cracks: mean failed-zone depth {before:.2} mm before the flow, {end:.2} mm at its end"
        ),
        _ => String::new(),
    };
    c.ours = format!(
        "DEM {w:.2} mm with flow against {w0:.2} mm dry; Risnes with P0 {t1:.2} mm (×{:.2}){cracks}",
        w / t1
    );
    c.criterion = format!(
        "wider than dry by at least the ring spacing ({step} mm), and within ×{FACTOR} of Risnes"
    );
    c.decide(w - w0 >= step && within_factor(w, t1), || {
        (w > w0 && w - w0 < step).then(|| {
            format!(
                "the widths differ by {:.2} mm, less than the {step} mm spacing of the rings: \
                 the growth is not resolved",
                w - w0
            )
        })
    });
    c
}

fn block_depths(out: &Path) -> Vec<Check> {
    let cases: [(&'static str, &'static str, f64); 2] = [
        (
            "block-iso",
            "Fig. 14a: dry plastic thickness 3 mm DEM (2.6 mm analytical), 60/60 MPa",
            3.0,
        ),
        (
            "block-aniso",
            "Fig. 14c: dry plastic thickness 8 mm DEM, 60/30 MPa",
            8.0,
        ),
    ];
    cases
        .iter()
        .map(|&(name, paper, mm)| {
            let mut c = check(name, paper);
            let Some((_, runs)) = finished(out, name) else {
                return c;
            };
            let (Some((dmax, dmean, _)), Some(end_max), Some(end_mean)) = (
                dry_state(&runs),
                mean_of(&runs, |s| Some(s.metrics.failed_zone_depth_max_mm)),
                mean_of(&runs, |s| Some(s.metrics.failed_zone_depth_mean_mm)),
            ) else {
                return c;
            };
            c.ours = format!(
                "before flow: failed-zone depth {dmax:.2} mm deepest (×{:.2}), {dmean:.2} mm mean \
                 over the sectors; at the end of the flow {end_max:.1} mm deepest, {end_mean:.1} mm \
                 mean{}",
                dmax / mm,
                fraction_note(out, name)
            );
            c.criterion = format!("deepest dry depth within ×{FACTOR} of the paper's");
            c.decide(within_factor(dmax, mm), || None);
            c
        })
        .collect()
}

fn block_shapes(out: &Path) -> Vec<Check> {
    let mut aniso = check(
        "block-aniso",
        "Fig. 14c–d, 16: V-shaped breakout along σh at 60/30 MPa",
    );
    let mut iso = check(
        "block-iso",
        "Fig. 14a–b: uniform circular breakout at 60/60 MPa",
    );
    for (c, name, clear) in [
        (&mut aniso, "block-aniso", true),
        (&mut iso, "block-iso", false),
    ] {
        let Some((_, runs)) = finished(out, name) else {
            continue;
        };
        let Some((h, big, ratio)) = pooled_v_shape(&out.join(name)) else {
            continue;
        };
        let depth = mean_of(&runs, |s| Some(s.metrics.depth_ratio_h_big_h));
        let dry = dry_state(&runs).map_or(String::new(), |d| {
            format!("; before the flow: V-shape ratio {:.2}", d.2)
        });
        c.ours = format!(
            "at the end of the flow: V-shape ratio {ratio:.2} ({h} cracks in the σh quadrants, \
             {big} in the σH ones), depth ratio h/H {}{dry}",
            depth.map_or("—".into(), |d| format!("{d:.2}"))
        );
        if clear {
            c.criterion = format!("V-shape ratio at the end ≥ {V_CLEAR}");
            c.decide(ratio >= V_CLEAR, || None);
        } else {
            c.criterion = format!(
                "V-shape ratio at the end within [{}, {}]",
                V_NEAR.0, V_NEAR.1
            );
            c.decide((V_NEAR.0..=V_NEAR.1).contains(&ratio), || None);
        }
    }
    vec![aniso, iso]
}

fn iso_against_aniso_sand(out: &Path) -> Check {
    let mut c = check(
        "block-aniso",
        "Fig. 16: more sand at 60/30 than at 60/60 MPa, but only slightly",
    );
    c.needs.push("block-iso");
    let (Some((_, ri)), Some((_, ra))) = (finished(out, "block-iso"), finished(out, "block-aniso"))
    else {
        return c;
    };
    let (Some(mi), Some(ma)) = (
        mean_of(&ri, |s| Some(s.produced_mass_g)),
        mean_of(&ra, |s| Some(s.produced_mass_g)),
    ) else {
        return c;
    };
    c.ours = format!(
        "60/30 MPa: {ma:.3} g; 60/60 MPa: {mi:.3} g (×{:.2})",
        ma / mi
    );
    c.criterion = format!(
        "60/30 more than 60/60, with a spread ≤ {:.0} %",
        100.0 * SPREAD_SAME
    );
    c.decide(ma > mi && spread(&[ma, mi]) <= SPREAD_SAME, || {
        // The reasons below are printed only where their numbers hold.
        let mut why = Vec::new();
        let u1 = mohr_coulomb_ucs(TABLE1_STRENGTH);
        // Only for runs of Table 2's own rock (not of a material put in its place).
        let table2_rock = super::named_material(out).is_none_or(|m| m == "table2");
        if let Some(u) = table2_ucs().filter(|&u| table2_rock && u < 0.5 * u1) {
            why.push(format!(
                "Table 2's micro-properties make a rock far weaker unconfined than Table 1's \
                 (UCS {u:.1} MPa in the virtual test against {u1:.1} MPa from c, φ)"
            ));
        }
        let (di, da, ri_h, ra_h) = (
            mean_of(&ri, |s| Some(s.metrics.failed_zone_depth_mean_mm))?,
            mean_of(&ra, |s| Some(s.metrics.failed_zone_depth_mean_mm))?,
            mean_of(&ri, |s| Some(s.metrics.depth_ratio_h_big_h))?,
            mean_of(&ra, |s| Some(s.metrics.depth_ratio_h_big_h))?,
        );
        if ma < mi && di > da && (V_NEAR.0..=V_NEAR.1).contains(&ri_h) && ra_h >= V_CLEAR {
            why.push(format!(
                "our 60/60 MPa hole fails all round (mean failed-zone depth {di:.1} mm over the \
                 sectors at the end, depth ratio h/H {ri_h:.2}) and the 60/30 MPa one in two lobes \
                 (mean {da:.1} mm, ratio {ra_h:.2}), so more failed rock is open to the flow in \
                 the isotropic case"
            ));
        }
        (!why.is_empty()).then(|| format!("not known for certain: {}", why.join("; ")))
    });
    c
}

fn pressure_series(out: &Path) -> Vec<Check> {
    let name = "block-pressure-series";
    let mut order = check(name, "Fig. 17: produced mass grows with P0");
    let mut jump = check(name, "Fig. 17: a big jump from P0 = 10 to 15 MPa");
    let Some((_, runs)) = finished(out, name) else {
        return vec![order, jump];
    };
    let Some(pts) = p0_masses(&runs) else {
        return vec![order, jump];
    };
    let frac = fraction_note(out, name);
    order.ours = format!(
        "{}{frac}",
        pts.iter()
            .map(|(p, m)| format!("{p} MPa: {m:.3} g"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    order.criterion = "rises at every step of P0".into();
    order.decide(pts.windows(2).all(|w| w[1].1 > w[0].1), || None);
    let mass = |p: f64| pts.iter().find(|x| x.0 == p).map(|x| x.1);
    if let (Some(a), Some(b), Some(c)) = (mass(5.0), mass(10.0), mass(15.0)) {
        jump.ours = format!(
            "{:+.3} g from 10 to 15 MPa against {:+.3} g from 5 to 10 MPa{frac}",
            c - b,
            b - a,
        );
        jump.criterion =
            format!("both increases positive, the 10→15 MPa one ≥ {JUMP}× the 5→10 MPa one");
        // Whether the 10 and 15 MPa runs still produced in their last iteration.
        let still: Vec<String> = sweep_curves(&runs)
            .iter()
            .filter(|c| c.value == "10.0" || c.value == "15.0")
            .filter_map(|c| {
                let (p, n) = (&c.points, c.points.len());
                (n >= 2 && p[n - 1].1 > p[n - 2].1).then(|| c.value.clone())
            })
            .collect();
        let full = fraction(&out.join(name)).map(|f| f.1);
        jump.decide(b - a > 0.0 && c - b >= JUMP * (b - a), || {
            let full = full?;
            (!still.is_empty()).then(|| {
                format!(
                    "not known; the {} MPa run(s) still produced sand in their last iteration, so \
                     the paper's full {full} s of flow may differ",
                    still.join(" and ")
                )
            })
        });
    }
    vec![order, jump]
}

/// One row of a run's `series.csv`, as the step-rate checks read it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Record {
    pub time_s: f64,
    pub load_step: usize,
    /// Cumulative produced mass (g), broken bonds and grains since the flow began.
    pub mass_g: f64,
    pub breaks: u64,
    pub grains: u64,
}

/// One load step of a run's flow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct StepSpan {
    /// Schedule index.
    pub k: usize,
    /// Simulated time at its start and at its last record (s).
    pub t0: f64,
    pub t1: f64,
    /// Cumulative produced mass at its start (g).
    pub mass0: f64,
    /// Produced mass (g), bonds broken and grains produced during it.
    pub mass: f64,
    pub breaks: u64,
    pub grains: u64,
    /// Its iterations (records).
    pub iterations: usize,
}

/// A run's records, with the flow's start as a first record of nothing produced.
pub(super) fn records(dir: &Path) -> Option<Vec<Record>> {
    let f = RunFolder::open(dir).ok()?;
    let rows = f.series().ok()?;
    let mut v = vec![Record {
        time_s: f.flow_start_time_s()?,
        load_step: 0,
        mass_g: 0.0,
        breaks: 0,
        grains: 0,
    }];
    v.extend(rows.iter().map(|r| Record {
        time_s: r.time_s,
        load_step: r.load_step as usize,
        mass_g: r.produced_mass_g,
        breaks: r.bonds_broken_tension + r.bonds_broken_shear,
        grains: r.produced_count,
    }));
    Some(v)
}

/// The load steps of `recs` (first the flow's start, then one record per iteration, load
/// steps in increasing order): each from the record before its first to its last.
pub(super) fn spans(recs: &[Record]) -> Vec<StepSpan> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..recs.len() {
        let r = &recs[i];
        if recs.get(i + 1).is_some_and(|n| n.load_step == r.load_step) {
            continue;
        }
        let s = &recs[start];
        out.push(StepSpan {
            k: r.load_step,
            t0: s.time_s,
            t1: r.time_s,
            mass0: s.mass_g,
            mass: r.mass_g - s.mass_g,
            breaks: r.breaks - s.breaks,
            grains: r.grains - s.grains,
            iterations: i - start,
        });
        start = i;
    }
    out
}

/// The curve of a step: (time since its start s, mass since its start g) at each record.
fn step_curve(recs: &[Record], span: &StepSpan) -> Vec<(f64, f64)> {
    recs.iter()
        .skip(1)
        .filter(|r| r.load_step == span.k && r.time_s > span.t0)
        .map(|r| (r.time_s - span.t0, r.mass_g - span.mass0))
        .collect()
}

/// A load step as "σ' 58, P0 20 MPa" (σ'H/σ'h when they differ).
pub(super) fn step_label(s: &Scenario, k: usize) -> String {
    let st = &s.schedule[k];
    let big = st.sigma_h_max_mpa.unwrap_or(s.loading.sigma_x_mpa);
    let small = st.sigma_h_min_mpa.unwrap_or(s.loading.sigma_y_mpa);
    if big == small {
        format!("σ' {big}, P0 {} MPa", st.p0_mpa)
    } else {
        format!("σ' {big}/{small}, P0 {} MPa", st.p0_mpa)
    }
}

/// σ'H of a load step (MPa).
fn level_of(s: &Scenario, k: usize) -> f64 {
    s.schedule[k]
        .sigma_h_max_mpa
        .unwrap_or(s.loading.sigma_x_mpa)
}

/// The stress levels of `spans` (consecutive load steps with the same σ'H): (σ'H MPa, mass
/// g, breaks, grains, iterations).
fn levels(s: &Scenario, spans: &[StepSpan]) -> Vec<(f64, f64, u64, u64, usize)> {
    let mut out: Vec<(f64, f64, u64, u64, usize)> = Vec::new();
    for sp in spans {
        let sig = level_of(s, sp.k);
        match out.last_mut() {
            Some(l) if l.0 == sig => {
                l.1 += sp.mass;
                l.2 += sp.breaks;
                l.3 += sp.grains;
                l.4 += sp.iterations;
            }
            _ => out.push((sig, sp.mass, sp.breaks, sp.grains, sp.iterations)),
        }
    }
    out
}

fn step_rate(out: &Path) -> Vec<Check> {
    let mut onset = check("step-rate-58", "Fig. 18: onset of sanding at σ' = 30 MPa");
    let mut massive = check(
        "step-rate-58",
        "Fig. 18: massive sanding in the final step, σ' 58 MPa at P0 20 MPa",
    );
    let mut less = check(
        "step-rate-65",
        "Fig. 19: much less sanding in the final step at σ' 65, P0 1 MPa than in the 58 MPa case's final step",
    );
    let mut zone = check(
        "step-rate-65",
        "Fig. 20: degraded zone small at σ' 50 (P0 20), larger at 58 (P0 20), small again at 65 MPa (P0 1)",
    );
    less.needs.push("step-rate-58");
    zone.needs.push("step-rate-58");
    let load = |name: &str| {
        let (s, r) = finished(out, name)?;
        let d = r.first()?.1.clone();
        let recs = records(&d)?;
        let sp = spans(&recs);
        (!sp.is_empty()).then_some((s, d, recs, sp))
    };
    let a = load("step-rate-58");
    let b = load("step-rate-65");
    if let Some((s, _, _, sp)) = &a {
        let lv = levels(s, sp);
        if let Some(first) = lv.iter().find(|l| l.1 > 0.0) {
            onset.ours = format!(
                "first sand in the σ' = {} MPa level; per level (g, bonds broken, grains): {}{}",
                first.0,
                lv.iter()
                    .map(|l| format!("{}: {:.3}, {}, {}", l.0, l.1, l.2, l.3))
                    .collect::<Vec<_>>()
                    .join("; "),
                fraction_note(out, "step-rate-58")
            );
            onset.criterion = format!(
                "the first stress level with produced sand (pre-flow debris not counted) is \
                 {PAPER_ONSET_MPA} MPa"
            );
            onset.decide(first.0 == PAPER_ONSET_MPA, || {
                // A broken bond frees at most two grains: the rest held no bond.
                let free = first.3.saturating_sub(2 * first.2);
                (free > 0).then(|| {
                    format!(
                        "{} grains ({:.3} g) came out in the {} MPa level while {} bonds broke in \
                         it, so at least {free} of them held no bond when the flow started (their \
                         bonds gone with the drilled balls, or never made: partial bonding); the \
                         first flow carries them out",
                        first.3, first.1, first.0, first.2
                    )
                })
            });
        }
        // Massive: the final step's production rate above every earlier step's.
        let rate = |x: &StepSpan| x.mass / (x.t1 - x.t0).max(1e-30);
        if let Some((last, earlier)) = sp.split_last().filter(|(_, e)| !e.is_empty()) {
            let top = earlier
                .iter()
                .max_by(|x, y| rate(x).total_cmp(&rate(y)))
                .expect("non-empty");
            massive.ours = format!(
                "final step ({}) {:.0} g/s ({:.3} g in {:.2} ms); the fastest earlier step ({}) \
                 {:.0} g/s{}",
                step_label(s, last.k),
                rate(last),
                last.mass,
                1e3 * (last.t1 - last.t0),
                step_label(s, top.k),
                rate(top),
                fraction_note(out, "step-rate-58")
            );
            massive.criterion = "the final step produces sand faster than any earlier step".into();
            massive.decide(rate(last) > rate(top), || None);
        }
    }
    if let (Some((sa, da, ra, spa)), Some((sb, db, rb, spb))) = (&a, &b) {
        let (fa, fb) = (spa.last().expect("spans"), spb.last().expect("spans"));
        let (ca, cb) = (step_curve(ra, fa), step_curve(rb, fb));
        let span = (fa.t1 - fa.t0).min(fb.t1 - fb.t0);
        let (ma, mb) = (value_at(&ca, span), value_at(&cb, span));
        less.ours = format!(
            "over the first {:.2} ms of each final step: {} {ma:.3} g, {} {mb:.3} g (×{:.2}); \
             the whole {} step ({:.2} ms) {:.3} g{}",
            1e3 * span,
            step_label(sa, fa.k),
            step_label(sb, fb.k),
            mb / ma,
            step_label(sb, fb.k),
            1e3 * (fb.t1 - fb.t0),
            fb.mass,
            fraction_note(out, "step-rate-65")
        );
        less.criterion = format!(
            "the 65 MPa case's final step produces at most {:.0} % of the 58 MPa case's over the \
             same time from the step's start (and the latter produces sand)",
            100.0 * MUCH_LESS
        );
        less.decide(ma > 0.0 && mb <= MUCH_LESS * ma, || None);
        // Fig. 20: mean failed-zone depth at the end of the last step of the 58 case's
        // level before its final one (σ' 50, P0 20 MPa), and after `span` into each final
        // step.
        let depth = |d: &Path, t: f64| {
            let f = RunFolder::open(d).ok()?;
            f.metrics_upto(f.before(t))
                .ok()
                .map(|m| m.failed_zone_depth_mean_mm)
        };
        let final_level = level_of(sa, fa.k);
        if let Some(prev) = spa.iter().rev().find(|x| level_of(sa, x.k) != final_level) {
            if let (Some(d50), Some(d58), Some(d65)) = (
                depth(da, prev.t1),
                depth(da, fa.t0 + span),
                depth(db, fb.t0 + span),
            ) {
                zone.ours = format!(
                    "mean failed-zone depth at the end of {} {d50:.2} mm; {:.2} ms into the final \
                     steps: {} {d58:.2} mm, {} {d65:.2} mm{}",
                    step_label(sa, prev.k),
                    1e3 * span,
                    step_label(sa, fa.k),
                    step_label(sb, fb.k),
                    fraction_note(out, "step-rate-65")
                );
                zone.criterion =
                    "the 58 MPa final step's zone deeper than both the step before its level's and the 65 MPa final step's"
                        .into();
                zone.decide(d58 > d50 && d58 > d65, || None);
            }
        }
    }
    vec![onset, massive, less, zone]
}

/// What a sensitivity run's flow did to the rock, from its `summary.json`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct FlowFailure {
    /// Bonds broken during the flow (tension and shear, not the pre-flow ones).
    breaks: u64,
    /// The failed zone's greatest depth from the hole wall (mm).
    depth_mm: f64,
}

impl FlowFailure {
    fn read(dir: &Path) -> Option<Self> {
        let v = summary(dir)?;
        Some(Self {
            breaks: v.bonds_broken_tension + v.bonds_broken_shear,
            depth_mm: v.metrics.failed_zone_depth_max_mm,
        })
    }
}

/// Why two runs with different steps per iteration (each: steps, iterations ended by the
/// common time, end state) disagree, where the figures tell: too few pressure updates to
/// judge, or failed zones that differ by at least [`FAILED_ZONE_RATIO`] in bonds broken,
/// which is the rock failing differently, not the coupling interval changing the sand
/// from one failed zone.
fn dem_steps_why(
    (na, ia, fa): (u64, usize, Option<FlowFailure>),
    (nb, ib, fb): (u64, usize, Option<FlowFailure>),
) -> Option<String> {
    if ia.min(ib) < FEW_ITERATIONS {
        return Some(format!(
            "not known; by then the {na}-step run had ended {ia} iterations (pressure \
             updates) and the {nb}-step run {ib}, too few to judge convergence"
        ));
    }
    failed_zones_differ(
        &[
            (format!("the {na}-step run"), fa),
            (format!("the {nb}-step run"), fb),
        ],
        "the coupling interval",
    )
}

/// Why the runs of a sensitivity study (each: "the … run", end state, in the sweep's order)
/// disagree when the rock failed differently: the runs with the fewest and the most bonds
/// broken in the flow differ by at least [`FAILED_ZONE_RATIO`]. `None` when they do not, or
/// when a run's summary lacks the figures.
fn failed_zones_differ(runs: &[(String, Option<FlowFailure>)], parameter: &str) -> Option<String> {
    let states: Vec<(usize, FlowFailure)> = runs
        .iter()
        .enumerate()
        .map(|(i, r)| Some((i, r.1?)))
        .collect::<Option<_>>()?;
    let lo = states.iter().min_by_key(|x| x.1.breaks)?;
    let hi = states.iter().max_by_key(|x| x.1.breaks)?;
    let (a, b) = if lo.0 < hi.0 { (lo, hi) } else { (hi, lo) };
    (hi.1.breaks as f64 >= FAILED_ZONE_RATIO * lo.1.breaks as f64 && hi.1.breaks > 0).then(|| {
        format!(
            "the failed zones differ, not only the sand from them: {} broke {} bonds in the \
             flow (failed zone at most {:.1} mm deep) and {} {} ({:.1} mm). Likely how far \
             failure spreads at this load, which one seed per value cannot separate from \
             {parameter} (several seeds per value would)",
            runs[a.0].0, a.1.breaks, a.1.depth_mm, runs[b.0].0, b.1.breaks, b.1.depth_mm
        )
    })
}

fn sensitivities(out: &Path) -> Vec<Check> {
    let mut dem = check(
        "sens-dem-steps",
        "Fig. 12: curves converge near 10,000 DEM steps per iteration",
    );
    let mut k = check(
        "sens-k-sanded",
        "Fig. 13: insensitive to the sanded-zone permeability above 50 D",
    );
    let mut sph = check(
        "sens-sphere-size",
        "§4.2: results insensitive to the measurement-sphere size once spheres hold ≥ 6 balls",
    );
    // The paper's claim is convergence as the steps per iteration grow: the two largest
    // values (10,000 and 20,000 at the paper's size) are compared at the common flow time
    // (the shortest run's end), with the iterations (pressure updates) each had by then.
    if let Some((_, runs)) = finished(out, "sens-dem-steps") {
        let curves = sweep_curves(&runs);
        let t = curves
            .iter()
            .filter_map(|c| c.points.last().map(|p| p.0))
            .reduce(f64::min)
            .unwrap_or(0.0);
        // (steps per iteration, mass g at t, iterations ended by t, the run's end state).
        let mut by_n: Vec<(u64, f64, usize, Option<FlowFailure>)> = curves
            .iter()
            .filter_map(|c| {
                let n = c.value.parse().ok()?;
                let done = c.points.iter().filter(|p| p.0 <= t * (1.0 + 1e-9)).count();
                Some((n, value_at(&c.points, t), done, FlowFailure::read(&c.dir)))
            })
            .collect();
        by_n.sort_by_key(|x| x.0);
        if let [.., (na, a, ia, fa), (nb, b, ib, fb)] = by_n[..] {
            dem.ours = format!(
                "at the common flow time {:.2} ms: {}; {na} against {nb} differ by {:.0} %{}",
                1e3 * t,
                by_n.iter()
                    .map(|(l, x, _, _)| format!("{l}: {x:.3} g"))
                    .collect::<Vec<_>>()
                    .join(", "),
                100.0 * spread(&[a, b]),
                fraction_note(out, "sens-dem-steps")
            );
            dem.criterion = format!(
                "the two largest steps per iteration within a spread of {:.0} %",
                100.0 * SPREAD_SAME
            );
            dem.decide(spread(&[a, b]) <= SPREAD_SAME, || {
                dem_steps_why((na, ia, fa), (nb, ib, fb))
            });
        }
    }
    if let Some((_, runs)) = finished(out, "sens-k-sanded") {
        // (k D, mass g, end state) per run, by k.
        let mut pts: Vec<(f64, f64, Option<FlowFailure>)> = runs
            .iter()
            .filter_map(|(l, d)| {
                let k: f64 = l.split_once('=')?.1.parse().ok()?;
                Some((k, summary(d)?.produced_mass_g, FlowFailure::read(d)))
            })
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let high: Vec<_> = pts.iter().filter(|p| p.0 >= 50.0).collect();
        let above: Vec<f64> = high.iter().map(|p| p.1).collect();
        let all: Vec<f64> = pts.iter().map(|p| p.1).collect();
        if above.len() >= 2 {
            k.ours = format!(
                "spread {:.0} % for k ≥ 50 D, {:.0} % over all ({} to {} D){}",
                100.0 * spread(&above),
                100.0 * spread(&all),
                pts.first().map_or(0.0, |p| p.0),
                pts.last().map_or(0.0, |p| p.0),
                fraction_note(out, "sens-k-sanded")
            );
            k.criterion = format!("spread ≤ {:.0} % for k ≥ 50 D", 100.0 * SPREAD_SAME);
            k.decide(spread(&above) <= SPREAD_SAME, || {
                let states: Vec<(String, Option<FlowFailure>)> = high
                    .iter()
                    .map(|p| (format!("the {} D run", p.0), p.2))
                    .collect();
                failed_zones_differ(&states, "the sanded-zone permeability")
            });
        }
    }
    if let Some((_, runs)) = finished(out, "sens-sphere-size") {
        // The fewest balls in a sphere: `None` for runs of builds before it was recorded,
        // and then the check has no data.
        let m: Option<Vec<(String, f64, u64)>> = runs
            .iter()
            .map(|(l, d)| {
                let v = summary(d)?;
                Some((
                    l.split_once('=').map_or(l.as_str(), |x| x.1).to_string(),
                    v.produced_mass_g,
                    u64::from(v.sphere_balls_min?),
                ))
            })
            .collect();
        if let Some(m) = m.filter(|m| m.len() >= 2) {
            let masses: Vec<f64> = m.iter().map(|x| x.1).collect();
            sph.ours = format!(
                "{}; spread {:.1} %{}",
                m.iter()
                    .map(|(l, g, n)| format!("{l}: {g:.3} g (fewest balls in a sphere {n})"))
                    .collect::<Vec<_>>()
                    .join(", "),
                100.0 * spread(&masses),
                fraction_note(out, "sens-sphere-size")
            );
            sph.criterion = format!(
                "every sphere ≥ 6 balls and a spread ≤ {:.0} %",
                100.0 * SPREAD_SAME
            );
            sph.decide(
                m.iter().all(|x| x.2 >= 6) && spread(&masses) <= SPREAD_SAME,
                || None,
            );
        }
    }
    vec![dem, k, sph]
}

/// The counts of each verdict, as "11 agree, 5 disagree, 0 not run, 0 without the files
/// they need".
pub fn tally(cs: &[Check]) -> String {
    let n = |v: Verdict| cs.iter().filter(|c| c.verdict == v).count();
    format!(
        "{} agree, {} disagree, {} not run, {} without the files they need",
        n(Verdict::Agrees),
        n(Verdict::Disagrees),
        n(Verdict::NotRun),
        n(Verdict::NoData)
    )
}

impl Verdict {
    /// The verdict as the report's tables write it.
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Agrees => "agrees",
            Verdict::Disagrees => "**disagrees**",
            Verdict::NotRun => "not run",
            Verdict::NoData => "no data",
        }
    }
}

/// The short results table of the README (`sanding reproduce --results-table`): each
/// checked claim of the paper and its verdict on the finished cases under `out`, linked to
/// the case's section of the report at `report` (a path as the README links it).
pub fn results_table(out: &Path, report: &str) -> String {
    let cs = checks(out);
    let mut r = format!(
        "**{}.**\n\n| case | the paper's claim | verdict |\n|---|---|---|\n",
        tally(&cs)
    );
    for c in &cs {
        r.push_str(&format!(
            "| [{}]({report}#{}) | {} | {} |\n",
            c.case,
            c.case,
            c.paper,
            c.verdict.label()
        ));
    }
    r
}

/// The agreement table in Markdown, with its counts.
pub fn section(out: &Path) -> String {
    let cs = checks(out);
    let mut r = format!(
        "## Agreement with the paper\n\nEach checked claim of the paper, our figure and a stated \
         criterion (computed from the runs below; margins in `sanding::reproduce::agreement`). \
         **{}.** Block depths are the paper's dry figures, taken before the flow starts; the step-rate final steps \
         are compared over the same time from each step's start. A reason is given where the \
         numbers behind it hold.\n\n| case | paper | sanding | criterion | verdict | why, if \
         known |\n|---|---|---|---|---|---|\n",
        tally(&cs)
    );
    for c in &cs {
        r.push_str(&format!(
            "| [{}](#{}) | {} | {} | {} | {} | {} |\n",
            c.case,
            c.case,
            c.paper,
            c.ours,
            c.criterion,
            c.verdict.label(),
            c.why
        ));
    }
    r.push('\n');
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::presets::preset;

    /// With no case folders every check says "not run" (none panics on missing files).
    #[test]
    fn nothing_run_is_not_run() {
        let out = std::env::temp_dir().join(format!("sanding-agree-none-{}", std::process::id()));
        let cs = checks(&out);
        assert_eq!(cs.len(), 16);
        assert!(cs.iter().all(|c| c.verdict == Verdict::NotRun));
        assert!(section(&out).contains("**0 agree, 0 disagree, 16 not run, 0 without"));
    }

    /// The committed block runs: Table 2's weakness is a reason only for Table 2's own rock,
    /// not for the calibrated Castlegate (whose 60/30 MPa block gives 0.96 times the sand of
    /// its 60/60 MPa one, also a disagreement).
    #[test]
    fn the_weak_rock_is_a_reason_for_table2_only() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/reproduction");
        let weak = "Table 2's micro-properties make a rock far weaker";
        let t2 = iso_against_aniso_sand(&root);
        assert!(
            t2.verdict == Verdict::Disagrees && t2.why.contains(weak),
            "{}",
            t2.why
        );
        let cg = iso_against_aniso_sand(&root.join("castlegate"));
        assert!(
            cg.verdict == Verdict::Disagrees && !cg.why.contains(weak),
            "{}",
            cg.why
        );
    }

    /// Load steps are cut at the record before each step's first, and stress levels sum
    /// their P0 steps, on hand-made records of the step-rate-65 schedule (26 steps, the last
    /// at σ' 65, P0 1 MPa): one record per step, three for the last.
    #[test]
    fn spans_and_levels_of_a_step_rate_schedule() {
        let s = Scenario::from_toml(preset("step-rate-65").unwrap()).unwrap();
        assert_eq!(s.schedule.len(), 26);
        let rec = |t: f64, k: usize, m: f64, b: u64, g: u64| Record {
            time_s: t,
            load_step: k,
            mass_g: m,
            breaks: b,
            grains: g,
        };
        let mut recs = vec![rec(1.0, 0, 0.0, 0, 0)];
        for k in 0..25 {
            let n = k as u64 + 1;
            recs.push(rec(1.0 + 0.1 * n as f64, k, 0.01 * n as f64, n, 2 * n));
        }
        for (i, m) in [0.5, 0.8, 0.9].iter().enumerate() {
            recs.push(rec(
                3.5 + 0.1 * (i + 1) as f64,
                25,
                0.25 + m,
                30 + i as u64,
                60,
            ));
        }
        let sp = spans(&recs);
        assert_eq!(sp.len(), 26);
        assert!(sp.iter().enumerate().all(|(k, x)| x.k == k));
        assert!((sp[0].t0 - 1.0).abs() < 1e-12 && sp[0].iterations == 1);
        let last = sp[25];
        assert!((last.t0 - 3.5).abs() < 1e-12 && (last.t1 - 3.8).abs() < 1e-12);
        assert_eq!((last.iterations, last.breaks, last.grains), (3, 7, 10));
        assert!((last.mass - 0.9).abs() < 1e-12);
        let c = step_curve(&recs, &last);
        assert_eq!(c.len(), 3);
        assert!((c[0].0 - 0.1).abs() < 1e-12 && (c[0].1 - 0.5).abs() < 1e-12);
        // Halfway through its second iteration: 0.5 + 0.5 × 0.3.
        assert!((value_at(&c, 0.15) - 0.65).abs() < 1e-12);
        let lv = levels(&s, &sp);
        let sig: Vec<f64> = lv.iter().map(|l| l.0).collect();
        assert_eq!(sig, [10.0, 20.0, 30.0, 40.0, 50.0, 65.0]);
        // Five P0 steps of 0.01 g, 1 break and 2 grains each per level.
        assert!((lv[0].1 - 0.05).abs() < 1e-12 && (lv[0].2, lv[0].3, lv[0].4) == (5, 10, 5));
        assert_eq!(step_label(&s, 25), "σ' 65, P0 1 MPa");
    }

    /// Table 1's c = 4.3 MPa, φ = 46.5° give an unconfined strength of 21.5 MPa
    /// (2c cos φ / (1 − sin φ) by hand: 2 · 4.3 · 0.6884 / (1 − 0.7254)); the virtual UCS test
    /// of Table 2's micro-properties is committed in docs/lab/envelope.json.
    #[test]
    fn unconfined_strengths() {
        assert!((mohr_coulomb_ucs(TABLE1_STRENGTH) - 21.56).abs() < 0.05);
        // The σ3 = 0 test is picked: the strength rises with confinement, so it is the
        // weakest of the envelope's tests.
        let u = table2_ucs().unwrap();
        let v: serde_json::Value =
            serde_json::from_str(include_str!("../../docs/lab/envelope.json")).unwrap();
        let peaks: Vec<f64> = v["tests"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["peak_stress_mpa"].as_f64().unwrap())
            .collect();
        assert!(peaks.len() >= 2 && peaks.iter().all(|&p| p >= u) && u > 0.0);
    }

    /// The reason given when the two largest steps per iteration disagree: too few
    /// iterations first, then failed zones that differ by the break ratio, else none.
    #[test]
    fn why_the_steps_per_iteration_disagree() {
        let f = |breaks, depth_mm| Some(FlowFailure { breaks, depth_mm });
        let few = dem_steps_why((10000, 3, f(10, 2.0)), (20000, 1, f(200, 9.0))).unwrap();
        assert!(few.contains("too few") && few.contains("ended 3 iterations"));
        let zone = dem_steps_why((10000, 34, f(256, 7.9)), (20000, 17, f(2196, 18.5))).unwrap();
        assert!(zone.contains("broke 256 bonds") && zone.contains("run 2196 (18.5 mm)"));
        // At the ratio it counts, just below it does not; a missing summary gives no reason.
        assert!(dem_steps_why((1, 5, f(100, 1.0)), (2, 5, f(200, 1.0))).is_some());
        assert!(dem_steps_why((1, 5, f(101, 1.0)), (2, 5, f(200, 1.0))).is_none());
        assert!(dem_steps_why((1, 5, f(0, 0.0)), (2, 5, f(0, 0.0))).is_none());
        assert!(dem_steps_why((1, 5, None), (2, 5, f(200, 1.0))).is_none());
    }

    /// Over several runs the fewest and the most breaks are compared, named in the sweep's
    /// order whichever has more.
    #[test]
    fn failed_zones_of_several_runs() {
        let f = |breaks, depth_mm| Some(FlowFailure { breaks, depth_mm });
        let runs = |b: [u64; 3]| -> Vec<(String, Option<FlowFailure>)> {
            ["50", "100", "200"]
                .iter()
                .zip(b)
                .map(|(k, n)| (format!("the {k} D run"), f(n, n as f64 / 100.0)))
                .collect()
        };
        let why = failed_zones_differ(&runs([2000, 600, 900]), "k").unwrap();
        assert!(
            why.contains("the 50 D run broke 2000 bonds")
                && why.contains("the 100 D run 600 (6.0 mm)"),
            "{why}"
        );
        assert!(
            why.ends_with("separate from k (several seeds per value would)"),
            "{why}"
        );
        assert!(failed_zones_differ(&runs([600, 1100, 900]), "k").is_none());
        let mut missing = runs([600, 5000, 900]);
        missing[1].1 = None;
        assert!(failed_zones_differ(&missing, "k").is_none());
    }

    /// The factor-of-2 rule is inclusive at both ends and refuses a zero or undefined ratio.
    #[test]
    fn within_a_factor_of_two() {
        assert!(within_factor(2.0, 1.0) && within_factor(0.5, 1.0));
        assert!(!within_factor(2.01, 1.0) && !within_factor(0.49, 1.0));
        assert!(!within_factor(0.0, 1.0) && !within_factor(1.0, 0.0));
        assert!(!within_factor(f64::NAN, 1.0));
    }
}
