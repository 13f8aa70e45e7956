//! The run driver behind `sanding run` and `sanding resume`: prepares the specimen, runs
//! the coupled stage, writes every output atomically after each flow iteration
//! ([`super::record`]), checkpoints at an interval and when its [`Cancel`] token is set
//! ([`super::checkpoint`]), and resumes bit-identically. It holds the folder's lock for the
//! whole run, and neither installs signal handlers nor exits the process: the command line
//! does both.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Instant;

use super::checkpoint::{self, Checkpoint, Which};
use super::record::{
    breakout_metrics, measure_rings, push_blocks, push_breakout, specimen_log, write_tables,
    write_vtk, RunRecords,
};
use super::{Scenario, ScenarioError};
use crate::cancel::Cancel;
use crate::coupling::Coupled;
use crate::domain::comm::{Alone, Comm};
use crate::fsutil::write_atomic;
use crate::output::vtk::VtkSeries;
use crate::output::RingProfile;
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
    /// The error of another rank, which stopped this one at the same point.
    #[error("on another rank: {0}")]
    Remote(String),
    #[error("interrupted at flow iteration {iteration}; the state is saved: resume with `sanding resume {}`", dir.display())]
    Interrupted { iteration: u64, dir: PathBuf },
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

pub(crate) fn io(path: &Path) -> impl Fn(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// The default of [`RunOptions::reorder_every`]: a generated specimen's balls sit in memory
/// in creation order, at random places in space; re-sorting them at every 10th rebuild
/// makes the paper-size block's flow-off stepping about 1.5 times as fast, for a re-sort
/// whose cost is lost in the noise (docs/performance.md "Memory order").
pub const REORDER_EVERY: u32 = 10;

/// How to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Stop (with a checkpoint, as on a cancel request) after this many flow iterations in
    /// total.
    pub stop_after_iterations: Option<u64>,
    /// No progress bar or log lines of the driver on the terminal (the preparation stages
    /// follow the `SANDING_QUIET` environment variable).
    pub quiet: bool,
    /// Folder of prepared specimens ([`super::cache`]): a run whose seed, material, specimen
    /// and loading match an entry starts from it instead of preparing; one that does not
    /// stores its drilled specimen there. `None`: always prepare, store nothing.
    pub specimen_cache: Option<PathBuf>,
    /// The stop request: once set, the run checkpoints at the end of the current flow
    /// iteration and returns [`RunError::Interrupted`]. The driver marks the token
    /// checkpointable while it is in the flow stage.
    pub cancel: Cancel,
    /// Which checkpoint `resume` continues from.
    pub checkpoint: Which,
    /// `run` into a folder that holds an unfinished run without a checkpoint (one stopped
    /// during preparation): clear it and start afresh.
    pub force: bool,
    /// In the flow stage, re-sort the balls in memory at every `reorder_every`-th
    /// neighbour-list rebuild (0: never), for cache locality as balls move and leave.
    /// Every output is the same for any value (docs/physics.md §1.6).
    pub reorder_every: u32,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            stop_after_iterations: None,
            quiet: false,
            specimen_cache: None,
            cancel: Cancel::default(),
            checkpoint: Which::default(),
            force: false,
            reorder_every: REORDER_EVERY,
        }
    }
}

/// The driver's lines on the terminal: above the progress bar when there is one.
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

fn available_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Runs a scenario into `out`, which must not hold a previous run. A sweep runs each case
/// into `out/KEY=VALUE/` and returns the last summary.
pub fn run(scn: &Scenario, out: &Path, opts: &RunOptions) -> Result<RunSummary, RunError> {
    run_on(scn, out, opts, &(Rc::new(Alone) as Rc<dyn Comm>))
}

