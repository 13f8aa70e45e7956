//! The two-way DEM–flow coupling (paper §2.2–§2.3; docs/physics.md §6.5–§6.8): N DEM steps per flow
//! iteration, then the implicit Darcy solve, the seepage forces re-evaluated at the balls'
//! current positions every DEM step, the per-block permeability and porosity update, sand
//! production, the steady state of a load step and load-step schedules.
//!
//! No density scaling is used here: the flow stage runs in physical time (docs/physics.md §3).

mod production;

pub use production::{ProducedGrain, ProductionRule};

use std::rc::Rc;
use std::time::Instant;

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::dem::{BrokenCounts, ContactSample, DemError, Simulation, WallContactSample};
use crate::domain::comm::Comm;
use crate::domain::Domain;
use crate::exact::ExactSum;
use crate::flow::{
    BlockFlowState, BlockLoss, BlockRates, DarcySolver, FlowError, FlowParams, Grid,
    PermeabilityParams, PorosityRateSource, PressureField, SandingOnset, SeepageScale,
};
use crate::measure::{
    sphere_radius_for_block, BlockPorosity, CountAndStrainRate, FlowDomain, MeasureOptions,
    MeasureSet, MeasureSphere, ParticleView, SphereLists, SphereMeasurement, SphereSizing,
};
use crate::specimen::{Lateral, Specimen};

/// Errors of a coupled run.
#[derive(Debug, thiserror::Error)]
pub enum CouplingError {
    #[error(transparent)]
    Dem(#[from] DemError),
    #[error("flow: {0}")]
    Flow(#[from] FlowError),
    #[error("invalid {field}: {message}")]
    Invalid { field: String, message: String },
}

fn invalid(field: &str, message: String) -> CouplingError {
    CouplingError::Invalid {
        field: field.into(),
        message,
    }
}

/// When a load step has reached its steady state (paper §4.1, §4.4; docs/physics.md §6.8 step 5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SteadyParams {
    /// Consecutive iterations that must satisfy the tolerances.
    pub iterations: u32,
    /// Relative change allowed per block in count, permeability and porosity (paper: 5 %).
    pub tolerance: f64,
    /// Produced mass may grow by at most this fraction of its total (or by no grain).
    pub mass_tolerance: f64,
}

impl Default for SteadyParams {
    fn default() -> Self {
        Self {
            iterations: 3,
            tolerance: 0.05,
            mass_tolerance: 1e-3,
        }
    }
}

/// Everything the coupling needs besides the specimen (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CouplingParams {
    /// Grid, fluid and initial block properties; the grid's axis and height are taken from
    /// the specimen.
    pub flow: FlowParams,
    /// DEM steps per flow iteration (paper: 10,000).
    pub dem_steps_per_iteration: u64,
    /// Seepage forces are re-evaluated every this many DEM steps (default 1).
    pub seepage_interval: u64,
    /// Within those evaluations, a ball's force is recomputed only when its centre has
    /// moved more than this fraction of its radius since its last evaluation (the pressure
    /// field is frozen within an iteration, so the force depends on position only). Every
    /// ball is re-evaluated at the start of each iteration. 0 recomputes every ball every
    /// time. Default 0.01: `tests/coupling.rs` shows it changes produced mass and inflow by
    /// well under the run-to-run scatter, at a fraction of the cost.
    pub seepage_tolerance: f64,
    /// The spheres' strain rate is sampled every this many steps for Eq. 14 (docs/physics.md §6.6).
    pub strain_interval: u64,
    /// Sand production is checked every this many steps (docs/physics.md §6.7: 100).
    pub production_interval: u64,
    pub production_rule: ProductionRule,
    pub seepage_scale: SeepageScale,
    pub permeability: PermeabilityParams,
    pub sphere_sizing: SphereSizing,
    /// Where the block spheres measure porosity.
    #[serde(default)]
    pub block_porosity: BlockPorosity,
    pub steady: SteadyParams,
}

impl Default for CouplingParams {
    fn default() -> Self {
        Self {
            flow: FlowParams::default(),
            dem_steps_per_iteration: 10_000,
            seepage_interval: 1,
            seepage_tolerance: 0.01,
            strain_interval: 10,
            production_interval: 100,
            production_rule: ProductionRule::Default,
            seepage_scale: SeepageScale::Paper,
            permeability: PermeabilityParams::default(),
            sphere_sizing: SphereSizing::Circumscribing,
            block_porosity: BlockPorosity::WholeSphere,
            steady: SteadyParams::default(),
        }
    }
}

/// One load step of a schedule: boundary stresses and outer pore pressure, held until the
/// steady state or until `max_time` (s) of simulated time in this step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoadStep {
    /// Box: σ on the x walls (σH) and the y walls (σh); cylinder: radial stress in `[0]`.
    /// Effective stresses (Pa, compression positive).
    pub sigma: [f64; 2],
    /// Outer boundary pressure P0 (Pa).
    pub p0: f64,
    /// Longest simulated time of this step (s).
    pub max_time: f64,
    /// Fewest iterations before the steady state may end it.
    pub min_iterations: u32,
}

