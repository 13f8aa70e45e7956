//! The quick reproduction (`sanding reproduce --quick`) as a test, with fixed seeds
//! (those of the presets and `quick_breakout_seeds`) and stated margins. It checks the
//! paper's qualitative outcomes on the reduced cases:
//! - more sand at higher P0 (Fig. 17);
//! - a V-shape ratio clearly above 1 at 60/30 MPa and near 1 at 60/60 MPa (Fig. 14, 16);
//! - a DEM plastic width within a factor of 2 of Risnes (Fig. 7).
//!
//! The runs are deterministic, so the margins guard against regressions of the physics
//! rather than against noise; the measured values are printed (run with `--nocapture`).

use std::path::{Path, PathBuf};

use sanding::reproduce::agreement::{checks, Verdict, FACTOR, V_CLEAR, V_NEAR};
use sanding::reproduce::{
    pooled_v_shape, reproduce, risnes_thickness, table2_strength, ReproduceOptions, TABLE1_STRENGTH,
};
use sanding::scenario::Scenario;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sanding-repro-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn options(case: &str, stop_after_iterations: Option<u64>) -> ReproduceOptions {
    std::env::set_var("SANDING_QUIET", "1");
    ReproduceOptions {
        quick: true,
        only: Some(case.into()),
        fraction: None,
        stop_after_iterations,
        ..ReproduceOptions::default()
    }
}

fn run_quick(out: &Path, case: &str) {
    reproduce(out, &options(case, None)).unwrap_or_else(|e| panic!("{case}: {e}"));
}

