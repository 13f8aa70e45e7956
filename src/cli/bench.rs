//! `sanding bench`: time steady DEM stepping, or the coupled flow iterations of a scenario.
use std::path::PathBuf;
use std::rc::Rc;

use anyhow::{bail, Context};
use clap::{Args, ValueEnum};
use glam::DVec3;
use sanding::bench::liggghts::{input_dir, run_liggghts, LIGGGHTS_HINT};
use sanding::bench::packing::{load_packing, tile_packing, Packing};
use sanding::bench::workload::{run_workload, WorkloadResult};
use sanding::bench::{prepare, run_case, run_case_domain, BenchModel};
use sanding::dem::Servo;
use sanding::domain::comm::Comm;

#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum Case {
    Linear,
    Bonded,
    Both,
}

#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum Model {
    /// Table 2 for a generated packing, LIGGGHTS' model for a --packing file.
    Auto,
    /// Table 2 micro-properties (E_c = 7 GPa, PFC4 stiffness, μ = 1.5), critical time step.
    Table2,
    /// the benchmark LIGGGHTS input (`bench/`): kn = 1e6, kt = 0.5e6 N/m, μ = 0.5, Δt = 1e-7 s.
    Liggghts,
}

/// Time steady DEM stepping on a dense packing, or the coupled flow iterations of a scenario.
///
/// Packing benchmark (default): steady stepping of a dense packing of balls with radii
/// uniform in [0.4, 1.3] mm, without bonds (`linear`) and with 30 % of contacts bonded
/// (`bonded`). With no --packing it generates one by radius growth (takes a while for
/// 50,000 balls). Prints particles, contacts and bonds at start and end, seconds per step,
/// particle-steps per second, stage times and a state hash that does not depend on
/// --threads.
///
/// Under mpirun (a build with `--features mpi`, docs/mpi.md) the packing is split over the
/// ranks by space, with the same state hash for any number of ranks; --json then adds to
/// each case:
///
///   ranks                 MPI ranks
///   threads_per_rank      worker threads of each rank
///   ghosts                ghost balls over all ranks at the end
///   ghost_fraction        ghosts over balls
///   comm_seconds          seconds in communication per rank (the ranks' mean), timed steps
///   comm_share            comm_seconds over the timed wall time
///   imbalance             the slowest rank's step time without communication over the mean
///   latency_seconds       one small all-reduce, measured after the steps (per message)
///   bandwidth_bytes_per_s an exchange of 1 MiB with every other rank (per byte)
///   shell_m               the ghost shell's width (m)
///   balls_per_m3          balls over the volume of their centres' bounding box
///
/// Real workload (--preset NAME or --scenario FILE): prepares the scenario's drilled
/// specimen as `sanding run` does (from or into --specimen-cache), runs its pre-flow steps
/// untimed, then times --iterations coupled flow iterations (fewer if the schedule ends).
/// Then the DEM as it was right before those iterations, cloned, makes the same number of
/// DEM steps with the flow off (bonded stepping only), and the ratio of the two speeds is
/// printed. With --json it prints one object:
///
///   scenario              the preset's name or the file's stem
///   threads               worker threads
///   reorder_every         balls re-sorted in memory every N-th neighbour rebuild (0: never)
///   particles_start       balls at the start of the timed iterations
///   particles             balls at their end (sand production removes balls)
///   contacts_per_ball     ball-ball contacts per ball at the start of the timed part
///   bonds_per_ball        intact bonds per ball at the start of the timed part
///   iterations            coupled iterations timed
///   schedule_finished     whether the schedule ended (then iterations may be fewer)
///   steps                 DEM steps made by the timed iterations
///   dt                    time step of the last iteration (s)
///   seconds               wall-clock seconds of the timed iterations
///   seconds_per_step      seconds / steps
///   steps_per_s           DEM steps per second
///   particle_steps_per_s  ball-steps per second (each iteration's steps times the mean
///                         of its balls at its start and end)
///   cpu_seconds_per_step  CPU seconds (user + system, all threads) per step, from
///                         /proc/self/stat, null off Linux; it hardly changes when other
///                         jobs share the cores, unlike seconds_per_step
///   stage_seconds         seconds per stage over the timed iterations only: the coupling
///                         stages update_blocks, pressure_solve, seepage, dem, strain,
///                         production, and within dem the DEM stages dem_neighbours,
///                         dem_contacts, dem_bonds, dem_walls, dem_gather,
///                         dem_body_forces, dem_motion, dem_gather+body+motion
///   flow_seconds          the flow time: the six coupling stages together
///   coupling_share        share of the flow time spent in strain, seepage, production,
///                         pressure_solve and update_blocks (the stages besides dem)
///   state_hash            hash of the final DEM state; the same for any --threads
///   bonded                the flow-off stepping, with the keys of a packing case: case,
///                         threads, particles, contacts_start, contacts, pairs (listed
///                         neighbour pairs), bonds_start, bonds, steps, dt,
///                         seconds_per_step, particle_steps_per_s, stage_seconds,
///                         rebuilds, cpu_seconds_per_step, state_hash
///   coupled_over_bonded   particle_steps_per_s of the coupled iterations over bonded's
#[derive(Debug, Args)]
#[command(
    verbatim_doc_comment,
    group(clap::ArgGroup::new("workload").args(["preset", "scenario"]))
)]
pub struct BenchArgs {
    /// Packing file: whitespace-separated `x y z radius` in metres (finite, radius > 0), `#`
    /// comments, `.gz` ok.
    #[arg(long)]
    packing: Option<PathBuf>,
    /// Six walls at X0,Y0,Z0,X1,Y1,Z1 (m); default: the packing's bounding box (refused if
    /// it has no extent along an axis).
    #[arg(long, value_name = "X0,Y0,Z0,X1,Y1,Z1")]
    r#box: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Timed steps per case.
    #[arg(long, default_value_t = 1000)]
    steps: u64,
    /// Untimed warm-up steps per case.
    #[arg(long, default_value_t = 200)]
    warmup: u64,
    /// Scale the --packing for a cost-against-size curve: FX,FY,FZ per axis, a whole number
    /// of side-by-side copies (1 to 100), every second one mirrored in the seam so that the
    /// seams are as settled as the walls, or a fraction in (0, 1) that keeps a corner of the
    /// box (e.g. 5,4,1 makes 1,000,000 balls of the benchmark packing, 0.45,0.45,1 about
    /// 10,000). Walls move to the new box. With --liggghts, LIGGGHTS runs the same packing.
    #[arg(long, value_name = "FX,FY,FZ")]
    tile: Option<String>,
    /// Number of balls of a generated packing.
    #[arg(long, default_value_t = 50_000)]
    particles: usize,
    /// Which case(s) to run.
    #[arg(long, value_enum, default_value_t = Case::Both)]
    case: Case,
    /// Contact model.
    #[arg(long, value_enum, default_value_t = Model::Auto)]
    model: Model,
    /// Seed of the generated packing and of the bonding.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print one JSON object per case instead of text.
    #[arg(long)]
    json: bool,
    /// Then run LIGGGHTS on the benchmark input in `bench/` with as many MPI ranks as threads, the same
    /// warm-up and timed steps, and print the ratio (needs `apt-get install -y liggghts`).
    #[arg(long)]
    liggghts: bool,
    /// Folder with `liggghts-bench.in` and `bench_liggghts.data.gz`; default: the
    /// --packing file's folder if it holds them, else the repository's `bench/` (looked for
    /// in the working directory, then in the source tree the binary was built from).
    #[arg(long, value_name = "DIR")]
    liggghts_input: Option<PathBuf>,
    /// Time the gather, body-force and motion stages separately (three passes over the
    /// balls, bit-identical results) instead of the default fused single pass, to see
    /// where that time goes; the fused pass is faster.
    #[arg(long)]
    split_stages: bool,
    /// Time the coupled flow iterations of this built-in preset (see `sanding preset list`)
    /// instead of a packing.
    #[arg(long, value_name = "NAME", conflicts_with_all = PACKING_OPTIONS)]
    preset: Option<String>,
    /// Time the coupled flow iterations of this scenario file instead of a packing.
    #[arg(long, value_name = "FILE", conflicts_with_all = PACKING_OPTIONS)]
    scenario: Option<PathBuf>,
    /// Coupled flow iterations to time (with --preset or --scenario; default 3).
    #[arg(long, value_name = "N", requires = "workload")]
    iterations: Option<u64>,
    /// Folder of prepared specimens (as for `sanding run`): start from the drilled specimen
    /// stored there for the same seed, [material], [specimen] and [loading], or store it.
    #[arg(long, value_name = "DIR", requires = "workload")]
    specimen_cache: Option<PathBuf>,
    /// Start from this saved state (`--state-out`, or a run's checkpointed DEM state)
    /// instead of a packing: no preparation and no new bonds; the case is named "state".
    /// Under mpirun every rank reads the file.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["packing", "box", "tile", "particles", "case", "model", "seed"])]
    state_in: Option<PathBuf>,
    /// Save the state after the timed steps to this file (atomically): one file, the same
    /// for any number of MPI ranks, that --state-in reads on any number.
    #[arg(long, value_name = "FILE")]
    state_out: Option<PathBuf>,
    /// Servo every wall of the packing to this normal stress (Pa) while stepping, so that
    /// the walls move (PFC's servo, docs/physics.md §4.2); default: fixed walls.
    #[arg(long, value_name = "PA")]
    servo: Option<f64>,
    /// Re-sort the balls in memory at every N-th neighbour-list rebuild (0: never), in the
    /// coupled iterations and the flow-off stepping alike (with --preset or --scenario).
    #[arg(long, value_name = "N", default_value_t = sanding::scenario::run::REORDER_EVERY)]
    reorder_every: u32,
}

