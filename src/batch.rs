//! Batches of runs (`sanding batch MANIFEST.toml`): a base scenario, a table of overrides
//! (one row per run, or the product of value lists) and seeds, run one after another or
//! several at once, each into its own folder, restartable, with one `batch.csv` row per run.
//!
//! A manifest:
//!
//! ```toml
//! [base]
//! preset = "demo"                 # or: file = "my-scenario.toml" (relative to the manifest)
//! seeds = [1, 2, 3]               # optional: every row once per seed
//!
//! [product]                       # every combination of these values ...
//! "flow.k_sanded_darcy" = [50.0, 100.0]
//!
//! [[runs]]                        # ... or one run per row (either or both; rows come first)
//! "loading.sigma_x_mpa" = 40.0
//! "material.bond_fraction" = 0.5
//! ```
//!
//! Runs are numbered from 0 in the order rows, then product combinations, each times the
//! seeds; run K goes into `OUT/run-KKK/`. A run whose folder holds a `summary.json` is
//! finished and never run again; one with a checkpoint is resumed; one stopped before its
//! first checkpoint starts afresh. Results do not depend on how many run at once.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use serde::Deserialize;

use crate::cancel::Cancel;
use crate::domain::comm::{Alone, Comm};
use crate::fsutil::write_atomic;
use crate::run_folder::RunFolder;
use crate::scenario::checkpoint;
use crate::scenario::presets::preset;
use crate::scenario::run::{resume_on, run_on, RunError, RunOptions};
use crate::scenario::{value_label, Scenario, ScenarioError};

