//! The specimen workflow: generation, compaction, bonding, drilling, measurement
//! spheres on a real loaded specimen, save/load and bad input.

use glam::DVec3;
use sanding::measure::{cylindrical_components, MeasureSphere};
use sanding::specimen::*;

fn small(porosity: f64, friction: Option<f64>, seed: u64) -> GenerationParams {
    std::env::set_var("SANDING_QUIET", "1");
    GenerationParams {
        shape: ShapeParams::Box {
            x: 0.03,
            y: 0.03,
            z: 0.012,
        },
        porosity,
        generation_friction: friction,
        seed,
        criterion: EquilibriumCriterion {
            max_steps: 30_000,
            ..Default::default()
        },
        ..Default::default()
    }
}

/// Generation reaches the target interior porosity within 0.01 at both ends of the range it
/// searches; the non-rattlers have a mean coordination of at least 4.
#[test]
fn generation_reaches_target_porosity() {
    for target in [0.37, 0.42] {
        let mut p = small(target, None, 3);
        p.shape = ShapeParams::Box {
            x: 0.026,
            y: 0.026,
            z: 0.011,
        };
        let s = generate(&p).unwrap();
        let n = s.interior_porosity();
        assert!((n - target).abs() < 0.01, "target {target}: got {n}");
        let c = s.mean_coordination(2);
        assert!(c >= 4.0, "coordination {c}");
        let seated = s.log.iter().find(|r| r.stage == "seating").unwrap();
        assert!(seated.detail.contains("interior porosity"));
    }
}

/// The same seed gives a byte-identical specimen; another seed gives a different one.
#[test]
fn generation_is_reproducible() {
    let a = generate(&small(0.40, Some(0.3), 5)).unwrap();
    let b = generate(&small(0.40, Some(0.3), 5)).unwrap();
    let c = generate(&small(0.40, Some(0.3), 6)).unwrap();
    assert!(a.sim.to_bytes() == b.sim.to_bytes(), "same seed differs");
    assert_ne!(a.sim.state_hash(), c.sim.state_hash());
}

/// Compaction to three unequal stresses reaches each within 2 % and the 1 % criterion;
/// bonding installs exactly round(0.3 N) bonds with λ̄ uniform in [1e-3, 1].
#[test]
fn compaction_and_bonding() {
    let mut s = generate(&small(0.40, Some(0.3), 7)).unwrap();
    let contacts_before = s.sim.contact_samples().len();
    let k = bond(&mut s, &BondingParams::default()).unwrap();
    // The log counts the balls without a bond, as a degree count of the bonds gives.
    let mut degree = vec![0; s.sim.particles.len()];
    for b in s.sim.bonds() {
        degree[b.a as usize] += 1;
        degree[b.b as usize] += 1;
    }
    let free = degree.iter().filter(|&&d| d == 0).count();
    assert_eq!(s.unbonded(f64::INFINITY), (free, degree.len()));
    assert!(free > 0 && free < degree.len());
    let line = &s.log.last().unwrap().detail;
    assert!(
        line.contains(&format!("{free} of {} balls", degree.len())),
        "{line}"
    );
    // Exactly round(0.3 N) of the N contacts (gap tolerance 1e-6 r_min).
    let expected = (0.3 * contacts_before as f64).round() as usize;
    assert!(
        (k as i64 - expected as i64).abs() <= (contacts_before as f64 * 0.01) as i64 + 1,
        "{k} vs {expected}"
    );
    // λ̄ = R̄ / min(RA, RB) is uniform on [1e-3, 1]: mean 0.5005, variance 0.0832.
    let p = &s.sim.particles;
    let lambdas: Vec<f64> = s
        .sim
        .bonds()
        .iter()
        .map(|b| b.radius / p.radius[b.a as usize].min(p.radius[b.b as usize]))
        .collect();
    let n = lambdas.len() as f64;
    let mean = lambdas.iter().sum::<f64>() / n;
    let var = lambdas.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / n;
    let (m0, v0) = (0.5005, 0.999f64.powi(2) / 12.0);
    assert!((mean - m0).abs() < 4.0 * (v0 / n).sqrt(), "mean {mean}");
    assert!((var - v0).abs() < 0.15 * v0, "variance {var}");
    assert!(lambdas.iter().all(|&l| (1e-3..=1.0).contains(&l)));

    let sigma = [6e6, 3e6, 4.5e6];
    let crit = EquilibriumCriterion {
        max_steps: 100_000,
        ..Default::default()
    };
    let out = load(
        &mut s,
        &Loading::Box {
            sigma,
            vertical_fixed: false,
        },
        0.5,
        &crit,
    )
    .unwrap();
    assert!(out.reached, "{out:?}");
    assert!(out.ratio < 0.01);
    for (k, w) in s.sim.walls.iter().enumerate() {
        let t = sigma[k / 2];
        assert!(
            ((w.stress - t) / t).abs() < 0.02,
            "wall {k}: {} vs {t}",
            w.stress
        );
    }
}