/// The options of the packing benchmark, refused with --preset or --scenario.
const PACKING_OPTIONS: [&str; 15] = [
    "servo",
    "state_in",
    "state_out",
    "packing",
    "box",
    "tile",
    "particles",
    "case",
    "model",
    "seed",
    "steps",
    "warmup",
    "liggghts",
    "liggghts_input",
    "split_stages",
];

/// `n` comma-separated numbers given to `flag` (whose value is spelled `names`).
fn parse_numbers(s: &str, n: usize, flag: &str, names: &str) -> anyhow::Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{flag} must be {n} comma-separated numbers, got {s:?}"))?;
    if v.len() != n {
        bail!(
            "{flag} must be {n} comma-separated numbers {names}, got {}",
            v.len()
        );
    }
    Ok(v)
}

fn parse_box(s: &str) -> anyhow::Result<(DVec3, DVec3)> {
    let v = parse_numbers(s, 6, "--box", "X0,Y0,Z0,X1,Y1,Z1")?;
    let (lo, hi) = (DVec3::new(v[0], v[1], v[2]), DVec3::new(v[3], v[4], v[5]));
    if !(hi.x > lo.x && hi.y > lo.y && hi.z > lo.z) {
        bail!("--box upper corner must exceed the lower corner on every axis, got {s:?}");
    }
    Ok((lo, hi))
}