/// One row of the per-iteration record (`series.csv`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    pub time_s: f64,
    pub step: u64,
    pub iteration: u64,
    pub load_step: usize,
    pub produced_mass_g: f64,
    pub produced_count: u64,
    pub sanding_rate_g_s: f64,
    pub flow_rate_cm3_s: f64,
    pub bonds_broken_tension: u64,
    pub bonds_broken_shear: u64,
    /// Measured wall stresses (MPa): box x, y, z walls; cylinder radial, axial, 0.
    pub sigma_mpa: [f64; 3],
    pub p0_mpa: f64,
    pub mean_porosity: f64,
    pub mean_permeability_darcy: f64,
    pub dt_s: f64,
    pub damping: f64,
}

/// Counts from before the flow was switched on (wall loading alone can free grains).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PreflowCounts {
    pub produced_mass: f64,
    pub produced_count: u64,
    pub bonds_tension: u64,
    pub bonds_shear: u64,
}

/// The state of a coupled run besides the specimen: serialisable for checkpoints.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CouplingState {
    pub params: CouplingParams,
    pub nodal_pressure: Vec<f64>,
    pub block_permeability: Vec<f64>,
    pub block_porosity: Vec<f64>,
    pub blocks: Vec<BlockState>,
    /// ε_v accumulated per block since the flow started (Eq. 14).
    pub eps_v: Vec<f64>,
    /// Block porosities of the previous iteration (for the `full` source term).
    pub prev_porosity: Vec<f64>,
    /// Counts, permeabilities and porosities at the end of the last iteration (steady state).
    pub last: Vec<[f64; 3]>,
    pub steady_count: u32,
    /// Sphere counts at the start of the previous iteration (N_start of docs/physics.md §6.6).
    pub n_ref: Vec<u32>,
    /// Grains produced from inside each sphere since `n_ref` was taken (the
    /// `produced_grains` onset rule).
    pub produced_ref: Vec<u32>,
    pub iteration: u64,
    pub load_step: usize,
    pub load_step_start: f64,
    pub load_step_iterations: u32,
    pub schedule: Vec<LoadStep>,
    pub flow_on: bool,
    pub flow_start_time: f64,
    pub produced: Vec<ProducedGrain>,
    pub produced_mass: f64,
    pub preflow: PreflowCounts,
    /// Initial position of every ball, by id, for the produced grains' origin.
    pub origin: Vec<[f64; 3]>,
    pub records: Vec<IterationRecord>,
    pub last_flow_rate: f64,
    pub finished: bool,
}

/// Where a coupled model's DEM state lives.
enum Engine {
    /// In this process: `spec.sim` is the whole state.
    Whole,
    /// Split between ranks ([`Coupled::split`]): the domain holds this rank's part, and
    /// `spec.sim` is the whole state gathered on rank 0 after each call (stale on the
    /// other ranks), with the last step's force samples beside it.
    Split {
        domain: Box<Domain>,
        samples: (Vec<ContactSample>, Vec<WallContactSample>),
    },
}

/// A grain leaving through the hole: what the production check records of it.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct Leaving {
    id: u64,
    /// Index in this rank's balls (meaningful on its own rank only).
    index: u32,
    pos: DVec3,
    radius: f64,
    mass: f64,
}

/// A coupled DEM–flow model.
pub struct Coupled {
    /// The specimen. When the model is split between ranks, its DEM state is the whole
    /// state as gathered on rank 0 after each iteration, for outputs and checkpoints.
    pub spec: Specimen,
    engine: Engine,
    pub grid: Grid,
    pub field: PressureField,
    pub state: CouplingState,
    /// Wall-clock seconds per stage of [`Coupled::iterate`] since this model was built or
    /// restored (not checkpointed); the DEM steps' own stages are in `spec.sim.times`.
    pub times: CouplingTimes,
    solver: DarcySolver,
    spheres: MeasureSet,
    /// The spheres' candidate balls between strain samples, and the samples' buffer (a
    /// cache: rebuilt on restore, results unchanged).
    sphere_lists: SphereLists,
    samples: Vec<CountAndStrainRate>,
    /// The balls the DEM's movement watch flagged at the last step (a reused buffer).
    seep_moved: Vec<u32>,
}

/// Seconds spent in each stage of the coupling iterations (docs/physics.md §6.8), besides the DEM
/// steps: what the flow phase costs on top of the DEM.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CouplingTimes {
    /// Block permeability and porosity update from the spheres (docs/physics.md §6.6).
    pub update_blocks: f64,
    /// Pressure solve (docs/physics.md §6.3).
    pub pressure_solve: f64,
    /// Seepage forces into the balls' body forces (Eq. 8–12).
    pub seepage: f64,
    /// The DEM steps.
    pub dem: f64,
    /// Sphere counts and strain rates sampled for Eq. 14.
    pub strain: f64,
    /// Sand production checks and removal (docs/physics.md §6.7).
    pub production: f64,
}

