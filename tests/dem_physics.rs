//! Closed-form checks of the DEM engine: each test
//! compares with a formula derived on paper or an independent computation.

use glam::DVec3;
use sanding::dem::contact::{linear_force, pair_geometry, LinearParams};
use sanding::dem::{
    BallMaterial, BondMaterial, BreakMode, DemError, DemParams, Simulation, Stiffness, Wall,
    WallArea, WallShape,
};
use std::f64::consts::PI;

fn undamped() -> DemParams {
    DemParams {
        local_damping: 0.0,
        ..DemParams::default()
    }
}

fn mat() -> BallMaterial {
    BallMaterial::default()
}

fn mass(r: f64, rho: f64) -> f64 {
    rho * 4.0 / 3.0 * PI * r.powi(3)
}

/// Two-ball head-on collision: contact duration π sqrt(m*/Kn), restitution 1, energy kept.
#[test]
fn head_on_collision_duration_restitution_energy() {
    let (ra, rb) = (1.0e-3, 0.6e-3);
    let m = mat();
    let mut sim = Simulation::new(undamped(), 1).unwrap();
    let gap = 1e-6;
    sim.add_ball(DVec3::ZERO, ra, &m).unwrap();
    sim.add_ball(DVec3::new(ra + rb + gap, 0.0, 0.0), rb, &m)
        .unwrap();
    let v0 = 0.5;
    sim.particles.vel_mut()[0] = DVec3::new(v0, 0.0, 0.0);
    // Time step: 1/1000 of the critical step of the pair in contact.
    let (ma, mb) = (mass(ra, m.density), mass(rb, m.density));
    let kn = (4.0 * ra * 7e9) * (4.0 * rb * 7e9) / (4.0 * ra * 7e9 + 4.0 * rb * 7e9);
    let dt = (mb / (1.2 * kn)).sqrt() / 1000.0;
    sim.set_timestep(dt).unwrap();
    let e0 = 0.5 * ma * v0 * v0;
    let mut t_start = None;
    let mut t_end = None;
    for _ in 0..200_000 {
        sim.step().unwrap();
        let touching = sim.contact_count() > 0;
        if touching && t_start.is_none() {
            t_start = Some(sim.time() - dt);
        }
        if !touching && t_start.is_some() {
            t_end = Some(sim.time() - dt);
            break;
        }
    }
    let duration = t_end.unwrap() - t_start.unwrap();
    let mstar = ma * mb / (ma + mb);
    let expected = PI * (mstar / kn).sqrt();
    assert!(
        ((duration - expected) / expected).abs() < 1e-3,
        "duration {duration} vs {expected}"
    );
    // Restitution: relative separation speed over approach speed.
    let p = &sim.particles;
    let vrel = (p.vel()[1] - p.vel()[0]).x;
    assert!(((vrel - v0) / v0).abs() < 1e-3, "restitution {}", vrel / v0);
    let e1 = 0.5 * ma * p.vel()[0].length_squared() + 0.5 * mb * p.vel()[1].length_squared();
    assert!(((e1 - e0) / e0).abs() < 1e-3, "energy {e1} vs {e0}");
    // Momentum is conserved to round-off.
    let mom = ma * p.vel()[0].x + mb * p.vel()[1].x;
    assert!(((mom - ma * v0) / (ma * v0)).abs() < 1e-12);
}

