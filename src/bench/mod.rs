//! The stepping benchmark behind `sanding bench`: steady stepping of a dense packing,
//! without and with parallel bonds, timed per stage. [`packing`] reads and scales the
//! packing file; [`liggghts`] runs LIGGGHTS on the same input for comparison;
//! [`workload`] times the coupled flow iterations of a scenario beside the same stepping
//! with the flow off.

pub mod liggghts;
pub mod packing;
pub mod workload;

use std::path::PathBuf;
use std::rc::Rc;
use std::time::Instant;

use glam::DVec3;
use serde::Serialize;

pub use crate::clock::process_cpu_seconds;
use crate::dem::{
    box_walls, BallMaterial, BondMaterial, DemError, DemParams, Simulation, Stiffness,
};
use crate::domain::{comm::Comm, Domain};
use crate::exact::ExactSum;
use crate::specimen::packing::{grow_in_box, GrowParams};

/// What went wrong in a benchmark, naming the file, line or run at fault.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A packing file that cannot be benchmarked; `line` is 1-based, `None` for the whole file.
    #[error(
        "packing file {}{}: {message}",
        .path.display(),
        .line.map(|l| format!(" line {l}")).unwrap_or_default()
    )]
    Packing {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },
    /// Tile factors that cannot scale the packing.
    #[error("{0}")]
    Tile(String),
    /// An option value the benchmark cannot run with; the message names the option.
    #[error("{0}")]
    Option(String),
    /// A missing or malformed LIGGGHTS input or data file.
    #[error("LIGGGHTS input {}: {message}", .path.display())]
    LiggghtsInput { path: PathBuf, message: String },
    /// LIGGGHTS ran but left no timing in its log.
    #[error("LIGGGHTS run failed ({status}): {output}")]
    LiggghtsRun { status: String, output: String },
    /// Reading or writing `path` failed; `source` says why (shown after the path by `{:#}`).
    #[error("{}", .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Dem(#[from] DemError),
    /// The scenario's specimen could not be prepared.
    #[error(transparent)]
    Run(#[from] crate::scenario::run::RunError),
    /// The coupled model could not be built or iterated.
    #[error(transparent)]
    Coupling(#[from] crate::coupling::CouplingError),
}

impl BenchError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| BenchError::Io { path, source }
    }
}

/// Contact model of the benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchModel {
    /// Table 2 micro-properties (PFC4 stiffness from E_c = 7 GPa, μ = 1.5), time step from
    /// the critical step.
    Table2,
    /// the benchmark LIGGGHTS input (`bench/`)'s model: kn = 1e6 N/m, kt = 0.5e6 N/m, μ = 0.5, walls
    /// kn = 1e6 N/m, Δt = 1e-7 s. Use it on the benchmark packing (`bench/`), whose overlaps are large.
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
    /// Listed neighbour pairs (within the skin) at the end.
    pub pairs: usize,
    pub bonds_start: usize,
    pub bonds: usize,
    pub steps: u64,
    pub dt: f64,
    pub seconds_per_step: f64,
    pub particle_steps_per_s: f64,
    pub stage_seconds: std::collections::BTreeMap<String, f64>,
    pub rebuilds: u64,
    /// CPU time (user + system, all threads) per step, from `/proc/self/stat` (Linux);
    /// unlike `seconds_per_step` it hardly changes when other jobs share the cores.
    pub cpu_seconds_per_step: Option<f64>,
    pub state_hash: String,
    /// The figures of a run split over ranks (`mpirun`), absent otherwise.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub domain: Option<DomainFigures>,
}

/// What a case run on a [`Domain`] adds to its figures (keys of `sanding bench --json`).
#[derive(Clone, Debug, Serialize)]
pub struct DomainFigures {
    pub ranks: usize,
    pub threads_per_rank: usize,
    /// Ghost balls over all ranks at the end.
    pub ghosts: usize,
    /// Seconds in communication per rank, the mean over ranks, over the timed steps.
    pub comm_seconds: f64,
    /// The largest rank's step time without communication over the mean of the ranks'.
    pub imbalance: f64,
    /// Ghosts over owned balls, all ranks.
    pub ghost_fraction: f64,
    /// Share of the timed wall time in communication (the ranks' mean).
    pub comm_share: f64,
    /// Measured after the timed steps: the time of one small all-reduce (s), the
    /// per-message cost, and the bandwidth of a large exchange between ranks (bytes/s),
    /// the per-byte cost; the inputs of docs/performance.md's scaling estimate.
    pub latency_seconds: f64,
    pub bandwidth_bytes_per_s: f64,
    /// The ghost shell's width (m) and the balls per m³ of their bounding box: the
    /// geometry of the scaling estimate.
    pub shell_m: f64,
    pub balls_per_m3: f64,
}