impl Coupled {
    /// Sets up the grid around the specimen's hole and the block spheres. The grid axis is
    /// the specimen's axis; its height and base are the specimen's.
    pub fn new(
        spec: Specimen,
        mut params: CouplingParams,
        schedule: Vec<LoadStep>,
    ) -> Result<Self, CouplingError> {
        let hole = spec.hole_radius.ok_or_else(|| {
            invalid(
                "specimen",
                "drill the borehole before the flow starts".into(),
            )
        })?;
        if schedule.is_empty() {
            return Err(invalid("schedule", "needs at least one load step".into()));
        }
        for (k, s) in schedule.iter().enumerate() {
            if !(s.max_time > 0.0 && s.max_time.is_finite()) {
                return Err(invalid(
                    &format!("schedule[{k}].max_time"),
                    format!("must be a positive time in s, got {}", s.max_time),
                ));
            }
            if s.p0.is_nan() || s.p0 < 0.0 || s.sigma.iter().any(|v| v.is_nan() || *v < 0.0) {
                return Err(invalid(
                    &format!("schedule[{k}]"),
                    "stresses and P0 must be >= 0".into(),
                ));
            }
        }
        for (f, v) in [
            (
                "flow.dem_steps_per_iteration",
                params.dem_steps_per_iteration,
            ),
            ("flow.seepage_interval", params.seepage_interval),
            ("flow.strain_interval", params.strain_interval),
            ("flow.production_interval", params.production_interval),
        ] {
            if v == 0 {
                return Err(invalid(f, "must be >= 1".into()));
            }
        }
        params.flow.r_inner = hole;
        params.flow.center = spec.axis.to_array();
        let (z0, z1) = platen_heights(&spec);
        params.flow.z0 = z0;
        params.flow.height = z1 - z0;
        let reach = spec.shape.max_flow_radius();
        if params.flow.r_outer > reach * (1.0 + 1e-12) {
            return Err(invalid(
                "flow.outer_radius",
                format!(
                    "{} m does not fit the sample (at most {reach:.4} m here)",
                    params.flow.r_outer
                ),
            ));
        }
        params.flow.p_outer = schedule[0].p0;
        let grid = Grid::new(&params.flow)?;
        let solver = DarcySolver::new(&grid)?;
        let field = PressureField::uniform(&grid, 0.0, params.flow.p_inner, 0.0);
        let spheres = block_spheres(&grid, params.sphere_sizing, params.block_porosity);
        let nb = grid.n_blocks();
        let mut origin = vec![
            [f64::NAN; 3];
            spec.sim
                .particles
                .id
                .iter()
                .max()
                .map_or(0, |&m| m as usize + 1)
        ];
        for (i, &id) in spec.sim.particles.id.iter().enumerate() {
            origin[id as usize] = spec.sim.particles.pos[i].to_array();
        }
        let state = CouplingState {
            nodal_pressure: field.nodal.clone(),
            block_permeability: grid.permeability.clone(),
            block_porosity: grid.porosity.clone(),
            blocks: Vec::new(),
            eps_v: vec![0.0; nb],
            prev_porosity: grid.porosity.clone(),
            last: Vec::new(),
            steady_count: 0,
            n_ref: Vec::new(),
            produced_ref: Vec::new(),
            iteration: 0,
            load_step: 0,
            load_step_start: spec.sim.time(),
            load_step_iterations: 0,
            schedule,
            flow_on: false,
            flow_start_time: spec.sim.time(),
            produced: Vec::new(),
            produced_mass: 0.0,
            preflow: PreflowCounts::default(),
            origin,
            records: Vec::new(),
            last_flow_rate: 0.0,
            finished: false,
            params,
        };
        let mut c = Coupled {
            spec,
            engine: Engine::Whole,
            grid,
            field,
            state,
            times: CouplingTimes::default(),
            solver,
            sphere_lists: SphereLists::for_set(&spheres),
            samples: Vec::new(),
            seep_moved: Vec::new(),
            spheres,
        };
        c.apply_load_step();
        Ok(c)
    }