fn ball_between_walls(k_wall: f64, overlap: f64) -> (Simulation, f64, f64) {
    let r = 1e-3;
    let m = mat();
    let mut sim = Simulation::new(undamped(), 1).unwrap();
    sim.add_ball(DVec3::ZERO, r, &m).unwrap();
    let w1 = Wall::new(
        WallShape::Plane {
            point: DVec3::new(-(r - overlap), 0.0, 0.0),
            normal: DVec3::X,
        },
        k_wall,
        WallArea::Fixed(1e-6),
    )
    .unwrap();
    let w2 = Wall::new(
        WallShape::Plane {
            point: DVec3::new(r - overlap, 0.0, 0.0),
            normal: -DVec3::X,
        },
        2.0 * k_wall,
        WallArea::Fixed(1e-6),
    )
    .unwrap();
    sim.add_wall(w1);
    sim.add_wall(w2);
    let kb = 4.0 * r * 7e9;
    let k1 = kb * k_wall / (kb + k_wall);
    let k2 = kb * 2.0 * k_wall / (kb + 2.0 * k_wall);
    (sim, mass(r, m.density), k1 + k2)
}

/// A ball pressed between two walls oscillates with period 2π sqrt(m/(K1+K2)); it is stable
/// at the computed time step and blows up far above it.
#[test]
fn ball_between_walls_period_and_stability() {
    let (mut sim, m, k) = ball_between_walls(2e7, 2e-6);
    // Small initial speed so that it stays in contact with both walls.
    let omega = (k / m).sqrt();
    sim.particles.vel_mut()[0] = DVec3::new(0.2e-6 * omega, 0.0, 0.0);
    let crit = sim.critical_timestep();
    assert!(
        ((crit - (m / k).sqrt()) / crit).abs() < 1e-12,
        "critical step"
    );
    let dt = crit / 200.0;
    sim.set_timestep(dt).unwrap();
    // Period from successive upward zero crossings of the velocity.
    let mut crossings = Vec::new();
    let mut prev = sim.particles.vel()[0].x;
    for _ in 0..20_000 {
        sim.step().unwrap();
        let v = sim.particles.vel()[0].x;
        if prev < 0.0 && v >= 0.0 {
            // Linear interpolation of the crossing time.
            crossings.push(sim.time() - dt * v / (v - prev));
        }
        prev = v;
    }
    assert!(crossings.len() >= 3);
    let period = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    let expected = 2.0 * PI * (m / k).sqrt();
    assert!(
        ((period - expected) / expected).abs() < 1e-3,
        "period {period} vs {expected}"
    );

    // Stable at the safe step over many periods; the amplitude stays bounded.
    let (mut sim, _, _) = ball_between_walls(2e7, 2e-6);
    sim.particles.vel_mut()[0] = DVec3::new(0.2e-6 * omega, 0.0, 0.0);
    sim.update_timestep();
    for _ in 0..50_000 {
        sim.step().unwrap();
        assert!(sim.particles.pos()[0].x.abs() < 2e-6);
    }

    // Far above the critical step (2.5×, above leap-frog's limit of 2×) it blows up.
    let (mut sim, _, _) = ball_between_walls(2e7, 2e-6);
    sim.particles.vel_mut()[0] = DVec3::new(0.2e-6 * omega, 0.0, 0.0);
    let crit = sim.critical_timestep();
    assert!(matches!(
        sim.set_timestep(2.5 * crit),
        Err(DemError::TimestepTooLarge { .. })
    ));
    sim.set_timestep_unchecked(2.5 * crit);
    let err = sim.run(100_000).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, DemError::Unstable { .. }), "{msg}");
    assert!(msg.contains("step") && msg.contains("ball id 0"), "{msg}");
}

