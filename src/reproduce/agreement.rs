//! The report's opening section (issue 10, "where we disagree with the paper, the report
//! says so, and why if known"): each claim of the paper the issue lists, the paper's number,
//! ours, the criterion, and whether they agree. Every figure is computed here from the case
//! folders; the criteria are the constants below, stated in the report beside each verdict.
//!
//! Two comparisons are made on the paper's own footing rather than on the end-of-run table:
//! - the block breakouts' depths are the paper's *dry* plastic thickness (§4.3: before flow),
//!   so they are taken from the cracks made before the flow began
//!   ([`crate::scenario::run::preflow_metrics`]);
//! - the step-rate tests' final steps (58/20 against 65/1 MPa, Fig. 18–20) are compared over
//!   the same length of time from the start of each step: the 65/1 case's last step runs for
//!   the rest of its flow time (0.52–0.6 s in the paper, five of our iterations at 0.05 of the
//!   time) while 58/20's last step has the per-step limit (one iteration).

use std::path::{Path, PathBuf};

use super::{
    fraction, mohr_coulomb_ucs, pooled_v_shape, risnes_thickness, summary, sweep_curves,
    table2_strength, table2_ucs, value_at, TABLE1_STRENGTH,
};
use crate::scenario::run::{metrics_upto, preflow_metrics};
use crate::scenario::Scenario;

/// Two figures agree when their ratio lies within [1/FACTOR, FACTOR]: the margin
/// for the DEM plastic width against Risnes, used for every depth and width.
pub const FACTOR: f64 = 2.0;
/// A V-shape ratio "clearly above 1" (anisotropic breakout along σh): at least this.
pub const V_CLEAR: f64 = 1.8;
/// A V-shape ratio "near 1" (uniform ring): within this range.
pub const V_NEAR: (f64, f64) = (0.67, 1.5);
/// "Insensitive", "converged", "the same": a spread (max − min)/mean of at most this.
pub const SPREAD_SAME: f64 = 0.2;
/// "Much less": at most this fraction of the other.
pub const MUCH_LESS: f64 = 2.0 / 3.0;
/// A "jump" of produced mass from P0 = 10 to 15 MPa: an increase at least this many times
/// the increase from 5 to 10 MPa (both steps are 5 MPa).
pub const JUMP: f64 = 2.0;

/// Whether our figure agrees with the paper's claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Agrees,
    Disagrees,
    /// A case it needs has not finished.
    NotRun,
    /// The cases have finished, but their folders lack a file the check reads (the quick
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

fn within_factor(a: f64, b: f64) -> bool {
    let r = a / b;
    r.is_finite() && (1.0 / FACTOR..=FACTOR).contains(&r)
}

fn verdict(ok: bool) -> Verdict {
    if ok {
        Verdict::Agrees
    } else {
        Verdict::Disagrees
    }
}

/// A case's scenario and its run folders (one, or one per sweep value), when every run has
/// finished.
fn finished(out: &Path, name: &str) -> Option<(Scenario, Vec<(String, PathBuf)>)> {
    let (s, runs) = super::case_runs(out, name)?;
    runs.iter()
        .all(|(_, d)| d.join("summary.json").exists())
        .then_some((s, runs))
}