    /// Rebuilds a coupled model from a specimen and a saved coupling state (resume).
    pub fn restore(spec: Specimen, state: CouplingState) -> Result<Self, CouplingError> {
        let mut grid = Grid::new(&state.params.flow)?;
        grid.permeability.clone_from(&state.block_permeability);
        grid.porosity.clone_from(&state.block_porosity);
        let solver = DarcySolver::new(&grid)?;
        let mut field = PressureField::uniform(&grid, 0.0, state.params.flow.p_inner, 0.0);
        field.nodal.clone_from(&state.nodal_pressure);
        let step = state.schedule[state.load_step.min(state.schedule.len() - 1)];
        field.p_outer = step.p0;
        let spheres = block_spheres(
            &grid,
            state.params.sphere_sizing,
            state.params.block_porosity,
        );
        let mut spec = spec;
        spec.sim.times = Default::default();
        Ok(Coupled {
            spec,
            engine: Engine::Whole,
            grid,
            field,
            state,
            times: CouplingTimes::default(),
            solver,
            sphere_lists: SphereLists::for_set(&spheres),
            samples: Vec::new(),
            seep_moved: Vec::new(),
            spheres,
        })
    }

    /// The checkpointable state, with the grid's current arrays.
    pub fn snapshot(&mut self) -> &CouplingState {
        self.state.nodal_pressure.clone_from(&self.field.nodal);
        self.state
            .block_permeability
            .clone_from(&self.grid.permeability);
        self.state.block_porosity.clone_from(&self.grid.porosity);
        &self.state
    }

    /// The measurement spheres of the blocks (docs/physics.md §5, one per block centre).
    pub fn block_spheres(&self) -> &[MeasureSphere] {
        self.spheres.spheres()
    }

    /// Splits the DEM state between the ranks of `comm` (docs/physics.md §1.7): from here
    /// on every method is collective, and results are bitwise those of one process. Call
    /// it on every rank, on the same model, before the first step.
    pub fn split(&mut self, comm: Rc<dyn Comm>) -> Result<(), CouplingError> {
        let domain = Domain::distribute(self.spec.sim.clone(), comm)?;
        self.engine = Engine::Split {
            domain: Box::new(domain),
            samples: Default::default(),
        };
        self.gather();
        Ok(())
    }

    /// The DEM state this process steps: the whole one, or this rank's part.
    fn sim(&self) -> &Simulation {
        match &self.engine {
            Engine::Whole => &self.spec.sim,
            Engine::Split { domain, .. } => domain.local(),
        }
    }

    fn sim_mut(&mut self) -> &mut Simulation {
        sim_mut(&mut self.engine, &mut self.spec)
    }