/// Slip starts exactly at |Fs| = μ Fn: the shear force grows by Ks·Δu per step and is then
/// held at μ Fn.
#[test]
fn friction_slip_threshold() {
    let (ra, rb) = (1e-3, 1e-3);
    let overlap = 1e-6;
    let xa = DVec3::ZERO;
    let xb = DVec3::new(ra + rb - overlap, 0.0, 0.0);
    let vb = DVec3::new(0.0, 0.01, 0.0);
    let g = pair_geometry(xa, xb, ra, rb, DVec3::ZERO, vb, DVec3::ZERO, DVec3::ZERO);
    let p = LinearParams {
        kn: 1e7,
        ks: 2e6,
        mu: 0.5,
        cn: 0.0,
        cs: 0.0,
    };
    let dt = 1e-7;
    let fn_ = p.kn * g.overlap;
    let mut fs = DVec3::ZERO;
    let step_inc = p.ks * 0.01 * dt;
    let mut steps = 0;
    loop {
        let before = fs.length();
        let f = linear_force(&mut fs, &g, &p, dt);
        steps += 1;
        assert!((f.x - p.kn * g.overlap).abs() < 1e-12 * fn_);
        if before + step_inc <= p.mu * fn_ {
            // Still sticking: elastic increment, exactly.
            assert!((fs.length() - (before + step_inc)).abs() < 1e-12 * p.mu * fn_);
        } else {
            // Slipping: held at the Coulomb limit.
            assert!((fs.length() - p.mu * fn_).abs() < 1e-12 * p.mu * fn_);
            assert!(fs.y < 0.0, "opposes the motion of B");
            break;
        }
        assert!(steps < 100_000);
    }
    let expected = (p.mu * fn_ / step_inc).ceil() as i64;
    assert!(
        (steps as i64 - expected).abs() <= 1,
        "slip after {steps} vs {expected}"
    );
}

fn bonded_pair(r: f64, bm: &BondMaterial, lambda: f64) -> Simulation {
    let m = mat();
    let mut sim = Simulation::new(undamped(), 1).unwrap();
    sim.add_ball(DVec3::ZERO, r, &m).unwrap();
    sim.add_ball(DVec3::new(2.0 * r, 0.0, 0.0), r, &m).unwrap();
    sim.install_bond(0, 1, lambda, bm).unwrap();
    // Very heavy balls: the imposed velocities are then what the bond sees, to round-off.
    for i in 0..2 {
        sim.particles.scale_inertial_mass(i, 1e15);
    }
    sim
}

/// Drives the pair kinematically (velocities imposed each step) until the bond breaks;
/// returns the time of breakage.
fn drive_until_break(
    sim: &mut Simulation,
    va: DVec3,
    vb: DVec3,
    wa: DVec3,
    wb: DVec3,
    max_steps: usize,
) -> f64 {
    for _ in 0..max_steps {
        let p = &mut sim.particles;
        p.vel_mut()[0] = va;
        p.vel_mut()[1] = vb;
        p.omega_mut()[0] = wa;
        p.omega_mut()[1] = wb;
        let t = sim.time();
        sim.step().unwrap();
        if !sim.breaks().is_empty() {
            return t;
        }
    }
    panic!("bond did not break");
}

/// Pure tension breaks at opening σ̄c (RA+RB)/Ē_c, mode tension; the force on the way there
/// is k̄n A δ.
#[test]
fn bond_pure_tension_breaks_at_critical_opening() {
    let r = 0.4e-3;
    let bm = BondMaterial::default();
    let mut sim = bonded_pair(r, &bm, 1.0);
    let dt = 1e-9;
    sim.set_timestep(dt).unwrap();
    let v = 1.0;
    // Check the bond force by hand at some opening before breakage.
    for _ in 0..1000 {
        sim.particles.vel_mut()[0] = DVec3::new(-v, 0.0, 0.0);
        sim.particles.vel_mut()[1] = DVec3::new(v, 0.0, 0.0);
        sim.step().unwrap();
    }
    let opening = 2.0 * v * dt * 1000.0;
    let area = PI * r * r;
    let kn = bm.modulus / (2.0 * r);
    let fn_expected = -kn * area * opening;
    let b = sim.bonds()[0];
    assert!(
        ((b.fn_ - fn_expected) / fn_expected).abs() < 1e-9,
        "{} vs {fn_expected}",
        b.fn_
    );
    let t_break = drive_until_break(
        &mut sim,
        DVec3::new(-v, 0.0, 0.0),
        DVec3::new(v, 0.0, 0.0),
        DVec3::ZERO,
        DVec3::ZERO,
        100_000,
    );
    let opening_at_break = 2.0 * v * (t_break + dt);
    let expected = bm.tensile_strength * (2.0 * r) / bm.modulus;
    assert!(
        ((opening_at_break - expected) / expected).abs() < 1e-3,
        "opening {opening_at_break} vs {expected}"
    );
    assert_eq!(sim.breaks()[0].mode, BreakMode::Tension);
    assert_eq!(<[u64; 3]>::from(sim.broken()), [1, 0, 0]);
    // The balls separate: no force acts any more.
    sim.particles.vel_mut()[0] = DVec3::ZERO;
    sim.particles.vel_mut()[1] = DVec3::ZERO;
    sim.step().unwrap();
    assert_eq!(sim.particles.force()[0], DVec3::ZERO);
}