/// Errors of a batch.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("{path}: {message}")]
    Manifest { path: String, message: String },
    #[error(transparent)]
    Run(#[from] RunError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestFile {
    base: Base,
    #[serde(default)]
    runs: Vec<BTreeMap<String, toml::Value>>,
    #[serde(default)]
    product: BTreeMap<String, Vec<toml::Value>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Base {
    preset: Option<String>,
    file: Option<PathBuf>,
    #[serde(default)]
    seeds: Vec<u64>,
}

/// One run of a batch.
#[derive(Clone, Debug)]
pub struct BatchRun {
    /// Its number, from 0 (`--only K`, a Slurm array's task id).
    pub index: usize,
    /// Its folder name, `run-KKK`.
    pub folder: String,
    /// The overrides of its row, by TOML path, and its seed.
    pub overrides: Vec<(String, toml::Value)>,
    pub seed: u64,
    pub scenario: Scenario,
}

/// A parsed manifest: every run, in order.
#[derive(Clone, Debug)]
pub struct Batch {
    pub runs: Vec<BatchRun>,
    /// The override keys of every row, in order of first appearance (the columns of
    /// `batch.csv`).
    pub keys: Vec<String>,
}

impl Batch {
    /// Reads a manifest; every run's scenario is built and validated, so a bad key or value
    /// is refused before anything runs.
    pub fn from_file(path: &Path) -> Result<Self, BatchError> {
        let err = |message: String| BatchError::Manifest {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|source| BatchError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let m: ManifestFile =
            toml::from_str(&text).map_err(|e| err(crate::scenario::bounded(&e.to_string())))?;
        let base_text = match (&m.base.preset, &m.base.file) {
            (Some(name), None) => preset(name)
                .ok_or_else(|| err(format!("base.preset: no preset named {name:?}")))?
                .to_string(),
            (None, Some(f)) => {
                let f = path.parent().unwrap_or(Path::new(".")).join(f);
                std::fs::read_to_string(&f)
                    .map_err(|e| err(format!("base.file: {}: {e}", f.display())))?
            }
            _ => return Err(err("[base] needs exactly one of preset or file".into())),
        };
        let base = Scenario::from_toml(&base_text).map_err(|e| err(format!("base: {e}")))?;
        if base.is_multi() {
            return Err(err(
                "base: a batch's base scenario may not hold a [sweep] or [run] seeds; put \
                 them in the manifest"
                    .into(),
            ));
        }
        let mut rows: Vec<Vec<(String, toml::Value)>> = m
            .runs
            .into_iter()
            .map(|r| r.into_iter().collect())
            .collect();
        if !m.product.is_empty() {
            let mut combos: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
            for (key, values) in &m.product {
                if values.is_empty() {
                    return Err(err(format!("product.{key}: needs at least one value")));
                }
                combos = combos
                    .into_iter()
                    .flat_map(|c| {
                        values.iter().map(move |v| {
                            let mut c = c.clone();
                            c.push((key.clone(), v.clone()));
                            c
                        })
                    })
                    .collect();
            }
            rows.extend(combos);
        }
        if rows.is_empty() {
            rows.push(Vec::new());
        }
        let seeds = if m.base.seeds.is_empty() {
            vec![base.run.seed]
        } else {
            m.base.seeds.clone()
        };
        if let Some(s) = seeds
            .iter()
            .find(|&&s| seeds.iter().filter(|&&t| t == s).count() > 1)
        {
            return Err(err(format!("base.seeds: seed {s} appears twice")));
        }
        let mut keys: Vec<String> = Vec::new();
        let mut runs = Vec::new();
        for (r, row) in rows.into_iter().enumerate() {
            // The batch sets each run's seed from `base.seeds`; a row's own would be replaced.
            if let Some((k, _)) = row
                .iter()
                .find(|(k, _)| k == "run.seed" || k == "run.seeds")
            {
                return Err(err(format!(
                    "row {r}: {k:?}: seeds are set by `seeds = [...]` in [base], not by a row"
                )));
            }
            for (k, _) in &row {
                if !keys.contains(k) {
                    keys.push(k.clone());
                }
            }
            for &seed in &seeds {
                let index = runs.len();
                let mut all = row.clone();
                all.push(("run.seed".into(), toml::Value::Integer(seed as i64)));
                let scenario = base
                    .with_overrides(&all)
                    .map_err(|e| err(format!("run {index} ({}): {e}", describe(&row, seed))))?;
                runs.push(BatchRun {
                    index,
                    folder: format!("run-{index:03}"),
                    overrides: row.clone(),
                    seed,
                    scenario,
                });
            }
        }
        Ok(Self { runs, keys })
    }
}

fn describe(row: &[(String, toml::Value)], seed: u64) -> String {
    let mut parts: Vec<String> = row
        .iter()
        .map(|(k, v)| format!("{k} = {}", value_label(v)))
        .collect();
    parts.push(format!("seed {seed}"));
    parts.join(", ")
}

/// How to run a batch.
#[derive(Clone, Debug, Default)]
pub struct BatchOptions {
    /// Runs at once on this machine (at least 1).
    pub jobs: usize,
    /// Worker threads in all; each run gets `threads / jobs` (at least 1). 0: all cores.
    pub threads: usize,
    /// Only this run (a Slurm array task); `batch.csv` is then left to `--status`.
    pub only: Option<usize>,
    /// The stop request, handed to every run; once set, no new run starts.
    pub cancel: Cancel,
    /// Quiet runs.
    pub quiet: bool,
    /// Under MPI, ranks per run: ranks 1 to N − 1 in groups of this many consecutive
    /// ranks, each group running its runs split over its ranks (0 or 1: a rank per run).
    pub ranks_per_run: usize,
}

/// Where a run of the batch stands.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Status {
    NotStarted,
    Finished,
    /// Stopped with a checkpoint; running the batch again resumes it.
    Interrupted,
    Failed(String),
}

impl Status {
    fn label(&self) -> String {
        match self {
            Status::NotStarted => "not started".into(),
            Status::Finished => "finished".into(),
            Status::Interrupted => "interrupted".into(),
            Status::Failed(m) => format!("failed: {m}"),
        }
    }
}

/// The status of run folder `dir` from its files.
fn folder_status(dir: &Path) -> Status {
    let (newest, previous) = checkpoint::paths(dir);
    if dir.join("summary.json").exists() {
        Status::Finished
    } else if newest.exists() || previous.exists() {
        Status::Interrupted
    } else {
        Status::NotStarted
    }
}

/// Runs `work(k)` for every `k` in `0..n` on `jobs` workers at once, each with its own
/// rayon pool of `threads / jobs` threads (`threads` 0: all cores), taking items from one
/// shared queue in order. A worker stops taking items once `stop()` is true. The machinery
/// under `sanding batch` and the seed ensembles of `sanding reproduce`; which worker runs
/// an item does not change its result, since each item's run is deterministic on any
/// number of threads. Only a thread pool that cannot be built is an error here.
pub fn run_queue(
    n: usize,
    jobs: usize,
    threads: usize,
    stop: impl Fn() -> bool + Sync,
    work: impl Fn(usize) + Sync,
) -> std::io::Result<()> {
    let jobs = jobs.clamp(1, n.max(1));
    let cores = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    let per_job = (cores / jobs).max(1);
    let next = AtomicUsize::new(0);
    let pool_error: Mutex<Option<std::io::Error>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| {
                let pool = match rayon::ThreadPoolBuilder::new().num_threads(per_job).build() {
                    Ok(p) => p,
                    Err(e) => {
                        let mut pe = pool_error.lock().expect("not poisoned");
                        pe.get_or_insert(std::io::Error::other(format!("thread pool: {e}")));
                        return;
                    }
                };
                while !stop() {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    if k >= n {
                        return;
                    }
                    pool.install(|| work(k));
                }
            });
        }
    });
    match pool_error.into_inner().expect("not poisoned") {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Runs the batch into `out` (see the module documentation); returns each run's status, in
/// order. Writes `out/batch.csv` unless `--only` is given.
pub fn run_batch(
    batch: &Batch,
    out: &Path,
    opts: &BatchOptions,
) -> Result<Vec<Status>, BatchError> {
    if let Some(k) = opts.only {
        if k >= batch.runs.len() {
            return Err(BatchError::Manifest {
                path: out.display().to_string(),
                message: format!(
                    "--only {k}: the batch has runs 0 to {}",
                    batch.runs.len() - 1
                ),
            });
        }
    }
    std::fs::create_dir_all(out).map_err(|source| BatchError::Io {
        path: out.display().to_string(),
        source,
    })?;
    let todo: Vec<usize> = match opts.only {
        Some(k) => vec![k],
        None => (0..batch.runs.len()).collect(),
    };
    let status: Mutex<Vec<Status>> = Mutex::new(
        batch
            .runs
            .iter()
            .map(|r| folder_status(&out.join(&r.folder)))
            .collect(),
    );
    let walls: Mutex<Vec<Option<f64>>> = Mutex::new(vec![None; batch.runs.len()]);
    run_queue(
        todo.len(),
        opts.jobs,
        opts.threads,
        || opts.cancel.is_requested(),
        |i| {
            let k = todo[i];
            let before = status.lock().expect("not poisoned")[k].clone();
            if before == Status::Finished {
                return;
            }
            let (st, wall) = run_one(batch, out, opts, k, &before);
            walls.lock().expect("not poisoned")[k] = Some(wall);
            status.lock().expect("not poisoned")[k] = st;
        },
    )
    .map_err(|source| BatchError::Io {
        path: "thread pool".into(),
        source,
    })?;
    let status = status.into_inner().expect("not poisoned");
    if opts.only.is_none() {
        write_table(
            batch,
            out,
            &status,
            &walls.into_inner().expect("not poisoned"),
        )?;
    }
    Ok(status)
}

/// Runs (or resumes) run `k` of the batch, whose folder stands at `before`; returns its new
/// status and its wall time (s).
fn run_one(
    batch: &Batch,
    out: &Path,
    opts: &BatchOptions,
    k: usize,
    before: &Status,
) -> (Status, f64) {
    run_one_on(
        batch,
        out,
        opts,
        k,
        before,
        &(Rc::new(Alone) as Rc<dyn Comm>),
    )
}

/// Run `k` of the batch on the ranks of `comm` (every rank of it calls this).
fn run_one_on(
    batch: &Batch,
    out: &Path,
    opts: &BatchOptions,
    k: usize,
    before: &Status,
    comm: &Rc<dyn Comm>,
) -> (Status, f64) {
    let r = &batch.runs[k];
    let dir = out.join(&r.folder);
    let ro = RunOptions {
        quiet: opts.quiet,
        cancel: opts.cancel.clone(),
        force: true,
        ..RunOptions::default()
    };
    let t = Instant::now();
    let result = match before {
        Status::Interrupted => resume_on(&dir, &ro, comm),
        _ => run_on(&r.scenario, &dir, &ro, comm),
    };
    let st = match result {
        Ok(_) => Status::Finished,
        Err(RunError::Interrupted { .. }) => Status::Interrupted,
        Err(e) => Status::Failed(e.to_string()),
    };
    (st, t.elapsed().as_secs_f64())
}

/// What a worker rank asks the serving rank for: its next run, or none (it stops).
const NEXT: u64 = 0;
const STOPPING: u64 = 1;
/// The serving rank's answer when no run is left for the asking rank.
const NONE_LEFT: u64 = u64::MAX;

/// [`run_batch`] over the ranks of `comm` (`mpirun -np N sanding batch`, docs/batch.md):
/// rank 0 serves the runs not yet finished, in order, one at a time, to ranks 1 to N − 1
/// as each asks for its next; each run goes on its rank alone, with that rank's threads
/// (`opts.jobs` is not used), or with `opts.ranks_per_run` = K on a group of K consecutive
/// ranks, split over them. Results are those of `--jobs 1`. Every rank must see the
/// batch's folder (one file system). Rank 0 writes `batch.csv` and returns every run's
/// status; with one rank this is [`run_batch`].
pub fn run_batch_on(
    batch: &Batch,
    out: &Path,
    opts: &BatchOptions,
    comm: &dyn Comm,
) -> Result<Vec<Status>, BatchError> {
    if comm.size() == 1 {
        return run_batch(batch, out, opts);
    }
    let refuse = |message: String| BatchError::Manifest {
        path: out.display().to_string(),
        message,
    };
    if opts.only.is_some() {
        return Err(refuse(
            "--only runs one run: start it without mpirun".into(),
        ));
    }
    let (me, workers, per) = (comm.rank(), comm.size() - 1, opts.ranks_per_run.max(1));
    if workers % per != 0 {
        let fits: Vec<String> = (1..=workers)
            .filter(|g| workers % g == 0)
            .map(|g| g.to_string())
            .collect();
        return Err(refuse(format!(
            "--ranks-per-run {per} must divide the {workers} ranks besides rank 0 \
             (with these ranks: {})",
            fits.join(", ")
        )));
    }
    let io = |source| BatchError::Io {
        path: out.display().to_string(),
        source,
    };
    std::fs::create_dir_all(out).map_err(io)?;
    let mut status: Vec<Status> = batch
        .runs
        .iter()
        .map(|r| folder_status(&out.join(&r.folder)))
        .collect();
    // Rank 0 alone, then the groups of `per` ranks in rank order.
    let group = comm.split(if me == 0 { 0 } else { 1 + (me - 1) / per });
    let leader = me != 0 && group.rank() == 0;
    let mut mine: Vec<(usize, Status, f64)> = Vec::new();
    if me == 0 {
        let todo: Vec<usize> = (0..status.len())
            .filter(|&k| status[k] != Status::Finished)
            .collect();
        let (mut next, mut working) = (0, workers / per);
        while working > 0 {
            let (from, ask) = comm.recv_u64();
            if ask == STOPPING || next == todo.len() || opts.cancel.is_requested() {
                comm.send_u64(from, NONE_LEFT);
                working -= 1;
            } else {
                comm.send_u64(from, todo[next] as u64);
                next += 1;
            }
        }
    } else {
        loop {
            // A stop requested on any rank of the group stops the group.
            let mut stop = [opts.cancel.is_requested() as i64];
            group.sum_i64(&mut stop);
            let mut k = Vec::new();
            if leader {
                comm.send_u64(0, if stop[0] > 0 { STOPPING } else { NEXT });
                k = comm.recv_u64().1.to_le_bytes().to_vec();
            }
            group.broadcast(0, &mut k);
            let k = u64::from_le_bytes(k[..8].try_into().unwrap());
            if k == NONE_LEFT {
                break;
            }
            let k = k as usize;
            let (st, wall) = run_one_on(batch, out, opts, k, &status[k], &group);
            if leader {
                mine.push((k, st, wall));
            } else {
                status[k] = st;
            }
        }
    }
    // Every rank's outcomes to rank 0.
    let mut send = vec![Vec::new(); comm.size()];
    send[0] = postcard::to_allocvec(&mine).expect("outcomes serialise");
    let got = comm.all_to_all(&send);
    let mut walls = vec![None; batch.runs.len()];
    if me != 0 {
        for (k, st, _) in mine {
            status[k] = st;
        }
        return Ok(status);
    }
    for b in &got {
        let theirs: Vec<(usize, Status, f64)> =
            postcard::from_bytes(b).expect("outcomes from a rank of this build");
        for (k, st, wall) in theirs {
            status[k] = st;
            walls[k] = Some(wall);
        }
    }
    write_table(batch, out, &status, &walls)?;
    Ok(status)
}

/// Writes `out/batch.csv` from the run folders as they stand, without running anything
/// (`sanding batch --status`, after the tasks of a Slurm array).
pub fn write_status(batch: &Batch, out: &Path) -> Result<Vec<Status>, BatchError> {
    let status: Vec<Status> = batch
        .runs
        .iter()
        .map(|r| folder_status(&out.join(&r.folder)))
        .collect();
    write_table(batch, out, &status, &vec![None; batch.runs.len()])?;
    Ok(status)
}

/// The CSV cell for `s`: quoted when it holds a comma or a quote.
fn cell(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn write_table(
    batch: &Batch,
    out: &Path,
    status: &[Status],
    walls: &[Option<f64>],
) -> Result<(), BatchError> {
    let mut text = String::from("index,folder,");
    for k in &batch.keys {
        text.push_str(&cell(k));
        text.push(',');
    }
    text.push_str(
        "seed,status,wall_time_s,produced_mass_g,produced_count,bonds_broken_tension,\
         bonds_broken_shear,failed_zone_depth_max_mm,breakout_azimuth_deg\n",
    );
    for (r, st) in batch.runs.iter().zip(status) {
        let mut line = format!("{},{},", r.index, r.folder);
        for k in &batch.keys {
            let v = r.overrides.iter().find(|(key, _)| key == k);
            line.push_str(&cell(&v.map(|(_, v)| value_label(v)).unwrap_or_default()));
            line.push(',');
        }
        line.push_str(&format!("{},{},", r.seed, cell(&st.label())));
        let summary = RunFolder::open(out.join(&r.folder))
            .ok()
            .filter(|f| f.finished())
            .and_then(|f| f.summary().ok());
        let wall = walls[r.index].or(summary.as_ref().map(|s| s.wall_time_s));
        line.push_str(&wall.map(|w| format!("{w:.1}")).unwrap_or_default());
        match &summary {
            Some(s) => line.push_str(&format!(
                ",{},{},{},{},{},{}",
                s.produced_mass_g,
                s.produced_count,
                s.bonds_broken_tension,
                s.bonds_broken_shear,
                s.metrics.failed_zone_depth_max_mm,
                s.metrics
                    .breakout_azimuth_deg
                    .map(|a| a.to_string())
                    .unwrap_or_default()
            )),
            None => line.push_str(",,,,,,"),
        }
        text.push_str(&line);
        text.push('\n');
    }
    let p = out.join("batch.csv");
    write_atomic(&p, text.as_bytes()).map_err(|source| BatchError::Io {
        path: p.display().to_string(),
        source,
    })
}

impl From<ScenarioError> for BatchError {
    fn from(e: ScenarioError) -> Self {
        BatchError::Run(RunError::Scenario(e))
    }
}