    /// This process's own balls (no ghosts).
    fn own_view(&self) -> ParticleView<'_> {
        let sim = self.sim();
        ParticleView::first(&sim.particles, sim.owned())
    }

    fn dem_run(&mut self, n: u64) -> Result<(), DemError> {
        match &mut self.engine {
            Engine::Whole => self.spec.sim.run(n),
            Engine::Split { domain, .. } => domain.run(n),
        }
    }

    /// Bonds broken so far (over every rank).
    fn broken(&self) -> BrokenCounts {
        match &self.engine {
            Engine::Whole => self.spec.sim.broken(),
            Engine::Split { domain, .. } => domain.broken(),
        }
    }

    /// The whole state into `spec.sim` on rank 0, when split.
    fn gather(&mut self) {
        if let Engine::Split { domain, samples } = &mut self.engine {
            if let Some((sim, c, w)) = domain.gather_with_samples() {
                self.spec.sim = sim;
                *samples = (c, w);
            }
        }
    }

    /// The last step's force samples of the whole state, numbered as `spec.sim`'s balls
    /// ([`Simulation::contact_samples`], [`Simulation::wall_contact_samples`]).
    pub fn force_samples(&self) -> (Vec<ContactSample>, Vec<WallContactSample>) {
        match &self.engine {
            Engine::Whole => (
                self.spec.sim.contact_samples(),
                self.spec.sim.wall_contact_samples(),
            ),
            Engine::Split { samples, .. } => samples.clone(),
        }
    }

    /// Count and strain rate of every block sphere now, over every rank's balls.
    fn sample_spheres(&self) -> Vec<CountAndStrainRate> {
        match &self.engine {
            Engine::Whole => self.spheres.count_and_strain_rate(&self.own_view()),
            Engine::Split { domain, .. } => self
                .spheres
                .count_and_strain_rate_ranks(&self.own_view(), &**domain.comm()),
        }
    }

    /// Count, porosity and strain rate of every block sphere now, over every rank's balls.
    fn measure_spheres(&self) -> Vec<SphereMeasurement> {
        match &self.engine {
            Engine::Whole => self.spheres.evaluate(&self.own_view(), &[], &[]),
            Engine::Split { domain, .. } => self
                .spheres
                .evaluate_ranks(&self.own_view(), &**domain.comm()),
        }
    }

    /// Balls in each block's measurement sphere now, from `spec.sim` (on rank 0 when split).
    pub fn sphere_counts(&self) -> Vec<u32> {
        self.spheres
            .count_and_strain_rate(&ParticleView::of(&self.spec.sim.particles))
            .iter()
            .map(|c| c.count)
            .collect()
    }

    fn counts(&self) -> Vec<u32> {
        self.sample_spheres().iter().map(|c| c.count).collect()
    }

    /// Sets the servo targets and P0 of the current load step.
    fn apply_load_step(&mut self) {
        let s = self.state.schedule[self.state.load_step];
        let lateral = self.spec.shape.lateral();
        for (k, &sigma) in s.sigma.iter().enumerate() {
            for &i in lateral.loaded_by(k) {
                if let Some(servo) = &mut self.sim_mut().walls[i].servo {
                    servo.target = sigma;
                }
            }
        }
        self.field.p_outer = s.p0;
        self.state.params.flow.p_outer = s.p0;
    }

    /// Whether the whole schedule has been run.
    pub fn finished(&self) -> bool {
        self.state.finished
    }

    /// Runs `steps` DEM steps without flow, checking sand production: the pre-flow stage,
    /// whose produced mass and broken bonds are kept apart.
    pub fn run_dry(&mut self, steps: u64) -> Result<(), CouplingError> {
        let every = self.state.params.production_interval;
        let mut done = 0;
        while done < steps {
            let n = every.min(steps - done);
            self.dem_run(n)?;
            done += n;
            let (m, c) = self.produce()?;
            self.state.preflow.produced_mass += m;
            self.state.preflow.produced_count += c;
        }
        self.state.produced_mass = 0.0;
        self.gather();
        Ok(())
    }

    /// Removes the produced balls (docs/physics.md §6.7); returns their mass and count.
    /// Split between ranks, each rank checks its own balls and every rank learns the list.
    fn produce(&mut self) -> Result<(f64, u64), CouplingError> {
        let hole = self.grid.params().r_inner;
        let axis = self.spec.axis;
        let rho = |x: DVec3| (DVec2::new(x.x, x.y) - axis).length();
        let rule = self.state.params.production_rule;
        let sim = self.sim();
        let (p, n) = (&sim.particles, sim.owned());
        let mut gone = Vec::new();
        // No ball can be produced outside the hole radius: most checks end here, before
        // the bonds are counted.
        if p.pos[..n].iter().any(|&x| rho(x) < hole) {
            let bonded = sim.bond_counts();
            for (i, &bonds) in bonded.iter().enumerate().take(n) {
                if rule.produced(rho(p.pos[i]), p.radius[i], hole, bonds > 0) {
                    gone.push(Leaving {
                        id: p.id[i],
                        index: i as u32,
                        pos: p.pos[i],
                        radius: p.radius[i],
                        mass: p.true_mass[i],
                    });
                }
            }
        }
        if let Engine::Split { domain, .. } = &self.engine {
            let comm = domain.comm();
            let bytes = postcard::to_allocvec(&gone).expect("serialising cannot fail");
            gone = comm
                .all_to_all(&vec![bytes; comm.size()])
                .iter()
                .flat_map(|b| {
                    postcard::from_bytes::<Vec<Leaving>>(b).expect("a list of this build")
                })
                .collect();
        }
        if gone.is_empty() {
            return Ok((0.0, 0));
        }
        // In id order, so that produced.csv does not depend on the balls' memory order.
        gone.sort_unstable_by_key(|g| g.id);
        // Only the produced-grains onset rule reads these counts.
        let onset = self.state.params.permeability.onset;
        if self.state.flow_on && onset == SandingOnset::ProducedGrains {
            self.state
                .produced_ref
                .resize(self.spheres.spheres().len(), 0);
            for g in &gone {
                for (b, s) in self.spheres.spheres().iter().enumerate() {
                    // Inside as the counts have it: the centre strictly within the sphere.
                    if (g.pos - s.centre).length_squared() < s.radius * s.radius {
                        self.state.produced_ref[b] += 1;
                    }
                }
            }
        }
        let mut mass = ExactSum::new();
        let time = self.sim().time();
        for g in &gone {
            let origin = self
                .state
                .origin
                .get(g.id as usize)
                .copied()
                .unwrap_or([f64::NAN; 3]);
            self.state.produced.push(ProducedGrain {
                time,
                id: g.id,
                radius: g.radius,
                mass: g.mass,
                origin,
                preflow: !self.state.flow_on,
            });
            mass.add(g.mass);
        }
        match &mut self.engine {
            Engine::Whole => {
                let mut remove = vec![false; self.spec.sim.particles.len()];
                for g in &gone {
                    remove[g.index as usize] = true;
                }
                self.spec.sim.delete_balls(&remove)?;
            }
            Engine::Split { domain, .. } => {
                let ids: Vec<u64> = gone.iter().map(|g| g.id).collect();
                domain.delete_ids(&ids)?;
            }
        }
        Ok((mass.value(), gone.len() as u64))
    }

    /// One coupling iteration (docs/physics.md §6.8): update k and φ from the blocks' spheres (after
    /// the first), solve the pressure, run N DEM steps with seepage forces at the current
    /// positions and sand production, record, and advance the schedule when the load step
    /// is steady or out of time.
    ///
    /// The update compares each sphere's count now with its count at the start of the
    /// previous iteration, so grains removed between iterations count as sand loss too.
    pub fn iterate(&mut self) -> Result<&IterationRecord, CouplingError> {
        if self.state.finished {
            return Err(invalid("schedule", "the schedule is finished".into()));
        }
        let prm = self.state.params.clone();
        let nb = self.grid.n_blocks();
        let mut clock = Instant::now();
        let mut lap = |slot: &mut f64| {
            let now = Instant::now();
            *slot += (now - clock).as_secs_f64();
            clock = now;
        };
        if !self.state.flow_on {
            self.start_flow()?;
            // The DEM stage timers count the flow phase's steps only.
            self.spec.sim.times = Default::default();
        } else {
            self.update_blocks()?;
        }
        lap(&mut self.times.update_blocks);
        // Time step recomputed each iteration and held constant within it (docs/physics.md §3).
        let dt = match &mut self.engine {
            Engine::Whole => self.spec.sim.update_timestep(),
            Engine::Split { domain, .. } => domain.update_timestep(),
        };
        let n = prm.dem_steps_per_iteration;
        let dt_f = n as f64 * dt;

        // Pressure solve with the lagged porosity-rate source (docs/physics.md §6.3).
        let phi_rate: Vec<f64> = (0..nb)
            .map(|b| (self.grid.porosity[b] - self.state.prev_porosity[b]) / dt_f)
            .collect();
        let strain_rate: Vec<f64> = self.state.blocks.iter().map(|b| b.eps_v_rate).collect();
        let rates = match prm.flow.porosity_rate_source {
            PorosityRateSource::Full => BlockRates {
                porosity_rate: &phi_rate,
                strain_rate: &[],
            },
            PorosityRateSource::DeformationOnly => BlockRates {
                porosity_rate: &[],
                strain_rate: &strain_rate,
            },
            PorosityRateSource::Off => BlockRates::NONE,
        };
        let (p_in, p_out) = (prm.flow.p_inner, self.field.p_outer);
        let q = self
            .solver
            .step(&self.grid, dt_f, rates, p_in, p_out, &mut self.field)?;
        self.state.last_flow_rate = q.inner;
        self.state.prev_porosity.clone_from(&self.grid.porosity);
        lap(&mut self.times.pressure_solve);

        // N DEM steps with seepage forces at the current positions.
        let mut eps = vec![0.0; nb];
        let mass0 = self.state.produced_mass;
        for k in 1..=n {
            if (k - 1) % prm.seepage_interval == 0 {
                self.apply_seepage(k == 1)?;
                lap(&mut self.times.seepage);
            }
            self.dem_run(1)?;
            lap(&mut self.times.dem);
            if k % prm.strain_interval == 0 {
                match &self.engine {
                    Engine::Whole => self.spheres.count_and_strain_rate_listed(
                        &ParticleView::of(&self.spec.sim.particles),
                        &mut self.sphere_lists,
                        &mut self.samples,
                    ),
                    Engine::Split { .. } => self.samples = self.sample_spheres(),
                }
                for (b, c) in self.samples.iter().enumerate() {
                    if let Some(r) = c.volumetric_strain_rate() {
                        eps[b] += r * prm.strain_interval as f64 * dt;
                    }
                }
                lap(&mut self.times.strain);
            }
            if k % prm.production_interval == 0 || k == n {
                let (m, _) = self.produce()?;
                self.state.produced_mass += m;
                lap(&mut self.times.production);
            }
        }
        for ((acc, blk), e) in self
            .state
            .eps_v
            .iter_mut()
            .zip(&mut self.state.blocks)
            .zip(&eps)
        {
            *acc += e;
            blk.eps_v_rate = e / dt_f;
        }

        // Record.
        let broken = self.broken();
        let sim = self.sim();
        let produced_count = self.state.produced.iter().filter(|g| !g.preflow).count() as u64;
        let dmass = self.state.produced_mass - mass0;
        let rec = IterationRecord {
            time_s: sim.time(),
            step: sim.steps(),
            iteration: self.state.iteration,
            load_step: self.state.load_step,
            produced_mass_g: self.state.produced_mass * 1e3,
            produced_count,
            sanding_rate_g_s: dmass * 1e3 / dt_f,
            flow_rate_cm3_s: q.inner / crate::units::CM3_PER_S,
            bonds_broken_tension: broken.tension - self.state.preflow.bonds_tension,
            bonds_broken_shear: broken.shear - self.state.preflow.bonds_shear,
            sigma_mpa: wall_stresses(&self.spec.shape, sim.walls()),
            p0_mpa: self.field.p_outer / crate::units::MPA,
            mean_porosity: self.grid.porosity.iter().sum::<f64>() / nb as f64,
            mean_permeability_darcy: self.grid.permeability.iter().sum::<f64>()
                / nb as f64
                / crate::units::DARCY,
            dt_s: dt,
            damping: sim.params.local_damping,
        };
        self.state.records.push(rec);
        self.state.iteration += 1;
        self.state.load_step_iterations += 1;

        // Steady state of the load step (docs/physics.md §6.8 step 5), then the schedule.
        let mass_steady =
            dmass == 0.0 || dmass <= prm.steady.mass_tolerance * self.state.produced_mass;
        if !mass_steady {
            self.state.steady_count = 0;
        }
        let step = self.state.schedule[self.state.load_step];
        let now = self.sim().time();
        let elapsed = now - self.state.load_step_start;
        let steady = self.state.steady_count >= prm.steady.iterations
            && self.state.load_step_iterations >= step.min_iterations;
        if steady || elapsed >= step.max_time - 0.5 * dt_f {
            if self.state.load_step + 1 < self.state.schedule.len() {
                self.state.load_step += 1;
                self.state.load_step_start = now;
                self.state.load_step_iterations = 0;
                self.state.steady_count = 0;
                self.apply_load_step();
            } else {
                self.state.finished = true;
            }
        }
        self.gather();
        Ok(self.state.records.last().unwrap())
    }

    /// The permeability and porosity update of every block (docs/physics.md §6.6) and the block part
    /// of the steady-state test.
    fn update_blocks(&mut self) -> Result<(), CouplingError> {
        let now = self.counts();
        let full = self.measure_spheres();
        let prm = &self.state.params;
        let mut changes = Vec::with_capacity(now.len());
        for b in 0..now.len() {
            let phi1 = full[b].porosity.clamp(0.0, 1.0);
            let loss = BlockLoss {
                n_start: self.state.n_ref[b] as usize,
                n_end: now[b] as usize,
                produced: self.state.produced_ref.get(b).copied().unwrap_or(0) as usize,
            };
            let (kb, pb) = self.state.blocks[b].state.update(
                loss,
                phi1,
                self.state.eps_v[b],
                &prm.permeability,
            )?;
            self.grid.permeability[b] = kb;
            self.grid.porosity[b] = pb;
            changes.push([now[b] as f64, kb, pb]);
        }
        let tol = prm.steady.tolerance;
        let steady = !self.state.last.is_empty()
            && self.state.last.iter().zip(&changes).all(|(a, b)| {
                (0..3).all(|q| (a[q] - b[q]).abs() <= tol * a[q].abs().max(b[q].abs()))
            });
        if steady {
            self.state.steady_count += 1;
        } else {
            self.state.steady_count = 0;
        }
        self.state.last = changes;
        self.state.n_ref = now;
        self.state.produced_ref.iter_mut().for_each(|c| *c = 0);
        Ok(())
    }

    /// Each block's porosity as its sphere measures it now (with the scenario's
    /// [`BlockPorosity`] rule), in [`Grid::block_index`] order: what the flow starts from.
    /// Collective when split.
    pub fn measured_block_porosity(&self) -> Vec<f64> {
        self.measure_spheres().iter().map(|m| m.porosity).collect()
    }

    /// Switches the flow on: reference block states (k0, φ0, ε_v = 0) are taken now
    /// (docs/physics.md §6.6), and the pre-flow bond counts are kept apart.
    fn start_flow(&mut self) -> Result<(), CouplingError> {
        let full = self.measure_spheres();
        let k0 = self.state.params.flow.permeability;
        let mut blocks = Vec::with_capacity(full.len());
        for (b, m) in full.iter().enumerate() {
            let phi0 = if m.porosity > 0.0 && m.porosity < 1.0 {
                m.porosity
            } else {
                self.state.params.flow.porosity
            };
            self.grid.porosity[b] = phi0;
            self.grid.permeability[b] = k0;
            blocks.push(BlockState {
                state: BlockFlowState::new(k0, phi0)?,
                eps_v_rate: 0.0,
            });
        }
        self.state.prev_porosity.clone_from(&self.grid.porosity);
        self.state.blocks = blocks;
        self.state.n_ref = self.counts();
        self.state.produced_ref = vec![0; self.state.n_ref.len()];
        self.state.flow_on = true;
        let (now, broken) = (self.sim().time(), self.broken());
        self.state.flow_start_time = now;
        self.state.load_step_start = now;
        self.state.preflow.bonds_tension = broken.tension;
        self.state.preflow.bonds_shear = broken.shear;
        Ok(())
    }

    /// Seepage forces (Eq. 8–12, sign corrected) into the own balls' body forces, at the
    /// balls' current positions; with `all = false` only for balls that moved more than
    /// `seepage_tolerance` × radius since their last evaluation (the DEM's movement watch,
    /// armed at the full evaluation, flags them).
    fn apply_seepage(&mut self, all: bool) -> Result<(), CouplingError> {
        let tol = self.state.params.seepage_tolerance;
        let scale = self.state.params.seepage_scale;
        let (grid, field) = (&self.grid, &self.field);
        let sim = sim_mut(&mut self.engine, &mut self.spec);
        let n = sim.owned();
        if tol > 0.0 && !all && sim.watch_armed() {
            self.seep_moved.clear();
            sim.moved_into(&mut self.seep_moved);
            for &i in self.seep_moved.iter().filter(|&&i| (i as usize) < n) {
                let i = i as usize;
                let p = &mut sim.particles;
                let (x, r) = (p.pos[i], p.radius[i]);
                p.body_force[i] = crate::flow::seepage_force(grid, field, x, r, scale);
                sim.rewatch(i, x);
            }
            return Ok(());
        }
        let p = &mut sim.particles;
        crate::flow::seepage_forces(
            grid,
            field,
            &p.pos[..n],
            &p.radius[..n],
            scale,
            &mut p.body_force[..n],
        )?;
        if tol > 0.0 {
            // The watch's squared distances, from the same products the check above uses.
            let p = &sim.particles;
            let limit2 = p.radius.iter().map(|&r| (tol * r) * (tol * r));
            sim.watch.arm(p.len(), p.pos.iter().copied(), limit2);
        }
        Ok(())
    }

    /// Where the specimen's mass has gone: initial = remaining + drilled + produced before
    /// and during the flow ([`MassBalance::residual`]).
    pub fn mass_balance(&self) -> MassBalance {
        MassBalance {
            initial: self.spec.initial_mass,
            remaining: self.spec.remaining_mass(),
            drilled: self.spec.drilled_mass,
            produced_preflow: self.state.preflow.produced_mass,
            produced: self.state.produced_mass,
        }
    }
}

