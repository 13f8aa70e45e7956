//! Verification of the analytical solutions (docs/physics.md §7, §10.4–10.5). Every check is
//! against a closed form, an independent computation (finite differences, equilibrium,
//! Darcy's law) or the tables of docs/physics.md §7, whose values came from independent scripts.
use sanding::analytical::{
    infinite_medium_no_flow, AnalyticalError, KirschInput, MohrCoulomb, OuterStress, RisnesInput,
    RisnesSolution,
};
use sanding::units::{CENTIPOISE, CM3_PER_S, DARCY, MM, MPA};
use std::f64::consts::PI;
use std::process::Command;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn table1(p0_mpa: f64, outer: OuterStress) -> RisnesInput {
    RisnesInput {
        p0: p0_mpa * MPA,
        outer_stress: outer,
        ..Default::default()
    }
}

/// A spread of inputs exercising both zones, flow, unequal permeabilities, β ≠ 1, Pi ≠ 0.
fn cases() -> Vec<RisnesInput> {
    let d = RisnesInput::default();
    vec![
        table1(0.0, OuterStress::Effective),
        table1(0.5, OuterStress::Effective),
        table1(10.0, OuterStress::Effective),
        table1(10.0, OuterStress::Total),
        RisnesInput {
            p0: 8.0 * MPA,
            k_plastic: 2.0 * DARCY,
            k_elastic: 0.3 * DARCY,
            ..d
        },
        RisnesInput {
            p0: 12.0 * MPA,
            pi: 2.0 * MPA,
            beta: 0.7,
            nu: 0.3,
            k_plastic: 0.2 * DARCY,
            ..d
        },
        RisnesInput {
            sigma: 90.0 * MPA,
            p0: 5.0 * MPA,
            friction_angle: 30f64.to_radians(),
            cohesion: 6.0 * MPA,
            ..d
        },
    ]
}

fn solve(inp: &RisnesInput) -> RisnesSolution {
    let s = inp.solve().expect("solves");
    assert!(s.wall_yields(), "case should have a plastic zone: {inp:?}");
    s
}

/// Residual of dσ_r/dr + (σ_r − σ_θ)/r by central differences, relative to σ_θ.
fn equilibrium_residual(s: &RisnesSolution, r: f64) -> f64 {
    let h = 1e-5 * r;
    let dsr = (s.sigma_r(r + h) - s.sigma_r(r - h)) / (2.0 * h);
    let res = dsr + (s.sigma_r(r) - s.sigma_theta(r)) / r;
    (res * r).abs() / s.sigma_theta(r).abs()
}

#[test]
fn radial_equilibrium_both_zones() {
    for inp in cases() {
        let s = solve(&inp);
        let (ri, rc, ro) = (inp.ri, s.rc, inp.ro);
        for k in 1..10 {
            let t = k as f64 / 10.0;
            let rp = ri + t * (rc - ri);
            let re = rc * (ro / rc).powf(t);
            assert!(
                equilibrium_residual(&s, rp) < 1e-7,
                "plastic r={rp} {inp:?}"
            );
            assert!(
                equilibrium_residual(&s, re) < 1e-7,
                "elastic r={re} {inp:?}"
            );
        }
    }
}

