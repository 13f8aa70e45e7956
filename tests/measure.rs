//! Measurement spheres (docs/physics.md §5, §10 item 9), each against a closed form or an independent
//! computation.

use std::f64::consts::PI;

use glam::{DMat3, DVec2, DVec3};
use rand::Rng;
use sanding::measure::*;

#[path = "common/specimens.rs"]
mod specimens;
use specimens::{grid_spheres, rand_vec, random_specimen, rng};

/// Ids equal to the indices, for views built by hand.
fn ids(n: usize) -> Vec<u64> {
    (0..n as u64).collect()
}

fn max_abs(m: DMat3) -> f64 {
    m.to_cols_array().iter().fold(0.0f64, |a, b| a.max(b.abs()))
}

// ---------------------------------------------------------------------------------------------
// V_∩ against Monte Carlo
// ---------------------------------------------------------------------------------------------

#[test]
fn intersection_volume_matches_monte_carlo() {
    let mut r = rng(1);
    let cases = [
        (1.0, 1.0, 1.0),
        (1.0, 0.5, 1.2),
        (1.0, 0.3, 0.9),
        (2.0, 0.7, 2.5),
        (0.4, 1.3, 1.0),
        (1.0, 0.999, 0.01),
        (1.0, 0.5, 0.5), // contained, exactly at the limit
        (1.0, 0.5, 0.2), // contained
        (1.0, 0.5, 1.5), // touching
        (1.0, 0.5, 2.0), // disjoint
    ];
    let n = 2_000_000u32;
    for (r1, r2, d) in cases {
        // Sample the bounding cube of the smaller sphere, placed at distance d along x.
        let (rs, cs, rl, cl) = if r1 <= r2 {
            (r1, DVec3::ZERO, r2, DVec3::new(d, 0.0, 0.0))
        } else {
            (r2, DVec3::new(d, 0.0, 0.0), r1, DVec3::ZERO)
        };
        let mut hits = 0u32;
        for _ in 0..n {
            let p = cs + (rand_vec(&mut r) * 2.0 - 1.0) * rs;
            if (p - cs).length_squared() < rs * rs && (p - cl).length_squared() < rl * rl {
                hits += 1;
            }
        }
        let box_v = (2.0 * rs).powi(3);
        let frac = hits as f64 / n as f64;
        let mc = box_v * frac;
        let sd = box_v * (frac * (1.0 - frac) / n as f64).sqrt();
        let v = sphere_intersection_volume(r1, r2, d);
        assert!(
            (v - mc).abs() <= 5.0 * sd + 1e-12,
            "(R1,R2,d)=({r1},{r2},{d}): formula {v}, MC {mc} ± {sd}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Porosity against an independent fine voxel count
// ---------------------------------------------------------------------------------------------

/// Volume of (∪ balls) ∩ sphere by a fine column count: an n × n grid of vertical columns
/// over the sphere's disk, each column's covered length computed exactly as the union of
/// z-intervals (a voxel count with infinite z resolution). Independent of the library.
fn column_union_volume(balls: &[(DVec3, f64)], c: DVec3, rm: f64, n: usize) -> f64 {
    let r_max = balls.iter().map(|b| b.1).fold(0.0, f64::max);
    let cs = 2.0 * r_max;
    let lo = DVec2::new(c.x - rm - cs, c.y - rm - cs);
    let nb = ((2.0 * (rm + cs)) / cs).ceil() as usize + 1;
    let mut bins: Vec<Vec<usize>> = vec![Vec::new(); nb * nb];
    for (k, (p, _)) in balls.iter().enumerate() {
        let i = ((p.x - lo.x) / cs).floor();
        let j = ((p.y - lo.y) / cs).floor();
        if i >= 0.0 && j >= 0.0 && (i as usize) < nb && (j as usize) < nb {
            bins[j as usize * nb + i as usize].push(k);
        }
    }
    let h = 2.0 * rm / n as f64;
    let mut total = 0.0;
    let mut iv: Vec<(f64, f64)> = Vec::new();
    for jy in 0..n {
        let y = c.y - rm + (jy as f64 + 0.5) * h;
        for ix in 0..n {
            let x = c.x - rm + (ix as f64 + 0.5) * h;
            let rho2 = (x - c.x).powi(2) + (y - c.y).powi(2);
            if rho2 >= rm * rm {
                continue;
            }
            let hs = (rm * rm - rho2).sqrt();
            let (z0, z1) = (c.z - hs, c.z + hs);
            iv.clear();
            let bi = ((x - lo.x) / cs).floor() as usize;
            let bj = ((y - lo.y) / cs).floor() as usize;
            for j in bj.saturating_sub(1)..=(bj + 1).min(nb - 1) {
                for i in bi.saturating_sub(1)..=(bi + 1).min(nb - 1) {
                    for &k in &bins[j * nb + i] {
                        let (p, r) = balls[k];
                        let q2 = (x - p.x).powi(2) + (y - p.y).powi(2);
                        if q2 < r * r {
                            let hb = (r * r - q2).sqrt();
                            let (a, b) = ((p.z - hb).max(z0), (p.z + hb).min(z1));
                            if b > a {
                                iv.push((a, b));
                            }
                        }
                    }
                }
            }
            iv.sort_by(|a, b| a.0.total_cmp(&b.0));
            let (mut len, mut cur) = (0.0, f64::NEG_INFINITY);
            for &(a, b) in &iv {
                let a = a.max(cur);
                if b > a {
                    len += b - a;
                    cur = b;
                }
            }
            total += len;
        }
    }
    total * h * h
}

struct Packing {
    pos: Vec<DVec3>,
    rad: Vec<f64>,
    contacts: Vec<ContactSample>,
}

/// Random non-overlapping balls around a unit sphere at `c`, plus overlapping pairs whose lens
/// lies wholly inside or wholly outside the sphere. The lens correction is exact only then
/// (a lens the sphere boundary cuts would be subtracted entirely or not at all), so the
/// geometry is built that way: with it the library's porosity is exact and the comparison
/// measures only the voxel error.
fn porosity_packing(c: DVec3, rm: f64, seed: u64) -> Packing {
    let mut r = rng(seed);
    let mut pos: Vec<DVec3> = Vec::new();
    let mut rad: Vec<f64> = Vec::new();
    let mut contacts = Vec::new();
    let free = |pos: &[DVec3], rad: &[f64], p: DVec3, rp: f64| {
        pos.iter()
            .zip(rad)
            .all(|(q, rq)| (*q - p).length() > rq + rp + 1e-9)
    };
    // Overlapping pairs first, so they get room: a radial pair with its lens (contained in
    // the ball of radius a_lens about the lens centre) at least 0.02 away from the boundary.
    let mut pairs = 0;
    let mut lens_inside = 0;
    while pairs < 40 {
        let ra = r.gen_range(0.08..0.15);
        let rb = r.gen_range(0.08..0.15);
        let d = r.gen_range(0.6..0.95) * (ra + rb);
        let u = (rand_vec(&mut r) * 2.0 - 1.0).normalize();
        let rho = r.gen_range(0.2..1.25) * rm;
        let pa = c + u * rho;
        let pb = pa + (rand_vec(&mut r) * 2.0 - 1.0).normalize() * d;
        // Lens plane centre and circle radius.
        let xa = (d * d + ra * ra - rb * rb) / (2.0 * d);
        let base = pa + (pb - pa) * (xa / d);
        let a_lens = (ra * ra - xa * xa).sqrt();
        let dist = (base - c).length();
        let inside = dist + a_lens < rm - 0.02;
        let outside = dist - a_lens > rm + 0.02;
        if !(inside || outside) || !free(&pos, &rad, pa, ra) || !free(&pos, &rad, pb, rb) {
            continue;
        }
        let ia = pos.len() as u32;
        pos.extend([pa, pb]);
        rad.extend([ra, rb]);
        contacts.push(ContactSample {
            a: ia,
            b: ia + 1,
            point: base,
            force_on_b: DVec3::ZERO,
        });
        pairs += 1;
        lens_inside += inside as usize;
    }
    assert!(lens_inside > 5 && lens_inside < 35, "{lens_inside}");
    // Singles, non-overlapping, by rejection in the box c ± 1.3 rm.
    for _ in 0..20_000 {
        let rp = r.gen_range(0.06..0.15);
        let p = c + (rand_vec(&mut r) * 2.0 - 1.0) * 1.3 * rm;
        if free(&pos, &rad, p, rp) {
            pos.push(p);
            rad.push(rp);
        }
    }
    Packing { pos, rad, contacts }
}

#[test]
fn porosity_matches_fine_voxel_count() {
    for seed in [3, 4] {
        let c = DVec3::new(0.1, -0.05, 0.02);
        let rm = 1.0;
        let pk = porosity_packing(c, rm, seed);
        let vel = vec![DVec3::ZERO; pk.pos.len()];
        let view = ParticleView {
            pos: &pk.pos,
            vel: &vel,
            radius: &pk.rad,
            id: &ids(pk.pos.len()),
        };
        let sphere = MeasureSphere {
            centre: c,
            radius: rm,
        };
        let pfc5 = MeasureSet::new(vec![sphere], MeasureOptions::default());
        let m5 = pfc5.evaluate(&view, &pk.contacts, &[])[0];
        let pfc4 = MeasureSet::new(
            vec![sphere],
            MeasureOptions {
                overlap_correction: false,
                ..Default::default()
            },
        );
        let m4 = pfc4.evaluate(&view, &pk.contacts, &[])[0];

        let balls: Vec<(DVec3, f64)> = pk.pos.iter().copied().zip(pk.rad.iter().copied()).collect();
        let v_union = column_union_volume(&balls, c, rm, 1500);
        let n_voxel = 1.0 - v_union / ball_volume(rm);
        let err = (m5.porosity - n_voxel).abs();
        println!(
            "seed {seed}: {} balls, porosity {:.6}, voxel {:.6}, |err| {err:.2e}, PFC4 {:.6}",
            pk.pos.len(),
            m5.porosity,
            n_voxel,
            m4.porosity
        );
        assert!(err < 1e-3, "porosity error {err}");
        // A real test of the correction: the PFC 4 form must be off by the inside lenses.
        assert!(m5.lens_volume > 0.0);
        assert!((m5.porosity - m4.porosity - m5.lens_volume / ball_volume(rm)).abs() < 1e-14);
        assert!((m4.porosity - n_voxel).abs() > 2.0 * err);
    }
}

#[test]
fn fcc_packing_returns_its_solid_fraction() {
    // Touching equal balls on an FCC lattice, cube edge a = 2√2 r; solid fraction π/(3√2).
    let r = 1.0;
    let a = 2.0 * 2f64.sqrt() * r;
    let basis = [
        DVec3::ZERO,
        DVec3::new(0.5, 0.5, 0.0),
        DVec3::new(0.5, 0.0, 0.5),
        DVec3::new(0.0, 0.5, 0.5),
    ];
    let mut pos = Vec::new();
    let m = 7;
    for k in -m..m {
        for j in -m..m {
            for i in -m..m {
                for b in basis {
                    pos.push((DVec3::new(i as f64, j as f64, k as f64) + b) * a);
                }
            }
        }
    }
    let rad = vec![r; pos.len()];
    let vel = vec![DVec3::ZERO; pos.len()];
    // Touching contacts (d = 2r) between nearest neighbours, for the coordination number.
    let index = BallIndex::build(&pos, &rad, 2.5 * r);
    let mut contacts = Vec::new();
    let mut cand = Vec::new();
    for (i, p) in pos.iter().enumerate() {
        cand.clear();
        index.candidates(*p, 2.0 * r + 1e-6, &mut cand);
        cand.sort_unstable();
        for &j in &cand {
            if (j as usize) > i && (pos[j as usize] - *p).length() < 2.0 * r + 1e-9 {
                contacts.push(ContactSample {
                    a: i as u32,
                    b: j,
                    point: (*p + pos[j as usize]) * 0.5,
                    force_on_b: DVec3::ZERO,
                });
            }
        }
    }
    let view = ParticleView {
        pos: &pos,
        vel: &vel,
        radius: &rad,
        id: &ids(pos.len()),
    };
    let exact = PI / (3.0 * 2f64.sqrt());
    // Spheres well inside the packing (the lattice spans ±19.8 r), at arbitrary centres.
    let spheres: Vec<MeasureSphere> = [
        DVec3::new(0.13, 0.41, -0.27),
        DVec3::new(-1.7, 2.2, 0.9),
        DVec3::new(0.0, 0.0, 0.0),
    ]
    .iter()
    .map(|&c| MeasureSphere {
        centre: c,
        radius: 8.0 * r,
    })
    .collect();
    let res = MeasureSet::new(spheres, MeasureOptions::default()).evaluate(&view, &contacts, &[]);
    for m in &res {
        let solid = 1.0 - m.porosity;
        println!("FCC solid fraction {solid:.5} (exact {exact:.5})");
        assert!((solid - exact).abs() < 3e-3, "{solid} vs {exact}");
        assert_eq!(m.coordination, Some(12.0));
        assert!(m.lens_volume.abs() < 1e-12);
    }
}

// ---------------------------------------------------------------------------------------------
// Strain rate
// ---------------------------------------------------------------------------------------------

#[test]
fn affine_velocity_field_returns_l() {
    let mut r = rng(5);
    // mm-scale specimen in metres, as the engine will feed it.
    let n = 20_000;
    let pos: Vec<DVec3> = (0..n)
        .map(|_| DVec3::new(0.12, 0.12, 0.015) * rand_vec(&mut r))
        .collect();
    let rad = vec![0.8e-3; n];
    let l = DMat3::from_cols_array(&[0.3, -1.2, 0.5, 2.0, 0.1, -0.7, -0.4, 0.9, -0.6]) * 1e-2;
    let v0 = DVec3::new(1e-3, -2e-3, 5e-4);
    let vel: Vec<DVec3> = pos.iter().map(|x| v0 + l * *x).collect();
    let view = ParticleView {
        pos: &pos,
        vel: &vel,
        radius: &rad,
        id: &ids(pos.len()),
    };
    let spheres: Vec<MeasureSphere> = (0..20)
        .map(|_| MeasureSphere {
            centre: DVec3::new(0.12, 0.12, 0.015) * rand_vec(&mut r),
            radius: 6e-3,
        })
        .collect();
    let set = MeasureSet::new(spheres, MeasureOptions::default());
    let cheap = set.count_and_strain_rate(&view);
    let full = set.evaluate(&view, &[], &[]);
    let mut worst: f64 = 0.0;
    for (c, f) in cheap.iter().zip(&full) {
        assert_eq!(c.count, f.count);
        assert!(c.count >= 5, "test geometry too sparse");
        let lc = c.velocity_gradient.expect("valid");
        assert_eq!(Some(lc), f.velocity_gradient);
        let rel = max_abs(lc - l) / max_abs(l);
        worst = worst.max(rel);
        let trace = l.x_axis.x + l.y_axis.y + l.z_axis.z;
        assert!((c.volumetric_strain_rate().unwrap() - trace).abs() < 1e-10 * max_abs(l));
    }
    println!("affine field: worst relative error of L {worst:.2e}");
    assert!(worst < 1e-10);
}

#[test]
fn strain_rate_invalid_with_fewer_than_five_balls() {
    let pos = [
        DVec3::new(0.1, 0.0, 0.0),
        DVec3::new(0.0, 0.1, 0.0),
        DVec3::new(0.0, 0.0, 0.1),
        DVec3::new(-0.1, -0.1, 0.05),
        DVec3::new(0.05, -0.1, -0.1),
    ];
    let vel: Vec<DVec3> = pos.iter().map(|x| *x * 2.0).collect();
    let rad = [0.01; 5];
    let s = |radius| MeasureSphere {
        centre: DVec3::ZERO,
        radius,
    };
    let set = MeasureSet::new(vec![s(0.5)], MeasureOptions::default());
    for k in 0..=5 {
        let view = ParticleView {
            pos: &pos[..k],
            vel: &vel[..k],
            radius: &rad[..k],
            id: &ids(pos[..k].len()),
        };
        let res = set.count_and_strain_rate(&view)[0];
        assert_eq!(res.count as usize, k);
        if k < 5 {
            assert!(res.velocity_gradient.is_none());
        } else {
            let l = res.velocity_gradient.unwrap();
            assert!(max_abs(l - DMat3::IDENTITY * 2.0) < 1e-12);
        }
    }
    // Five coplanar balls: condition number infinite → invalid.
    let flat: Vec<DVec3> = pos.iter().map(|p| DVec3::new(p.x, p.y, 0.0)).collect();
    let view = ParticleView {
        pos: &flat,
        vel: &vel,
        radius: &rad,
        id: &ids(flat.len()),
    };
    assert!(set.count_and_strain_rate(&view)[0]
        .velocity_gradient
        .is_none());
}

// ---------------------------------------------------------------------------------------------
// Stress on a synthetic equilibrium lattice
// ---------------------------------------------------------------------------------------------

struct Lattice {
    pos: Vec<DVec3>,
    rad: Vec<f64>,
    contacts: Vec<ContactSample>,
    walls: Vec<WallContactSample>,
}

/// Simple cubic lattice of touching balls (spacing 2r) in a box of six walls. Every contact
/// along axis k carries a compressive normal force F_k, those along x and y also a shear: on
/// ball p the contact on its +x side acts with (−Fx, τ_x, 0), on its +y side with
/// (τ_y, −Fy, 0), on its +z side with (0, 0, −Fz), and each −side contact with the opposite.
/// Boundary balls get the same loads from the walls, so every ball is in force equilibrium,
/// and in moment equilibrium when τ_x = τ_y.
fn lattice(n: usize, r: f64, f: DVec3, tau_x: f64, tau_y: f64) -> Lattice {
    let id = |i: usize, j: usize, k: usize| ((k * n + j) * n + i) as u32;
    let mut pos = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                pos.push(DVec3::new(i as f64, j as f64, k as f64) * 2.0 * r);
            }
        }
    }
    // Force on the ball at its +axis side (the −axis side gets the opposite).
    let plus = [
        DVec3::new(-f.x, tau_x, 0.0),
        DVec3::new(tau_y, -f.y, 0.0),
        DVec3::new(0.0, 0.0, -f.z),
    ];
    let axes = [DVec3::X, DVec3::Y, DVec3::Z];
    let mut contacts = Vec::new();
    let mut walls = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let ijk = [i, j, k];
                let p = id(i, j, k);
                let xp = pos[p as usize];
                for ax in 0..3 {
                    if ijk[ax] + 1 < n {
                        let mut q = ijk;
                        q[ax] += 1;
                        // Ball b (at +axis of a) feels the "−side" load, −plus.
                        contacts.push(ContactSample {
                            a: p,
                            b: id(q[0], q[1], q[2]),
                            point: xp + axes[ax] * r,
                            force_on_b: -plus[ax],
                        });
                    } else {
                        walls.push(WallContactSample {
                            ball: p,
                            point: xp + axes[ax] * r,
                            force_on_ball: plus[ax],
                        });
                    }
                    if ijk[ax] == 0 {
                        walls.push(WallContactSample {
                            ball: p,
                            point: xp - axes[ax] * r,
                            force_on_ball: -plus[ax],
                        });
                    }
                }
            }
        }
    }
    Lattice {
        rad: vec![r; pos.len()],
        pos,
        contacts,
        walls,
    }
}

