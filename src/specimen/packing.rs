//! Dense packings of balls with uniformly distributed radii.
//!
//! [`grow_in_box`] is radius growth from a jittered lattice, after P&C 2004's radius
//! expansion (docs/physics.md §4.1): balls start at a fraction of their final radii on lattice sites
//! (so none overlap), are grown in stages inside six fixed frictionless walls, and cycled
//! with local damping until they settle. The final radii follow the requested distribution.

use glam::DVec3;
use rand::{seq::SliceRandom, Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::dem::{box_walls, BallMaterial, DemError, DemParams, Simulation};

/// Inputs of [`grow_in_box`].
#[derive(Clone, Debug)]
pub struct GrowParams {
    /// Box lower and upper corners (m).
    pub lo: DVec3,
    pub hi: DVec3,
    /// Number of balls.
    pub count: usize,
    /// Radius range (m), uniform distribution of R.
    pub r_min: f64,
    pub r_max: f64,
    /// Seed of the positions and radii.
    pub seed: u64,
    /// Growth stages and steps per stage, then settling steps.
    pub stages: usize,
    pub steps_per_stage: u64,
    pub settle_steps: u64,
}

impl GrowParams {
    /// The benchmark's packing: `count` balls, radii U(0.4, 1.3) mm, in the benchmark box
    /// 120 × 120 × 18.5 mm scaled in plan so the porosity stays that of 50,000 balls.
    pub fn bench(count: usize, seed: u64) -> Self {
        let scale = (count as f64 / 50_000.0).sqrt();
        Self {
            lo: DVec3::ZERO,
            hi: DVec3::new(0.12 * scale, 0.12 * scale, 0.0185),
            count,
            r_min: 0.4e-3,
            r_max: 1.3e-3,
            seed,
            // 1,500 steps in all (it was 4,500), in small growth increments (2.5 %) so that
            // the new overlaps stay gentle: a dense, settled benchmark packing, three times
            // cheaper, so that a million balls take minutes.
            stages: 20,
            steps_per_stage: 45,
            settle_steps: 600,
        }
    }

    /// A cube holding `count` balls with radii U(0.4, 1.3) mm at porosity `porosity`
    /// (docs/physics.md §4.1 step 2 solved for the volume).
    pub fn cube(count: usize, porosity: f64, seed: u64) -> Self {
        let (a, b) = (0.4e-3f64, 1.3e-3f64);
        let mean_r3 = (b.powi(4) - a.powi(4)) / (4.0 * (b - a));
        let solid = count as f64 * 4.0 / 3.0 * std::f64::consts::PI * mean_r3;
        let edge = (solid / (1.0 - porosity)).cbrt();
        Self {
            lo: DVec3::ZERO,
            hi: DVec3::splat(edge),
            count,
            r_min: a,
            r_max: b,
            seed,
            stages: 10,
            steps_per_stage: 200,
            settle_steps: 1000,
        }
    }
}

/// Jittered lattice sites and radii, without overlaps, at `start_scale` of the final radii.
pub fn lattice_seed(p: &GrowParams, start_scale: f64) -> Result<Vec<(DVec3, f64)>, DemError> {
    if p.count == 0 {
        return Err(DemError::Invalid {
            field: "particles".into(),
            message: "must be at least 1".into(),
        });
    }
    if !(p.r_min > 0.0 && p.r_max >= p.r_min) {
        return Err(DemError::Invalid {
            field: "radius range".into(),
            message: format!("need 0 < r_min <= r_max, got [{}, {}]", p.r_min, p.r_max),
        });
    }
    let ext = p.hi - p.lo;
    let mut rng = Pcg64::seed_from_u64(p.seed);
    let a = (ext.x * ext.y * ext.z / p.count as f64).cbrt();
    let dims = [
        ((ext.x / a).floor() as usize).max(1),
        ((ext.y / a).floor() as usize).max(1),
        ((ext.z / a).floor() as usize).max(1),
    ];
    let mut dims = dims;
    while dims[0] * dims[1] * dims[2] < p.count {
        let k = (0..3)
            .max_by(|&i, &j| (ext[i] / dims[i] as f64).total_cmp(&(ext[j] / dims[j] as f64)))
            .unwrap();
        dims[k] += 1;
    }
    let cell = DVec3::new(
        ext.x / dims[0] as f64,
        ext.y / dims[1] as f64,
        ext.z / dims[2] as f64,
    );
    let half_min = 0.5 * cell.min_element();
    if start_scale * p.r_max >= half_min {
        return Err(DemError::Invalid {
            field: "particles".into(),
            message: format!(
                "{} balls of radius up to {} m do not fit the box at the start of growth",
                p.count, p.r_max
            ),
        });
    }
    let mut sites: Vec<[usize; 3]> = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                sites.push([i, j, k]);
            }
        }
    }
    sites.shuffle(&mut rng);
    sites.truncate(p.count);
    sites.sort_unstable_by_key(|s| (s[2], s[1], s[0]));
    let mut out = Vec::with_capacity(p.count);
    for s in sites {
        let r = rng.gen_range(p.r_min..=p.r_max);
        let free = half_min - start_scale * r;
        let jitter = DVec3::new(
            rng.gen_range(-free..free),
            rng.gen_range(-free..free),
            rng.gen_range(-free..free),
        );
        let c = p.lo + (DVec3::new(s[0] as f64, s[1] as f64, s[2] as f64) + 0.5) * cell + jitter;
        out.push((c, r));
    }
    Ok(out)
}

/// Builds a settled, dense packing in a box by staged radius growth. Friction is zero while
/// growing (dense, isotropic packing, docs/physics.md §4.1 step 4) and set to `mat.friction` at the end.
pub fn grow_in_box(
    p: &GrowParams,
    mat: &BallMaterial,
    params: DemParams,
) -> Result<Simulation, DemError> {
    let start = 0.5;
    let seeds = lattice_seed(p, start)?;
    let mut sim = Simulation::new(params, p.seed)?;
    let frictionless = BallMaterial {
        friction: 0.0,
        ..*mat
    };
    for &(c, r) in &seeds {
        sim.add_ball(c, start * r, &frictionless)?;
    }
    let (kn_wall, _) = mat.stiffness.ball(0.5 * (p.r_min + p.r_max));
    for w in box_walls(p.lo, p.hi, kn_wall)? {
        sim.add_wall(w);
    }
    sim.reorder_spatially();
    for stage in 1..=p.stages {
        let s = start + (1.0 - start) * stage as f64 / p.stages as f64;
        // Reordering permuted the balls; ids are the seed indices.
        let id_radius: Vec<f64> = sim
            .particles
            .id
            .iter()
            .map(|&id| seeds[id as usize].1 * s)
            .collect();
        sim.set_radii(&id_radius, &frictionless)?;
        sim.update_timestep();
        sim.run(p.steps_per_stage)?;
    }
    sim.update_timestep();
    sim.run(p.settle_steps)?;
    sim.particles.friction.fill(mat.friction);
    Ok(sim)
}
