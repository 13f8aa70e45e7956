//! Timing of the measurement spheres (docs/physics.md §5): 324 spheres of radius 3 mm over
//! 40,000 random balls, on one and two threads. Prints the mean time of a cheap evaluation
//! (counts and strain rates), of building the sphere index, of the cheap evaluation with a
//! prebuilt index, and of the full evaluation (porosity, coordination, stress).
//!
//! Run with `cargo bench --bench measure_spheres`.

use std::time::Instant;

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use sanding::measure::*;

struct Random {
    pos: Vec<DVec3>,
    vel: Vec<DVec3>,
    rad: Vec<f64>,
    contacts: Vec<ContactSample>,
    walls: Vec<WallContactSample>,
}

fn rand_vec(r: &mut Pcg64) -> DVec3 {
    DVec3::new(r.gen(), r.gen(), r.gen())
}

/// Random balls (radius U(0.4, 1.3) mm, overlaps allowed) in a box of `size` metres, with a
/// contact for every overlapping pair and random forces; balls near z = 0 touch a wall.
fn random_specimen(n: usize, size: DVec3, seed: u64) -> Random {
    let mut r = Pcg64::seed_from_u64(seed);
    let pos: Vec<DVec3> = (0..n).map(|_| size * rand_vec(&mut r)).collect();
    let rad: Vec<f64> = (0..n).map(|_| r.gen_range(0.4e-3..1.3e-3)).collect();
    let vel: Vec<DVec3> = (0..n).map(|_| rand_vec(&mut r) - 0.5).collect();
    let index = BallIndex::build(&pos, &rad, 2.6e-3);
    let mut contacts = Vec::new();
    let mut cand = Vec::new();
    for i in 0..n {
        cand.clear();
        index.candidates(pos[i], rad[i] + 1.3e-3, &mut cand);
        cand.sort_unstable();
        for &j in &cand {
            let j = j as usize;
            if j > i && (pos[j] - pos[i]).length() < rad[i] + rad[j] {
                let u = (pos[j] - pos[i]).normalize();
                contacts.push(ContactSample {
                    a: i as u32,
                    b: j as u32,
                    point: pos[i] + u * rad[i].min((pos[j] - pos[i]).length()),
                    force_on_b: (rand_vec(&mut r) - 0.5) * 10.0,
                });
            }
        }
    }
    let walls = (0..n)
        .filter(|&i| pos[i].z < rad[i])
        .map(|i| WallContactSample {
            ball: i as u32,
            point: DVec3::new(pos[i].x, pos[i].y, 0.0),
            force_on_ball: DVec3::new(0.1, 0.0, 3.0),
        })
        .collect();
    Random {
        pos,
        vel,
        rad,
        contacts,
        walls,
    }
}

/// An `nx` × `ny` grid of spheres on the mid-plane of the box.
fn grid_spheres(size: DVec3, nx: usize, ny: usize, radius: f64) -> Vec<MeasureSphere> {
    let mut out = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            out.push(MeasureSphere {
                centre: DVec3::new(
                    (i as f64 + 0.5) / nx as f64 * size.x,
                    (j as f64 + 0.5) / ny as f64 * size.y,
                    0.5 * size.z,
                ),
                radius,
            });
        }
    }
    out
}

/// Mean seconds per call of `f` over `reps` calls; `f` returns a checksum so that the work
/// is not optimised away.
fn time(reps: u32, acc: &mut u64, mut f: impl FnMut() -> u64) -> f64 {
    let t = Instant::now();
    for _ in 0..reps {
        *acc = acc.wrapping_add(std::hint::black_box(f()));
    }
    t.elapsed().as_secs_f64() / reps as f64
}

fn main() {
    let size = DVec3::new(0.12, 0.12, 0.015);
    let sp = random_specimen(40_000, size, 1);
    let view = ParticleView {
        pos: &sp.pos,
        vel: &sp.vel,
        radius: &sp.rad,
    };
    let set = MeasureSet::new(grid_spheres(size, 18, 18, 3e-3), MeasureOptions::default());
    println!(
        "{} balls, {} contacts, {} wall contacts, {} spheres",
        sp.pos.len(),
        sp.contacts.len(),
        sp.walls.len(),
        set.spheres().len(),
    );
    let counts = |v: &[CountAndStrainRate]| v.iter().map(|c| c.count as u64).sum::<u64>();
    let full_counts = |v: &[SphereMeasurement]| v.iter().map(|c| c.count as u64).sum::<u64>();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let reps = 50;
            let mut acc = 0u64;
            let cheap = time(reps, &mut acc, || counts(&set.count_and_strain_rate(&view)));
            let build = time(reps, &mut acc, || set.build_index(&view).len() as u64);
            let index = set.build_index(&view);
            let cheap_idx = time(reps, &mut acc, || {
                counts(&set.count_and_strain_rate_with_index(&view, &index))
            });
            let full = time(reps, &mut acc, || {
                full_counts(&set.evaluate(&view, &sp.contacts, &sp.walls))
            });
            println!(
                "{threads} thread(s): cheap {:.3} ms, index build {:.3} ms, cheap with prebuilt \
                 index {:.3} ms, full {:.3} ms (checksum {acc})",
                cheap * 1e3,
                build * 1e3,
                cheap_idx * 1e3,
                full * 1e3
            );
        });
    }
}