fn lattice_eval(lat: &Lattice, spheres: Vec<MeasureSphere>) -> Vec<SphereMeasurement> {
    let vel = vec![DVec3::ZERO; lat.pos.len()];
    let view = ParticleView {
        pos: &lat.pos,
        vel: &vel,
        radius: &lat.rad,
        id: &ids(lat.pos.len()),
    };
    MeasureSet::new(spheres, MeasureOptions::default()).evaluate(&view, &lat.contacts, &lat.walls)
}

#[test]
fn lattice_stress_matches_closed_form_and_wall_stress() {
    let (n, r) = (24, 1e-3);
    let f = DVec3::new(3.0, 2.0, 5.0);
    let tau = 0.7;
    let lat = lattice(n, r, f, tau, tau);
    let mid = DVec3::splat((n - 1) as f64 * r);
    let spheres = vec![
        MeasureSphere {
            centre: mid + DVec3::new(0.3, -0.2, 0.1) * r,
            radius: 9.0 * r,
        },
        MeasureSphere {
            centre: mid + DVec3::new(-2.1, 1.4, 0.7) * r,
            radius: 7.5 * r,
        },
    ];
    let res = lattice_eval(&lat, spheres);
    // Per ball, Σ_c (x_c − x_p) ⊗ F = 2r T with T = [[−Fx, τ, 0], [τ, −Fy, 0], [0, 0, −Fz]],
    // so by the definition σ = (1 − n) · 2r T / V_p. With the lattice solid fraction π/6 this
    // is T / (2r)², the wall traction.
    let t = DMat3::from_cols(
        DVec3::new(-f.x, tau, 0.0),
        DVec3::new(tau, -f.y, 0.0),
        DVec3::new(0.0, 0.0, -f.z),
    );
    // Wall stress from the wall contacts: total normal force on the +x wall over its area.
    let side = n as f64 * 2.0 * r;
    let fx_wall: f64 = lat
        .walls
        .iter()
        .filter(|w| w.point.x > side - 2.0 * r)
        .map(|w| -w.force_on_ball.x)
        .sum();
    let wall_sxx = fx_wall / (side * side);
    assert!((wall_sxx - f.x / (4.0 * r * r)).abs() < 1e-9 * wall_sxx);
    for m in &res {
        let s = m.stress.unwrap();
        let by_definition = t * ((1.0 - m.porosity) * 2.0 * r / ball_volume(r));
        assert!(max_abs(s - by_definition) < 1e-12 * max_abs(by_definition));
        assert_eq!(s, s.transpose());
        let lattice_form = t * (1.0 / (4.0 * r * r));
        let rel = max_abs(s - lattice_form) / max_abs(lattice_form);
        let sxx_comp = compression_positive(s).x_axis.x;
        let wall_err = (sxx_comp - wall_sxx).abs() / wall_sxx;
        println!(
            "lattice: 1-n = {:.4} (π/6 = {:.4}), σ vs T/(2r)² rel {rel:.2e}, σxx vs wall {wall_err:.2e}",
            1.0 - m.porosity,
            PI / 6.0
        );
        assert!(wall_err < 0.03);
        assert!(rel < 0.03);
        // All balls of P are interior: six ball–ball contacts each.
        assert_eq!(m.coordination, Some(6.0));
        assert_eq!(m.coordination_ball_ball, Some(6.0));
        // Cylindrical components about an axis off to the side agree with direct projection.
        let axis = DVec2::new(mid.x - 20.0 * r, mid.y - 5.0 * r);
        let cs = cylindrical_components(s, mid, axis).unwrap();
        let er = DVec3::new(mid.x - axis.x, mid.y - axis.y, 0.0).normalize();
        assert!((cs.rr - er.dot(s * er)).abs() < 1e-12 * max_abs(s));
    }
}