/// Pure bending breaks at relative rotation σ̄c/(k̄n R̄); the bending moment is k̄n I θ.
#[test]
fn bond_pure_bending_breaks_at_critical_rotation() {
    let r = 0.5e-3;
    let lambda = 0.7;
    let bm = BondMaterial::default();
    let mut sim = bonded_pair(r, &bm, lambda);
    let dt = 1e-9;
    sim.set_timestep(dt).unwrap();
    let w = 1000.0; // rad/s, about z (perpendicular to n = x)
    let (wa, wb) = (DVec3::new(0.0, 0.0, -w), DVec3::new(0.0, 0.0, w));
    let t_break = drive_until_break(&mut sim, DVec3::ZERO, DVec3::ZERO, wa, wb, 1_000_000);
    let rbar = lambda * r;
    let kn = bm.modulus / (2.0 * r);
    let theta = 2.0 * w * (t_break + dt);
    let expected = bm.tensile_strength / (kn * rbar);
    assert!(
        ((theta - expected) / expected).abs() < 1e-3,
        "{theta} vs {expected}"
    );
    assert_eq!(sim.breaks()[0].mode, BreakMode::Tension);
}

/// Pure twist breaks at relative rotation τ̄c/(k̄s R̄), mode shear; the twisting moment is
/// k̄s J θ.
#[test]
fn bond_pure_twist_breaks_at_critical_rotation() {
    let r = 0.5e-3;
    let lambda = 0.9;
    let bm = BondMaterial::default();
    let mut sim = bonded_pair(r, &bm, lambda);
    let dt = 1e-9;
    sim.set_timestep(dt).unwrap();
    let w = 5000.0;
    let (wa, wb) = (DVec3::new(-w, 0.0, 0.0), DVec3::new(w, 0.0, 0.0));
    // Moment check part-way.
    for _ in 0..1000 {
        sim.particles.omega_mut()[0] = wa;
        sim.particles.omega_mut()[1] = wb;
        sim.step().unwrap();
    }
    let rbar = lambda * r;
    let ks = bm.stiffness_ratio * bm.modulus / (2.0 * r);
    let polar = 0.5 * PI * rbar.powi(4);
    let theta = 2.0 * w * dt * 1000.0;
    let mt = sim.bonds()[0].mt;
    assert!(((mt.x + ks * polar * theta) / (ks * polar * theta)).abs() < 1e-9);
    assert!(mt.y == 0.0 && mt.z == 0.0);
    let t_break = drive_until_break(&mut sim, DVec3::ZERO, DVec3::ZERO, wa, wb, 2_000_000);
    let theta = 2.0 * w * (t_break + dt);
    let expected = bm.shear_strength / (ks * rbar);
    assert!(
        ((theta - expected) / expected).abs() < 1e-3,
        "{theta} vs {expected}"
    );
    assert_eq!(sim.breaks()[0].mode, BreakMode::Shear);
    assert_eq!(<[u64; 3]>::from(sim.broken()), [0, 1, 0]);
}