/// The per-message and per-byte costs of `comm`: the mean time of 200 one-word
/// all-reduces, and the bytes per second of 20 exchanges of 1 MiB with every other rank
/// (the slowest rank's time). Collective: every rank calls it.
pub fn comm_costs(comm: &dyn Comm) -> (f64, f64) {
    let mut w = [0i64];
    comm.sum_i64(&mut w);
    let t0 = Instant::now();
    for _ in 0..200 {
        comm.sum_i64(&mut w);
    }
    let latency = t0.elapsed().as_secs_f64() / 200.0;
    let n = comm.size();
    if n == 1 {
        return (latency, f64::INFINITY);
    }
    let per = (1 << 20) / 8;
    let counts: Vec<usize> = (0..n)
        .map(|r| if r == comm.rank() { 0 } else { per })
        .collect();
    let send = vec![1.0; per * (n - 1)];
    let mut recv = vec![0.0; per * (n - 1)];
    comm.sum_i64(&mut w);
    let t0 = Instant::now();
    for _ in 0..20 {
        comm.exchange_f64(&send, &counts, &mut recv, &counts);
    }
    let mut t = [t0.elapsed().as_secs_f64()];
    comm.max_f64(&mut t);
    let bytes = 20.0 * (8 * per * (n - 1)) as f64;
    (latency, bytes / t[0])
}

/// The exact sum over the ranks of `x`.
fn rank_sum(comm: &dyn Comm, x: f64) -> f64 {
    crate::domain::comm::sum_exact(comm, &std::iter::once(x).collect::<ExactSum>()).value()
}

/// [`run_case`] on a [`Domain`] over the ranks of `comm`: every rank passes the same
/// `base`; rank 0 gets the figures (the others `None`).
pub fn run_case_domain(
    base: &Simulation,
    bonded: bool,
    warmup: u64,
    steps: u64,
    comm: Rc<dyn Comm>,
    save: Option<&std::path::Path>,
) -> Result<Option<BenchResult>, BenchError> {
    let mut sim = base.clone();
    if bonded {
        bond_for_bench(&mut sim)?;
    }
    let mut d = Domain::distribute(sim, comm.clone())?;
    d.run(warmup)?;
    let contacts_start = d.contact_count();
    let bonds_start = d.intact_bond_count();
    let rebuilds0 = d.rebuilds();
    let (c0, s0) = (d.comm_seconds, d.step_seconds);
    d.sum(0); // all ranks start the clock together
    let (ran, wall, cpu) = timed(|| d.run(steps));
    ran?;
    let compute = (d.step_seconds - s0) - (d.comm_seconds - c0);
    let ranks = comm.size();
    let mean_compute = rank_sum(&*comm, compute) / ranks as f64;
    let max_compute = d.max(compute);
    let comm_seconds = rank_sum(&*comm, d.comm_seconds - c0) / ranks as f64;
    let cpu = cpu.map(|c| rank_sum(&*comm, c));
    let (contacts, bonds, pairs, ghosts) = (
        d.contact_count(),
        d.intact_bond_count(),
        d.pair_count(),
        d.ghost_count(),
    );
    let n = d.sum(d.owned() as u64) as usize;
    let (latency_seconds, bandwidth_bytes_per_s) = comm_costs(&*comm);
    let volume = d.bounding_box_volume();
    if let Some(path) = save {
        d.save(path)?;
    }
    let Some(hash) = d.state_hash() else {
        return Ok(None);
    };
    let per_step = steps.max(1) as f64;
    let mut stage_seconds: std::collections::BTreeMap<String, f64> = d
        .local()
        .times
        .named()
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
    stage_seconds.insert("communication".into(), d.comm_seconds - c0);
    Ok(Some(BenchResult {
        case: if bonded { "bonded" } else { "linear" }.into(),
        threads: rayon::current_num_threads(),
        particles: n,
        contacts_start,
        contacts,
        pairs,
        bonds_start,
        bonds,
        steps,
        dt: d.dt(),
        seconds_per_step: wall / per_step,
        particle_steps_per_s: n as f64 * steps as f64 / wall,
        stage_seconds,
        rebuilds: d.rebuilds() - rebuilds0,
        cpu_seconds_per_step: cpu.map(|c| c / per_step),
        state_hash: format!("{hash:016x}"),
        domain: Some(DomainFigures {
            ranks,
            threads_per_rank: rayon::current_num_threads(),
            ghosts,
            comm_seconds,
            imbalance: if mean_compute > 0.0 {
                max_compute / mean_compute
            } else {
                1.0
            },
            ghost_fraction: ghosts as f64 / n.max(1) as f64,
            comm_share: comm_seconds / wall.max(1e-300),
            latency_seconds,
            bandwidth_bytes_per_s,
            shell_m: d.shell(),
            balls_per_m3: n as f64 / volume,
        }),
    }))
}