#[test]
fn reported_stress_is_symmetric_part_and_walls_count_in_coordination() {
    // Shear only on the x contacts: the per-ball moment is not balanced and the raw sum is
    // asymmetric (xy = 2rτ, yx = 0); the reported tensor is its symmetric part (rτ each).
    let (n, r) = (10, 1.0);
    let f = DVec3::splat(1.0);
    let tau = 0.5;
    let lat = lattice(n, r, f, tau, 0.0);
    let corner = MeasureSphere {
        centre: DVec3::splat(0.5 * r),
        radius: 3.1 * r,
    };
    let mid = MeasureSphere {
        centre: DVec3::splat((n - 1) as f64 * r),
        radius: 3.1 * r,
    };
    let res = lattice_eval(&lat, vec![mid, corner]);
    let m = res[0];
    let s = m.stress.unwrap();
    let k = (1.0 - m.porosity) * 2.0 * r / ball_volume(r);
    assert!((s.y_axis.x - 0.5 * k * tau).abs() < 1e-12);
    assert!((s.x_axis.y - 0.5 * k * tau).abs() < 1e-12);
    assert!((s.x_axis.x + k * f.x).abs() < 1e-12);
    // Near the corner, boundary balls have wall contacts: the total stays 6 per ball, the
    // ball–ball part drops below it.
    let c = res[1];
    assert_eq!(c.coordination, Some(6.0));
    assert!(c.coordination_ball_ball.unwrap() < 6.0);
    // Count the corner sphere's ball–ball contacts independently, by brute force.
    let inside: Vec<usize> = (0..lat.pos.len())
        .filter(|&i| (lat.pos[i] - corner.centre).length() < corner.radius)
        .collect();
    let n_bb: usize = lat
        .contacts
        .iter()
        .map(|k| {
            inside.contains(&(k.a as usize)) as usize + inside.contains(&(k.b as usize)) as usize
        })
        .sum();
    assert_eq!(c.count as usize, inside.len());
    assert_eq!(
        c.coordination_ball_ball,
        Some(n_bb as f64 / inside.len() as f64)
    );
}

