//! The run driver behind `sanding run` and `sanding resume`: prepares the
//! specimen, runs the coupled stage, writes every output atomically after each flow
//! iteration, checkpoints at an interval and on Ctrl-C, and resumes bit-identically.

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use super::{Scenario, ScenarioError, ShapeKind};
use crate::coupling::{Coupled, CouplingState};
use crate::dem::BreakMode;
use crate::fsutil::write_atomic;
use crate::measure::{
    cylindrical_components, FlowDomain, MeasureOptions, MeasureSet, MeasureSphere, ParticleView,
};
use crate::output::breakout::{
    compute, BreakoutMetrics, BreakoutRow, HoleFrame, MetricsInput, OnsetCriterion,
};
use crate::output::plot::{draw_all, AnalyticalCurves, BreakPhases, RunFigures};
use crate::output::vtk::VtkSeries;
use crate::output::{BallsFrame, BondsFrame, BreakPoint, GridFrame, RingProfile, SeriesRow};
use crate::run_folder::{RunFolder, RunSummary, StageSeconds};
use crate::specimen::{self, Specimen};

/// Errors of a run; each says what to do.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Dem(#[from] crate::dem::DemError),
    #[error(transparent)]
    Coupling(#[from] crate::coupling::CouplingError),
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    #[error("{0}")]
    Refused(String),
    #[error("interrupted at flow iteration {iteration}; the state is saved: resume with `sanding resume {}`", dir.display())]
    Interrupted { iteration: u64, dir: PathBuf },
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// How to run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Stop (with a checkpoint, as on Ctrl-C) after this many flow iterations in total.
    pub stop_after_iterations: Option<u64>,
    /// No progress bar or log lines on the terminal.
    pub quiet: bool,
    /// Folder of prepared specimens ([`super::cache`]): a run whose seed, material, specimen
    /// and loading match an entry starts from it instead of preparing; one that does not
    /// stores its drilled specimen there. `None`: always prepare, store nothing.
    pub specimen_cache: Option<PathBuf>,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static IN_FLOW: AtomicBool = AtomicBool::new(false);

/// Installs the handler of Ctrl-C, SIGTERM and SIGHUP (what batch schedulers, `timeout` and
/// a closed terminal send) once. In the flow stage the run checkpoints at the end of the
/// current iteration and stops; before it (specimen preparation, which has no checkpoint) it
/// stops at once, leaving only files that were completely written.
pub fn install_interrupt_handler() {
    let _ = ctrlc::set_handler(|| {
        if IN_FLOW.load(Ordering::SeqCst) && !INTERRUPTED.swap(true, Ordering::SeqCst) {
            eprintln!("\nstop requested: checkpointing at the end of this flow iteration (again to quit now)");
        } else {
            eprintln!("\ninterrupted");
            std::process::exit(130);
        }
    });
}

const CKPT_MAGIC: &[u8; 8] = b"SANDRUN\0";
/// Version of the run checkpoint format.
pub const CHECKPOINT_VERSION: u32 = 2;

/// Everything needed to continue a run exactly.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    specimen: Vec<u8>,
    coupling: Option<CouplingState>,
    extra: RunExtra,
}

/// Run-level records kept in the checkpoint so that a resumed run writes the same files.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct RunExtra {
    block_lines: Vec<String>,
    ring_lines: Vec<String>,
    breakout_lines: Vec<String>,
    vtk_frames: u64,
    wall_time: f64,
    preparation_done: bool,
    /// Wall-clock seconds and DEM steps of the coupled iterations (the flow phase).
    flow_wall_time: f64,
    flow_steps: u64,
}

struct Log {
    quiet: bool,
    bar: Option<indicatif::ProgressBar>,
}

impl Log {
    fn line(&self, s: &str) {
        if self.quiet {
            return;
        }
        match &self.bar {
            Some(b) => b.println(s),
            None => eprintln!("{s}"),
        }
    }
}

fn read_checkpoint(dir: &Path) -> Result<Checkpoint, RunError> {
    let path = dir.join("checkpoint.bin");
    let b = std::fs::read(&path).map_err(|e| {
        RunError::Refused(format!(
            "{}: no checkpoint to resume from ({e})",
            path.display()
        ))
    })?;
    if b.len() < 12 || &b[..8] != CKPT_MAGIC {
        return Err(RunError::Refused(format!(
            "{} is not a sanding checkpoint",
            path.display()
        )));
    }
    let v = u32::from_le_bytes(b[8..12].try_into().unwrap());
    if v != CHECKPOINT_VERSION {
        return Err(RunError::Refused(format!(
            "{}: checkpoint version {v}, this build reads {CHECKPOINT_VERSION}",
            path.display()
        )));
    }
    postcard::from_bytes(&b[12..])
        .map_err(|e| RunError::Refused(format!("{}: corrupt checkpoint: {e}", path.display())))
}

fn write_checkpoint(dir: &Path, c: &Checkpoint) -> Result<(), RunError> {
    let mut b = Vec::new();
    b.extend_from_slice(CKPT_MAGIC);
    b.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
    b.extend_from_slice(&postcard::to_allocvec(c).expect("checkpoint serialises"));
    let path = dir.join("checkpoint.bin");
    write_atomic(&path, &b).map_err(io(&path))
}