/// Hand-computed three-ball bonded case: a chain A–B–C along x with B pulled in +y. Each
/// bond's shear force is k̄s A Δu and the moments follow from the lever arms.
#[test]
fn three_ball_bonded_chain_matches_hand_computation() {
    let r = 0.5e-3;
    let bm = BondMaterial::default();
    let m = mat();
    let mut sim = Simulation::new(undamped(), 1).unwrap();
    for i in 0..3 {
        sim.add_ball(DVec3::new(2.0 * r * i as f64, 0.0, 0.0), r, &m)
            .unwrap();
    }
    sim.install_bond(0, 1, 1.0, &bm).unwrap();
    sim.install_bond(1, 2, 1.0, &bm).unwrap();
    let dt = 1e-9;
    sim.set_timestep(dt).unwrap();
    // One step with B moving in +y at speed v: shear increment v dt on both bonds.
    let v = 1e-2;
    sim.particles.vel_mut()[1] = DVec3::new(0.0, v, 0.0);
    sim.step().unwrap();
    let area = PI * r * r;
    let ks = bm.stiffness_ratio * bm.modulus / (2.0 * r);
    let fs = ks * area * v * dt;
    // Bond AB: B moves +y relative to A → force on B is −y; bond BC: B is "A" of that bond
    // and moves +y, so C's relative motion is −y and the force on C is +y.
    let f = sim.particles.force().to_vec();
    let mo = sim.particles.moment().to_vec();
    assert!((f[1].y + 2.0 * fs).abs() < 1e-12 * fs, "{:?}", f[1]);
    assert!((f[0].y - fs).abs() < 1e-12 * fs);
    assert!((f[2].y - fs).abs() < 1e-12 * fs);
    // Contact points sit at x = r and x = 3r, on the line; lever arm r along ±x.
    // Moment on A: (r x̂) × (fs ŷ) = r fs ẑ. Moment on C: (−r x̂) × (fs ŷ) = −r fs ẑ.
    assert!((mo[0].z - r * fs).abs() < 1e-9 * r * fs, "{:?}", mo[0]);
    assert!((mo[2].z + r * fs).abs() < 1e-9 * r * fs, "{:?}", mo[2]);
    // B: (−r x̂)×(−fs ŷ) + (r x̂)×(−fs ŷ) = r fs ẑ − r fs ẑ = 0.
    assert!(mo[1].length() < 1e-9 * r * fs);
}

/// A ball deleted with bonds logs them as `removal`; others keep their history.
#[test]
fn deleting_bonded_ball_logs_removal_and_keeps_other_history() {
    let r = 0.5e-3;
    let bm = BondMaterial::default();
    let m = mat();
    let mut sim = Simulation::new(undamped(), 1).unwrap();
    for i in 0..4 {
        sim.add_ball(DVec3::new(1.9 * r * i as f64, 0.0, 0.0), r, &m)
            .unwrap();
    }
    sim.install_bond(0, 1, 1.0, &bm).unwrap();
    sim.install_bond(1, 2, 1.0, &bm).unwrap();
    sim.install_bond(2, 3, 1.0, &bm).unwrap();
    sim.set_timestep(1e-9).unwrap();
    sim.particles.vel_mut()[3] = DVec3::new(0.0, 0.1, 0.0);
    for _ in 0..10 {
        sim.step().unwrap();
    }
    let bond23 = sim.bonds()[2];
    let removed = sim.delete_balls(&[false, true, false, false]).unwrap();
    assert!((removed - mass(r, m.density)).abs() < 1e-18);
    let removal: Vec<_> = sim
        .breaks()
        .iter()
        .filter(|b| b.mode == BreakMode::Removal)
        .collect();
    assert_eq!(removal.len(), 2);
    assert_eq!(<[u64; 3]>::from(sim.broken()), [0, 0, 2]);
    assert_eq!(sim.bonds().len(), 1);
    let kept = sim.bonds()[0];
    assert_eq!(
        (kept.fn_, kept.fs, kept.mt, kept.mb),
        (bond23.fn_, bond23.fs, bond23.mt, bond23.mb)
    );
    assert_eq!(sim.particles.id(), vec![0, 2, 3]);
    // The shear history of the 2–3 contact is untouched as well.
    let hist = sim
        .pairs()
        .iter()
        .find(|q| q.a == 1 && q.b == 2)
        .unwrap()
        .fs;
    assert!(hist.length() > 0.0);
}