// ---------------------------------------------------------------------------------------------
// Determinism across thread counts
// ---------------------------------------------------------------------------------------------

fn bits_full(m: &SphereMeasurement) -> Vec<u64> {
    let mut v = vec![
        m.count as u64,
        m.coordination.unwrap_or(-1.0).to_bits(),
        m.coordination_ball_ball.unwrap_or(-1.0).to_bits(),
        m.porosity.to_bits(),
        m.cut_volume.to_bits(),
        m.lens_volume.to_bits(),
    ];
    for t in [m.stress, m.velocity_gradient] {
        v.extend(
            t.unwrap_or(DMat3::NAN)
                .to_cols_array()
                .iter()
                .map(|x| x.to_bits()),
        );
    }
    v
}

#[test]
fn results_are_bit_identical_for_one_and_two_threads() {
    let size = DVec3::new(0.04, 0.04, 0.015);
    let sp = random_specimen(6000, size, 9);
    let view = ParticleView {
        pos: &sp.pos,
        vel: &sp.vel,
        radius: &sp.rad,
        id: &ids(sp.pos.len()),
    };
    let set = MeasureSet::new(grid_spheres(size, 8, 8, 3e-3), MeasureOptions::default());
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let full: Vec<Vec<u64>> = set
                .evaluate(&view, &sp.contacts, &sp.walls)
                .iter()
                .map(bits_full)
                .collect();
            let cheap: Vec<Vec<u64>> = set
                .count_and_strain_rate(&view)
                .iter()
                .map(|c| {
                    let mut v = vec![c.count as u64];
                    v.extend(
                        c.velocity_gradient
                            .unwrap_or(DMat3::NAN)
                            .to_cols_array()
                            .iter()
                            .map(|x| x.to_bits()),
                    );
                    v
                })
                .collect();
            (full, cheap)
        })
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one, two);
    assert!(one.0.iter().any(|b| b[5] != 0), "some lens volume expected");
}

