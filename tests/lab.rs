//! The virtual laboratory, on `--small` specimens (R = 6 mm, h = 12 mm, ~260
//! balls) and one R10 pair for the rate check on the peak, so that the file runs in about
//! two and a half minutes on two cores.

use sanding::lab::*;

fn quiet() {
    std::env::set_var("SANDING_QUIET", "1");
}

/// Runs the `sanding` binary quietly.
fn cli(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_sanding"))
        .args(args)
        .env("SANDING_QUIET", "1")
        .output()
        .unwrap()
}

/// [`cli`]'s standard output, or a failure that shows its error.
fn cli_ok(args: &[&str]) -> Vec<u8> {
    let out = cli(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn small(material: Material) -> TestParams {
    TestParams {
        material,
        specimen: SpecimenParams::small(),
        ..TestParams::default()
    }
}

/// A bond-controlled material for the tests that need the strength to follow the bonds:
/// every contact bonded (P&C 2004's usual setting) with a quarter of Table 2's strengths
/// (σ̄_c = 100, τ̄_c = 225 MPa). With Table 2's 30 % the bond network of a small specimen
/// barely percolates and its strength is frictional (see the README section).
fn bonded_all() -> Material {
    Material {
        bond_fraction: 1.0,
        ..Material::default()
    }
    .with_strength_scale(0.25)
}

/// Peak stress rises with confinement (Table 2 properties, one packing, σ3 = 0, 2, 5 MPa).
#[test]
fn peak_rises_with_confinement() {
    quiet();
    // At 2.5 /s (twice the default) to halve the confined tests' steps to the 3 % cap; the
    // ordering of the peaks and the servo do not depend on it.
    let base = TestParams {
        strain_rate: 2.5,
        ..small(Material::default())
    };
    let env = envelope(&base, &[0.0, 2e6, 5e6]).unwrap();
    let peaks: Vec<f64> = env.tests.iter().map(|t| t.peak_stress_mpa).collect();
    assert!(peaks[0] < peaks[1] && peaks[1] < peaks[2], "{peaks:?}");
    for t in &env.tests[1..] {
        assert!(
            (t.lateral_stress_at_peak_mpa - t.confining_mpa).abs() < 0.05 * t.confining_mpa,
            "servo σ3 {} vs {}",
            t.lateral_stress_at_peak_mpa,
            t.confining_mpa
        );
    }
    assert!(env.fit.is_some());
}

/// An unbonded specimen's UCS is near zero: below 10 % of the same packing bonded with
/// Table 2's properties (and below 0.1 MPa).
#[test]
fn unbonded_ucs_near_zero() {
    quiet();
    let prep = prepare(&SpecimenParams::small()).unwrap();
    let bonded = compression_test_on(&prep, &small(Material::default())).unwrap();
    let loose = compression_test_on(
        &prep,
        &small(Material {
            bond_fraction: 0.0,
            ..Material::default()
        }),
    )
    .unwrap();
    assert_eq!(loose.bonds_installed, 0);
    // With no bond every ball is unbonded; with bonds some are not, and no more balls hold a
    // bond than two per bond.
    assert_eq!(loose.unbonded_share, 1.0);
    let held = (1.0 - bonded.unbonded_share) * bonded.balls as f64;
    assert!(held > 0.0 && held <= 2.0 * bonded.bonds_installed as f64 + 1e-9);
    // Non-rattlers have at least two contacts; a random packing stays well below 12.
    assert!(
        (2.0..12.0).contains(&loose.coordination),
        "{}",
        loose.coordination
    );
    assert_eq!(
        loose.coordination, bonded.coordination,
        "one packing, one seating"
    );
    assert!(bonded.peak_stress_mpa > 0.0);
    assert!(
        loose.peak_stress_mpa < 0.1 * bonded.peak_stress_mpa && loose.peak_stress_mpa < 0.1,
        "unbonded {} vs bonded {} MPa",
        loose.peak_stress_mpa,
        bonded.peak_stress_mpa
    );
}

/// Doubling both bond strengths gives a clearly stronger specimen (UCS × > 1.5) on the
/// bond-controlled material.
#[test]
fn doubled_bond_strength_is_stronger() {
    quiet();
    let prep = prepare(&SpecimenParams::small()).unwrap();
    let weak = compression_test_on(&prep, &small(bonded_all())).unwrap();
    let strong = compression_test_on(&prep, &small(bonded_all().with_strength_scale(2.0))).unwrap();
    assert!(
        strong.peak_stress_mpa > 1.5 * weak.peak_stress_mpa,
        "{} vs {} MPa",
        strong.peak_stress_mpa,
        weak.peak_stress_mpa
    );
    assert!(weak.bonds_broken_tension + weak.bonds_broken_shear > 0);
}

/// Deviator stress (Pa) at axial strain `e`, interpolated on the curve.
fn deviator_at(t: &TestResult, e: f64) -> f64 {
    let c = &t.curve;
    let k = c.iter().position(|s| s.axial_strain >= e).unwrap();
    let (a, b) = (c[k - 1], c[k]);
    let f = (e - a.axial_strain) / (b.axial_strain - a.axial_strain);
    a.deviator() + f * (b.deviator() - a.deviator())
}

/// One test at `p`'s strain rate and one at half of it, on the same packing.
fn at_rate_and_half(prep: &Prepared, p: &TestParams) -> (TestResult, TestResult) {
    let a = compression_test_on(prep, p).unwrap();
    let half = TestParams {
        strain_rate: 0.5 * p.strain_rate,
        ..*p
    };
    (a, compression_test_on(prep, &half).unwrap())
}

/// Quasi-static: halving the default strain rate changes the stress–strain curve little
/// (bond-controlled material): at every 0.05 % of strain up to 90 % of the strain at the
/// earlier peak, by less than 1 % on average and 5 % at any point. A burst of bond breaks
/// before the peak can come at a slightly different strain in the two runs, a transient
/// drop of a few per cent at one point (3.5 % at 0.55 % strain, back within 0.1 % at 0.6 %).
/// The peak itself is not compared: which of its modes a run finds is chaotic (see the
/// README's quasi-static check).
#[test]
fn halving_the_strain_rate_changes_the_curve_little() {
    quiet();
    let prep = prepare(&SpecimenParams::small()).unwrap();
    let p = small(bonded_all());
    let (a, b) = at_rate_and_half(&prep, &p);
    let end = 0.9 * a.axial_strain_at_peak.min(b.axial_strain_at_peak);
    assert!(end > 0.004, "peak at {end}");
    let mut e = 5e-4;
    let mut deviations = Vec::new();
    while e <= end {
        let (sa, sb) = (deviator_at(&a, e), deviator_at(&b, e));
        let d = (sa - sb).abs() / sb;
        assert!(
            d < 0.05,
            "at εa {:.2} %: {} vs {} MPa ({:.2} %)",
            100.0 * e,
            sa / 1e6,
            sb / 1e6,
            100.0 * d
        );
        deviations.push(d);
        e += 5e-4;
    }
    let mean = deviations.iter().sum::<f64>() / deviations.len() as f64;
    assert!(mean < 0.01, "mean deviation {:.2} %", 100.0 * mean);
}

/// Quasi-static, on the peak itself: for a bond-controlled material on a specimen large
/// enough that its peak is not one slip event (R = 10 mm, h = 20 mm, 1,221 balls, every
/// contact bonded, a quarter of Table 2's strengths), halving the default strain rate
/// (1.25 → 0.625 /s) changes the UCS by less than 2 %. Measured: 18.246 → 18.133 MPa
/// (−0.6 %). The same material at twice the default rate is where the check starts to bite:
/// Table 2's strengths with every contact bonded gave 77.7, 82.7 and 81.9 MPa at 2.5, 1.25
/// and 0.625 /s (README), i.e. 6 % for 2.5 → 1.25 and 1 % for 1.25 → 0.625.
#[test]
fn halving_the_default_rate_changes_a_bonded_peak_by_under_2pct() {
    quiet();
    let spec = SpecimenParams {
        radius: 10e-3,
        height: 20e-3,
        ..SpecimenParams::standard()
    };
    let prep = prepare(&spec).unwrap();
    let p = TestParams {
        material: bonded_all(),
        specimen: spec,
        ..TestParams::default()
    };
    let (a, b) = at_rate_and_half(&prep, &p);
    let d = (b.peak_stress_mpa - a.peak_stress_mpa).abs() / a.peak_stress_mpa;
    assert!(
        d < 0.02,
        "UCS {:.3} MPa at {} /s, {:.3} MPa at half ({:.2} %)",
        a.peak_stress_mpa,
        p.strain_rate,
        b.peak_stress_mpa,
        100.0 * d
    );
}

/// Table 2's material, unconfined (the hardest case for quasi-static loading): up to the
/// peak the mean unbalanced force stays below 1 % of the mean contact force at the default
/// rate (docs/physics.md §4.3), and halving the rate lowers it (its inertial part scales with the
/// rate). The peaks are not compared: this weakly bonded specimen fails in a chaotic
/// sequence of bond-cascade slips, so any perturbation (even a rate 0.04 % off) moves its
/// UCS by several % (module docs of `sanding::lab`, README).
#[test]
fn table2_loading_is_quasi_static() {
    quiet();
    let prep = prepare(&SpecimenParams::small()).unwrap();
    let p = small(Material::default());
    let (a, b) = at_rate_and_half(&prep, &p);
    assert!(
        a.unbalanced_ratio_mean > 0.0 && a.unbalanced_ratio_mean < 0.01,
        "mean unbalanced ratio {:.4} at {} /s",
        a.unbalanced_ratio_mean,
        p.strain_rate
    );
    assert!(
        b.unbalanced_ratio_mean < 0.8 * a.unbalanced_ratio_mean,
        "ratio {:.4} at half rate vs {:.4}",
        b.unbalanced_ratio_mean,
        a.unbalanced_ratio_mean
    );
}

/// Two runs of the binary with the same arguments print identical JSON with the keys
/// `sanding lab --help` documents (at 2.5 /s, twice the default, to halve the steps to the
/// strain cap).
#[test]
fn identical_runs_identical_json() {
    let run = || {
        String::from_utf8(cli_ok(&[
            "lab",
            "triaxial",
            "--confining",
            "2",
            "--small",
            "--json",
            "--strain-rate",
            "2.5",
        ]))
        .unwrap()
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    let v: serde_json::Value = serde_json::from_str(&a).unwrap();
    for k in [
        "peak_stress_mpa",
        "youngs_modulus_gpa",
        "poisson_ratio",
        "bonds_broken_tension",
        "bonds_broken_shear",
        "unbalanced_ratio_mean",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
}

/// `calibrate` recovers a known micro-property within 10 %: the UCS target comes from a
/// small test on the bond-controlled material, and the search starts from σ̄_c × 0.7 with
/// everything else at the truth. (Searching E_c-with-Ē_c and σ̄_c together from E and UCS
/// on this 260-ball specimen converged to residuals below 0.1 % at moduli 7.8 % and σ̄_c
/// 13.7 % off the truth: at this size two materials can give the same E and UCS; see the
/// README section.)
#[test]
fn calibrate_recovers_known_properties() {
    quiet();
    let truth = bonded_all();
    let t = compression_test(&small(truth)).unwrap();
    let start = Material {
        bond_tensile_strength: 0.7 * truth.bond_tensile_strength,
        ..truth
    };
    let cp = CalibrateParams {
        base: small(start),
        targets: Targets {
            youngs_modulus: None,
            poisson_ratio: None,
            ucs: Some(t.peak_stress_mpa * 1e6),
            cohesion: None,
            friction_angle_deg: None,
            weights: [1.0; 5],
            nu_over_confinements: false,
        },
        params: vec![CalParam::TensileStrength],
        confinements: vec![],
        max_evals: 10,
        tolerance: 0.01,
        seeds: vec![],
    };
    let cal = calibrate(&cp).unwrap();
    let m = cal.material;
    let s = m.bond_tensile_strength / truth.bond_tensile_strength - 1.0;
    assert!(
        s.abs() < 0.10,
        "σ̄_c off by {:.1} % after {} evaluations: {:?}",
        100.0 * s,
        cal.evaluations.len(),
        cal.residuals
    );
    for r in &cal.residuals {
        assert!(r.relative.abs() < 0.02, "{r:?}");
    }
    // The fragment carries exactly the scenario keys and reads back.
    let toml = m.to_toml();
    for key in [
        "density_kg_m3",
        "contact_modulus_gpa",
        "stiffness_ratio",
        "friction",
        "bond_modulus_gpa",
        "bond_stiffness_ratio",
        "bond_tensile_strength_mpa",
        "bond_shear_strength_mpa",
        "bond_fraction",
        "radius_multiplier_min",
        "radius_multiplier_max",
        "local_damping",
    ] {
        assert!(
            toml.contains(&format!("\n{key} = ")),
            "{key} missing:\n{toml}"
        );
    }
    // It is a scenario's [material] table: the scenario's reader reads it back.
    let back = sanding::scenario::materials::of_text(&toml).unwrap();
    let back = Material::from_section(&back);
    assert!((back.contact_modulus / m.contact_modulus - 1.0).abs() < 1e-12);
    assert!((back.bond_tensile_strength / m.bond_tensile_strength - 1.0).abs() < 1e-12);
}

/// A seed-averaged objective: each evaluation tests every seed's packing, records each
/// seed's figures, and compares their mean with the target; one seed's UCS equals a plain
/// test on that seed's packing.
#[test]
fn calibration_averages_its_objective_over_the_seeds() {
    let base = TestParams {
        strain_cap: 0.005,
        ..small(bonded_all())
    };
    let cp = CalibrateParams {
        base,
        targets: Targets {
            youngs_modulus: None,
            poisson_ratio: None,
            ucs: Some(1e6),
            cohesion: None,
            friction_angle_deg: None,
            weights: [1.0; 5],
            nu_over_confinements: false,
        },
        params: vec![CalParam::Strengths],
        confinements: vec![],
        max_evals: 1,
        tolerance: 0.01,
        seeds: vec![1, 2],
    };
    let cal = calibrate(&cp).unwrap();
    let e = &cal.evaluations[0];
    assert_eq!(e.per_seed.len(), 2);
    let mean = 0.5 * (e.per_seed[0][2] + e.per_seed[1][2]);
    assert!((e.measured[2] - mean).abs() <= 1e-12 * mean, "{:?}", e);
    for (k, seed) in [1u64, 2].iter().enumerate() {
        let mut p = base;
        p.specimen.seed = *seed;
        let t = compression_test(&p).unwrap();
        // The same test; the record goes through Pa and back to MPa (a rounding or two).
        let rel = (e.per_seed[k][2] / t.peak_stress_mpa - 1.0).abs();
        assert!(
            rel < 1e-14,
            "seed {seed}: {} vs {}",
            e.per_seed[k][2],
            t.peak_stress_mpa
        );
    }
    assert_ne!(
        e.per_seed[0][2], e.per_seed[1][2],
        "two packings, two peaks"
    );
}

/// `nu_over_confinements`: the ν compared with the target is the mean of the envelope's
/// tests' ν, each seed's unconfined ν is recorded beside it, and both equal what the same
/// envelope run on its own gives.
#[test]
fn nu_over_confinements_compares_the_mean_of_the_envelope() {
    quiet();
    let base = TestParams {
        strain_cap: 0.005,
        ..small(bonded_all())
    };
    let confinements = vec![0.0, 2e6];
    let cp = CalibrateParams {
        base,
        targets: Targets {
            youngs_modulus: None,
            poisson_ratio: Some(0.2),
            ucs: None,
            cohesion: None,
            friction_angle_deg: None,
            weights: [1.0; 5],
            nu_over_confinements: true,
        },
        params: vec![CalParam::Strengths],
        confinements: confinements.clone(),
        max_evals: 1,
        tolerance: 0.01,
        seeds: vec![],
    };
    let cal = calibrate(&cp).unwrap();
    let e = &cal.evaluations[0];
    let env = envelope(&base, &confinements).unwrap();
    assert_eq!(env.tests.len(), 2);
    let mean = 0.5 * (env.tests[0].poisson_ratio + env.tests[1].poisson_ratio);
    assert!(
        (e.measured[1] - mean).abs() <= 1e-12 * mean.abs(),
        "ν {} against the envelope's mean {mean}",
        e.measured[1]
    );
    assert_ne!(
        env.tests[0].poisson_ratio, env.tests[1].poisson_ratio,
        "two confinements, two ν: the mean is not the unconfined value"
    );
    assert_eq!(
        e.unconfined_nu_per_seed,
        vec![Some(env.tests[0].poisson_ratio)]
    );
}

/// The calibrated Castlegate (`materials/castlegate.toml`) against Table 2 as read, on the
/// same small packing and seed: at least 3 times Table 2's UCS, with an unconfined ν below
/// 0.5. At full size the two rocks differ by a factor of about 6 (docs/lab.md); on the
/// small specimen Table 2's 30 % of bonds barely percolate and seed 1 gives 9.9 against
/// 0.49 MPa, a factor of 20. 3× separates a calibrated rock from Table 2 relabelled with
/// room for the small specimen's scatter. ν < 0.5 is the bound an elastic solid obeys;
/// Table 2 gives 3.3 here. The small specimen's core (the balls 2 r_max inside its surface)
/// is a few dozen balls, so its ν is coarse (Castlegate's is −0.16 on seed 1) and only the
/// bound is checked; the full-size figures are in docs/lab.md.
#[test]
fn castlegate_is_stronger_than_table2_and_elastic() {
    quiet();
    let castlegate = Material::from_section(
        &sanding::scenario::materials::named("castlegate").expect("a built-in material"),
    );
    let prep = prepare(&SpecimenParams::small()).unwrap();
    let t2 = compression_test_on(&prep, &small(Material::default())).unwrap();
    let cg = compression_test_on(&prep, &small(castlegate)).unwrap();
    assert!(
        cg.peak_stress_mpa >= 3.0 * t2.peak_stress_mpa,
        "Castlegate {} MPa against Table 2 {} MPa",
        cg.peak_stress_mpa,
        t2.peak_stress_mpa
    );
    assert!(cg.poisson_ratio < 0.5, "Castlegate ν {}", cg.poisson_ratio);
}

/// `sanding lab specimen` reports the specimen a test starts from: its porosity,
/// coordination, bonds and unbonded share equal those a UCS test of the same options
/// reports; a hole whose wall band would leave the specimen is refused, naming the option.
#[test]
fn specimen_report_is_the_tested_specimen() {
    let run = cli;
    let spec = run(&[
        "lab",
        "specimen",
        "--small",
        "--hole-radius-mm",
        "3",
        "--json",
    ]);
    assert!(
        spec.status.success(),
        "{}",
        String::from_utf8_lossy(&spec.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&spec.stdout).unwrap();
    let ucs = run(&["lab", "ucs", "--small", "--json", "--strain-cap-pct", "0.2"]);
    assert!(
        ucs.status.success(),
        "{}",
        String::from_utf8_lossy(&ucs.stderr)
    );
    let u: serde_json::Value = serde_json::from_slice(&ucs.stdout).unwrap();
    for k in [
        "porosity",
        "coordination",
        "unbonded_share",
        "bonds_installed",
        "balls",
    ] {
        assert_eq!(s[k], u[k], "{k}");
    }
    let share = s["hole_wall_unbonded_share"].as_f64().unwrap();
    let (n, removed) = (
        s["hole_wall_balls"].as_u64().unwrap(),
        s["hole_removed"].as_u64().unwrap(),
    );
    assert!(n > 0 && removed > 0 && (0.0..=1.0).contains(&share), "{s}");
    let bad = run(&[
        "lab",
        "specimen",
        "--small",
        "--hole-radius-mm",
        "5",
        "--json",
    ]);
    assert!(!bad.status.success());
    let e = String::from_utf8_lossy(&bad.stderr);
    assert!(e.contains("--hole-radius-mm") && e.contains("mm"), "{e}");
}

/// `--eliminate-floaters` leaves the bonded specimen fewer floaters and, with every contact
/// bonded, fewer balls without a bond than the same packing with its floaters.
#[test]
fn eliminating_floaters_bonds_more_balls() {
    let run = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["lab", "specimen", "--small", "--hole-radius-mm", "3"];
        args.extend([
            "--bond-fraction",
            "1",
            "--bond-radius-multiplier",
            "1",
            "--json",
        ]);
        args.extend(extra);
        serde_json::from_slice(&cli_ok(&args)).unwrap()
    };
    let (plain, grown) = (run(&[]), run(&["--eliminate-floaters"]));
    let share = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
    assert!(share(&plain, "floater_share") > 0.05, "{plain}");
    assert!(plain.get("floater_elimination").is_none());
    assert!(
        share(&grown, "floater_share") < share(&plain, "floater_share"),
        "{grown}"
    );
    let e = &grown["floater_elimination"];
    let n = grown["balls"].as_f64().unwrap();
    assert_eq!(
        e["after"].as_f64().unwrap(),
        (share(&grown, "floater_share") * n).round()
    );
    assert!(e["rounds"].as_u64().unwrap() >= 1 && e["largest_growth"].as_f64().unwrap() > 1.0);
    // With all contacts bonded only a ball that touches none stays unbonded.
    assert!(share(&grown, "unbonded_share") < share(&plain, "unbonded_share"));
    assert!(share(&grown, "porosity") < share(&plain, "porosity"));
}

/// Bad options are refused before any specimen is made, naming the option and its range,
/// with a non-zero exit.
#[test]
fn bad_options_are_refused_naming_the_option() {
    let cases: &[(&[&str], &str)] = &[
        (
            &["envelope", "--confining", "10,5"],
            "--confining: the confinements must be strictly ascending",
        ),
        (
            &["envelope", "--confining", "5"],
            "--confining: at least 2 confinements",
        ),
        (
            &["envelope", "--confining", "0,nan"],
            "each confinement must be in [0, 1000] MPa",
        ),
        (
            &["triaxial", "--confining", "inf"],
            "--confining must be in [0, 1000] MPa",
        ),
        (
            &["ucs", "--strain-rate", "inf"],
            "--strain-rate must be in (0, 1000]",
        ),
        (
            &["ucs", "--strain-cap-pct", "0"],
            "--strain-cap-pct must be in (0, 100]",
        ),
        (
            &["ucs", "--bond-fraction", "1.5"],
            "--bond-fraction must be in [0, 1]",
        ),
        (
            &["ucs", "--bond-radius-multiplier", "1,0.5"],
            "--bond-radius-multiplier must be LO,HI",
        ),
        (
            &["ucs", "--radius-mm=-3"],
            "--radius-mm must be in (0, 1000] mm",
        ),
        (
            &["calibrate", "--small", "--target-nu=-5"],
            "the poisson_ratio target must be in (-1, 0.5)",
        ),
        (
            &["calibrate", "--small", "--table1", "--tolerance=-1"],
            "the tolerance must be in (0, 1)",
        ),
        (
            &[
                "calibrate",
                "--small",
                "--target-c-mpa",
                "4",
                "--envelope-confining",
                "0",
            ],
            "at least two confinements",
        ),
    ];
    let dir = std::env::temp_dir().join(format!("sanding-lab-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (args, want) in cases {
        // Not quiet, so that a specimen made before the refusal would show in the log.
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_sanding"))
            .arg("lab")
            .args(*args)
            .env_remove("SANDING_QUIET")
            .current_dir(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(want),
            "{args:?}: {err}"
        );
        assert!(
            !err.contains("[generation]"),
            "{args:?} made a specimen first: {err}"
        );
    }
    // A folder that cannot take the results is refused before the test, too.
    std::fs::write(dir.join("a-file"), "kept").unwrap();
    let out = cli(&[
        "lab",
        "ucs",
        "--small",
        "--out",
        &dir.join("a-file").to_string_lossy(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--out"), "{err}");
    assert!(!err.contains("[generation]"), "{err}");
    assert_eq!(std::fs::read_to_string(dir.join("a-file")).unwrap(), "kept");
    std::fs::remove_dir_all(&dir).unwrap();
}