fn available_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Runs a scenario into `out`, which must not hold a previous run. A sweep runs each case
/// into `out/KEY=VALUE/` and returns the last summary.
pub fn run(scn: &Scenario, out: &Path, opts: &RunOptions) -> Result<RunSummary, RunError> {
    scn.validate()?;
    if scn.sweep.is_some() {
        refuse_non_empty(out)?;
        std::fs::create_dir_all(out).map_err(io(out))?;
        let sp = out.join("scenario.toml");
        write_atomic(&sp, scn.to_toml().as_bytes()).map_err(io(&sp))?;
        let mut last = None;
        for (sub, case) in scn.expand()? {
            last = Some(run(&case, &out.join(sub), opts)?);
        }
        return Ok(last.expect("a sweep has at least one case"));
    }
    let need = scn.memory_estimate();
    if let Some(avail) = available_memory() {
        if need > avail {
            return Err(RunError::Refused(format!(
                "this scenario needs about {:.1} GiB ({} balls) but the machine has {:.1} GiB \
                 available; make the specimen smaller",
                need as f64 / 1073741824.0,
                scn.ball_count(),
                avail as f64 / 1073741824.0
            )));
        }
    }
    refuse_non_empty(out)?;
    std::fs::create_dir_all(out).map_err(io(out))?;
    let _lock = lock_folder(out)?;
    let sp = out.join("scenario.toml");
    write_atomic(&sp, scn.to_toml().as_bytes()).map_err(io(&sp))?;
    drive(scn, out, None, opts)
}

/// Takes the advisory lock of a run folder (`DIR/.lock`, holding the writer's pid) for as
/// long as the returned file lives, so that a second `run` or `resume` cannot write the
/// folder at the same time. The OS releases it when the process ends, however it ends.
fn lock_folder(dir: &Path) -> Result<std::fs::File, RunError> {
    use std::io::{Read, Write};
    let path = dir.join(".lock");
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(io(&path))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = f.read_to_string(&mut pid);
            return Err(RunError::Refused(format!(
                "{} is being written by another sanding process (pid {}); wait for it, or stop \
                 it (Ctrl-C or SIGTERM checkpoints) and resume",
                dir.display(),
                pid.trim()
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(&path)(e)),
    }
    f.set_len(0).map_err(io(&path))?;
    f.write_all(std::process::id().to_string().as_bytes())
        .map_err(io(&path))?;
    Ok(f)
}

fn refuse_non_empty(out: &Path) -> Result<(), RunError> {
    if out.exists() && std::fs::read_dir(out).map_err(io(out))?.next().is_some() {
        return Err(RunError::Refused(format!(
            "refusing to write into {}: it is not empty (a previous run?). Use `sanding resume {}` \
             or choose another --out",
            out.display(),
            out.display()
        )));
    }
    Ok(())
}

/// Continues the run in `dir` from its last checkpoint (for a sweep: every unfinished case).
pub fn resume(dir: &Path, opts: &RunOptions) -> Result<RunSummary, RunError> {
    let scn = RunFolder::open(dir)?.scenario()?;
    if scn.sweep.is_some() {
        let mut last = None;
        for (sub, case) in scn.expand()? {
            let d = dir.join(&sub);
            last = Some(if d.join("summary.json").exists() {
                continue;
            } else if d.join("checkpoint.bin").exists() {
                resume(&d, opts)?
            } else {
                if d.exists() {
                    std::fs::remove_dir_all(&d).map_err(io(&d))?;
                }
                run(&case, &d, opts)?
            });
        }
        return last.ok_or_else(|| RunError::Refused("every case of the sweep is finished".into()));
    }
    let _lock = lock_folder(dir)?;
    let ck = read_checkpoint(dir)?;
    drive(&scn, dir, Some(ck), opts)
}

fn prepare(scn: &Scenario, log: &Log, cache: Option<&Path>) -> Result<Specimen, RunError> {
    if let Some(path) = &scn.specimen.load_from {
        log.line(&format!("[specimen] loading {path}"));
        return Ok(Specimen::load(Path::new(path))?);
    }
    if let Some(dir) = cache {
        let t = Instant::now();
        if let Some(mut spec) = super::cache::lookup(dir, scn) {
            let (path, _) = super::cache::entry(dir, scn);
            let prepared: f64 = spec.log.iter().map(|r| r.seconds).sum();
            log.line(&format!("[specimen] from the cache: {}", path.display()));
            spec.log.push(specimen::StageRecord {
                stage: "cache".into(),
                steps: 0,
                seconds: t.elapsed().as_secs_f64(),
                detail: format!(
                    "loaded from {} (its preparation took {prepared:.1} s)",
                    path.display()
                ),
            });
            return Ok(spec);
        }
        let spec = prepare(scn, log, None)?;
        super::cache::store(dir, scn, &spec).map_err(io(dir))?;
        return Ok(spec);
    }
    let mut spec = specimen::generate(&scn.generation())?;
    let crit = scn.criterion();
    if !scn.specimen.bond_at_target_stress {
        specimen::bond(&mut spec, &scn.bonding())?;
    }
    specimen::load(
        &mut spec,
        &scn.loading(),
        scn.loading.servo_speed_m_s,
        &crit,
    )?;
    if scn.specimen.bond_at_target_stress {
        specimen::bond(&mut spec, &scn.bonding())?;
    }
    if scn.loading.hole_radius_mm > 0.0 {
        specimen::drill(&mut spec, &scn.drilling())?;
    }
    Ok(spec)
}

fn drive(
    scn: &Scenario,
    dir: &Path,
    ck: Option<Checkpoint>,
    opts: &RunOptions,
) -> Result<RunSummary, RunError> {
    INTERRUPTED.store(false, Ordering::SeqCst);
    let quiet = opts.quiet || std::env::var_os("SANDING_QUIET").is_some();
    if quiet {
        std::env::set_var("SANDING_QUIET", "1");
    }
    let mut log = Log { quiet, bar: None };
    let t0 = Instant::now();
    let (spec, coupling, mut extra) = match ck {
        Some(c) => {
            log.line(&format!("[resume] {}", dir.display()));
            (Specimen::from_bytes(&c.specimen)?, c.coupling, c.extra)
        }
        None => {
            log.line(&format!("[run] {} → {}", scn.run.name, dir.display()));
            let spec = prepare(scn, &log, opts.specimen_cache.as_deref())?;
            let p = dir.join("specimen.log");
            let mut text = String::new();
            for r in &spec.log {
                let _ = writeln!(
                    text,
                    "{}\t{}\t{:.2} s\t{}",
                    r.stage, r.steps, r.seconds, r.detail
                );
            }
            write_atomic(&p, text.as_bytes()).map_err(io(&p))?;
            (spec, None, RunExtra::default())
        }
    };
    let wall0 = extra.wall_time;

    if !scn.flow.enabled {
        // Dry run: the specimen after drilling and the pre-flow stage.
        let mut spec = spec;
        if !extra.preparation_done {
            spec.sim.run(scn.loading.preflow_steps)?;
            extra.preparation_done = true;
        }
        let ring = rings(&spec, scn, None, &mut extra);
        write_common(scn, dir, &spec, None, &extra)?;
        let wall = wall0 + t0.elapsed().as_secs_f64();
        let summary = summary(scn, &spec, None, &extra, wall, ring.as_ref());
        finish(scn, dir, &summary, &log)?;
        return Ok(summary);
    }

    let mut c = match coupling {
        Some(state) => Coupled::restore(spec, state)?,
        None => {
            let mut c = Coupled::new(spec, scn.coupling(), scn.schedule())?;
            c.run_dry(scn.loading.preflow_steps)?;
            c
        }
    };
    extra.preparation_done = true;
    IN_FLOW.store(true, Ordering::SeqCst);
    let total_time: f64 = c.state.schedule.iter().map(|s| s.max_time).sum();
    if !quiet && std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:30} {percent:>3}% {msg} [{elapsed_precise}]",
            )
            .expect("valid template"),
        );
        log.bar = Some(bar);
    }
    let mut vtk = VtkSeries::open(dir.join("vtk"))?;
    let mut last_ring = None;
    while !c.finished() {
        let tick = Instant::now();
        let steps0 = c.spec.sim.steps();
        c.iterate()?;
        let rec = *c.state.records.last().unwrap();
        let sps = (c.spec.sim.steps() - steps0) as f64 / tick.elapsed().as_secs_f64();
        extra.flow_wall_time += tick.elapsed().as_secs_f64();
        extra.flow_steps += c.spec.sim.steps() - steps0;
        last_ring = rings(&c.spec, scn, Some(&c), &mut extra);
        block_lines(&c, &mut extra);
        breakout_line(&c, scn, last_ring.as_ref(), &mut extra);
        let it = c.state.iteration;
        let every = scn.output.vtk_every;
        if (every > 0 && it % every == 0) || c.finished() {
            write_vtk(&mut vtk, &c, &mut extra)?;
        }
        write_common(scn, dir, &c.spec, Some(&c), &extra)?;
        let elapsed_flow = rec.time_s - c.state.flow_start_time;
        let msg = format!(
            "t {:.4} s, {:.0} steps/s, sand {:.3} g, bonds broken {} T / {} S, step {}",
            elapsed_flow,
            sps,
            rec.produced_mass_g,
            rec.bonds_broken_tension,
            rec.bonds_broken_shear,
            rec.load_step
        );
        match &log.bar {
            Some(b) => {
                b.set_position((1000.0 * elapsed_flow / total_time).min(1000.0) as u64);
                b.set_message(msg);
            }
            None => log.line(&format!("[flow] iteration {it}: {msg}")),
        }
        let stop = opts.stop_after_iterations.is_some_and(|n| it >= n);
        let interrupted = INTERRUPTED.load(Ordering::SeqCst) || stop;
        if interrupted || it % scn.output.checkpoint_every.max(1) == 0 || c.finished() {
            extra.wall_time = wall0 + t0.elapsed().as_secs_f64();
            let specimen = c.spec.to_bytes();
            let state = c.snapshot().clone();
            write_checkpoint(
                dir,
                &Checkpoint {
                    specimen,
                    coupling: Some(state),
                    extra: extra.clone(),
                },
            )?;
        }
        if interrupted && !c.finished() {
            if let Some(b) = &log.bar {
                b.abandon();
            }
            return Err(RunError::Interrupted {
                iteration: it,
                dir: dir.to_path_buf(),
            });
        }
    }
    if let Some(b) = &log.bar {
        b.finish();
    }
    let summary = summary(
        scn,
        &c.spec,
        Some(&c),
        &extra,
        wall0 + t0.elapsed().as_secs_f64(),
        last_ring.as_ref(),
    );
    finish(scn, dir, &summary, &log)?;
    Ok(summary)
}