#[test]
fn results_do_not_depend_on_the_order_of_balls_or_contacts() {
    // The same balls under a random memory order (ids travel with them) and with the
    // contact and wall samples shuffled: every figure of every sphere keeps its bits.
    use rand::seq::SliceRandom;
    let size = DVec3::new(0.04, 0.04, 0.015);
    let sp = random_specimen(6000, size, 9);
    let n = sp.pos.len();
    let set = MeasureSet::new(grid_spheres(size, 8, 8, 3e-3), MeasureOptions::default());
    let id = ids(n);
    let view = ParticleView {
        pos: &sp.pos,
        vel: &sp.vel,
        radius: &sp.rad,
        id: &id,
    };
    let before: Vec<Vec<u64>> = set
        .evaluate(&view, &sp.contacts, &sp.walls)
        .iter()
        .map(bits_full)
        .collect();

    let mut r = rng(4);
    let mut order: Vec<usize> = (0..n).collect(); // new index k holds old ball order[k]
    order.shuffle(&mut r);
    let mut new_of = vec![0u32; n];
    for (k, &o) in order.iter().enumerate() {
        new_of[o] = k as u32;
    }
    let pick = |v: &[DVec3]| order.iter().map(|&o| v[o]).collect::<Vec<_>>();
    let (pos, vel) = (pick(&sp.pos), pick(&sp.vel));
    let rad: Vec<f64> = order.iter().map(|&o| sp.rad[o]).collect();
    let id2: Vec<u64> = order.iter().map(|&o| id[o]).collect();
    let mut contacts: Vec<ContactSample> = sp
        .contacts
        .iter()
        .map(|c| ContactSample {
            a: new_of[c.a as usize],
            b: new_of[c.b as usize],
            ..*c
        })
        .collect();
    contacts.shuffle(&mut r);
    let walls: Vec<WallContactSample> = sp
        .walls
        .iter()
        .map(|w| WallContactSample {
            ball: new_of[w.ball as usize],
            ..*w
        })
        .collect();
    let view2 = ParticleView {
        pos: &pos,
        vel: &vel,
        radius: &rad,
        id: &id2,
    };
    let after: Vec<Vec<u64>> = set
        .evaluate(&view2, &contacts, &walls)
        .iter()
        .map(bits_full)
        .collect();
    assert_eq!(before, after);
    assert!(
        before.iter().any(|b| b[5] != 0),
        "some lens volume expected"
    );
}