/// Builds the benchmark specimen: the given packing (with walls at `bounds`, or at its
/// bounding box), or a generated one of `particles` balls.
pub fn prepare(
    packing: Option<&[(DVec3, f64)]>,
    bounds: Option<(DVec3, DVec3)>,
    particles: usize,
    model: BenchModel,
    seed: u64,
) -> Result<Simulation, BenchError> {
    let mat = model.material();
    let params = DemParams::default();
    let mut sim = match packing {
        Some(balls) => {
            let mut sim = Simulation::new(params, seed)?;
            for &(x, r) in balls {
                sim.add_ball(x, r, &mat)?;
            }
            let (lo, hi) = bounds.unwrap_or_else(|| packing::bounding_box(balls));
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

/// Runs one case on a copy of `base`: `warmup` untimed steps, then `steps` timed ones, on
/// the fused or (`split_stages`) the split path of stages 5–7; then saves the state to
/// `save`, if given.
pub fn run_case(
    base: &Simulation,
    bonded: bool,
    warmup: u64,
    steps: u64,
    split_stages: bool,
    save: Option<&std::path::Path>,
) -> Result<BenchResult, BenchError> {
    let mut sim = base.clone();
    sim.split_stages = split_stages;
    if bonded {
        bond_for_bench(&mut sim)?;
    }
    sim.run(warmup)?;
    let r = time_steps(&mut sim, steps, if bonded { "bonded" } else { "linear" })?;
    if let Some(path) = save {
        sim.save(path)?;
    }
    Ok(r)
}

/// Bonds 30 % of the contacts (Table 2's bonds) and lowers the time step if they need it.
fn bond_for_bench(sim: &mut Simulation) -> Result<(), BenchError> {
    sim.bond_random_contacts(0.3, (1e-3, 1.0), 1e-9, &BondMaterial::default())?;
    let crit = sim.critical_timestep() * sim.params.timestep_safety;
    if crit < sim.dt() {
        sim.set_timestep(crit)?;
    }
    Ok(())
}

/// Wall-clock and CPU seconds (user + system, all threads; `None` off Linux) of `f`.
pub(crate) fn timed<T>(f: impl FnOnce() -> T) -> (T, f64, Option<f64>) {
    let cpu0 = process_cpu_seconds();
    let t0 = Instant::now();
    let out = f();
    let wall = t0.elapsed().as_secs_f64();
    let cpu = process_cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
    (out, wall, cpu)
}

/// Times `steps` steps of `sim` as it is, with its stage timers reset first, and reports
/// them as the case named `case`.
pub fn time_steps(sim: &mut Simulation, steps: u64, case: &str) -> Result<BenchResult, BenchError> {
    let contacts_start = sim.contact_count();
    let bonds_start = sim.intact_bond_count();
    sim.times = Default::default();
    let rebuilds0 = sim.rebuilds();
    let (ran, wall, cpu) = timed(|| sim.run(steps));
    ran?;
    let per_step = steps.max(1) as f64;
    let n = sim.particles.len();
    Ok(BenchResult {
        case: case.into(),
        threads: rayon::current_num_threads(),
        particles: n,
        contacts_start,
        contacts: sim.contact_count(),
        pairs: sim.pairs().len(),
        bonds_start,
        bonds: sim.intact_bond_count(),
        steps,
        dt: sim.dt(),
        seconds_per_step: wall / per_step,
        particle_steps_per_s: n as f64 * steps as f64 / wall,
        stage_seconds: sim
            .times
            .named()
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect(),
        rebuilds: sim.rebuilds() - rebuilds0,
        cpu_seconds_per_step: cpu.map(|c| c / per_step),
        state_hash: format!("{:016x}", sim.state_hash()),
        domain: None,
    })
}