#[test]
fn continuity_boundary_conditions_and_yield() {
    for inp in cases() {
        let s = solve(&inp);
        let mc = inp.strength();
        let (c0, n) = (mc.ucs(), mc.n());
        let scale = s.sigma_theta(s.rc);
        // Continuity of σ_r, σ_θ and P across Rc.
        let (a, b) = (s.rc * (1.0 - 1e-11), s.rc * (1.0 + 1e-11));
        assert!((s.sigma_r(a) - s.sigma_r(b)).abs() < 1e-8 * scale);
        assert!((s.sigma_theta(a) - s.sigma_theta(b)).abs() < 1e-8 * scale);
        assert!((s.pressure(a) - s.pressure(b)).abs() < 1e-8 * inp.p0.max(MPA));
        // Boundary conditions.
        assert!((s.sigma_r(inp.ri) - inp.pi).abs() < 1e-9 * scale);
        assert!((s.pressure(inp.ri) - inp.pi).abs() < 1e-6);
        assert!((s.pressure(inp.ro) - inp.p0).abs() < 1e-6);
        let sr0 = match inp.outer_stress {
            OuterStress::Total => inp.sigma,
            OuterStress::Effective => inp.sigma + inp.p0,
        };
        assert!((s.sigma_r(inp.ro) - sr0).abs() < 1e-9 * scale);
        // Yield at Rc, approached from the elastic side (Terzaghi effective stress).
        let pc = s.pressure(b);
        let yield_el = (s.sigma_theta(b) - pc) - (c0 + n * (s.sigma_r(b) - pc));
        assert!(yield_el.abs() < 1e-7 * scale, "{yield_el} {inp:?}");
        // The plastic zone is at yield everywhere; the elastic zone is below it.
        for k in 0..=10 {
            let r = inp.ri + (s.rc - inp.ri) * k as f64 / 10.0 * (1.0 - 1e-12);
            let p = s.pressure(r);
            let f = (s.sigma_theta(r) - p) - (c0 + n * (s.sigma_r(r) - p));
            assert!(f.abs() < 1e-8 * scale);
            let r = s.rc * (inp.ro / s.rc).powf((k as f64 + 0.5) / 11.0);
            let p = s.pressure(r);
            let (s1, s3) = (s.sigma_theta(r) - p, s.sigma_r(r) - p);
            assert!(mc.overstress(s1.max(s3), s1.min(s3)) < 0.0);
        }
    }
}

#[test]
fn darcy_in_both_zones_and_series_flow() {
    for inp in cases() {
        let s = solve(&inp);
        let b = inp.mu * s.q / (2.0 * PI * inp.height * inp.k_plastic);
        // Plastic zone: dP/dr = B/r (Eq. 17's log term), by central differences.
        let r = 0.5 * (inp.ri + s.rc);
        let h = 1e-6 * r;
        let dpdr = (s.pressure(r + h) - s.pressure(r - h)) / (2.0 * h);
        assert!(rel(dpdr * r, b) < 1e-6, "{inp:?}");
        // Elastic zone: the same q passes through k_e.
        let r = (s.rc * inp.ro).sqrt();
        let h = 1e-6 * r;
        let dpdr = (s.pressure(r + h) - s.pressure(r - h)) / (2.0 * h);
        let q_el = 2.0 * PI * r * inp.height * inp.k_elastic / inp.mu * dpdr;
        assert!(rel(q_el, s.q) < 1e-6, "{inp:?}");
    }
}

#[test]
fn eq19_flow_rate_when_permeabilities_equal() {
    for p0 in [0.5, 10.0] {
        let s = solve(&table1(p0, OuterStress::Effective));
        let i = s.input;
        let eq19 = 2.0 * PI * i.k_elastic * i.height * (i.p0 - i.pi) / (i.mu * (i.ro / i.ri).ln());
        assert!(rel(s.q, eq19) < 1e-12);
    }
}

#[test]
fn infinite_medium_no_flow_closed_form() {
    let inp = RisnesInput {
        ro: 1e4 * 8.0 * MM,
        ..Default::default()
    };
    let s = solve(&inp);
    // Closed form written out here independently of the library (docs/physics.md §7.1).
    let phi = inp.friction_angle;
    let n = (1.0 + phi.sin()) / (1.0 - phi.sin());
    let gamma = n - 1.0;
    let c0 = 2.0 * inp.cohesion * n.sqrt();
    let src = (2.0 * inp.sigma - c0) / (gamma + 2.0);
    let rc = inp.ri * (1.0 + gamma * src / c0).powf(1.0 / gamma);
    assert!(rel(s.rc, rc) < 1e-6, "{} vs {}", s.rc, rc);
    assert!(rel(s.sigma_rc, src) < 1e-5);
    let (rc2, src2) = infinite_medium_no_flow(inp.sigma, inp.strength(), inp.ri);
    assert!(rel(rc2, rc) < 1e-12 && rel(src2, src) < 1e-12);
    // docs/physics.md §7.1: 10.550 mm for Ro → ∞.
    assert!(rel(s.rc / MM, 10.550) < 1e-3);
}

