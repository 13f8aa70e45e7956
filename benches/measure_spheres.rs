//! Timing of the measurement spheres (docs/physics.md §5): 324 spheres of radius 3 mm over
//! 40,000 random balls, on one and two threads. Prints the mean time of a cheap evaluation
//! (counts and strain rates), of building the sphere index, of the cheap evaluation with a
//! prebuilt index, and of the full evaluation (porosity, coordination, stress).
//!
//! Run with `cargo bench --bench measure_spheres`.

use std::time::Instant;

use glam::DVec3;
use sanding::measure::*;

#[path = "../tests/common/specimens.rs"]
mod specimens;
use specimens::{grid_spheres, random_specimen};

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
        id: &(0..sp.pos.len() as u64).collect::<Vec<u64>>(),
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