fn fmt(v: f64) -> String {
    format!("{v}")
}

fn write_csv(dir: &Path, name: &str, header: &str, lines: &[String]) -> Result<(), RunError> {
    let mut s = String::with_capacity(64 * (lines.len() + 1));
    s.push_str(header);
    s.push('\n');
    for l in lines {
        s.push_str(l);
        s.push('\n');
    }
    let p = dir.join(name);
    write_atomic(&p, s.as_bytes()).map_err(io(&p))
}

/// series.csv, blocks.csv, rings.csv, breaks.csv, produced.csv, breakout.csv.
fn write_common(
    scn: &Scenario,
    dir: &Path,
    spec: &Specimen,
    c: Option<&Coupled>,
    extra: &RunExtra,
) -> Result<(), RunError> {
    let cyl = scn.specimen.shape == ShapeKind::Cylinder;
    let sig = if cyl {
        "sigma_r_mpa,sigma_z_mpa"
    } else {
        "sigma_x_mpa,sigma_y_mpa,sigma_z_mpa"
    };
    let header = format!(
        "time_s,step,load_step,produced_mass_g,produced_count,sanding_rate_g_s,flow_rate_cm3_s,\
         bonds_broken_tension,bonds_broken_shear,{sig},p0_mpa,mean_porosity,\
         mean_permeability_darcy,dt_s,damping"
    );
    let series: Vec<String> = c
        .map(|c| {
            c.state
                .records
                .iter()
                .map(|r| {
                    let s = if cyl {
                        format!("{},{}", fmt(r.sigma_mpa[0]), fmt(r.sigma_mpa[1]))
                    } else {
                        format!(
                            "{},{},{}",
                            fmt(r.sigma_mpa[0]),
                            fmt(r.sigma_mpa[1]),
                            fmt(r.sigma_mpa[2])
                        )
                    };
                    format!(
                        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                        fmt(r.time_s),
                        r.step,
                        r.load_step,
                        fmt(r.produced_mass_g),
                        r.produced_count,
                        fmt(r.sanding_rate_g_s),
                        fmt(r.flow_rate_cm3_s),
                        r.bonds_broken_tension,
                        r.bonds_broken_shear,
                        s,
                        fmt(r.p0_mpa),
                        fmt(r.mean_porosity),
                        fmt(r.mean_permeability_darcy),
                        fmt(r.dt_s),
                        fmt(r.damping)
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    write_csv(dir, "series.csv", &header, &series)?;
    write_csv(
        dir,
        "blocks.csv",
        "time_s,i,j,k,r_mm,theta_deg,z_mm,pressure_mpa,permeability_darcy,porosity,count",
        &extra.block_lines,
    )?;
    write_csv(
        dir,
        "rings.csv",
        "time_s,r_mm,sigma_r_mpa,sigma_theta_mpa,pressure_mpa",
        &extra.ring_lines,
    )?;
    write_csv(
        dir,
        "breakout.csv",
        "time_s,load_step,n_breaks,failed_zone_depth_max_mm,failed_zone_depth_mean_mm,\
         breakout_azimuth_deg,breakout_width_deg,depth_ratio_h_H,plastic_width_mm",
        &extra.breakout_lines,
    )?;
    let breaks: Vec<String> = spec
        .sim
        .breaks
        .iter()
        .map(|b| {
            format!(
                "{},{},{},{},{},{},{}",
                fmt(b.time),
                fmt(b.point.x * 1e3),
                fmt(b.point.y * 1e3),
                fmt(b.point.z * 1e3),
                b.mode.as_str(),
                b.id_a,
                b.id_b
            )
        })
        .collect();
    write_csv(
        dir,
        "breaks.csv",
        "time_s,x_mm,y_mm,z_mm,mode,id_a,id_b",
        &breaks,
    )?;
    let produced: Vec<String> = c
        .map(|c| {
            c.state
                .produced
                .iter()
                .map(|g| {
                    format!(
                        "{},{},{},{},{},{},{},{}",
                        fmt(g.time),
                        g.id,
                        fmt(g.radius * 1e3),
                        fmt(g.mass * 1e3),
                        fmt(g.origin[0] * 1e3),
                        fmt(g.origin[1] * 1e3),
                        fmt(g.origin[2] * 1e3),
                        g.preflow
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    write_csv(
        dir,
        "produced.csv",
        "time_s,id,radius_mm,mass_g,origin_x_mm,origin_y_mm,origin_z_mm,preflow",
        &produced,
    )?;
    Ok(())
}

/// σr and σθ from rings of measurement spheres (radial spacing ≤ 1 mm), 12 per ring,
/// independent of the flow grid; effective stress, compression positive.
fn rings(
    spec: &Specimen,
    scn: &Scenario,
    c: Option<&Coupled>,
    extra: &mut RunExtra,
) -> Option<RingProfile> {
    let hole = spec.hole_radius?;
    let rm = scn.output.ring_sphere_radius_mm * 1e-3;
    let dr = scn.output.ring_spacing_mm * 1e-3;
    let outer = match spec.shape {
        specimen::Shape::Box { size } => 0.5 * size[0].min(size[1]),
        specimen::Shape::Cylinder { radius, .. } => radius,
    } - rm;
    let zc = 0.5 * spec.shape.height();
    let mut radii = Vec::new();
    let mut r = hole + 0.5 * dr;
    while r <= outer {
        radii.push(r);
        r += dr;
    }
    if radii.is_empty() {
        return None;
    }
    let mut spheres = Vec::with_capacity(radii.len() * 12);
    for &r in &radii {
        for k in 0..12 {
            let a = k as f64 * std::f64::consts::PI / 6.0;
            spheres.push(MeasureSphere {
                centre: DVec3::new(spec.axis.x + r * a.cos(), spec.axis.y + r * a.sin(), zc),
                radius: rm,
            });
        }
    }
    // Spheres of the first rings reach into the empty hole; their porosity (and so the
    // (1 − n) factor of the stress) is measured on the sphere ∩ rock (docs/physics.md §5 "near-wall
    // bias", option `clip_to_flow_domain`).
    let opts = MeasureOptions {
        clip_to_flow_domain: Some(FlowDomain {
            axis: spec.axis,
            r_inner: hole,
            r_outer: f64::INFINITY,
            z_min: f64::NEG_INFINITY,
            z_max: f64::INFINITY,
        }),
        ..MeasureOptions::default()
    };
    let set = MeasureSet::new(spheres.clone(), opts);
    let p = &spec.sim.particles;
    let view = ParticleView {
        pos: &p.pos,
        vel: &p.vel,
        radius: &p.radius,
    };
    let m = set.evaluate(
        &view,
        &spec.sim.contact_samples(),
        &spec.sim.wall_contact_samples(),
    );
    let t = spec.sim.time();
    let mut prof = RingProfile {
        time_s: t,
        ..Default::default()
    };
    for (i, &r) in radii.iter().enumerate() {
        let (mut sr, mut st, mut n, mut pr) = (0.0, 0.0, 0, 0.0);
        for k in 0..12 {
            let j = i * 12 + k;
            if let Some(sig) = m[j].stress {
                if let Some(cs) = cylindrical_components(-sig, spheres[j].centre, spec.axis) {
                    sr += cs.rr;
                    st += cs.tt;
                    n += 1;
                }
            }
            if let Some(c) = c {
                pr += c.field.pressure_at(&c.grid, spheres[j].centre);
            }
        }
        if n == 0 {
            continue;
        }
        let (sr, st, pr) = (sr / n as f64 / 1e6, st / n as f64 / 1e6, pr / 12.0 / 1e6);
        prof.r_mm.push(r * 1e3);
        prof.sigma_r_mpa.push(sr);
        prof.sigma_theta_mpa.push(st);
        extra.ring_lines.push(format!(
            "{},{},{},{},{}",
            fmt(t),
            fmt(r * 1e3),
            fmt(sr),
            fmt(st),
            fmt(pr)
        ));
    }
    Some(prof)
}

fn block_lines(c: &Coupled, extra: &mut RunExtra) {
    let g = &c.grid;
    let t = c.spec.sim.time();
    let counts = count_per_block(c);
    for (b, count) in counts.iter().enumerate() {
        let [i, j, k] = g.block_ijk(b);
        let ctr = g.block_centre(b);
        let (r, th, z) = g.cylindrical(ctr);
        let nodes = g.block_nodes(b);
        let p = nodes.iter().map(|&n| c.field.nodal[n]).sum::<f64>() / 8.0;
        extra.block_lines.push(format!(
            "{},{i},{j},{k},{},{},{},{},{},{},{}",
            fmt(t),
            fmt(r * 1e3),
            fmt(th.to_degrees()),
            fmt(z * 1e3),
            fmt(p / 1e6),
            fmt(g.permeability[b] / crate::units::DARCY),
            fmt(g.porosity[b]),
            count
        ));
    }
}

fn count_per_block(c: &Coupled) -> Vec<u32> {
    let mut n = vec![0u32; c.grid.n_blocks()];
    for x in &c.spec.sim.particles.pos {
        if let Some(b) = c.grid.block_containing(*x) {
            n[b] += 1;
        }
    }
    n
}

/// Azimuth of σ'H from +x (degrees): the x walls carry `sigma_x_mpa`, the y walls
/// `sigma_y_mpa`, so σ'H is along x (0°) unless the y walls carry more (90°). Cylinders and
/// equal stresses have no preferred axis; 0° is used.
pub fn sigma_h_max_azimuth_deg(scn: &Scenario) -> f64 {
    match scn.specimen.shape {
        ShapeKind::Box if scn.loading.sigma_y_mpa > scn.loading.sigma_x_mpa => 90.0,
        _ => 0.0,
    }
}

/// The gap that ends a sector's failed zone ([`HoleFrame::depth_gap_mm`]): two mean ball
/// diameters, 2 (r_min + r_max). A connected failed zone has cracks at about every ball
/// contact, a ball diameter apart at most; two diameters allow one unbroken ball between.
pub fn depth_gap_mm(scn: &Scenario) -> f64 {
    2.0 * (scn.specimen.r_min_mm + scn.specimen.r_max_mm)
}

/// The hole as the metrics see it: axis `center` and radius (m) with the scenario's σ_H
/// direction and depth gap.
fn hole_frame(scn: &Scenario, center: DVec2, hole_radius: f64) -> HoleFrame {
    HoleFrame::new(center.to_array(), hole_radius, sigma_h_max_azimuth_deg(scn))
        .with_depth_gap_mm(depth_gap_mm(scn))
}

fn breakout_metrics(
    spec: &Specimen,
    scn: &Scenario,
    c: Option<&Coupled>,
    ring: Option<&RingProfile>,
) -> crate::output::breakout::BreakoutMetrics {
    let t0 = spec.drill_time.unwrap_or(0.0);
    let breaks: Vec<BreakPoint> = spec
        .sim
        .breaks
        .iter()
        .filter(|b| b.time >= t0 && b.mode != BreakMode::Removal)
        .map(BreakPoint::from)
        .collect();
    let p = &spec.sim.particles;
    let balls: Vec<(DVec3, f64)> = p
        .pos
        .iter()
        .copied()
        .zip(p.radius.iter().copied())
        .collect();
    let series: Vec<SeriesRow> = c
        .map(|c| {
            c.state
                .records
                .iter()
                .map(|r| SeriesRow {
                    time_s: r.time_s,
                    load_step: r.load_step as u32,
                    produced_mass_g: r.produced_mass_g,
                    produced_count: r.produced_count,
                    sanding_rate_g_s: r.sanding_rate_g_s,
                    bonds_broken_tension: r.bonds_broken_tension,
                    bonds_broken_shear: r.bonds_broken_shear,
                    dt_s: r.dt_s,
                })
                .collect()
        })
        .unwrap_or_default();
    compute(&MetricsInput {
        hole: hole_frame(scn, spec.axis, spec.hole_radius.unwrap_or(0.0)),
        breaks: &breaks,
        balls: &balls,
        ring,
        series: &series,
        onset: OnsetCriterion::default(),
    })
}

fn breakout_line(c: &Coupled, scn: &Scenario, ring: Option<&RingProfile>, extra: &mut RunExtra) {
    let m = breakout_metrics(&c.spec, scn, Some(c), ring);
    let row = BreakoutRow::new(c.spec.sim.time(), c.state.load_step as u32, &m);
    let o = |v: Option<f64>| v.map(fmt).unwrap_or_default();
    extra.breakout_lines.push(format!(
        "{},{},{},{}",
        fmt(row.time_s),
        row.load_step,
        breakout_break_fields(&m),
        o(m.plastic_width_mm),
    ));
}

/// The columns of a `breakout.csv` row that come from the breaks alone, from `n_breaks` to
/// `depth_ratio_h_H` ([`reanalyse`] re-writes these).
fn breakout_break_fields(m: &crate::output::breakout::BreakoutMetrics) -> String {
    let o = |v: Option<f64>| v.map(fmt).unwrap_or_default();
    format!(
        "{},{},{},{},{},{}",
        m.n_breaks,
        fmt(m.failed_zone_depth_max_mm),
        fmt(m.failed_zone_depth_mean_mm),
        o(m.breakout_azimuth_deg),
        o(m.breakout_width_deg),
        fmt(m.depth_ratio_h_big_h),
    )
}

fn balls_frame(spec: &Specimen) -> BallsFrame {
    let p = &spec.sim.particles;
    BallsFrame {
        id: p.id.clone(),
        pos: p.pos.clone(),
        radius: p.radius.clone(),
        vel: p.vel.clone(),
        bond_count: spec.sim.bond_counts(),
        produced: vec![false; p.len()],
    }
}

fn write_vtk(vtk: &mut VtkSeries, c: &Coupled, extra: &mut RunExtra) -> Result<(), RunError> {
    let f = extra.vtk_frames;
    let t = c.spec.sim.time();
    let balls = balls_frame(&c.spec);
    vtk.write_balls(f, t, &balls)?;
    let bonds = BondsFrame {
        pairs: c
            .spec
            .sim
            .bonds()
            .iter()
            .filter(|b| b.is_intact())
            .map(|b| [b.a, b.b])
            .collect(),
    };
    vtk.write_bonds(f, t, &balls, &bonds)?;
    let breaks: Vec<BreakPoint> = c.spec.sim.breaks.iter().map(BreakPoint::from).collect();
    vtk.write_breaks(f, t, &breaks)?;
    let grid = GridFrame::from_grid(&c.grid, &c.field.nodal, &count_per_block(c))?;
    vtk.write_grid(f, t, &grid)?;
    extra.vtk_frames += 1;
    Ok(())
}

fn summary(
    scn: &Scenario,
    spec: &Specimen,
    c: Option<&Coupled>,
    extra: &RunExtra,
    wall: f64,
    ring: Option<&RingProfile>,
) -> RunSummary {
    let sim = &spec.sim;
    let (pre, flow, count, pre_t, pre_s) = match c {
        Some(c) => (
            c.state.preflow.produced_mass,
            c.state.produced_mass,
            c.state.produced.iter().filter(|g| !g.preflow).count() as u64,
            c.state.preflow.bonds_tension,
            c.state.preflow.bonds_shear,
        ),
        None => (0.0, 0.0, 0, sim.broken().tension, sim.broken().shear),
    };
    let stages = c.map(|c| StageSeconds::new(&c.times, &c.spec.sim.times));
    let mut counts = c.map_or(Vec::new(), |c| c.sphere_counts());
    counts.sort_unstable();
    RunSummary {
        name: scn.run.name.clone(),
        version: env!("CARGO_PKG_VERSION").into(),
        seed: scn.run.seed,
        initial_mass_g: spec.initial_mass * 1e3,
        drilled_mass_g: spec.drilled_mass * 1e3,
        produced_mass_g: flow * 1e3,
        produced_mass_preflow_g: pre * 1e3,
        remaining_mass_g: spec.remaining_mass() * 1e3,
        produced_count: count,
        bonds_broken_tension: sim.broken().tension - pre_t,
        bonds_broken_shear: sim.broken().shear - pre_s,
        bonds_broken_tension_preflow: pre_t,
        bonds_broken_shear_preflow: pre_s,
        flow_iterations: c.map_or(0, |c| c.state.iteration),
        simulated_time_s: sim.time(),
        dt_s: sim.dt(),
        damping: sim.params.local_damping,
        wall_time_s: wall,
        balls: sim.particles.len(),
        drill_time_s: spec.drill_time,
        flow_start_time_s: c.map(|c| c.state.flow_start_time),
        flow_wall_time_s: Some(extra.flow_wall_time),
        flow_steps: Some(extra.flow_steps),
        flow_stage_seconds: stages,
        sphere_balls_min: counts.first().copied(),
        sphere_balls_median: (!counts.is_empty()).then(|| {
            let n = counts.len();
            0.5 * (counts[(n - 1) / 2] + counts[n / 2]) as f64
        }),
        metrics: breakout_metrics(spec, scn, c, ring),
    }
}

fn finish(scn: &Scenario, dir: &Path, s: &RunSummary, log: &Log) -> Result<(), RunError> {
    let p = dir.join("summary.json");
    write_atomic(&p, s.to_json().as_bytes()).map_err(io(&p))?;
    if scn.output.figures {
        figures(scn, dir)?;
    }
    log.line(&format!(
        "[done] produced {:.4} g (pre-flow {:.4} g), bonds broken {} T / {} S, {:.1} s; outputs in {}",
        s.produced_mass_g,
        s.produced_mass_preflow_g,
        s.bonds_broken_tension,
        s.bonds_broken_shear,
        s.wall_time_s,
        dir.display()
    ));
    Ok(())
}

/// The hole axis (x, y) (m) of a scenario's specimen: the centre of a box, the origin of a
/// cylinder (as [`crate::specimen`] places them).
fn hole_axis(scn: &Scenario) -> DVec2 {
    match scn.specimen.shape {
        ShapeKind::Box => {
            DVec2::new(0.5 * scn.specimen.size_x_mm, 0.5 * scn.specimen.size_y_mm) * 1e-3
        }
        ShapeKind::Cylinder => DVec2::ZERO,
    }
}

/// The hole frame of a run folder's scenario, for metrics and figures re-made from files.
fn file_hole_frame(scn: &Scenario) -> HoleFrame {
    hole_frame(scn, hole_axis(scn), scn.loading.hole_radius_mm * 1e-3)
}

/// Every tension and shear break of a run folder's `breaks.csv`, from preparation on
/// (removal events are not breaks of the rock). A mode other than `tension`, `shear` or
/// `removal` is refused, naming the file and the row.
pub(crate) fn read_all_breaks(dir: &Path) -> Result<Vec<BreakPoint>, RunError> {
    use crate::output::table::read_csv;
    #[derive(Deserialize)]
    struct Br {
        time_s: f64,
        x_mm: f64,
        y_mm: f64,
        z_mm: f64,
        mode: String,
    }
    let path = dir.join("breaks.csv");
    let br: Vec<Br> = read_csv(&path)?;
    let mut out = Vec::with_capacity(br.len());
    for (i, b) in br.iter().enumerate() {
        let mode = match b.mode.as_str() {
            "tension" => BreakMode::Tension,
            "shear" => BreakMode::Shear,
            "removal" => continue,
            m => {
                return Err(RunError::Refused(format!(
                    "{}: row {}: mode \"{m}\" is not tension, shear or removal",
                    path.display(),
                    i + 2
                )))
            }
        };
        out.push(BreakPoint {
            time: b.time_s,
            pos: DVec3::new(b.x_mm, b.y_mm, b.z_mm) * 1e-3,
            mode,
        });
    }
    Ok(out)
}

/// Equal to 1e-9 relative: `breaks.csv` keeps positions in mm as decimal text, so a metric
/// re-made from it can differ from the run's own in the last digits.
fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// The same figure up to [`close`] numbers.
trait SameFigure {
    fn same(&self, other: &Self) -> bool;
}

impl SameFigure for f64 {
    fn same(&self, other: &Self) -> bool {
        close(*self, *other)
    }
}

impl SameFigure for Option<f64> {
    fn same(&self, other: &Self) -> bool {
        match (self, other) {
            (Some(a), Some(b)) => close(*a, *b),
            (a, b) => a == b,
        }
    }
}

impl SameFigure for Vec<f64> {
    fn same(&self, other: &Self) -> bool {
        self.len() == other.len() && self.iter().zip(other).all(|(a, b)| close(*a, *b))
    }
}

impl SameFigure for usize {
    fn same(&self, other: &Self) -> bool {
        self == other
    }
}

impl SameFigure for crate::output::breakout::AngularDistribution {
    fn same(&self, other: &Self) -> bool {
        self == other
    }
}

/// Brings the metrics that come from the broken bonds alone in `old` to `new`'s, keeping
/// every value that is the [`SameFigure`]; the ellipse, plastic width and onset need the
/// balls, the rings or the series, which a run folder holds only in part, and are kept.
/// Returns whether a value changed.
fn renew_break_metrics(old: &mut BreakoutMetrics, new: BreakoutMetrics) -> bool {
    fn renew<T: SameFigure>(old: &mut T, new: T, changed: &mut bool) {
        if !old.same(&new) {
            *old = new;
            *changed = true;
        }
    }
    let mut c = false;
    renew(&mut old.n_breaks, new.n_breaks, &mut c);
    renew(
        &mut old.failed_zone_depth_mm,
        new.failed_zone_depth_mm,
        &mut c,
    );
    renew(
        &mut old.failed_zone_depth_max_mm,
        new.failed_zone_depth_max_mm,
        &mut c,
    );
    renew(
        &mut old.failed_zone_depth_mean_mm,
        new.failed_zone_depth_mean_mm,
        &mut c,
    );
    renew(
        &mut old.angular_distribution,
        new.angular_distribution,
        &mut c,
    );
    renew(
        &mut old.breakout_azimuth_deg,
        new.breakout_azimuth_deg,
        &mut c,
    );
    renew(
        &mut old.breakout_axis_strength,
        new.breakout_axis_strength,
        &mut c,
    );
    renew(&mut old.breakout_width_deg, new.breakout_width_deg, &mut c);
    renew(
        &mut old.breakout_azimuth_counts_deg,
        new.breakout_azimuth_counts_deg,
        &mut c,
    );
    renew(
        &mut old.breakout_axis_strength_counts,
        new.breakout_axis_strength_counts,
        &mut c,
    );
    renew(
        &mut old.breakout_width_counts_deg,
        new.breakout_width_counts_deg,
        &mut c,
    );
    renew(
        &mut old.depth_ratio_h_big_h,
        new.depth_ratio_h_big_h,
        &mut c,
    );
    renew(
        &mut old.breaks_near_sigma_h,
        new.breaks_near_sigma_h,
        &mut c,
    );
    renew(
        &mut old.breaks_near_sigma_big_h,
        new.breaks_near_sigma_big_h,
        &mut c,
    );
    renew(&mut old.v_shape_ratio, new.v_shape_ratio, &mut c);
    c
}

/// Re-computes the metrics that come from the broken bonds alone (failed-zone depth,
/// breakout direction and width, depth ratio, angular and V-shape counts) for a finished run
/// folder, from its `breaks.csv`, with the definitions of this build, and re-writes them in
/// `summary.json` and in every row of `breakout.csv` (each row from the breaks up to its
/// time). The other figures are kept, and so is every value that equals the re-made one to
/// `close`: for a folder written by this build nothing changes, while the runs of older
/// builds are brought up to date when a definition changes (`sanding reproduce`, which
/// calls this before it writes its report). Returns whether a file changed.
pub fn reanalyse(scn: &Scenario, dir: &Path) -> Result<bool, RunError> {
    let folder = RunFolder::open(dir)?;
    let mut summary = folder.summary()?;
    let breaks = folder.breaks_since_drilling()?;
    let metrics = |upto: f64| break_metrics(scn, &breaks, upto);
    let mut changed = renew_break_metrics(&mut summary.metrics, metrics(f64::INFINITY));
    if changed {
        let sp = dir.join("summary.json");
        write_atomic(&sp, summary.to_json().as_bytes()).map_err(io(&sp))?;
    }
    // breakout.csv: keep time, load step and plastic width; re-make the columns between.
    let bp = dir.join("breakout.csv");
    if let Ok(old) = std::fs::read_to_string(&bp) {
        let mut out = String::with_capacity(old.len());
        let mut csv_changed = false;
        for (i, line) in old.lines().enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            if i == 0 || f.len() != 9 {
                out.push_str(line);
            } else {
                let t: f64 = f[0].parse().map_err(|_| {
                    RunError::Refused(format!("{}: line {}: bad time_s", bp.display(), i + 1))
                })?;
                // The row was written at the end of its iteration: the breaks of its steps,
                // not those of the next step, which carry `t` itself.
                let fields = breakout_break_fields(&metrics(folder.before(t)));
                let same = fields.split(',').zip(&f[2..8]).all(|(a, b)| {
                    a == *b
                        || matches!((a.parse::<f64>(), b.parse::<f64>()),
                        (Ok(x), Ok(y)) if close(x, y))
                });
                if same {
                    out.push_str(line);
                } else {
                    out.push_str(&format!("{},{},{},{}", f[0], f[1], fields, f[8]));
                    csv_changed = true;
                }
            }
            out.push('\n');
        }
        if csv_changed {
            write_atomic(&bp, out.as_bytes()).map_err(io(&bp))?;
            changed = true;
        }
    }
    Ok(changed)
}

/// The break-derived metrics of `breaks` (since drilling) up to simulated time `upto` (s).
pub(crate) fn break_metrics(scn: &Scenario, breaks: &[BreakPoint], upto: f64) -> BreakoutMetrics {
    let b: Vec<BreakPoint> = breaks.iter().filter(|b| b.time <= upto).cloned().collect();
    compute(&MetricsInput {
        hole: file_hole_frame(scn),
        breaks: &b,
        balls: &[],
        ring: None,
        series: &[],
        onset: OnsetCriterion::default(),
    })
}

/// Draws every figure of a run folder from its written files (`sanding plot DIR`).
pub fn figures(scn: &Scenario, dir: &Path) -> Result<Vec<PathBuf>, RunError> {
    use crate::output::table::ring_profiles;
    let folder = RunFolder::open(dir)?;
    let series = folder.series()?;
    let breaks = folder.breaks()?;
    // Without a drilling time (older folders) nothing is called preparation.
    let drill = folder.summary().ok().and_then(|s| s.drill_time_s);
    let phases = drill.map(|drill_start_s| BreakPhases {
        drill_start_s,
        flow_start_s: folder.flow_start_time_s().unwrap_or(f64::INFINITY),
    });
    let hole = scn.loading.hole_radius_mm * 1e-3;
    let axis = hole_axis(scn);
    let ring_rows = folder.rings().unwrap_or_default();
    let rings = ring_profiles(&ring_rows);
    let height = match scn.specimen.shape {
        ShapeKind::Box => scn.specimen.size_z_mm,
        ShapeKind::Cylinder => scn.specimen.height_mm,
    } * 1e-3;
    let half = match scn.specimen.shape {
        ShapeKind::Box => 0.5 * scn.specimen.size_x_mm.min(scn.specimen.size_y_mm),
        ShapeKind::Cylinder => scn.specimen.radius_mm,
    };
    let grid_frame = if scn.flow.enabled {
        let mut fp = scn.coupling().flow;
        fp.r_inner = hole;
        fp.center = axis.to_array();
        fp.height = height;
        let rows = folder.blocks().unwrap_or_default();
        // The last iteration's rows only.
        let last = rows.last().map_or(0.0, |r| r.time_s);
        let rows: Vec<_> = rows.into_iter().filter(|r| r.time_s == last).collect();
        crate::flow::Grid::new(&fp).ok().and_then(|g| {
            let geo = GridFrame::geometry(&g);
            crate::output::table::grid_from_blocks(&geo, &rows).ok()
        })
    } else {
        None
    };
    let figs = dir.join("figures");
    std::fs::create_dir_all(&figs).map_err(io(&figs))?;
    let ring = rings.last();
    // With flow, the TWC figure compares total stresses: the rings' effective
    // stress plus the pore pressure at each ring (β = 1), against Risnes with P0 and both
    // readings of the outer stress (the servo wall applies σ', so "effective" is ours).
    let twc = scn.specimen.shape == ShapeKind::Cylinder;
    let p0_mpa = match scn.schedule.first() {
        Some(st) if scn.flow.enabled && twc => st.p0_mpa,
        _ => 0.0,
    };
    let ring_total = ring.filter(|_| p0_mpa > 0.0).map(|r| {
        let mut tot = r.clone();
        let rows: Vec<_> = ring_rows.iter().filter(|x| x.time_s == r.time_s).collect();
        for (i, rr) in tot.r_mm.iter().enumerate() {
            if let Some(x) = rows.iter().find(|x| x.r_mm == *rr) {
                tot.sigma_r_mpa[i] += x.pressure_mpa;
                tot.sigma_theta_mpa[i] += x.pressure_mpa;
            }
        }
        tot
    });
    let ring = ring_total.as_ref().or(ring);
    // Risnes with Table 1's strength (the paper's comparison), the outer stress read as
    // effective (what the servo wall applies) and, with flow, also as total (docs/physics.md §7.1).
    let readings: &[(crate::analytical::OuterStress, &str)] = if p0_mpa > 0.0 {
        &[
            (
                crate::analytical::OuterStress::Effective,
                "outer σ effective",
            ),
            (crate::analytical::OuterStress::Total, "outer σ total"),
        ]
    } else {
        &[(crate::analytical::OuterStress::Effective, "")]
    };
    let risnes: Vec<AnalyticalCurves> = readings
        .iter()
        .filter(|_| twc && ring.is_some())
        .filter_map(|&(outer_stress, reading)| {
            let input = crate::analytical::RisnesInput {
                sigma: scn.loading.sigma_r_mpa * 1e6,
                outer_stress,
                p0: p0_mpa * 1e6,
                ri: hole,
                ro: scn.specimen.radius_mm * 1e-3,
                height,
                ..Default::default()
            };
            let (sigma_r, sigma_theta) =
                crate::output::plot::risnes_curves(&input.solve().ok()?, 200);
            Some(AnalyticalCurves {
                name: if reading.is_empty() {
                    "Risnes et al. (1982)".into()
                } else {
                    format!("Risnes, {reading}")
                },
                sigma_r,
                sigma_theta,
            })
        })
        .collect();
    let f = RunFigures {
        series: &series,
        breaks: &breaks,
        phases,
        hole: file_hole_frame(scn),
        z_range: (0.0, height),
        crack_half_extent_mm: half,
        grid: grid_frame.as_ref().map(|g| (g, 0)),
        ring: ring.map(|r| (r, risnes)),
        title: scn.run.name.clone(),
    };
    Ok(draw_all(&figs, &f)?)
}