fn summary(dir: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(dir.join("summary.json"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    serde_json::from_str(&t).unwrap()
}

/// Fig. 17: produced mass rises with P0. Margins: the 15 MPa run produces at least 1.5× the
/// 0.1 MPa run, 10 MPa more than 0.1 MPa, and the two highest pressures together more than
/// the two lowest. Neighbouring pressures of one seed can swap (10 and 15 MPa gave 0.24 and
/// 0.20 g), so the test does not order them.
#[test]
fn quick_more_sand_at_higher_p0() {
    let out = tmp("p0");
    // Stopped in its first run, as by Ctrl-C, then continued by the same command (the
    // resumed run is bit-identical to an uninterrupted one: tests/scenario.rs).
    let e = reproduce(&out, &options("block-pressure-series", Some(1)))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("run the same `sanding reproduce` command again"),
        "{e}"
    );
    let first = out.join("block-pressure-series").join("p0_mpa=0.1");
    assert!(first.join("checkpoint.bin").exists() && !first.join("summary.json").exists());
    run_quick(&out, "block-pressure-series");
    let case = out.join("block-pressure-series");
    let mass = |p: &str| {
        summary(&case.join(format!("p0_mpa={p}")))["produced_mass_g"]
            .as_f64()
            .unwrap()
    };
    let m: Vec<(&str, f64)> = ["0.1", "1.0", "5.0", "10.0", "15.0"]
        .iter()
        .map(|&p| (p, mass(p)))
        .collect();
    println!("produced mass (g) by P0 (MPa): {m:?}");
    let (m01, m1, m10, m15) = (m[0].1, m[1].1, m[3].1, m[4].1);
    assert!(m15 >= 1.5 * m01, "15 MPa {m15} g vs 0.1 MPa {m01} g");
    assert!(m10 > m01, "10 MPa {m10} g vs 0.1 MPa {m01} g");
    assert!(
        m10 + m15 > m01 + m1,
        "10 and 15 MPa {} g vs 0.1 and 1 MPa {} g",
        m10 + m15,
        m01 + m1
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Fig. 14, 16: broken bonds concentrate along σh at 60/30 MPa and not at 60/60. The V-shape
/// ratio (cracks in the σh quadrants + 1)/(cracks in the σ_H quadrants + 1) is pooled over
/// the two quick seeds. Margins (the report's, `agreement::V_CLEAR` and `V_NEAR`): ≥ 1.8
/// anisotropic, within [0.67, 1.5] isotropic.
#[test]
fn quick_v_shape_along_sigma_h_only_when_anisotropic() {
    let out = tmp("shape");
    run_quick(&out, "block-aniso");
    run_quick(&out, "block-iso");
    let (ha, bha, aniso) = pooled_v_shape(&out.join("block-aniso")).expect("aniso finished");
    let (hi, bhi, iso) = pooled_v_shape(&out.join("block-iso")).expect("iso finished");
    println!("V-shape: aniso {ha}/{bha} → {aniso:.3}; iso {hi}/{bhi} → {iso:.3}");
    assert!(
        ha + bha >= 100 && hi + bhi >= 100,
        "too few cracks to judge a shape"
    );
    assert!(aniso >= V_CLEAR, "60/30 MPa V-shape ratio {aniso}");
    assert!(
        (V_NEAR.0..=V_NEAR.1).contains(&iso),
        "60/60 MPa V-shape ratio {iso}"
    );
    assert!(aniso > 1.5 * iso);
    // The report's agreement table reads the same runs with the same margins.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Agreement with the paper"));
    // Every file the report links is there, and a sweep links each run's figures.
    for link in report
        .split("](")
        .skip(1)
        .filter_map(|s| s.split(')').next())
    {
        if !link.starts_with('#') && !link.starts_with("http") {
            assert!(out.join(link).is_file(), "report.md links a missing {link}");
        }
    }
    assert!(report.contains("(block-aniso/seed=2/figures/cracks.png)"));
    let shapes: Vec<Verdict> = checks(&out)
        .into_iter()
        .filter(|c| c.paper.contains("V-shaped") || c.paper.contains("uniform circular"))
        .map(|c| c.verdict)
        .collect();
    assert_eq!(shapes, [Verdict::Agrees, Verdict::Agrees]);
    let _ = std::fs::remove_dir_all(&out);
}

/// Fig. 7: the DEM plastic width (radius of peak σθ on the rings − Ri) against Risnes for the
/// quick TWC geometry. Like for like, Risnes takes the strength Table 2's micro-properties
/// give in the virtual triaxial tests (docs/lab/envelope.json): the DEM width must lie within
/// a factor of 2 of it. Against Table 1's stronger c = 4.3 MPa, φ = 46.5° (the paper's
/// comparison) the DEM zone is wider, and within the same factor of 2 (the agreement table's
/// criterion, `FACTOR`): the ratio must lie in (1, FACTOR].
#[test]
fn quick_twc_plastic_width_within_factor_two_of_risnes() {
    let out = tmp("twc");
    run_quick(&out, "twc-dry");
    let dir = out.join("twc-dry");
    let dem = summary(&dir)["plastic_width_mm"].as_f64().unwrap();
    let s =
        Scenario::from_toml(&std::fs::read_to_string(dir.join("scenario.toml")).unwrap()).unwrap();
    let (own, _) = risnes_thickness(&s, 0.0, table2_strength());
    let (t1, _) = risnes_thickness(&s, 0.0, TABLE1_STRENGTH);
    println!(
        "DEM plastic width {dem:.3} mm; Risnes {own:.3} mm (DEM material), {t1:.3} mm (Table 1)"
    );
    let r = dem / own;
    assert!(
        (1.0 / FACTOR..=FACTOR).contains(&r),
        "DEM/Risnes(DEM material) = {r}"
    );
    let r1 = dem / t1;
    assert!(r1 > 1.0 && r1 <= FACTOR, "DEM/Risnes(Table 1) = {r1}");
    let _ = std::fs::remove_dir_all(&out);
}

/// A seed ensemble of the cheapest quick case, two seeds at once: one tree per seed with
/// that seed in every run's scenario, each tree the same as the seed run alone, the
/// ensemble report with the rule and "k of 2" for each claim, and a second call that finds
/// everything finished and runs nothing.
#[test]
fn a_seed_ensemble_runs_each_seed_once_and_judges_on_all() {
    use sanding::reproduce::ensemble::{seed_trees, tallies};
    use sanding::reproduce::reproduce_ensemble;
    let out = tmp("ensemble");
    let o = ReproduceOptions {
        jobs: 2,
        ..options("sens-sphere-size", None)
    };
    let report = reproduce_ensemble(&out, &o, &[1, 2]).unwrap();
    // Seed 2 alone, one job: the same files as in the ensemble run two at a time.
    let alone = tmp("ensemble-alone");
    reproduce(
        &alone,
        &ReproduceOptions {
            seed: Some(2),
            ..options("sens-sphere-size", None)
        },
    )
    .unwrap();
    for sub in [
        "sphere_sizing=circumscribing",
        "sphere_sizing=paper_literal",
    ] {
        let a = alone.join("sens-sphere-size").join(sub);
        let b = out.join("seed=2/sens-sphere-size").join(sub);
        for f in ["series.csv", "blocks.csv", "produced.csv"] {
            let read = |d: &Path| {
                std::fs::read(d.join(f)).or_else(|_| std::fs::read(d.join(format!("{f}.gz"))))
            };
            assert_eq!(read(&a).unwrap(), read(&b).unwrap(), "{sub}/{f}");
        }
    }
    let _ = std::fs::remove_dir_all(&alone);
    let trees = seed_trees(&out);
    assert_eq!(trees.iter().map(|t| t.0).collect::<Vec<_>>(), vec![1, 2]);
    for (k, d) in &trees {
        let case = d.join("sens-sphere-size");
        for sub in std::fs::read_dir(&case).unwrap() {
            let sub = sub.unwrap().path();
            if sub.join("summary.json").exists() {
                assert_eq!(
                    summary(&sub)["seed"].as_u64(),
                    Some(*k),
                    "{}",
                    sub.display()
                );
            }
        }
        assert!(d.join("report.md").exists());
    }
    let ts = tallies(&trees);
    assert_eq!(ts.len(), 16);
    let text = std::fs::read_to_string(&report).unwrap();
    assert!(text.contains("3k ≥ 2n"), "the rule is stated");
    assert!(text.contains("### sens-sphere-size"));
    // The sphere-size claim was judged on both seeds (each a real verdict).
    let sph = ts.iter().find(|t| t.case == "sens-sphere-size").unwrap();
    assert_eq!(sph.counts().1, 2, "{:?}", sph.per_seed);
    assert!(text.contains(&format!(
        "| sens-sphere-size | {} | {} of 2 |",
        sph.paper,
        sph.counts().0
    )));
    let table = sanding::reproduce::ensemble::results_table(&out, "r.md");
    assert!(table.starts_with("**On 2 seeds: "), "{table}");
    assert!(
        table.contains("| [sens-sphere-size](r.md#sens-sphere-size) |"),
        "{table}"
    );
    // Compared with itself, no claim's verdicts differ between the sides.
    let cmp = sanding::reproduce::compare::comparison_table(&out, &out, "r.md").unwrap();
    assert!(
        cmp.starts_with("**`table2` (2 seeds) against `table2` (2 seeds): "),
        "{cmp}"
    );
    assert!(cmp.contains("the set-up explains 0,"), "{cmp}");
    assert!(!cmp.contains("| the set-up |"), "{cmp}");
    // Finished seeds are not run again: the second call only re-writes the reports.
    let t = std::time::Instant::now();
    let before = std::fs::metadata(trees[0].1.join("sens-sphere-size").join("scenario.toml"))
        .and_then(|m| m.modified())
        .ok();
    reproduce_ensemble(&out, &o, &[1, 2]).unwrap();
    let after = std::fs::metadata(trees[0].1.join("sens-sphere-size").join("scenario.toml"))
        .and_then(|m| m.modified())
        .ok();
    assert_eq!(before, after, "a finished case was run again");
    eprintln!("second call: {:.1} s", t.elapsed().as_secs_f64());
    let _ = std::fs::remove_dir_all(&out);
}

/// `reproduce --compare` refuses a folder without a finished case and options that would
/// run something, with a non-zero exit and the reason, and writes nothing.
#[test]
fn compare_refuses_empty_folders_and_run_options() {
    let empty = tmp("compare-empty");
    std::fs::create_dir_all(&empty).unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["reproduce", "--out"];
        args.push(empty.to_str().unwrap());
        args.extend(["--compare", "docs/reproduction/quick-seeds"]);
        args.extend(extra);
        std::process::Command::new(env!("CARGO_BIN_EXE_sanding"))
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap()
    };
    for (extra, reason) in [
        (&[][..], "nothing to compare"),
        (&["--seeds", "2"][..], "--compare runs nothing"),
    ] {
        let out = run(extra);
        assert!(!out.status.success(), "{extra:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(reason), "{extra:?}: {err}");
    }
    assert!(!empty.join("comparison.md").exists());
    let _ = std::fs::remove_dir_all(&empty);
}

/// `--report-only` and `--results-table` read a reproduction: a missing folder, or one that
/// holds no case (whose own `report.md` the report would replace), is refused.
#[test]
fn report_only_refuses_a_folder_without_cases() {
    let dir = tmp("report-only");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("report.md"), "mine").unwrap();
    for (out, reason) in [
        (dir.clone(), "holds no case of the reproduction"),
        (dir.join("missing"), "no such folder"),
    ] {
        for flag in ["--report-only", "--results-table"] {
            let o = std::process::Command::new(env!("CARGO_BIN_EXE_sanding"))
                .args(["reproduce", flag, "--out"])
                .arg(&out)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!o.status.success() && err.contains(reason), "{flag}: {err}");
        }
    }
    assert_eq!(
        std::fs::read_to_string(dir.join("report.md")).unwrap(),
        "mine"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The ensemble report's table for a case whose runs are named after the seed (the quick
/// blocks pool two specimens, `seed=2K−1` and `seed=2K`, under ensemble seed K) matches the
/// runs by position, so every seed's value is in each row. From the committed Castlegate
/// ensemble's block-iso, seeds 1 and 2; a table keyed by the runs' names would list seed 1
/// alone.
#[test]
fn an_ensemble_table_matches_runs_named_after_their_seed() {
    let committed =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/reproduction/quick-seeds-castlegate");
    let out = tmp("ensemble-pooled");
    for k in [1, 2] {
        let from = committed.join(format!("seed={k}/block-iso"));
        let to = out.join(format!("seed={k}/block-iso"));
        for entry in walk(&from) {
            let dest = to.join(entry.strip_prefix(&from).unwrap());
            std::fs::create_dir_all(dest.parent().unwrap()).unwrap();
            std::fs::copy(&entry, &dest).unwrap();
        }
    }
    let text = sanding::reproduce::ensemble::report_text(&out, true);
    let row = |run: &str| {
        text.lines()
            .find(|l| l.starts_with(&format!("| {run} | produced sand in the flow (g) |")))
            .unwrap_or_else(|| panic!("no {run} row:\n{text}"))
            .to_string()
    };
    for run in ["run 1 of 2", "run 2 of 2"] {
        let r = row(run);
        assert!(r.contains(" 1: ") && r.contains(", 2: "), "{r}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files.extend(walk(&p));
        } else {
            files.push(p);
        }
    }
    files
}