pub fn run(a: BenchArgs) -> anyhow::Result<()> {
    #[cfg(feature = "mpi")]
    if sanding::domain::mpi::launched_by_mpirun() {
        return super::on_mpi_ranks(a.threads, |comm| packing_bench(a, Some(comm)));
    }
    packing_bench(a, None)
}

/// The packing benchmark, on one process or (`comm`) split over MPI ranks.
fn packing_bench(a: BenchArgs, comm: Option<Rc<dyn Comm>>) -> anyhow::Result<()> {
    let rank0 = comm.as_ref().is_none_or(|c| c.rank() == 0);
    if a.preset.is_some() || a.scenario.is_some() {
        if comm.is_some() {
            bail!("--preset and --scenario do not run under mpirun yet: run them without it");
        }
        return workload(a);
    }
    if comm.is_some() && a.liggghts {
        bail!("--liggghts does not run under mpirun: LIGGGHTS is started with its own ranks");
    }
    if a.state_out.is_some() && a.case == Case::Both && a.state_in.is_none() {
        bail!("--state-out saves one case's state: give --case linear or --case bonded");
    }
    if let Some(p) = a.servo {
        if !(p.is_finite() && p > 0.0) {
            bail!("--servo must be a positive, finite stress in Pa, got {p}");
        }
    }
    if a.steps == 0 {
        bail!("--steps must be at least 1");
    }
    if !(1..=20_000_000).contains(&a.particles) {
        bail!("--particles must be in [1, 2e7] (got {})", a.particles);
    }
    if a.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    let threads = a.threads.unwrap_or(0);
    let bounds = a.r#box.as_deref().map(parse_box).transpose()?;
    let mut packing = a
        .packing
        .as_deref()
        .map(|p| load_packing(p, bounds))
        .transpose()?;
    let mut tile = None;
    if let Some(t) = a.tile.as_deref() {
        let v = parse_numbers(t, 3, "--tile", "FX,FY,FZ")?;
        let Some(p) = packing.as_ref() else {
            bail!("--tile needs a --packing file to scale");
        };
        let f = [v[0], v[1], v[2]];
        let tiled =
            tile_packing(&p.balls, p.bounds, f).map_err(|e| anyhow::anyhow!("--tile: {e}"))?;
        packing = Some(Packing {
            balls: tiled.balls,
            bounds: tiled.bounds,
        });
        tile = Some(f);
    }
    let model = match (a.model, packing.is_some()) {
        (Model::Table2, _) | (Model::Auto, false) => BenchModel::Table2,
        (Model::Liggghts, _) | (Model::Auto, true) => BenchModel::Liggghts,
    };
    let body = |comm: Option<Rc<dyn Comm>>| -> anyhow::Result<()> {
        let quiet = a.json || !rank0;
        if !quiet {
            eprintln!(
                "preparing the packing ({})...",
                match &a.packing {
                    Some(p) => format!("{}", p.display()),
                    None => format!("{} balls by radius growth", a.particles),
                }
            );
        }
        let t0 = std::time::Instant::now();
        let mut base = match &a.state_in {
            Some(path) => sanding::dem::Simulation::load(path)
                .with_context(|| format!("--state-in {}", path.display()))?,
            None => prepare(
                packing.as_ref().map(|p| p.balls.as_slice()),
                packing.as_ref().map(|p| p.bounds),
                a.particles,
                model,
                a.seed,
            )?,
        };
        if let Some(p) = a.servo {
            for w in base.walls_mut() {
                w.servo = Some(Servo::new(p));
            }
        }
        if !quiet {
            eprintln!("prepared in {:.1} s", t0.elapsed().as_secs_f64());
        }
        let cases: &[bool] = match a.case {
            _ if a.state_in.is_some() => &[false],
            Case::Linear => &[false],
            Case::Bonded => &[true],
            Case::Both => &[false, true],
        };
        let mut linear_rate = None;
        for &bonded in cases {
            let save = a.state_out.as_deref();
            let mut r = match &comm {
                None => run_case(&base, bonded, a.warmup, a.steps, a.split_stages, save)?,
                Some(c) => {
                    match run_case_domain(&base, bonded, a.warmup, a.steps, c.clone(), save)? {
                        Some(r) => r,
                        None => continue, // not rank 0
                    }
                }
            };
            if a.state_in.is_some() {
                r.case = "state".into();
            }
            if !bonded {
                linear_rate = Some(r.particle_steps_per_s);
            }
            if a.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                match &r.domain {
                    None => println!("case {} ({} threads, model {model:?})", r.case, r.threads),
                    Some(d) => {
                        println!(
                            "case {} ({} ranks x {} threads, model {model:?})",
                            r.case, d.ranks, d.threads_per_rank
                        );
                        println!(
                            "  ghosts               {} ({:.2} % of the balls)",
                            d.ghosts,
                            100.0 * d.ghost_fraction
                        );
                        println!(
                            "  comm seconds         {:.3} per rank ({:.1} % of the time)",
                            d.comm_seconds,
                            100.0 * d.comm_share
                        );
                        println!("  imbalance            {:.3} (max / mean)", d.imbalance);
                        println!(
                            "  all-reduce latency   {:.2e} s, exchange {:.2e} bytes/s",
                            d.latency_seconds, d.bandwidth_bytes_per_s
                        );
                    }
                }
                println!("  particles            {}", r.particles);
                println!(
                    "  contacts start/end   {} / {}",
                    r.contacts_start, r.contacts
                );
                println!("  listed pairs         {}", r.pairs);
                println!("  bonds start/end      {} / {}", r.bonds_start, r.bonds);
                println!(
                    "  steps                {} (dt {:.3e} s, {} rebuilds)",
                    r.steps, r.dt, r.rebuilds
                );
                println!("  seconds per step     {:.4e}", r.seconds_per_step);
                if let Some(c) = r.cpu_seconds_per_step {
                    println!("  CPU seconds per step {c:.4e} (all threads)");
                }
                println!("  particle-steps/s     {:.3e}", r.particle_steps_per_s);
                let total: f64 = r.stage_seconds.values().sum();
                for (k, v) in r.stage_seconds.iter().filter(|s| *s.1 > 0.0) {
                    println!(
                        "  stage {k:<18} {:>8.3} s ({:>4.1} %)",
                        v,
                        100.0 * v / total.max(1e-300)
                    );
                }
                println!("  state_hash           {}", r.state_hash);
            }
        }
        if a.liggghts {
            let dir = input_dir(a.liggghts_input.as_deref(), a.packing.as_deref());
            let ranks = rayon::current_num_threads();
            if !a.json {
                eprintln!(
                    "running LIGGGHTS on {} ({ranks} ranks, {} + {} steps)...",
                    dir.display(),
                    a.warmup,
                    a.steps
                );
            }
            match run_liggghts(&dir, ranks, a.warmup, a.steps, tile)? {
                None => eprintln!("{LIGGGHTS_HINT}"),
                Some(l) => {
                    let ratio = linear_rate.map(|s| s / l.particle_steps_per_s);
                    if a.json {
                        let mut v = serde_json::to_value(&l)?;
                        v["sanding_over_liggghts"] = serde_json::json!(ratio);
                        println!("{v}");
                    } else {
                        println!(
                            "LIGGGHTS 3.8 ({} ranks, same {})",
                            l.ranks,
                            if tile.is_some() {
                                "tiled packing"
                            } else {
                                "input"
                            }
                        );
                        println!("  particles            {}", l.particles);
                        if let Some(c) = l.contacts {
                            println!("  contacts end         {c}");
                        }
                        println!(
                            "  steps                {} after {} warm-up",
                            l.steps, l.warmup
                        );
                        println!("  seconds per step     {:.4e}", l.seconds_per_step);
                        println!("  particle-steps/s     {:.3e}", l.particle_steps_per_s);
                        match ratio {
                            Some(r) => println!("sanding linear / LIGGGHTS = {r:.2}"),
                            None => println!("(run --case linear or both for the ratio)"),
                        }
                    }
                }
            }
        }
        Ok(())
    };
    match comm {
        None => rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?
            .install(|| body(None)),
        // Already on the rank's pool (see `run`).
        Some(c) => body(Some(c)),
    }
}

