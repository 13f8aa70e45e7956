//! The real workload: coupled flow iterations of a scenario (DEM steps with seepage forces,
//! pressure solves, block updates, strain sampling and sand production) timed per stage,
//! and beside them the same balls stepped with the flow off, to show what the coupling
//! costs on top of the bonded DEM.

use std::path::Path;

use serde::Serialize;

use super::{time_steps, timed, BenchError, BenchResult};
use crate::coupling::{Coupled, CouplingError};
use crate::run_folder::StageSeconds;
use crate::scenario::Scenario;

/// The figures of one workload benchmark (the keys of `sanding bench --preset/--scenario
/// --json`; `sanding bench --help` describes each).
#[derive(Clone, Debug, Serialize)]
pub struct WorkloadResult {
    pub scenario: String,
    pub threads: usize,
    /// Balls re-sorted in memory at every `reorder_every`-th neighbour rebuild (0: never).
    pub reorder_every: u32,
    /// Balls at the start and at the end of the timed iterations.
    pub particles_start: usize,
    pub particles: usize,
    /// Ball–ball contacts and intact bonds per ball at the start of the timed iterations.
    pub contacts_per_ball: f64,
    pub bonds_per_ball: f64,
    /// Coupled iterations timed; fewer than asked when the schedule ended first.
    pub iterations: u64,
    pub schedule_finished: bool,
    /// DEM steps made by the timed iterations.
    pub steps: u64,
    /// The time step of the last iteration (s).
    pub dt: f64,
    pub seconds: f64,
    pub seconds_per_step: f64,
    pub steps_per_s: f64,
    /// Ball-steps per second, each iteration's steps counted with the mean of its balls at
    /// its start and its end (sand production removes balls).
    pub particle_steps_per_s: f64,
    pub cpu_seconds_per_step: Option<f64>,
    /// Seconds per stage over the timed iterations only.
    pub stage_seconds: StageSeconds,
    /// The flow time: the six coupling stages of `stage_seconds` together.
    pub flow_seconds: f64,
    /// Share of the flow time (the six coupling stages together) spent in the stages
    /// besides the DEM steps: strain, seepage, production, pressure_solve, update_blocks.
    pub coupling_share: f64,
    pub state_hash: String,
    /// The same balls stepped with the flow off (see [`run_workload`]).
    pub bonded: BenchResult,
    /// `particle_steps_per_s` of the coupled iterations over that of `bonded`.
    pub coupled_over_bonded: f64,
}

/// Prepares the drilled specimen of `scn` (through `cache` when given), builds the coupled
/// model, runs the pre-flow steps untimed, then times up to `iterations` coupled flow
/// iterations. Then the DEM as it was right before those iterations (a clone, with the time
/// step recomputed as the first iteration does) makes the same number of DEM steps with no
/// flow: no seepage forces, pressure, strain sampling or production, only the bonded DEM.
pub fn run_workload(
    scn: &Scenario,
    name: &str,
    iterations: u64,
    cache: Option<&Path>,
    quiet: bool,
    reorder_every: u32,
) -> Result<WorkloadResult, BenchError> {
    if iterations == 0 {
        return Err(BenchError::Option("--iterations must be at least 1".into()));
    }
    let spec = crate::scenario::run::prepare_specimen(scn, cache, quiet)?;
    let mut c = Coupled::new(spec, scn.coupling(), scn.schedule())?;
    c.spec.sim.set_reorder_every(reorder_every);
    c.run_dry(scn.loading.preflow_steps)?;

    let mut dry = c.spec.sim.clone();
    dry.update_timestep();
    dry.set_reorder_every(reorder_every);
    let balls0 = c.spec.sim.particles.len();
    let per_ball = |n: usize| n as f64 / balls0.max(1) as f64;
    let contacts_per_ball = per_ball(c.spec.sim.contact_count());
    let bonds_per_ball = per_ball(c.spec.sim.intact_bond_count());

    // The first iteration switches the flow on and zeroes the DEM stage timers itself (the
    // run folder's timers count the flow phase only), so a difference taken across it would
    // lose the pre-flow steps' share: both timers start from zero here instead, and what they
    // hold afterwards is the timed iterations' own.
    c.times = Default::default();
    c.spec.sim.times = Default::default();
    let (mut done, mut steps, mut ball_steps) = (0u64, 0u64, 0.0);
    let (ran, wall, cpu) = timed(|| -> Result<(), CouplingError> {
        while done < iterations && !c.finished() {
            let (n0, s0) = (c.spec.sim.particles.len(), c.spec.sim.steps());
            c.iterate()?;
            let ds = c.spec.sim.steps() - s0;
            let n1 = c.spec.sim.particles.len();
            ball_steps += 0.5 * (n0 + n1) as f64 * ds as f64;
            steps += ds;
            done += 1;
        }
        Ok(())
    });
    ran?;
    let stages = StageSeconds::new(&c.times, &c.spec.sim.times);
    let t = &c.times;
    let besides_dem = t.strain + t.seepage + t.production + t.pressure_solve + t.update_blocks;
    let flow = besides_dem + t.dem;
    let particle_steps_per_s = ball_steps / wall;

    let bonded = time_steps(&mut dry, steps, "bonded, flow off")?;
    let per_step = steps.max(1) as f64;
    Ok(WorkloadResult {
        scenario: name.into(),
        threads: rayon::current_num_threads(),
        reorder_every,
        particles_start: balls0,
        particles: c.spec.sim.particles.len(),
        contacts_per_ball,
        bonds_per_ball,
        iterations: done,
        schedule_finished: c.finished(),
        steps,
        dt: c.spec.sim.dt(),
        seconds: wall,
        seconds_per_step: wall / per_step,
        steps_per_s: steps as f64 / wall,
        particle_steps_per_s,
        cpu_seconds_per_step: cpu.map(|s| s / per_step),
        stage_seconds: stages,
        flow_seconds: flow,
        coupling_share: besides_dem / flow.max(1e-300),
        state_hash: format!("{:016x}", c.spec.sim.state_hash()),
        coupled_over_bonded: particle_steps_per_s / bonded.particle_steps_per_s,
        bonded,
    })
}