/// The specimen's mass budget (kg, physical masses).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassBalance {
    /// After generation.
    pub initial: f64,
    /// Still in the specimen.
    pub remaining: f64,
    /// Removed by drilling.
    pub drilled: f64,
    /// Produced before the flow was switched on, and during it.
    pub produced_preflow: f64,
    pub produced: f64,
}

impl MassBalance {
    /// initial − (remaining + drilled + produced), relative to the initial mass: zero to
    /// rounding when no mass is lost or made.
    pub fn residual(&self) -> f64 {
        let total = self.remaining + self.drilled + self.produced_preflow + self.produced;
        (self.initial - total) / self.initial
    }
}

/// Per-block coupling state: the permeability state machine and the last strain rate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlockState {
    pub state: BlockFlowState,
    /// Mean volumetric strain rate of the block's sphere over the last iteration (1/s).
    pub eps_v_rate: f64,
}

fn platen_heights(spec: &Specimen) -> (f64, f64) {
    let z = |k: usize| match spec.sim.walls[k].shape {
        crate::dem::WallShape::Plane { point, .. } => point.z,
        _ => 0.0,
    };
    let [bottom, top] = spec.shape.platens();
    (z(bottom), z(top))
}

/// The DEM state a process steps: the whole one, or this rank's part.
fn sim_mut<'a>(engine: &'a mut Engine, spec: &'a mut Specimen) -> &'a mut Simulation {
    match engine {
        Engine::Whole => &mut spec.sim,
        Engine::Split { domain, .. } => domain.local_mut(),
    }
}