/// `sanding bench --preset NAME | --scenario FILE`: the coupled flow iterations.
fn workload(a: BenchArgs) -> anyhow::Result<()> {
    let iterations = a.iterations.unwrap_or(3);
    if iterations == 0 {
        bail!("--iterations must be at least 1");
    }
    let (scn, name) = super::run::scenario_of(a.scenario.as_ref(), a.preset.as_deref())
        .with_context(|| match &a.preset {
            Some(_) => "--preset".to_string(),
            None => "--scenario".to_string(),
        })?;
    if !scn.flow.enabled {
        bail!("{name}: the scenario has no flow ([flow] enabled = false); --preset and --scenario need a coupled one");
    }
    super::run::quiet_stages(a.json);
    let r = super::run::pool(a.threads)?.install(|| {
        if !a.json {
            eprintln!("preparing the specimen of {name} and its pre-flow steps...");
        }
        run_workload(
            &scn,
            &name,
            iterations,
            a.specimen_cache.as_deref(),
            a.json,
            a.reorder_every,
        )
    })?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print_workload(&r);
    }
    Ok(())
}

fn print_workload(r: &WorkloadResult) {
    let b = &r.bonded;
    println!("workload {} ({} threads)", r.scenario, r.threads);
    println!(
        "  balls start/end      {} / {}",
        r.particles_start, r.particles
    );
    println!(
        "  per ball at start    {:.2} contacts, {:.2} intact bonds",
        r.contacts_per_ball, r.bonds_per_ball
    );
    println!(
        "  coupled iterations   {}{} ({} DEM steps, dt {:.3e} s, {:.1} s)",
        r.iterations,
        if r.schedule_finished {
            ", schedule finished"
        } else {
            ""
        },
        r.steps,
        r.dt,
        r.seconds
    );
    println!("  DEM steps/s          {:.1}", r.steps_per_s);
    println!("  seconds per step     {:.4e}", r.seconds_per_step);
    if let Some(c) = r.cpu_seconds_per_step {
        println!("  CPU seconds per step {c:.4e} (all threads)");
    }
    println!("  ball-steps/s         {:.3e}", r.particle_steps_per_s);
    let s = serde_json::to_value(r.stage_seconds).unwrap_or_default();
    let stages: Vec<(&String, f64)> = s
        .as_object()
        .into_iter()
        .flatten()
        .filter_map(|(k, v)| v.as_f64().filter(|v| *v > 0.0).map(|v| (k, v)))
        .collect();
    // The coupling stages, then the DEM's own stages within `dem`.
    for within_dem in [false, true] {
        for (k, v) in stages
            .iter()
            .filter(|s| s.0.starts_with("dem_") == within_dem)
        {
            println!(
                "  {}stage {k:<22} {v:>8.3} s ({:>4.1} % of the flow time)",
                if within_dem { "  " } else { "" },
                100.0 * v / r.flow_seconds.max(1e-300)
            );
        }
    }
    println!(
        "  coupling stages      {:.1} % of the flow time (strain, seepage, production, pressure_solve, update_blocks)",
        100.0 * r.coupling_share
    );
    println!("  state_hash           {}", r.state_hash);
    println!("flow off, same balls ({} bonded DEM steps)", b.steps);
    println!("  seconds per step     {:.4e}", b.seconds_per_step);
    if let Some(c) = b.cpu_seconds_per_step {
        println!("  CPU seconds per step {c:.4e} (all threads)");
    }
    println!("  ball-steps/s         {:.3e}", b.particle_steps_per_s);
    println!(
        "coupled / bonded ball-steps/s = {:.3}",
        r.coupled_over_bonded
    );
}