#[test]
fn spec_table_effective_outer_stress() {
    // docs/physics.md §7.1 reference table (σ'_0 = 60 MPa, Table 1): P0, Rc, q, σ_rc, σ_θ(Rc).
    let rows = [
        (0.0, 10.575, 0.0, 13.74, 107.9),
        (0.5, 10.601, 12.12, 13.89, 108.5),
        (10.0, 11.141, 242.4, 16.92, 120.3),
    ];
    for (p0, rc, q, src, st) in rows {
        let s = solve(&table1(p0, OuterStress::Effective));
        assert!(rel(s.rc / MM, rc) < 1e-3, "P0={p0}: Rc {}", s.rc / MM);
        if q == 0.0 {
            assert_eq!(s.q, 0.0);
        } else {
            assert!(
                rel(s.q / CM3_PER_S, q) < 1e-3,
                "P0={p0}: q {}",
                s.q / CM3_PER_S
            );
        }
        assert!(rel(s.sigma_rc / MPA, src) < 1e-3, "P0={p0}: σ_rc");
        assert!(rel(s.sigma_theta(s.rc) / MPA, st) < 1e-3, "P0={p0}: σθ(Rc)");
        assert!(s.warnings.is_empty());
    }
    // The paper's 2.6 mm dry plastic zone (spec: 2.58 mm).
    let s = solve(&table1(0.0, OuterStress::Effective));
    assert!((s.plastic_thickness() / MM - 2.58).abs() < 0.005);
    assert!((s.plastic_thickness() / MM - 2.6).abs() < 0.05);
}

#[test]
fn spec_values_total_outer_stress() {
    // docs/physics.md §7.1 "With `total`": P0, Rc, σ_rc, σ_θ(Rc).
    for (p0, rc, src, st) in [(0.5, 10.585, 13.75, 107.6), (10.0, 10.808, 14.01, 102.7)] {
        let s = solve(&table1(p0, OuterStress::Total));
        assert!(rel(s.rc / MM, rc) < 1e-3, "P0={p0}: Rc {}", s.rc / MM);
        assert!(rel(s.sigma_rc / MPA, src) < 1e-3, "P0={p0}: σ_rc");
        assert!(rel(s.sigma_theta(s.rc) / MPA, st) < 1e-3, "P0={p0}: σθ(Rc)");
    }
    let s = solve(&table1(10.0, OuterStress::Total));
    assert!((s.plastic_thickness() / MM - 2.81).abs() < 0.005);
    // P0 = 0: both readings coincide.
    let a = solve(&table1(0.0, OuterStress::Total));
    let b = solve(&table1(0.0, OuterStress::Effective));
    assert_eq!(a.rc, b.rc);
}

#[test]
fn table1_typo_alpha_615_gives_7mm() {
    // docs/physics.md §7.1: α = 61.5° (φ = 33°) in both C0 and N gives 7.2 mm at Ro = 80 mm.
    let s = solve(&RisnesInput {
        friction_angle: 33f64.to_radians(),
        ..Default::default()
    });
    assert!((s.plastic_thickness() / MM - 7.2).abs() < 0.05);
}

#[test]
fn elastic_wall_is_lame_plus_poroelastic() {
    // No yield: Rc = Ri and σ_θ(Ri) from the thick-cylinder (Lamé) solution, here dry.
    let s = RisnesInput {
        sigma: 8.0 * MPA,
        ..Default::default()
    }
    .solve()
    .unwrap();
    assert_eq!(s.rc, s.input.ri);
    let (ri, ro) = (s.input.ri, s.input.ro);
    let r = 2.0 * ri;
    let a = 8.0 * MPA * ro * ro / (ro * ro - ri * ri);
    let lame_t = a * (1.0 + (ri / r).powi(2));
    let lame_r = a * (1.0 - (ri / r).powi(2));
    assert!(rel(s.sigma_theta(r), lame_t) < 1e-12);
    assert!(rel(s.sigma_r(r), lame_r) < 1e-12);
}

#[test]
fn tension_failure_reported() {
    // docs/physics.md §7.1 stability: B = (P0 − Pi)/ln(Ro/Ri) > C0 needs P0 > ~49.7 MPa here.
    let e = table1(55.0, OuterStress::Effective).solve().unwrap_err();
    assert!(matches!(e, AnalyticalError::TensionFailure { .. }));
    let s = RisnesInput {
        sigma: 5.0 * MPA,
        outer_stress: OuterStress::Total,
        p0: 20.0 * MPA,
        ..Default::default()
    }
    .solve()
    .unwrap();
    assert!(!s.warnings.is_empty());
}