/// Measured wall stresses (MPa): box σx, σy, σz (means of opposite walls); cylinder σr, σz.
pub fn wall_stresses(shape: &crate::specimen::Shape, w: &[crate::dem::Wall]) -> [f64; 3] {
    let m = |[a, b]: [usize; 2]| 0.5 * (w[a].stress + w[b].stress) / 1e6;
    let platens = m(shape.platens());
    match shape.lateral() {
        Lateral::Box { x, y } => [m(x), m(y), platens],
        Lateral::Cylinder { side } => [w[side].stress / 1e6, platens, 0.0],
    }
}

fn block_spheres(grid: &Grid, sizing: SphereSizing, porosity: BlockPorosity) -> MeasureSet {
    let mut s = Vec::with_capacity(grid.n_blocks());
    for b in 0..grid.n_blocks() {
        let e = grid.block_extent(b);
        let rc = 0.5 * (e.r[0] + e.r[1]);
        let r = sphere_radius_for_block(
            e.r[1] - e.r[0],
            rc,
            e.theta[1] - e.theta[0],
            e.z[1] - e.z[0],
            sizing,
        );
        s.push(MeasureSphere {
            centre: grid.block_centre(b),
            radius: r,
        });
    }
    let clip = match porosity {
        BlockPorosity::WholeSphere => None,
        BlockPorosity::ClippedToFlowDomain => {
            let f = grid.params();
            Some(FlowDomain {
                axis: glam::DVec2::from_array(f.center),
                r_inner: f.r_inner,
                r_outer: f.r_outer,
                z_min: 0.0,
                z_max: f.height,
            })
        }
    };
    MeasureSet::new(
        s,
        MeasureOptions {
            clip_to_flow_domain: clip,
            ..MeasureOptions::default()
        },
    )
}