// ---------------------------------------------------------------------------------------------
// Clipping to the flow domain
// ---------------------------------------------------------------------------------------------

#[test]
fn clipped_porosity_of_sphere_straddling_the_hole() {
    // Random (overlapping) balls only outside the hole r < Ri. A sphere centred on the hole
    // wall sees the empty hole as pore space unless clipped; clipped, it must give the
    // porosity of sphere ∩ domain, computed independently as 1 − V_union / V_dom with
    // V_union by column counting (all balls lie in the domain) and V_dom by Monte Carlo.
    let size = DVec3::new(0.04, 0.04, 0.015);
    let sp = random_specimen(6000, size, 21);
    let axis = DVec2::new(0.02, 0.02);
    let ri = 0.008;
    let keep: Vec<usize> = (0..sp.pos.len())
        .filter(|&i| (DVec2::new(sp.pos[i].x, sp.pos[i].y) - axis).length() >= ri + sp.rad[i])
        .collect();
    let pos: Vec<DVec3> = keep.iter().map(|&i| sp.pos[i]).collect();
    let rad: Vec<f64> = keep.iter().map(|&i| sp.rad[i]).collect();
    let vel = vec![DVec3::ZERO; pos.len()];
    let view = ParticleView {
        pos: &pos,
        vel: &vel,
        radius: &rad,
        id: &ids(pos.len()),
    };
    let dom = FlowDomain {
        axis,
        r_inner: ri,
        r_outer: 1.0,
        z_min: -1.0,
        z_max: 1.0,
    };
    let wall = MeasureSphere {
        centre: DVec3::new(axis.x + ri, axis.y, 0.0075),
        radius: 3e-3,
    };
    let bulk = MeasureSphere {
        centre: DVec3::new(axis.x - 0.014, axis.y, 0.0075),
        radius: 3e-3,
    };
    let set = |clip| {
        MeasureSet::new(
            vec![wall, bulk],
            MeasureOptions {
                overlap_correction: false,
                clip_to_flow_domain: clip,
                cell_size: None,
            },
        )
    };
    let plain = set(None).evaluate(&view, &[], &[]);
    let clipped = set(Some(dom)).evaluate(&view, &[], &[]);
    // A sphere wholly inside the domain keeps the exact formula.
    assert_eq!(plain[1].porosity, clipped[1].porosity);

    let balls: Vec<(DVec3, f64)> = pos.iter().copied().zip(rad.iter().copied()).collect();
    let v_union = column_union_volume(&balls, wall.centre, wall.radius, 600);
    let mut rg = rng(2);
    let (mut in_dom, mut tot) = (0u64, 0u64);
    while tot < 2_000_000 {
        let p = wall.centre + (rand_vec(&mut rg) * 2.0 - 1.0) * wall.radius;
        if (p - wall.centre).length() < wall.radius {
            tot += 1;
            in_dom += ((DVec2::new(p.x, p.y) - axis).length() >= ri) as u64;
        }
    }
    let v_dom = ball_volume(wall.radius) * in_dom as f64 / tot as f64;
    let expect = 1.0 - v_union / v_dom;
    let (np, nc) = (plain[0].porosity, clipped[0].porosity);
    println!("near-wall sphere: plain n = {np:.4}, clipped n = {nc:.4}, independent {expect:.4}");
    assert!(np > nc + 0.05);
    assert!((nc - expect).abs() < 0.01);
}