#[test]
fn risnes_validation_names_field() {
    let d = RisnesInput::default();
    let bad: Vec<(&str, RisnesInput)> = vec![
        ("ri", RisnesInput { ri: -1e-3, ..d }),
        ("ro", RisnesInput { ro: 5e-3, ..d }),
        ("ro", RisnesInput { ro: d.ri, ..d }),
        (
            "friction_angle",
            RisnesInput {
                friction_angle: 0.0,
                ..d
            },
        ),
        (
            "friction_angle",
            RisnesInput {
                friction_angle: PI / 2.0,
                ..d
            },
        ),
        (
            "k_plastic",
            RisnesInput {
                k_plastic: -DARCY,
                ..d
            },
        ),
        (
            "k_elastic",
            RisnesInput {
                k_elastic: 0.0,
                ..d
            },
        ),
        (
            "mu",
            RisnesInput {
                mu: 0.0 * CENTIPOISE,
                ..d
            },
        ),
        ("height", RisnesInput { height: -1.0, ..d }),
        ("nu", RisnesInput { nu: 0.5, ..d }),
        ("beta", RisnesInput { beta: 1.5, ..d }),
        (
            "cohesion",
            RisnesInput {
                cohesion: -1.0,
                ..d
            },
        ),
        (
            "sigma",
            RisnesInput {
                sigma: f64::NAN,
                ..d
            },
        ),
    ];
    for (field, inp) in bad {
        match inp.solve() {
            Err(AnalyticalError::Input(e)) => {
                assert_eq!(e.field, field);
                assert!(e.to_string().contains(field));
            }
            other => panic!("{field}: expected an input error, got {other:?}"),
        }
    }
}

// ---------------------------------------------------------------- Kirsch

#[test]
fn kirsch_wall_values_and_far_field() {
    let k = KirschInput {
        sigma_h_max: 60.0 * MPA,
        sigma_h_min: 30.0 * MPA,
        pw: 5.0 * MPA,
        ..Default::default()
    };
    let (sh, sl, pw, a) = (k.sigma_h_max, k.sigma_h_min, k.pw, k.a);
    let w90 = k.stress(a, PI / 2.0);
    let w0 = k.stress(a, 0.0);
    assert!(rel(w90.sigma_theta, 3.0 * sh - sl - pw) < 1e-12);
    assert!(rel(w0.sigma_theta, 3.0 * sl - sh - pw) < 1e-12);
    for deg in [0.0f64, 17.0, 45.0, 90.0, 123.0] {
        let t = deg.to_radians();
        let w = k.stress(a, t);
        assert!(w.tau_rtheta.abs() < 1e-6);
        assert!((w.sigma_r - pw).abs() < 1e-6);
        // Far field: rotate the (σH, σh) tensor into polar axes.
        let f = k.stress(1e4 * a, t);
        let (c, s) = (t.cos(), t.sin());
        let tol = 1e-6 * sh;
        assert!((f.sigma_r - (sh * c * c + sl * s * s)).abs() < tol);
        assert!((f.sigma_theta - (sh * s * s + sl * c * c)).abs() < tol);
        assert!((f.tau_rtheta + (sh - sl) * s * c).abs() < tol);
    }
}

#[test]
fn kirsch_satisfies_polar_equilibrium() {
    // ∂σr/∂r + (1/r)∂τ/∂θ + (σr − σθ)/r = 0 ;  ∂τ/∂r + (1/r)∂σθ/∂θ + 2τ/r = 0.
    let k = KirschInput {
        pw: 3.0 * MPA,
        ..Default::default()
    };
    for (rr, deg) in [(1.1, 10.0f64), (1.5, 40.0), (2.5, 75.0), (4.0, 130.0)] {
        let (r, t) = (rr * k.a, deg.to_radians());
        let (hr, ht) = (1e-6 * r, 1e-6);
        let s = k.stress(r, t);
        let dr = |f: fn(&sanding::analytical::PolarStress) -> f64| {
            (f(&k.stress(r + hr, t)) - f(&k.stress(r - hr, t))) / (2.0 * hr)
        };
        let dt = |f: fn(&sanding::analytical::PolarStress) -> f64| {
            (f(&k.stress(r, t + ht)) - f(&k.stress(r, t - ht))) / (2.0 * ht)
        };
        let e1 = dr(|p| p.sigma_r) + dt(|p| p.tau_rtheta) / r + (s.sigma_r - s.sigma_theta) / r;
        let e2 = dr(|p| p.tau_rtheta) + dt(|p| p.sigma_theta) / r + 2.0 * s.tau_rtheta / r;
        let scale = 60.0 * MPA / r;
        assert!(e1.abs() < 1e-6 * scale && e2.abs() < 1e-6 * scale);
    }
}