/// Bad input is refused with an error naming the value.
#[test]
fn bad_input_is_refused_naming_the_value() {
    let mut sim = Simulation::new(DemParams::default(), 1).unwrap();
    let m = mat();
    let e = sim.add_ball(DVec3::ZERO, -1.0, &m).unwrap_err().to_string();
    assert!(e.contains("ball.radius") && e.contains("-1"), "{e}");
    let e = sim.add_ball(DVec3::ZERO, 0.0, &m).unwrap_err().to_string();
    assert!(e.contains("ball.radius"), "{e}");
    let e = sim
        .add_ball(DVec3::new(f64::NAN, 0.0, 0.0), 1e-3, &m)
        .unwrap_err()
        .to_string();
    assert!(e.contains("ball.position"), "{e}");
    let bad = BallMaterial { density: 0.0, ..m };
    let e = sim
        .add_ball(DVec3::ZERO, 1e-3, &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("material.density"), "{e}");
    let bad = BallMaterial {
        stiffness: Stiffness::Pfc4 {
            modulus: -7e9,
            ratio: 0.2,
        },
        ..m
    };
    let e = sim
        .add_ball(DVec3::ZERO, 1e-3, &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("material.contact_modulus"), "{e}");
    let e = Wall::new(
        WallShape::Plane {
            point: DVec3::ZERO,
            normal: DVec3::Z,
        },
        -1.0,
        WallArea::Fixed(1.0),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("wall.kn"), "{e}");
    let e = Simulation::new(
        DemParams {
            local_damping: f64::NAN,
            ..DemParams::default()
        },
        1,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("local_damping"), "{e}");
    let bm = BondMaterial {
        tensile_strength: 0.0,
        ..BondMaterial::default()
    };
    sim.add_ball(DVec3::ZERO, 1e-3, &m).unwrap();
    sim.add_ball(DVec3::new(2e-3, 0.0, 0.0), 1e-3, &m).unwrap();
    let e = sim.install_bond(0, 1, 1.0, &bm).unwrap_err().to_string();
    assert!(e.contains("bond.tensile_strength"), "{e}");
    let e = sim.set_timestep(1.0).unwrap_err().to_string();
    assert!(e.contains("critical"), "{e}");
}

/// A plane wall under 3,000 balls, each pressed into it by its own overlap δ_i and apart
/// from the others: the wall's normal force is Σ k_i δ_i with k_i the series stiffness of
/// the ball's 4 r_i E_c and the wall's, its contact count is 3,000, and both are the same
/// bits on 1 and 2 threads (the wall's candidates are summed in tasks of 1,024, merged
/// exactly).
#[test]
fn wall_force_is_the_sum_over_many_pressed_balls() {
    let m = mat();
    let k_wall = 3e6;
    let n = 3000;
    let build = || {
        let mut sim = Simulation::new(undamped(), 1).unwrap();
        let mut expected = 0.0;
        for i in 0..n {
            let r = 0.4e-3 + 0.3e-3 * ((i * 37) % 101) as f64 / 100.0;
            let delta = 1e-7 * (1 + i % 7) as f64;
            let (x, y) = ((i % 60) as f64 * 3e-3, (i / 60) as f64 * 3e-3);
            sim.add_ball(DVec3::new(x, y, r - delta), r, &m).unwrap();
            let kb = 4.0 * r * 7e9;
            expected += kb * k_wall / (kb + k_wall) * delta;
        }
        let wall = Wall::new(
            WallShape::Plane {
                point: DVec3::ZERO,
                normal: DVec3::Z,
            },
            k_wall,
            WallArea::Fixed(1.0),
        )
        .unwrap();
        sim.add_wall(wall);
        sim.set_timestep(1e-9).unwrap();
        (sim, expected)
    };
    let mut got = Vec::new();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (mut sim, expected) = build();
        pool.install(|| sim.step().unwrap());
        let w = &sim.walls()[0];
        assert_eq!(w.contacts, n as u32);
        assert!(
            (w.normal_force / expected - 1.0).abs() < 1e-12,
            "{} against Σ k δ = {expected}",
            w.normal_force
        );
        got.push(w.normal_force.to_bits());
    }
    assert_eq!(got[0], got[1], "the same bits on 1 and 2 threads");
}