/// [`run`] on the ranks of `comm` (docs/mpi.md): every rank calls it with the same
/// arguments. Rank 0 checks, locks and writes the folder; the specimen's preparation
/// ([`crate::specimen::ranks`]) and the flow stage ([`Coupled::split`]) are split between the
/// ranks; every output is that of one process, byte for byte. An error on any rank stops
/// every rank.
pub fn run_on(
    scn: &Scenario,
    out: &Path,
    opts: &RunOptions,
    comm: &Rc<dyn Comm>,
) -> Result<RunSummary, RunError> {
    scn.validate()?;
    let root = comm.rank() == 0;
    if scn.is_multi() {
        settle(
            &**comm,
            if root {
                (|| {
                    refuse_non_empty(out, false)?;
                    std::fs::create_dir_all(out).map_err(io(out))?;
                    let sp = out.join("scenario.toml");
                    write_atomic(&sp, scn.to_toml().as_bytes()).map_err(io(&sp))
                })()
            } else {
                Ok(())
            },
        )?;
        let mut last = None;
        for (sub, case) in scn.expand()? {
            last = Some(run_on(&case, &out.join(sub), opts, comm)?);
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
    let _lock = settle(
        &**comm,
        if root {
            (|| {
                refuse_non_empty(out, opts.force)?;
                std::fs::create_dir_all(out).map_err(io(out))?;
                let lock = lock_folder(out)?;
                if opts.force {
                    clear_unfinished(out)?;
                }
                let sp = out.join("scenario.toml");
                write_atomic(&sp, scn.to_toml().as_bytes()).map_err(io(&sp))?;
                Ok(Some(lock))
            })()
        } else {
            Ok(None)
        },
    )?;
    drive(scn, out, None, opts, comm)
}

/// Every rank's result of a step only some ranks do: an error on any rank is returned on
/// every rank (elsewhere as [`RunError::Remote`], with the lowest failing rank's message).
fn settle<T>(comm: &dyn Comm, r: Result<T, RunError>) -> Result<T, RunError> {
    settle_flag(comm, r, false).map(|(t, _)| t)
}

/// [`settle`], and whether any rank raised `flag` (one collective for both).
fn settle_flag<T>(
    comm: &dyn Comm,
    r: Result<T, RunError>,
    flag: bool,
) -> Result<(T, bool), RunError> {
    if comm.size() == 1 {
        return r.map(|t| (t, flag));
    }
    let mut msg = vec![flag as u8];
    if let Err(e) = &r {
        msg.extend_from_slice(e.to_string().as_bytes());
    }
    let all = comm.all_to_all(&vec![msg; comm.size()]);
    let any = all.iter().any(|m| m[0] == 1);
    match r {
        Err(e) => Err(e),
        Ok(t) => match all.iter().find(|m| m.len() > 1) {
            Some(m) => Err(RunError::Remote(
                String::from_utf8_lossy(&m[1..]).into_owned(),
            )),
            None => Ok((t, any)),
        },
    }
}

/// Rank 0's `make()` on every rank, as bytes (its error stops every rank).
fn from_root(
    comm: &dyn Comm,
    make: impl FnOnce() -> Result<Vec<u8>, RunError>,
) -> Result<Vec<u8>, RunError> {
    let mine = if comm.rank() == 0 {
        make()
    } else {
        Ok(Vec::new())
    };
    if comm.size() == 1 {
        return mine;
    }
    let mut bytes = match &mine {
        Ok(b) => [&[0u8][..], b].concat(),
        Err(e) => [&[1u8][..], e.to_string().as_bytes()].concat(),
    };
    comm.broadcast(0, &mut bytes);
    match (mine, bytes[0]) {
        (Err(e), _) => Err(e),
        (Ok(_), 1) => Err(RunError::Remote(
            String::from_utf8_lossy(&bytes[1..]).into_owned(),
        )),
        (Ok(_), _) => Ok(bytes.split_off(1)),
    }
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

/// Refuses a non-empty `out`, saying what it holds and what to do. With `force`, a folder
/// holding an unfinished run without a checkpoint (stopped during preparation) is let
/// through, to be cleared once its lock is held.
fn refuse_non_empty(out: &Path, force: bool) -> Result<(), RunError> {
    // A folder holding only a lock (one cleared by `clear_unstarted`) counts as empty.
    if !out.exists()
        || std::fs::read_dir(out)
            .map_err(io(out))?
            .all(|e| e.is_ok_and(|e| e.file_name() == ".lock"))
    {
        return Ok(());
    }
    let d = out.display();
    let (newest, previous) = checkpoint::paths(out);
    let has_checkpoint = newest.exists() || previous.exists();
    let is_run = out.join("scenario.toml").exists();
    if force && is_run && !has_checkpoint && !out.join("summary.json").exists() {
        return Ok(());
    }
    Err(RunError::Refused(if out.join("summary.json").exists() {
        format!("refusing to write into {d}: it holds a finished run; choose another --out")
    } else if has_checkpoint {
        format!(
            "refusing to write into {d}: it holds an unfinished run with a checkpoint; continue \
             it with `sanding resume {d}`, or choose another --out"
        )
    } else if is_run {
        format!(
            "refusing to write into {d}: it holds a run that stopped before its first \
             checkpoint; start it again with `--force`, or delete the folder"
        )
    } else {
        format!("refusing to write into {d}: it is not empty and not a run folder; choose another --out")
    }))
}

/// Removes everything but the lock from a run folder that stopped before its first
/// checkpoint (`run --force`).
fn clear_unfinished(dir: &Path) -> Result<(), RunError> {
    for e in std::fs::read_dir(dir).map_err(io(dir))? {
        let e = e.map_err(io(dir))?;
        if e.file_name() == ".lock" {
            continue;
        }
        let p = e.path();
        if p.is_dir() {
            std::fs::remove_dir_all(&p).map_err(io(&p))?;
        } else {
            std::fs::remove_file(&p).map_err(io(&p))?;
        }
    }
    Ok(())
}

/// Clears a run folder that stopped before its first checkpoint, under its lock: a folder
/// another process is writing is refused, not removed, and one holding a checkpoint or a
/// finished run is refused too. The lock file stays; `run` then takes the folder as empty.
pub(crate) fn clear_unstarted(dir: &Path) -> Result<(), RunError> {
    let (newest, previous) = checkpoint::paths(dir);
    if newest.exists() || previous.exists() || dir.join("summary.json").exists() {
        return Err(RunError::Refused(format!(
            "{}: holds a checkpoint or a finished run; it is not cleared",
            dir.display()
        )));
    }
    let _lock = lock_folder(dir)?;
    clear_unfinished(dir)
}

/// Continues the run in `dir` from its last checkpoint (for a sweep: every unfinished case).
pub fn resume(dir: &Path, opts: &RunOptions) -> Result<RunSummary, RunError> {
    resume_on(dir, opts, &(Rc::new(Alone) as Rc<dyn Comm>))
}

/// [`resume`] on the ranks of `comm`, as [`run_on`]: a run checkpointed on any number of
/// ranks continues on any other.
pub fn resume_on(
    dir: &Path,
    opts: &RunOptions,
    comm: &Rc<dyn Comm>,
) -> Result<RunSummary, RunError> {
    let root = comm.rank() == 0;
    let text = from_root(&**comm, || {
        RunFolder::open(dir)?;
        let p = dir.join("scenario.toml");
        std::fs::read(&p).map_err(io(&p))
    })?;
    let scn = Scenario::from_toml(&String::from_utf8_lossy(&text))
        .map_err(|e| RunError::Refused(format!("{}: {e}", dir.join("scenario.toml").display())))?;
    if scn.is_multi() {
        let mut last = None;
        for (sub, case) in scn.expand()? {
            let d = dir.join(&sub);
            // What rank 0 finds: 0 finished, 1 to resume, 2 to run afresh.
            let what = from_root(&**comm, || {
                let (newest, previous) = checkpoint::paths(&d);
                Ok(vec![if d.join("summary.json").exists() {
                    0
                } else if newest.exists() || previous.exists() {
                    1
                } else {
                    if d.exists() {
                        clear_unstarted(&d)?;
                    }
                    2
                }])
            })?;
            last = Some(match what[0] {
                0 => continue,
                1 => resume_on(&d, opts, comm)?,
                _ => run_on(&case, &d, opts, comm)?,
            });
        }
        return last.ok_or_else(|| RunError::Refused("every case of the sweep is finished".into()));
    }
    let _lock = settle(
        &**comm,
        if root {
            lock_folder(dir).map(Some)
        } else {
            Ok(None)
        },
    )?;
    let ck = if comm.size() == 1 {
        checkpoint::load(dir, opts.checkpoint)?
    } else {
        let bytes = from_root(&**comm, || {
            let c = checkpoint::load(dir, opts.checkpoint)?;
            Ok(postcard::to_allocvec(&c).expect("a checkpoint serialises"))
        })?;
        postcard::from_bytes(&bytes).expect("a checkpoint of this build")
    };
    drive(&scn, dir, Some(ck), opts, comm)
}

/// The drilled specimen of a scenario, as `sanding run` makes it before the flow: loaded from
/// `specimen.load_from`, taken from the specimen cache `cache` when it holds a match (and
/// stored there when it does not), or generated, bonded, loaded and drilled. `quiet`
/// silences the driver's lines (the preparation stages follow `SANDING_QUIET`).
pub fn prepare_specimen(
    scn: &Scenario,
    cache: Option<&Path>,
    quiet: bool,
) -> Result<Specimen, RunError> {
    scn.validate()?;
    prepare(scn, &Log { quiet, bar: None }, cache)
}

fn prepare(scn: &Scenario, log: &Log, cache: Option<&Path>) -> Result<Specimen, RunError> {
    prepare_on(scn, log, cache, &(Rc::new(Alone) as Rc<dyn Comm>))
}

/// [`prepare`] on every rank of `comm`: rank 0 reads a specimen file or the cache and sends
/// the specimen to all; otherwise every rank takes part in each stage ([`specimen::ranks`])
/// and rank 0 stores the result in the cache.
fn prepare_on(
    scn: &Scenario,
    log: &Log,
    cache: Option<&Path>,
    comm: &Rc<dyn Comm>,
) -> Result<Specimen, RunError> {
    let root = comm.rank() == 0;
    // The specimen file or the cache entry, read on rank 0 (empty: none there).
    let found = from_root(&**comm, || {
        if let Some(path) = &scn.specimen.load_from {
            log.line(&format!("[specimen] loading {path}"));
            return Ok(Specimen::load(Path::new(path))?.to_bytes());
        }
        let Some(dir) = cache else {
            return Ok(Vec::new());
        };
        let t = Instant::now();
        let Some(mut spec) = super::cache::lookup(dir, scn) else {
            return Ok(Vec::new());
        };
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
        Ok(spec.to_bytes())
    })?;
    if !found.is_empty() {
        return Ok(Specimen::from_bytes(&found)?);
    }
    let spec = settle(&**comm, prepare_fresh(scn, comm))?;
    if let Some(dir) = cache {
        let stored = if root {
            super::cache::store(dir, scn, &spec).map_err(io(dir))
        } else {
            Ok(())
        };
        settle(&**comm, stored)?;
    }
    Ok(spec)
}

/// The scenario's specimen generated, bonded, loaded and drilled, every stage's stepping
/// split over the ranks of `comm`.
fn prepare_fresh(scn: &Scenario, comm: &Rc<dyn Comm>) -> Result<Specimen, RunError> {
    let mut spec = specimen::generate_on(&scn.generation(), comm)?;
    let crit = scn.criterion();
    if !scn.specimen.bond_at_target_stress {
        specimen::bond(&mut spec, &scn.bonding())?;
    }
    specimen::load_on(
        &mut spec,
        &scn.loading(),
        scn.loading.servo_speed_m_s,
        &crit,
        comm,
    )?;
    if scn.specimen.bond_at_target_stress {
        specimen::bond(&mut spec, &scn.bonding())?;
    }
    if scn.loading.hole_radius_mm > 0.0 {
        specimen::drill_on(&mut spec, &scn.drilling(), comm)?;
    }
    Ok(spec)
}

fn drive(
    scn: &Scenario,
    dir: &Path,
    ck: Option<Checkpoint>,
    opts: &RunOptions,
    comm: &Rc<dyn Comm>,
) -> Result<RunSummary, RunError> {
    let root = comm.rank() == 0;
    let quiet = !root || opts.quiet || std::env::var_os("SANDING_QUIET").is_some();
    let mut log = Log { quiet, bar: None };
    let t0 = Instant::now();
    let (spec, coupling, mut rec) = match ck {
        Some(c) => {
            log.line(&format!("[resume] {}", dir.display()));
            (Specimen::from_bytes(&c.specimen)?, c.coupling, c.records)
        }
        None => {
            log.line(&format!("[run] {} → {}", scn.run.name, dir.display()));
            let cache = opts.specimen_cache.as_deref();
            let spec = prepare_on(scn, &log, cache, comm)?;
            let p = dir.join("specimen.log");
            let written = if root {
                write_atomic(&p, specimen_log(&spec).as_bytes()).map_err(io(&p))
            } else {
                Ok(())
            };
            settle(&**comm, written)?;
            (spec, None, RunRecords::default())
        }
    };
    let wall0 = rec.wall_time;

    if !scn.flow.enabled {
        // Dry run: the specimen after drilling and the pre-flow stage, on rank 0.
        return from_root_summary(&**comm, || {
            let mut spec = spec;
            if !rec.preparation_done {
                spec.sim.run(scn.loading.preflow_steps)?;
                rec.preparation_done = true;
            }
            let ring = measure_rings(&spec, scn, None, &mut rec);
            write_tables(scn, dir, &spec, None, &rec)?;
            let wall = wall0 + t0.elapsed().as_secs_f64();
            let summary = summary(scn, &spec, None, &rec, wall, ring.as_ref());
            finish(scn, dir, &summary, &log)?;
            Ok(summary)
        });
    }

    let mut c = match coupling {
        Some(state) => Coupled::restore(spec, state)?,
        None => Coupled::new(spec, scn.coupling(), scn.schedule())?,
    };
    if comm.size() > 1 {
        c.split(comm.clone())?;
    } else {
        c.spec.sim.set_reorder_every(opts.reorder_every);
    }
    if !rec.preparation_done {
        c.run_dry(scn.loading.preflow_steps)?;
    }
    rec.preparation_done = true;
    // From here a stop request is answered with a checkpoint, not lost work.
    opts.cancel.set_checkpointable(true);
    let result = flow(scn, dir, opts, &mut log, c, rec, t0, wall0, comm);
    opts.cancel.set_checkpointable(false);
    result
}

/// Rank 0's `make()`, a run's summary, on every rank ([`from_root`]).
fn from_root_summary(
    comm: &dyn Comm,
    make: impl FnOnce() -> Result<RunSummary, RunError>,
) -> Result<RunSummary, RunError> {
    if comm.size() == 1 {
        return make();
    }
    let bytes = from_root(comm, || make().map(|s| s.to_json().into_bytes()))?;
    serde_json::from_slice(&bytes)
        .map_err(|e| RunError::Remote(format!("rank 0's summary does not parse: {e}")))
}

/// The coupled iterations, from the state in `c` to the end of the schedule or a stop.
/// Every rank iterates; rank 0 writes.
#[allow(clippy::too_many_arguments)]
fn flow(
    scn: &Scenario,
    dir: &Path,
    opts: &RunOptions,
    log: &mut Log,
    mut c: Coupled,
    mut rec: RunRecords,
    t0: Instant,
    wall0: f64,
    comm: &Rc<dyn Comm>,
) -> Result<RunSummary, RunError> {
    let root = comm.rank() == 0;
    let quiet = log.quiet;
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
    let mut vtk = if root {
        Some(VtkSeries::open(dir.join("vtk"))?)
    } else {
        None
    };
    let mut last_ring = None;
    while !c.finished() {
        let tick = Instant::now();
        let cpu0 = crate::clock::process_cpu_seconds();
        // (`spec.sim` is stale on ranks other than 0; the records are not.)
        let steps0 = c
            .state
            .records
            .last()
            .map_or(c.spec.sim.steps(), |r| r.step);
        c.iterate()?;
        let last = *c
            .state
            .records
            .last()
            .expect("an iteration leaves a record");
        let sps = (last.step - steps0) as f64 / tick.elapsed().as_secs_f64();
        rec.flow_wall_time += tick.elapsed().as_secs_f64();
        rec.flow_steps += last.step - steps0;
        if let (Some(a), Some(b)) = (cpu0, crate::clock::process_cpu_seconds()) {
            rec.flow_cpu_time += b - a;
        }
        let it = c.state.iteration;
        let written = match &mut vtk {
            Some(vtk) => (|| {
                last_ring = measure_rings(&c.spec, scn, Some(&c), &mut rec);
                push_blocks(&c, &mut rec);
                push_breakout(&c, scn, last_ring.as_ref(), &mut rec);
                let every = scn.output.vtk_every;
                if (every > 0 && it.is_multiple_of(every)) || c.finished() {
                    write_vtk(vtk, &c, &mut rec)?;
                }
                write_tables(scn, dir, &c.spec, Some(&c), &rec)
            })(),
            None => Ok(()),
        };
        let elapsed_flow = last.time_s - c.state.flow_start_time;
        let msg = format!(
            "t {:.4} s, {:.0} steps/s, sand {:.3} g, bonds broken {} T / {} S, step {}",
            elapsed_flow,
            sps,
            last.produced_mass_g,
            last.bonds_broken_tension,
            last.bonds_broken_shear,
            last.load_step
        );
        match &log.bar {
            Some(b) => {
                b.set_position((1000.0 * elapsed_flow / total_time).min(1000.0) as u64);
                b.set_message(msg);
            }
            None => log.line(&format!("[flow] iteration {it}: {msg}")),
        }
        let stop = opts.stop_after_iterations.is_some_and(|n| it >= n);
        // A stop request on any rank stops every rank at this iteration.
        let ((), interrupted) = settle_flag(&**comm, written, opts.cancel.is_requested() || stop)?;
        if interrupted || it.is_multiple_of(scn.output.checkpoint_every.max(1)) || c.finished() {
            rec.wall_time = wall0 + t0.elapsed().as_secs_f64();
            let saved = if root {
                checkpoint::save(
                    dir,
                    &Checkpoint {
                        specimen: c.spec.to_bytes(),
                        coupling: Some(c.snapshot().clone()),
                        records: rec.clone(),
                    },
                )
            } else {
                Ok(())
            };
            settle(&**comm, saved)?;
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
    from_root_summary(&**comm, || {
        let summary = summary(
            scn,
            &c.spec,
            Some(&c),
            &rec,
            wall0 + t0.elapsed().as_secs_f64(),
            last_ring.as_ref(),
        );
        finish(scn, dir, &summary, log).map(|()| summary)
    })
}

fn summary(
    scn: &Scenario,
    spec: &Specimen,
    c: Option<&Coupled>,
    rec: &RunRecords,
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
        build: Some(crate::BUILD.into()),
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
        flow_wall_time_s: Some(rec.flow_wall_time),
        flow_steps: Some(rec.flow_steps),
        flow_cpu_time_s: crate::clock::process_cpu_seconds().map(|_| rec.flow_cpu_time),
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
        super::figures::figures(scn, dir)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `clear_unstarted` empties a folder stopped before its first checkpoint (but for its
    /// lock, after which a run takes it as empty), refuses one whose lock another writer
    /// holds, and never touches a checkpoint or a finished run.
    #[test]
    fn clearing_an_unstarted_folder_respects_locks_and_checkpoints() {
        let dir = std::env::temp_dir().join(format!("sanding-clear-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("vtk")).unwrap();
        std::fs::write(dir.join("scenario.toml"), "x").unwrap();
        let held = lock_folder(&dir).unwrap();
        let e = clear_unstarted(&dir).unwrap_err().to_string();
        assert!(e.contains("another sanding process"), "{e}");
        assert!(
            dir.join("scenario.toml").exists(),
            "refused, nothing removed"
        );
        drop(held);
        clear_unstarted(&dir).unwrap();
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, [".lock"]);
        refuse_non_empty(&dir, false).unwrap();
        for kept in ["checkpoint.prev.bin", "summary.json"] {
            std::fs::write(dir.join(kept), "x").unwrap();
            assert!(clear_unstarted(&dir).is_err(), "{kept}");
            assert!(dir.join(kept).exists(), "{kept}");
            std::fs::remove_file(dir.join(kept)).unwrap();
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
