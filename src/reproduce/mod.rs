//! `sanding reproduce` (issue 10): runs the paper's cases (spec §8.1) from the presets,
//! full size or `--quick` (clearly labelled reduced versions), and writes `report.md`
//! putting the paper's claim next to our number for each case. Cases run one at a time may
//! be merged: a case whose folder already holds a `summary.json` is not run again.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::analytical::{OuterStress, RisnesInput};
use crate::scenario::presets::preset;
use crate::scenario::run::{run, RunError, RunOptions};
use crate::scenario::{Scenario, ShapeKind};

/// The cases of the paper, in the report's order: (preset, figure, the paper's claim).
pub const CASES: &[(&str, &str, &str)] = &[
    ("twc-dry", "Fig. 7", "plastic zone 2.6 mm (Risnes, 60 MPa dry); DEM σθ peak lower and smoother; both → 60 MPa at R0"),
    ("twc-flow", "Fig. 8", "plastic zone grows with flow at P0 = 10 MPa (Risnes ≈ 3.1 mm effective / 2.8 mm total reading)"),
    ("block-iso", "Fig. 14a-b, 16", "uniform circular breakout; plastic thickness 3 mm DEM vs 2.6 mm analytical"),
    ("block-aniso", "Fig. 14c-d, 16", "V-shaped breakout along σh, 8 mm DEM (the paper's 7 mm analytical cannot be reproduced, spec §7.3); slightly more sand than isotropic"),
    ("block-pressure-series", "Fig. 17", "produced mass grows with P0, with a jump from 10 to 15 MPa"),
    ("step-rate-58", "Fig. 18, 20", "sanding onset at σ' = 30 MPa; massive sanding at 58/20 MPa"),
    ("step-rate-65", "Fig. 19, 20", "much less sanding at 65/1 MPa than at 58/20"),
    ("sens-dem-steps", "Fig. 12", "sanding curves converge near 10,000 DEM steps per iteration; total mass the same"),
    ("sens-k-sanded", "Fig. 13", "insensitive to the sanded-zone permeability above 50 D"),
    ("sens-sphere-size", "§4.2", "results need ≥ 6 balls per sphere; 1.6 × block length adopted"),
];

/// The reduced version of a case for `--quick`: a smaller specimen (40 × 40 × 10 mm block,
/// R 30 × 8 mm cylinder, 6 mm hole), a coarse grid with ≥ 6 balls per block, 1,500 DEM
/// steps per iteration and at most a few iterations per load step. Same micro-properties.
pub fn quick(mut s: Scenario) -> Scenario {
    let sp = &mut s.specimen;
    match sp.shape {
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
    s.loading.hole_radius_mm = 6.0;
    s.loading.drill_stages = 5;
    s.loading.drill_steps_per_stage = 400;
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

/// Runs the chosen cases into `out/CASE/` and writes `out/report.md`.
pub fn reproduce(out: &Path, quick_mode: bool, only: Option<&str>) -> Result<PathBuf, RunError> {
    if let Some(c) = only {
        if !CASES.iter().any(|k| k.0 == c) {
            return Err(RunError::Refused(format!(
                "no case {c:?}; cases: {}",
                CASES.iter().map(|k| k.0).collect::<Vec<_>>().join(", ")
            )));
        }
    }
    std::fs::create_dir_all(out)
        .map_err(|e| RunError::Refused(format!("{}: {e}", out.display())))?;
    for (name, _, _) in CASES {
        if only.is_some_and(|c| c != *name) {
            continue;
        }
        let dir = out.join(name);
        if dir.join("summary.json").exists() || sweep_done(&dir) {
            continue;
        }
        if dir.exists() {
            std::fs::remove_dir_all(&dir)
                .map_err(|e| RunError::Refused(format!("{}: {e}", dir.display())))?;
        }
        let mut s = Scenario::from_toml(preset(name).expect("every case has a preset"))?;
        if quick_mode {
            s = quick(s);
        }
        let t = Instant::now();
        run(&s, &dir, &RunOptions::default())?;
        let _ = std::fs::write(
            dir.join("run_time_s.txt"),
            format!("{:.1}\n", t.elapsed().as_secs_f64()),
        );
    }
    let report = out.join("report.md");
    crate::fsutil::write_atomic(&report, report_text(out, quick_mode).as_bytes())
        .map_err(|e| RunError::Refused(format!("{}: {e}", report.display())))?;
    Ok(report)
}

fn sweep_done(dir: &Path) -> bool {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return false;
    };
    let subs: Vec<_> = rd
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .collect();
    !subs.is_empty() && subs.iter().all(|e| e.path().join("summary.json").exists())
}

fn summary(dir: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).ok()?).ok()
}

