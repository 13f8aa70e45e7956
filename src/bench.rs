//! The stepping benchmark behind `sanding bench` (issue 2 and 7): steady stepping of a
//! dense packing, without and with parallel bonds, timed per stage.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::time::Instant;

use glam::DVec3;
use serde::Serialize;

use crate::dem::{
    box_walls, BallMaterial, BondMaterial, DemError, DemParams, Simulation, Stiffness,
};
use crate::specimen::packing::{grow_in_box, GrowParams};

/// Contact model of the benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchModel {
    /// Table 2 micro-properties (PFC4 stiffness from E_c = 7 GPa, μ = 1.5), time step from
    /// the critical step.
    Table2,
    /// The shared LIGGGHTS input's model: kn = 1e6 N/m, kt = 0.5e6 N/m, μ = 0.5, walls
    /// kn = 1e6 N/m, Δt = 1e-7 s. Use it on the shared packing, whose overlaps are large.
    Liggghts,
}

impl BenchModel {
    pub fn material(&self) -> BallMaterial {
        match self {
            BenchModel::Table2 => BallMaterial::default(),
            BenchModel::Liggghts => BallMaterial {
                density: 2650.0,
                stiffness: Stiffness::Direct { kn: 1e6, ks: 0.5e6 },
                friction: 0.5,
            },
        }
    }
}

/// One benchmark case's figures (the keys of `sanding bench --json`).
#[derive(Clone, Debug, Serialize)]
pub struct BenchResult {
    pub case: String,
    pub threads: usize,
    pub particles: usize,
    pub contacts_start: usize,
    pub contacts: usize,
    pub bonds_start: usize,
    pub bonds: usize,
    pub steps: u64,
    pub dt: f64,
    pub seconds_per_step: f64,
    pub particle_steps_per_s: f64,
    pub stage_seconds: std::collections::BTreeMap<String, f64>,
    pub rebuilds: u64,
    pub state_hash: String,
}

/// Reads whitespace-separated `x y z radius` lines in metres (`#` starts a comment);
/// a `.gz` file is decompressed.
pub fn read_packing(path: &Path) -> Result<Vec<(DVec3, f64)>, DemError> {
    let file = std::fs::File::open(path)
        .map_err(|e| DemError::Format(format!("cannot open packing {}: {e}", path.display())))?;
    let reader: Box<dyn Read> = if path.extension().is_some_and(|e| e == "gz") {
        Box::new(flate2::read::GzDecoder::new(file))
    } else {
        Box::new(file)
    };
    let mut out = Vec::new();
    for (k, line) in BufReader::new(reader).lines().enumerate() {
        let line = line.map_err(|e| DemError::Format(format!("{}: {e}", path.display())))?;
        let body = line.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let v: Vec<f64> = body
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| {
                DemError::Format(format!("{} line {}: {e}: {line:?}", path.display(), k + 1))
            })?;
        if v.len() != 4 {
            return Err(DemError::Format(format!(
                "{} line {}: expected 4 numbers `x y z radius`, got {}",
                path.display(),
                k + 1,
                v.len()
            )));
        }
        out.push((DVec3::new(v[0], v[1], v[2]), v[3]));
    }
    Ok(out)
}

/// Builds the benchmark specimen: the given packing (with walls at `bounds`, or at its
/// bounding box), or a generated one of `particles` balls.
pub fn prepare(
    packing: Option<&[(DVec3, f64)]>,
    bounds: Option<(DVec3, DVec3)>,
    particles: usize,
    model: BenchModel,
    seed: u64,
) -> Result<Simulation, DemError> {
    let mat = model.material();
    let params = DemParams::default();
    let mut sim = match packing {
        Some(balls) => {
            let mut sim = Simulation::new(params, seed)?;
            for &(x, r) in balls {
                sim.add_ball(x, r, &mat)?;
            }
            let (lo, hi) = bounds.unwrap_or_else(|| {
                let mut lo = DVec3::splat(f64::INFINITY);
                let mut hi = DVec3::splat(f64::NEG_INFINITY);
                for &(x, r) in balls {
                    lo = lo.min(x - r);
                    hi = hi.max(x + r);
                }
                (lo, hi)
            });
            let kw = match model {
                BenchModel::Liggghts => 1e6,
                BenchModel::Table2 => mat.stiffness.ball(0.85e-3).0,
            };
            for w in box_walls(lo, hi, kw)? {
                sim.add_wall(w);
            }
            sim.reorder_spatially();
            sim
        }
        None => grow_in_box(&GrowParams::bench(particles, seed), &mat, params)?,
    };
    match model {
        BenchModel::Liggghts => sim.set_timestep(1e-7)?,
        BenchModel::Table2 => {
            sim.update_timestep();
        }
    }
    Ok(sim)
}

/// Runs one case on a copy of `base`: `warmup` untimed steps, then `steps` timed ones.
pub fn run_case(
    base: &Simulation,
    bonded: bool,
    warmup: u64,
    steps: u64,
) -> Result<BenchResult, DemError> {
    let mut sim = base.clone();
    if bonded {
        sim.bond_random_contacts(0.3, (1e-3, 1.0), 1e-9, &BondMaterial::default())?;
        let crit = sim.critical_timestep() * sim.params.timestep_safety;
        if crit < sim.dt {
            sim.dt = crit;
        }
    }
    sim.run(warmup)?;
    let contacts_start = sim.contact_count();
    let bonds_start = sim.intact_bond_count();
    sim.times = Default::default();
    let rebuilds0 = sim.rebuilds();
    let t0 = Instant::now();
    sim.run(steps)?;
    let wall = t0.elapsed().as_secs_f64();
    let n = sim.particles.len();
    Ok(BenchResult {
        case: if bonded { "bonded" } else { "linear" }.into(),
        threads: rayon::current_num_threads(),
        particles: n,
        contacts_start,
        contacts: sim.contact_count(),
        bonds_start,
        bonds: sim.intact_bond_count(),
        steps,
        dt: sim.dt,
        seconds_per_step: wall / steps.max(1) as f64,
        particle_steps_per_s: n as f64 * steps as f64 / wall,
        stage_seconds: sim
            .times
            .named()
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect(),
        rebuilds: sim.rebuilds() - rebuilds0,
        state_hash: format!("{:016x}", sim.state_hash()),
    })
}