#[test]
fn kirsch_overstress_depths_match_spec() {
    // docs/physics.md §7.3: Kirsch over-stress region 1.3 mm at 60/30 and 1.1 mm at 60/60, Ri = 8 mm.
    let aniso = KirschInput::default();
    let (_, d) = aniso.max_overstressed_depth();
    assert!((d / MM - 1.3).abs() < 0.05, "60/30: {}", d / MM);
    let iso = KirschInput {
        sigma_h_min: 60.0 * MPA,
        ..Default::default()
    };
    let (_, d) = iso.max_overstressed_depth();
    assert!((d / MM - 1.1).abs() < 0.05, "60/60: {}", d / MM);
    // Isotropic closed form: σ'θ = σ0(1 + x), σ'r = σ0(1 − x), x = a²/r², yield at
    // x = (C0 + γσ0)/((N + 1)σ0).
    let mc = MohrCoulomb {
        cohesion: 4.3 * MPA,
        friction_angle: 46.5f64.to_radians(),
    };
    let (n, c0, s0) = (mc.n(), mc.ucs(), 60.0 * MPA);
    let x = (c0 + (n - 1.0) * s0) / ((n + 1.0) * s0);
    assert!(rel(d, iso.a / x.sqrt() - iso.a) < 1e-9);
    // The depth is where the over-stress changes sign.
    let t = PI / 2.0;
    let d90 = aniso.overstressed_depth(t);
    assert!(aniso.overstress(aniso.a + d90 * 0.999, t) > 0.0);
    assert!(aniso.overstress(aniso.a + d90 * 1.001, t) < 0.0);
    // No failure when the far field is gentle.
    let gentle = KirschInput {
        sigma_h_max: 5.0 * MPA,
        sigma_h_min: 5.0 * MPA,
        ..Default::default()
    };
    assert_eq!(gentle.overstressed_depth(0.0), 0.0);
}

#[test]
fn kirsch_validation_names_field() {
    let d = KirschInput::default();
    let e = KirschInput { a: -1.0, ..d }.validate().unwrap_err();
    assert_eq!(e.field, "a");
    let e = KirschInput {
        friction_angle: 2.0,
        ..d
    }
    .validate()
    .unwrap_err();
    assert_eq!(e.field, "friction_angle");
}

// ---------------------------------------------------------------- CLI

fn sanding(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sanding"))
        .args(args)
        .output()
        .expect("runs the binary")
}