fn num(v: &serde_json::Value, k: &str) -> String {
    match v.get(k).and_then(|x| x.as_f64()) {
        Some(x) => format!("{x:.3}"),
        None => "—".into(),
    }
}

/// Risnes plastic thickness (mm) for a TWC scenario, with both readings of the outer stress.
fn risnes_thickness(s: &Scenario, p0: f64) -> (f64, f64) {
    let th = |outer| {
        RisnesInput {
            sigma: s.loading.sigma_r_mpa * 1e6,
            outer_stress: outer,
            p0: p0 * 1e6,
            ri: s.loading.hole_radius_mm * 1e-3,
            ro: s.specimen.radius_mm * 1e-3,
            height: s.specimen.height_mm * 1e-3,
            ..Default::default()
        }
        .solve()
        .map(|x| x.plastic_thickness() * 1e3)
        .unwrap_or(f64::NAN)
    };
    (th(OuterStress::Effective), th(OuterStress::Total))
}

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
            "These are **reduced** versions (`sanding reproduce --quick`): 40 × 40 × 10 mm blocks or R 30 × 8 mm \
             cylinders with a 6 mm hole, a 3 × 8 × 1 grid, 1,500 DEM steps per iteration and a few iterations per \
             load step. They check the chain and the direction of the effects, not the paper's numbers.\n"
        );
    }
    for (name, fig, claim) in CASES {
        let dir = out.join(name);
        let _ = writeln!(r, "## {name} ({fig})\n\n**Paper:** {claim}\n");
        let t = std::fs::read_to_string(dir.join("run_time_s.txt")).unwrap_or_default();
        let Ok(text) = std::fs::read_to_string(dir.join("scenario.toml")) else {
            let _ = writeln!(r, "_Not run._\n");
            continue;
        };
        let Ok(s) = Scenario::from_toml(&text) else {
            continue;
        };
        let runs: Vec<(String, PathBuf)> = match s.expand() {
            Ok(v) if s.sweep.is_some() => v
                .into_iter()
                .map(|(sub, _)| (sub.clone(), dir.join(sub)))
                .collect(),
            _ => vec![(String::new(), dir.clone())],
        };
        let _ = writeln!(r, "| run | produced g | pre-flow g | breaks T/S | failed-zone depth max mm | depth ratio h/H | plastic width mm | onset s |");
        let _ = writeln!(r, "|---|---|---|---|---|---|---|---|");
        for (label, d) in &runs {
            match summary(d) {
                Some(v) => {
                    let _ = writeln!(
                        r,
                        "| {} | {} | {} | {}/{} | {} | {} | {} | {} |",
                        if label.is_empty() {
                            name.to_string()
                        } else {
                            label.clone()
                        },
                        num(&v, "produced_mass_g"),
                        num(&v, "produced_mass_preflow_g"),
                        v["bonds_broken_tension"],
                        v["bonds_broken_shear"],
                        num(&v, "failed_zone_depth_max_mm"),
                        num(&v, "depth_ratio_h_H"),
                        num(&v, "plastic_width_mm"),
                        num(&v, "onset_time_s"),
                    );
                }
                None => {
                    let _ = writeln!(r, "| {label} | not finished | | | | | | |");
                }
            }
        }
        if s.specimen.shape == ShapeKind::Cylinder {
            let p0 = s.schedule.first().map_or(0.0, |x| x.p0_mpa);
            let (e, t) = risnes_thickness(&s, if s.flow.enabled { p0 } else { 0.0 });
            let _ = writeln!(
                r,
                "\nRisnes for this geometry: plastic thickness {e:.2} mm (outer stress effective), {t:.2} mm (total). \
                 DEM plastic width = radius of peak σθ on the rings − Ri (above)."
            );
        }
        let figs = if runs.len() == 1 {
            dir.join("figures")
        } else {
            runs[0].1.join("figures")
        };
        let rel = |f: &str| {
            figs.join(f)
                .strip_prefix(out)
                .map(|p| p.display().to_string())
                .unwrap_or_default()
        };
        let _ = writeln!(
            r,
            "\nFigures: [sand]({}) · [cracks]({}) · [rings]({})",
            rel("sand.png"),
            rel("cracks.png"),
            rel("rings.png")
        );
        if !t.is_empty() {
            let _ = writeln!(r, "\nRun time: {} s.", t.trim());
        }
        let _ = writeln!(r);
    }
    r
}