/// The mean over a case's runs (seeds in the quick version) of a summary number.
fn mean_of(runs: &[(String, PathBuf)], key: &str) -> Option<f64> {
    let v: Option<Vec<f64>> = runs
        .iter()
        .map(|(_, d)| summary(d)?[key].as_f64())
        .collect();
    let v = v?;
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// A note for a verdict made on a fraction run.
fn fraction_note(out: &Path, name: &str) -> String {
    fraction(&out.join(name))
        .map(|(f, _)| format!(" (fraction run: {f} of the paper's time)"))
        .unwrap_or_default()
}

/// Dry (before-flow) failed-zone depth of a block case, mean over its runs of the maximum
/// and of the mean over sectors (mm).
fn dry_depth(s: &Scenario, runs: &[(String, PathBuf)]) -> Option<(f64, f64)> {
    let mut m = Vec::new();
    for (_, d) in runs {
        let x = preflow_metrics(s, d).ok()?;
        m.push((x.failed_zone_depth_max_mm, x.failed_zone_depth_mean_mm));
    }
    let n = m.len().max(1) as f64;
    Some((
        m.iter().map(|x| x.0).sum::<f64>() / n,
        m.iter().map(|x| x.1).sum::<f64>() / n,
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
    let Some(dem) = mean_of(&runs, "plastic_width_mm") else {
        return c;
    };
    let (t1, _) = risnes_thickness(&s, 0.0, TABLE1_STRENGTH);
    let (t2, _) = risnes_thickness(&s, 0.0, table2_strength());
    c.ours = format!(
        "DEM {dem:.2} mm; Risnes {t1:.2} mm with Table 1's strength (×{:.2}), {t2:.2} mm with \
         the DEM material's (×{:.2})",
        dem / t1,
        dem / t2
    );
    c.criterion = format!("DEM within ×{FACTOR} of both");
    c.verdict = verdict(within_factor(dem, t1) && within_factor(dem, t2));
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
        mean_of(&runs, "plastic_width_mm"),
        mean_of(&dry, "plastic_width_mm"),
    ) else {
        return c;
    };
    let p0 = s.schedule.first().map_or(0.0, |x| x.p0_mpa);
    let (t1, _) = risnes_thickness(&s, p0, TABLE1_STRENGTH);
    c.ours = format!(
        "DEM {w:.2} mm with flow against {w0:.2} mm dry; Risnes with P0 {t1:.2} mm (×{:.2})",
        w / t1
    );
    c.criterion = format!("wider than dry, and within ×{FACTOR} of Risnes");
    c.verdict = verdict(w > w0 && within_factor(w, t1));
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
            let Some((s, runs)) = finished(out, name) else {
                return c;
            };
            let (Some((dmax, dmean)), Some(end_max), Some(end_mean)) = (
                dry_depth(&s, &runs),
                mean_of(&runs, "failed_zone_depth_max_mm"),
                mean_of(&runs, "failed_zone_depth_mean_mm"),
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
            c.verdict = verdict(within_factor(dmax, mm));
            if c.verdict == Verdict::Disagrees {
                c.why = "not known".into();
            }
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
        if finished(out, name).is_none() {
            continue;
        }
        let Some((h, big, ratio)) = pooled_v_shape(&out.join(name)) else {
            continue;
        };
        let depth = finished(out, name).and_then(|(_, r)| mean_of(&r, "depth_ratio_h_H"));
        c.ours = format!(
            "V-shape ratio {ratio:.2} ({h} cracks in the σh quadrants, {big} in the σH ones); \
             depth ratio h/H {}",
            depth.map_or("—".into(), |d| format!("{d:.2}"))
        );
        if clear {
            c.criterion = format!("V-shape ratio ≥ {V_CLEAR}");
            c.verdict = verdict(ratio >= V_CLEAR);
        } else {
            c.criterion = format!("V-shape ratio within [{}, {}]", V_NEAR.0, V_NEAR.1);
            c.verdict = verdict((V_NEAR.0..=V_NEAR.1).contains(&ratio));
        }
        if c.verdict == Verdict::Disagrees {
            c.why = "not known".into();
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
        mean_of(&ri, "produced_mass_g"),
        mean_of(&ra, "produced_mass_g"),
    ) else {
        return c;
    };
    c.ours = format!(
        "60/30 MPa: {ma:.3} g; 60/60 MPa: {mi:.3} g (×{:.2})",
        ma / mi
    );
    c.criterion = format!(
        "60/30 more than 60/60, by at most {:.0} %",
        100.0 * SPREAD_SAME
    );
    c.verdict = verdict(ma > mi && ma <= (1.0 + SPREAD_SAME) * mi);
    if c.verdict == Verdict::Disagrees {
        let (di, da) = (
            mean_of(&ri, "failed_zone_depth_mean_mm"),
            mean_of(&ra, "failed_zone_depth_mean_mm"),
        );
        let weak = table2_ucs().map_or(String::new(), |u| {
            format!(
                "Table 2's micro-properties make a rock far weaker unconfined than Table 1's \
                 (UCS {u:.1} MPa in the virtual test against {:.1} MPa from c, φ); ",
                mohr_coulomb_ucs(TABLE1_STRENGTH)
            )
        });
        c.why = match (di, da) {
            (Some(di), Some(da)) if ma < mi && di > da => format!(
                "not known for certain: {weak}our 60/60 MPa hole fails all round (mean \
                 failed-zone depth {di:.1} mm over the sectors at the end) and the 60/30 MPa one \
                 in two lobes (mean {da:.1} mm), so more failed rock is open to the flow in the \
                 isotropic case"
            ),
            _ => "not known".into(),
        };
    }
    c
}

fn pressure_series(out: &Path) -> Vec<Check> {
    let name = "block-pressure-series";
    let mut order = check(name, "Fig. 17: produced mass grows with P0");
    let mut jump = check(name, "Fig. 17: a big jump from P0 = 10 to 15 MPa");
    let Some((_, runs)) = finished(out, name) else {
        return vec![order, jump];
    };
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for (label, d) in &runs {
        let (Some(p0), Some(m)) = (
            label
                .strip_prefix("p0_mpa=")
                .and_then(|x| x.parse::<f64>().ok()),
            summary(d).and_then(|v| v["produced_mass_g"].as_f64()),
        ) else {
            return vec![order, jump];
        };
        pts.push((p0, m));
    }
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let frac = fraction_note(out, name);
    order.ours = format!(
        "{}{frac}",
        pts.iter()
            .map(|(p, m)| format!("{p} MPa: {m:.3} g"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    order.criterion = "rises at every step of P0".into();
    order.verdict = verdict(pts.windows(2).all(|w| w[1].1 > w[0].1));
    let mass = |p: f64| pts.iter().find(|x| x.0 == p).map(|x| x.1);
    if let (Some(a), Some(b), Some(c)) = (mass(5.0), mass(10.0), mass(15.0)) {
        jump.ours = format!(
            "+{:.3} g from 10 to 15 MPa against +{:.3} g from 5 to 10 MPa (×{:.2}){frac}",
            c - b,
            b - a,
            (c - b) / (b - a)
        );
        jump.criterion = format!("the 10→15 MPa increase ≥ {JUMP}× the 5→10 MPa one");
        jump.verdict = verdict(c - b >= JUMP * (b - a));
        if jump.verdict == Verdict::Disagrees {
            jump.why = if frac.is_empty() {
                "not known".into()
            } else {
                "not known; the runs are still producing at their end, so the full length may \
                 differ (the paper's curves run to 0.05 s)"
                    .into()
            };
        }
    }
    vec![order, jump]
}

/// (time s, load step, cumulative mass g, cumulative breaks, cumulative grains).
type Rec = (f64, usize, f64, u64, u64);

/// A step-rate run's coupled records: (time s, load step, cumulative mass g, cumulative
/// breaks, cumulative grains), with the flow's start as a first record at zero.
fn step_records(s: &Scenario, dir: &Path) -> Option<Vec<Rec>> {
    #[derive(serde::Deserialize)]
    struct Row {
        time_s: f64,
        load_step: usize,
        produced_mass_g: f64,
        bonds_broken_tension: u64,
        bonds_broken_shear: u64,
        produced_count: u64,
    }
    let rows: Vec<Row> = crate::output::table::read_csv(&dir.join("series.csv")).ok()?;
    let t0 = crate::scenario::run::flow_start_time_s(s, dir)?;
    let mut v = vec![(t0, 0, 0.0, 0, 0)];
    v.extend(rows.iter().map(|r| {
        (
            r.time_s,
            r.load_step,
            r.produced_mass_g,
            r.bonds_broken_tension + r.bonds_broken_shear,
            r.produced_count,
        )
    }));
    Some(v)
}

/// A run's final load step: (its start time s, its curve of (time since its start s, mass
/// produced since its start g)).
fn final_step(recs: &[Rec]) -> Option<(f64, Vec<(f64, f64)>)> {
    let last = recs.last()?.1;
    let i = recs.iter().rposition(|r| r.1 != last || r.0 == recs[0].0)?;
    let (t0, m0) = (recs[i].0, recs[i].2);
    let pts = recs[i + 1..]
        .iter()
        .map(|r| (r.0 - t0, r.2 - m0))
        .collect::<Vec<_>>();
    (!pts.is_empty()).then_some((t0, pts))
}

/// The produced mass, breaks and grains of each stress level (load steps with the same
/// σ'H/σ'h, in schedule order): (σ'H MPa, mass g, breaks, grains).
fn levels(s: &Scenario, recs: &[Rec]) -> Vec<(f64, f64, u64, u64)> {
    let mut out: Vec<(f64, f64, u64, u64)> = Vec::new();
    let (mut m0, mut b0, mut g0) = (0.0, 0, 0);
    for k in 0..s.schedule.len() {
        let Some(end) = recs.iter().skip(1).rfind(|r| r.1 == k) else {
            break;
        };
        let sig = s.schedule[k]
            .sigma_h_max_mpa
            .unwrap_or(s.loading.sigma_x_mpa);
        match out.last_mut() {
            Some(l) if l.0 == sig => {
                l.1 += end.2 - m0;
                l.2 += end.3 - b0;
                l.3 += end.4 - g0;
            }
            _ => out.push((sig, end.2 - m0, end.3 - b0, end.4 - g0)),
        }
        (m0, b0, g0) = (end.2, end.3, end.4);
    }
    out
}

fn step_rate(out: &Path) -> Vec<Check> {
    let mut onset = check("step-rate-58", "Fig. 18: onset of sanding at σ' = 30 MPa");
    let mut massive = check("step-rate-58", "Fig. 18: massive sanding at 58/20 MPa");
    let mut less = check(
        "step-rate-65",
        "Fig. 19: much less sanding in the final 65/1 MPa step than in the final 58/20 MPa one",
    );
    let mut zone = check(
        "step-rate-65",
        "Fig. 20: degraded zone small at 50/20, larger at 58/20, small again at 65/1 MPa",
    );
    less.needs.push("step-rate-58");
    zone.needs.push("step-rate-58");
    let a = finished(out, "step-rate-58").and_then(|(s, r)| {
        let d = r[0].1.clone();
        step_records(&s, &d).map(|rec| (s, d, rec))
    });
    let b = finished(out, "step-rate-65").and_then(|(s, r)| {
        let d = r[0].1.clone();
        step_records(&s, &d).map(|rec| (s, d, rec))
    });
    if let Some((s, _, rec)) = &a {
        let lv = levels(s, rec);
        if let Some(first) = lv.iter().find(|l| l.1 > 0.0) {
            onset.ours = format!(
                "first sand in the σ' = {} MPa level; per level (g, bonds broken): {}{}",
                first.0,
                lv.iter()
                    .map(|l| format!("{}: {:.3}, {}", l.0, l.1, l.2))
                    .collect::<Vec<_>>()
                    .join("; "),
                fraction_note(out, "step-rate-58")
            );
            onset.criterion =
                "the first stress level with produced sand (pre-flow debris not counted) is 30 MPa"
                    .into();
            onset.verdict = verdict(first.0 == 30.0);
            if onset.verdict == Verdict::Disagrees {
                // Fewer bonds broke in the level than grains came out: most of those grains
                // held no bond when the flow started.
                onset.why = if first.2 < first.3 {
                    format!(
                        "{} grains ({:.3} g) came out in the {} MPa level while {} bonds broke in \
                         it: most were already free, their bonds gone with the drilled balls or \
                         never made (partial bonding), and the first flow carries them out",
                        first.3, first.1, first.0, first.2
                    )
                } else {
                    "not known".into()
                };
            }
        }
        // Massive: the final step produces more than any earlier one.
        let steps: Vec<(usize, f64)> = (0..s.schedule.len())
            .filter_map(|k| {
                let end = rec.iter().rfind(|r| r.1 == k && r.0 > rec[0].0)?;
                let start = rec
                    .iter()
                    .rfind(|r| r.0 < end.0 && (r.1 < k || r.0 == rec[0].0))?;
                Some((k, end.2 - start.2))
            })
            .collect();
        if let Some(&(k_last, m_last)) = steps.last() {
            let (k_next, m_next) = steps[..steps.len() - 1]
                .iter()
                .copied()
                .max_by(|x, y| x.1.total_cmp(&y.1))
                .unwrap_or((k_last, 0.0));
            let label = |k: usize| {
                let st = &s.schedule[k];
                format!(
                    "{}/{}",
                    st.sigma_h_max_mpa.unwrap_or(s.loading.sigma_x_mpa),
                    st.p0_mpa
                )
            };
            massive.ours = format!(
                "final step ({}) {m_last:.3} g; the most of any earlier step {m_next:.3} g ({}){}",
                label(k_last),
                label(k_next),
                fraction_note(out, "step-rate-58")
            );
            massive.criterion = "the final step produces more than any earlier step".into();
            massive.verdict = verdict(m_last > m_next);
            if massive.verdict == Verdict::Disagrees {
                massive.why = "not known".into();
            }
        }
    }
    if let (Some((sa, da, ra)), Some((sb, db, rb))) = (&a, &b) {
        if let (Some((ta, ca)), Some((tb, cb))) = (final_step(ra), final_step(rb)) {
            let span = ca
                .last()
                .map_or(0.0, |p| p.0)
                .min(cb.last().map_or(0.0, |p| p.0));
            let (ma, mb) = (value_at(&ca, span), value_at(&cb, span));
            let whole_b = cb.last().map_or(0.0, |p| p.1);
            less.ours = format!(
                "over the first {:.2} ms of each final step: 58/20 {ma:.3} g, 65/1 {mb:.3} g \
                 (×{:.2}); the whole 65/1 step ({:.2} ms) {whole_b:.3} g{}",
                1e3 * span,
                mb / ma,
                1e3 * cb.last().map_or(0.0, |p| p.0),
                fraction_note(out, "step-rate-65")
            );
            less.criterion = format!(
                "65/1 at most {:.0} % of 58/20 over the same time from the step's start",
                100.0 * MUCH_LESS
            );
            less.verdict = verdict(mb <= MUCH_LESS * ma);
            if less.verdict == Verdict::Disagrees {
                less.why = "not known".into();
            }
            // Fig. 20: mean failed-zone depth at the end of 50/20 (the 58 case's step
            // before its last), of 58/20, and of 65/1 after the same time.
            let depth = |s: &Scenario, d: &Path, t: f64| {
                metrics_upto(s, d, t)
                    .ok()
                    .map(|m| m.failed_zone_depth_mean_mm)
            };
            if let (Some(d50), Some(d58), Some(d65)) = (
                depth(sa, da, ta),
                depth(sa, da, ta + span),
                depth(sb, db, tb + span),
            ) {
                zone.ours = format!(
                    "mean failed-zone depth at the end of 50/20 {d50:.2} mm, of 58/20 {d58:.2} mm, \
                     65/1 after the same {:.2} ms {d65:.2} mm{}",
                    1e3 * span,
                    fraction_note(out, "step-rate-65")
                );
                zone.criterion = "58/20 deeper than both 50/20 and 65/1".into();
                zone.verdict = verdict(d58 > d50 && d58 > d65);
                if zone.verdict == Verdict::Disagrees {
                    zone.why = "not known".into();
                }
            }
        }
    }
    vec![onset, massive, less, zone]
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
    let spread = |m: &[f64]| {
        let lo = m.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = m.iter().copied().fold(0.0, f64::max);
        (hi - lo) / (0.5 * (hi + lo)).max(1e-12)
    };
    // The paper's claim is convergence as the steps per iteration grow: the two largest
    // values (10,000 and 20,000 at the paper's size) are compared at the common flow time
    // (the shortest run's end), with the iterations (pressure updates) each had by then.
    if let Some((_, runs)) = finished(out, "sens-dem-steps") {
        let curves = sweep_curves(&runs);
        let t = curves
            .iter()
            .filter_map(|c| c.1.last().map(|p| p.0))
            .reduce(f64::min)
            .unwrap_or(0.0);
        // (steps per iteration, mass g at t, iterations ended by t).
        let mut by_n: Vec<(u64, f64, usize)> = curves
            .iter()
            .filter_map(|(l, pts)| {
                let n = l.split(" = ").nth(1)?.parse().ok()?;
                let done = pts.iter().filter(|p| p.0 <= t * (1.0 + 1e-9)).count();
                Some((n, value_at(pts, t), done))
            })
            .collect();
        by_n.sort_by_key(|x| x.0);
        if let [.., (na, a, ia), (nb, b, ib)] = by_n[..] {
            dem.ours = format!(
                "at the common flow time {:.2} ms: {}; {na} against {nb} differ by {:.0} %{}",
                1e3 * t,
                by_n.iter()
                    .map(|(l, x, _)| format!("{l}: {x:.3} g"))
                    .collect::<Vec<_>>()
                    .join(", "),
                100.0 * spread(&[a, b]),
                fraction_note(out, "sens-dem-steps")
            );
            dem.criterion = format!(
                "the two largest steps per iteration within {:.0} % of each other",
                100.0 * SPREAD_SAME
            );
            dem.verdict = verdict(spread(&[a, b]) <= SPREAD_SAME);
            if dem.verdict == Verdict::Disagrees {
                dem.why = format!(
                    "not known; by then the {na}-step run had ended {ia} iterations (pressure \
                     updates) and the {nb}-step run {ib}, so the comparison rests on very few"
                );
            }
        }
    }
    if let Some((_, runs)) = finished(out, "sens-k-sanded") {
        let pts: Vec<(f64, f64)> = runs
            .iter()
            .filter_map(|(l, d)| {
                let k: f64 = l.split_once('=')?.1.parse().ok()?;
                Some((k, summary(d)?["produced_mass_g"].as_f64()?))
            })
            .collect();
        let above: Vec<f64> = pts.iter().filter(|p| p.0 >= 50.0).map(|p| p.1).collect();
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
            k.verdict = verdict(spread(&above) <= SPREAD_SAME);
            if k.verdict == Verdict::Disagrees {
                k.why = "not known".into();
            }
        }
    }
    if let Some((_, runs)) = finished(out, "sens-sphere-size") {
        // The fewest balls in a sphere: `None` for runs of builds before it was recorded.
        let m: Option<Vec<(String, f64, Option<u64>)>> = runs
            .iter()
            .map(|(l, d)| {
                let v = summary(d)?;
                Some((
                    l.split_once('=').map_or(l.as_str(), |x| x.1).to_string(),
                    v["produced_mass_g"].as_f64()?,
                    v["sphere_balls_min"].as_u64(),
                ))
            })
            .collect();
        if let Some(m) = m.filter(|m| m.len() >= 2) {
            let masses: Vec<f64> = m.iter().map(|x| x.1).collect();
            sph.ours = format!(
                "{}; spread {:.1} %{}",
                m.iter()
                    .map(|(l, g, n)| format!(
                        "{l}: {g:.3} g (fewest balls in a sphere {})",
                        n.map_or("not recorded".into(), |n| n.to_string())
                    ))
                    .collect::<Vec<_>>()
                    .join(", "),
                100.0 * spread(&masses),
                fraction_note(out, "sens-sphere-size")
            );
            sph.criterion = format!(
                "no sphere below 6 balls and a spread ≤ {:.0} %",
                100.0 * SPREAD_SAME
            );
            sph.verdict = verdict(
                m.iter().all(|x| x.2.is_none_or(|n| n >= 6)) && spread(&masses) <= SPREAD_SAME,
            );
            if sph.verdict == Verdict::Disagrees {
                sph.why = "not known".into();
            }
        }
    }
    vec![dem, k, sph]
}

/// The agreement table in Markdown, with its counts.
pub fn section(out: &Path) -> String {
    let cs = checks(out);
    let n = |v: Verdict| cs.iter().filter(|c| c.verdict == v).count();
    let mut r = format!(
        "## Agreement with the paper\n\nEach claim the issue lists, our figure and a stated \
         criterion (computed from the runs below; margins in `sanding::reproduce::agreement`). \
         **{} agree, {} disagree, {} not run, {} without the files they need.** Block depths are the paper's dry figures, taken \
         before the flow starts; the step-rate final steps are compared over the same time from \
         each step's start.\n\n| case | paper | sanding | criterion | verdict | why, if known |\n\
         |---|---|---|---|---|---|\n",
        n(Verdict::Agrees),
        n(Verdict::Disagrees),
        n(Verdict::NotRun),
        n(Verdict::NoData)
    );
    for c in &cs {
        let v = match c.verdict {
            Verdict::Agrees => "agrees",
            Verdict::Disagrees => "**disagrees**",
            Verdict::NotRun => "not run",
            Verdict::NoData => "no data",
        };
        r.push_str(&format!(
            "| [{}](#{}) | {} | {} | {} | {v} | {} |\n",
            c.case,
            c.case,
            c.paper,
            c.ours,
            c.criterion,
            if c.why.is_empty() { "" } else { &c.why }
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

    /// The final load step is cut from the step before it, and stress levels sum their P0
    /// steps, on hand-made records of the step-rate-65 schedule (26 steps, the last at
    /// 65/1 MPa): one record per step, three for the last.
    #[test]
    fn final_step_and_levels_of_a_step_rate_schedule() {
        let s = Scenario::from_toml(preset("step-rate-65").unwrap()).unwrap();
        assert_eq!(s.schedule.len(), 26);
        let mut recs: Vec<Rec> = vec![(1.0, 0, 0.0, 0, 0)];
        for k in 0..25 {
            let n = k as u64 + 1;
            recs.push((1.0 + 0.1 * n as f64, k, 0.01 * n as f64, n, 2 * n));
        }
        for (i, m) in [0.5, 0.8, 0.9].iter().enumerate() {
            recs.push((3.5 + 0.1 * (i + 1) as f64, 25, 0.25 + m, 30 + i as u64, 60));
        }
        let (t0, pts) = final_step(&recs).unwrap();
        assert!((t0 - 3.5).abs() < 1e-12);
        assert_eq!(pts.len(), 3);
        assert!((pts[0].0 - 0.1).abs() < 1e-12 && (pts[0].1 - 0.5).abs() < 1e-12);
        // Halfway through its second iteration: 0.5 + 0.5 × 0.3.
        assert!((value_at(&pts, 0.15) - 0.65).abs() < 1e-12);
        let lv = levels(&s, &recs);
        let sig: Vec<f64> = lv.iter().map(|l| l.0).collect();
        assert_eq!(sig, [10.0, 20.0, 30.0, 40.0, 50.0, 65.0]);
        // Five P0 steps of 0.01 g, 1 break and 2 grains each per level; the last level all
        // that its step added.
        assert!((lv[0].1 - 0.05).abs() < 1e-12 && lv[0].2 == 5 && lv[0].3 == 10);
        assert!((lv[5].1 - 0.9).abs() < 1e-12 && lv[5].2 == 7 && lv[5].3 == 10);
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

    /// The factor-of-2 rule is inclusive at both ends and refuses a zero or undefined ratio.
    #[test]
    fn within_a_factor_of_two() {
        assert!(within_factor(2.0, 1.0) && within_factor(0.5, 1.0));
        assert!(!within_factor(2.01, 1.0) && !within_factor(0.49, 1.0));
        assert!(!within_factor(0.0, 1.0) && !within_factor(1.0, 0.0));
        assert!(!within_factor(f64::NAN, 1.0));
    }
}