#[test]
fn cli_risnes_json_has_keys_and_values() {
    let out = sanding(&[
        "analytical",
        "risnes",
        "--p0",
        "0.5",
        "--json",
        "--points",
        "7",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    for k in [
        "q_cm3_s",
        "rc_mm",
        "plastic_thickness_mm",
        "profile",
        "warnings",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    assert!(rel(v["rc_mm"].as_f64().unwrap(), 10.601) < 1e-3);
    assert!(rel(v["q_cm3_s"].as_f64().unwrap(), 12.12) < 1e-3);
    let p = &v["profile"];
    let len = p["r_mm"].as_array().unwrap().len();
    assert_eq!(len, 8); // 7 points + Rc
    for k in ["sigma_r_mpa", "sigma_theta_mpa", "p_mpa"] {
        assert_eq!(p[k].as_array().unwrap().len(), len, "{k}");
    }
    assert_eq!(p["r_mm"][0].as_f64().unwrap(), 8.0);
    assert!(rel(p["p_mpa"][len - 1].as_f64().unwrap(), 0.5) < 1e-12);
}

#[test]
fn cli_risnes_table_and_kirsch_outputs() {
    let out = sanding(&["analytical", "risnes"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("Rc") && text.contains("r_mm") && text.contains("cm3/s"));

    let out = sanding(&[
        "analytical",
        "kirsch",
        "--r-points",
        "3",
        "--theta-step",
        "90",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(
        rows[0],
        "r_mm,theta_deg,sigma_r_mpa,sigma_theta_mpa,tau_rtheta_mpa,overstress_mpa,failed"
    );
    assert_eq!(rows.len(), 1 + 3 * 4);
    // Row at (Ri, 90°): σθ = 3σH − σh = 150 MPa.
    let wall90: Vec<&str> = rows
        .iter()
        .find(|l| l.starts_with("8,90,"))
        .unwrap()
        .split(',')
        .collect();
    assert!(rel(wall90[3].parse::<f64>().unwrap(), 150.0) < 1e-9);

    let out = sanding(&[
        "analytical",
        "kirsch",
        "--sigma-H",
        "60",
        "--sigma-h",
        "60",
        "--json",
    ]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    assert!((v["max_overstress_depth_mm"].as_f64().unwrap() - 1.1).abs() < 0.05);
    for k in [
        "r_mm",
        "theta_deg",
        "sigma_r_mpa",
        "sigma_theta_mpa",
        "tau_rtheta_mpa",
        "overstress_mpa",
        "failed",
    ] {
        assert!(v["map"][k].is_array(), "missing map.{k}");
    }
}

#[test]
fn cli_bad_input_names_the_option() {
    let cases: &[(&[&str], &str)] = &[
        (&["risnes", "--ri", "-5"], "--ri"),
        (&["risnes", "--ro", "-80"], "--ro"),
        (&["risnes", "--ro", "5"], "--ro must be greater than --ri"),
        (&["risnes", "--ro", "8"], "--ro must be greater than --ri"),
        (&["risnes", "--friction-angle", "0"], "--friction-angle"),
        (&["risnes", "--friction-angle", "90"], "--friction-angle"),
        (&["risnes", "--friction-angle", "-10"], "--friction-angle"),
        (&["risnes", "--k-plastic", "-0.6"], "--k-plastic"),
        (&["risnes", "--k-elastic", "-1"], "--k-elastic"),
        (&["risnes", "--mu", "0"], "--mu"),
        (&["risnes", "--height", "-15"], "--height"),
        (&["risnes", "--nu", "0.5"], "--nu"),
        (&["risnes", "--beta", "2"], "--beta"),
        (&["risnes", "--cohesion", "-1"], "--cohesion"),
        (&["risnes", "--points", "1"], "--points"),
        (&["risnes", "--outer-stress", "both"], "--outer-stress"),
        (&["risnes", "--p0", "55"], "tension failure"),
        // A tensile far field or a negative pressure is outside the solution's premises.
        (
            &["risnes", "--sigma", "-60"],
            "--sigma must be zero or positive",
        ),
        (&["risnes", "--p0", "-1"], "--p0 must be zero or positive"),
        // Of the right sign but infinite in Pa.
        (
            &["risnes", "--sigma", "1e308"],
            "--sigma is too large (got 1e308 MPa)",
        ),
        (
            &["risnes", "--points", "100000000000"],
            "--points must be in [2, 1000000]",
        ),
        (
            &["kirsch", "--r-points", "1000000", "--theta-step", "0.001"],
            "take fewer radii or a coarser step",
        ),
        (&["risnes", "--pi", "-1"], "--pi must be zero or positive"),
        (
            &["kirsch", "--sigma-H", "-60"],
            "--sigma-H must be zero or positive",
        ),
        (
            &["kirsch", "--sigma-h", "-30"],
            "--sigma-h must be zero or positive",
        ),
        (&["kirsch", "--pw", "-1"], "--pw must be zero or positive"),
        (&["kirsch", "--ri", "-8"], "--ri"),
        (&["kirsch", "--friction-angle", "95"], "--friction-angle"),
        (&["kirsch", "--cohesion", "-2"], "--cohesion"),
        (&["kirsch", "--r-max", "4"], "--r-max"),
        (&["kirsch", "--theta-step", "0"], "--theta-step"),
    ];
    for (args, needle) in cases {
        let mut full = vec!["analytical"];
        full.extend_from_slice(args);
        let out = sanding(&full);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} should fail");
        assert!(
            err.contains(needle),
            "{args:?}: stderr {err:?} lacks {needle:?}"
        );
    }
    // The message reports the value in the user's units.
    let out = sanding(&["analytical", "risnes", "--ro", "5"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("5 mm") && err.contains("8 mm"), "{err}");
}