/// The movement watch: after each step, the balls it flags are exactly those whose centre
/// lies farther than their distance from their origin (computed here from the positions),
/// on the fused and on the split motion pass; re-watching a ball clears it; deleting a ball
/// keeps the others' watch.
#[test]
fn movement_watch_flags_exactly_the_balls_beyond_their_distance() {
    let m = mat();
    for split in [false, true] {
        let mut sim = Simulation::new(undamped(), 1).unwrap();
        let n = 2500;
        for i in 0..n {
            let (x, y) = ((i % 50) as f64 * 3e-3, (i / 50) as f64 * 3e-3);
            sim.add_ball(DVec3::new(x, y, 0.0), 1e-3, &m).unwrap();
            // Speeds from 0 to 2.5 m/s: over 40 steps of 0.5 µs, 0 to 50 µm.
            sim.particles.vel_mut()[i] = DVec3::new(1e-3 * i as f64, 0.0, 0.0);
        }
        sim.split_stages = split;
        sim.set_timestep(5e-7).unwrap();
        let origin: Vec<DVec3> = sim.particles.pos().to_vec();
        let limit: Vec<f64> = (0..n).map(|i| 1e-6 * (1 + i % 40) as f64).collect();
        sim.watch_moves(origin.iter().copied(), limit.iter().copied());
        let mut origin = origin;
        let mut flagged = Vec::new();
        let mut seen = 0;
        for step in 0..40 {
            sim.step().unwrap();
            assert!(sim.watch_armed());
            flagged.clear();
            sim.moved_into(&mut flagged);
            let want: Vec<u32> = (0..n)
                .filter(|&i| {
                    let d2 = (sim.particles.pos()[i] - origin[i]).length_squared();
                    d2 > limit[i] * limit[i]
                })
                .map(|i| i as u32)
                .collect();
            assert_eq!(flagged, want, "step {step}, split {split}");
            seen += want.len();
            // Watch every other flagged ball again from where it is now.
            for &i in flagged.iter().step_by(2) {
                let x = sim.particles.pos()[i as usize];
                sim.rewatch(i as usize, x);
                origin[i as usize] = x;
            }
        }
        assert!(seen > 1000, "the test flags balls: {seen}");
        // A deletion carries every other ball's origin and distance along.
        let mut remove = vec![false; n];
        remove[7] = true;
        sim.delete_balls(&remove).unwrap();
        assert!(sim.watch_armed(), "a deletion keeps the watch");
        origin.remove(7);
        let mut limit = limit;
        limit.remove(7);
        for step in 0..5 {
            sim.step().unwrap();
            flagged.clear();
            sim.moved_into(&mut flagged);
            let want: Vec<u32> = (0..n - 1)
                .filter(|&i| {
                    let d2 = (sim.particles.pos()[i] - origin[i]).length_squared();
                    d2 > limit[i] * limit[i]
                })
                .map(|i| i as u32)
                .collect();
            assert!(!want.is_empty());
            assert_eq!(
                flagged, want,
                "after the deletion, step {step}, split {split}"
            );
        }
    }
}