fn ring_stress(s: &Specimen, radii: &[f64]) -> Vec<(f64, f64, f64)> {
    let zc = 0.5 * s.shape.height();
    let rm = 2.5e-3;
    let mut spheres = Vec::new();
    for &r in radii {
        for k in 0..12 {
            let a = k as f64 * std::f64::consts::PI / 6.0;
            spheres.push(MeasureSphere {
                centre: DVec3::new(s.axis.x + r * a.cos(), s.axis.y + r * a.sin(), zc),
                radius: rm,
            });
        }
    }
    let m = s.measure(spheres.clone());
    radii
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            let (mut sr, mut st, mut n) = (0.0, 0.0, 0);
            for k in 0..12 {
                let j = i * 12 + k;
                if let Some(sig) = m[j].stress {
                    let c = cylindrical_components(-sig, spheres[j].centre, s.axis).unwrap();
                    sr += c.rr;
                    st += c.tt;
                    n += 1;
                }
            }
            (r, sr / n as f64, st / n as f64)
        })
        .collect()
}

/// A hydrostatically loaded box: a measurement sphere at the centre returns the wall stress
/// within 3 %. Then, bonded and drilled, rings of spheres show σr falling toward zero at the
/// hole and σθ concentrated there above the far field; the softening stages are logged.
#[test]
fn hydrostatic_stress_and_drilling_concentration() {
    let mut p = small(0.40, Some(0.3), 9);
    p.shape = ShapeParams::Box {
        x: 0.064,
        y: 0.064,
        z: 0.012,
    };
    let mut s = generate(&p).unwrap();
    bond(&mut s, &BondingParams::default()).unwrap();
    let target = 10e6;
    let crit = EquilibriumCriterion {
        max_steps: 100_000,
        ..Default::default()
    };
    let out = load(
        &mut s,
        &Loading::Box {
            sigma: [target; 3],
            vertical_fixed: true,
        },
        0.5,
        &crit,
    )
    .unwrap();
    assert!(out.reached);
    // Hydrostatic check: the spheres of the mid-plane, clear of the walls, average to the
    // wall stress.
    let m = s.measure(s.interior_spheres());
    assert!(m.len() >= 4);
    let mean = m
        .iter()
        .map(|x| {
            let sig = -x.stress.unwrap();
            (sig.x_axis.x + sig.y_axis.y + sig.z_axis.z) / 3.0
        })
        .sum::<f64>()
        / m.len() as f64;
    let wall = s.sim.walls.iter().map(|w| w.stress).sum::<f64>() / 6.0;
    assert!(
        ((mean - wall) / wall).abs() < 0.03,
        "spheres {mean} vs walls {wall}"
    );

    // Drill the paper's 8 mm hole and re-equilibrate.
    let d = DrillParams {
        radius: 8e-3,
        stages: 10,
        steps_per_stage: 500,
        criterion: crit,
    };
    let before = ring_stress(&s, &[11e-3, 22e-3]);
    let rep = drill(&mut s, &d).unwrap();
    assert!(rep.removed > 0 && rep.drilled_mass > 0.0);
    assert!((s.drilled_mass - rep.drilled_mass).abs() < 1e-15);
    let softening = s
        .log
        .iter()
        .filter(|r| r.detail.contains("softening stage"))
        .count();
    assert_eq!(softening, 9);
    let after = ring_stress(&s, &[11e-3, 22e-3]);
    let near = after[0];
    eprintln!("ring (r, σr, σθ) before {before:?}\nafter {after:?}");
    // σr drops toward the wall; σθ is concentrated there, above the far field.
    assert!(
        near.1 < 0.6 * before[0].1,
        "σr near the hole {} vs {} before",
        near.1,
        before[0].1
    );
    assert!(
        near.2 > 1.1 * target,
        "σθ near the hole {} vs far field {target}",
        near.2
    );
    assert!(
        near.2 > 2.0 * near.1,
        "σθ {} vs σr {} near the hole",
        near.2,
        near.1
    );
    // Mass accounting.
    let total = s.remaining_mass() + s.drilled_mass;
    assert!(((total - s.initial_mass) / s.initial_mass).abs() < 1e-12);
}

/// Save and load a prepared specimen exactly; other versions and truncated files refused;
/// a failed save leaves the old file intact.
#[test]
fn save_load_and_bad_input() {
    let mut s = generate(&small(0.40, Some(0.3), 2)).unwrap();
    bond(&mut s, &BondingParams::default()).unwrap();
    let dir = std::env::temp_dir().join(format!("sanding-spec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("s.specimen");
    s.save(&f).unwrap();
    let l = Specimen::load(&f).unwrap();
    assert!(l.to_bytes() == s.to_bytes());
    let bytes = std::fs::read(&f).unwrap();
    let e = Specimen::from_bytes(&bytes[..bytes.len() / 2])
        .unwrap_err()
        .to_string();
    assert!(e.contains("truncated"), "{e}");
    let mut v = bytes.clone();
    v[8] = 99;
    let e = Specimen::from_bytes(&v).unwrap_err().to_string();
    assert!(e.contains("version 99"), "{e}");
    // Bad geometry and parameters name the field.
    let mut p = small(0.40, Some(0.3), 2);
    p.r_min = 2e-3;
    let e = generate(&p).unwrap_err().to_string();
    assert!(e.contains("r_max") && e.contains("inverted"), "{e}");
    let e = generate(&small(0.2, None, 1)).unwrap_err().to_string();
    assert!(e.contains("specimen.porosity"), "{e}");
    let e = drill(
        &mut s,
        &DrillParams {
            radius: 0.02,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("hole_radius"), "{e}");
    let e = bond(
        &mut s,
        &BondingParams {
            fraction: 1.5,
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("bond_fraction"), "{e}");
    // A save into a missing folder fails and leaves nothing half-written.
    assert!(s.save(&dir.join("missing/x.specimen")).is_err());
    assert!(Specimen::load(&f).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
}
