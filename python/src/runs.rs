//! Runs: the command line's driver (`sanding run`/`resume`) with the GIL released, a
//! per-run rayon pool and a per-run cancel token set from Python's signal state; and the
//! run folder's typed readers.

use std::path::PathBuf;
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::Duration;

use pyo3::exceptions::{PyKeyError, PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::columns;
use crate::errors;
use crate::scenario::Scenario;
use sanding::cancel::Cancel;
use sanding::run_folder::RunFolder;
use sanding::scenario::checkpoint::Which;
use sanding::scenario::run::{self as driver, RunError, RunOptions};

/// How often the waiting thread looks at Python's signal state: short enough that Ctrl-C
/// feels immediate, long enough to cost nothing against a flow iteration.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// A pool of `threads` workers (all cores when `None`), owned by one call: runs in two
/// Python threads never share or resize each other's pool, and the global pool is untouched.
pub fn pool(threads: Option<usize>) -> PyResult<rayon::ThreadPool> {
    if threads == Some(0) {
        return Err(PyValueError::new_err("threads must be at least 1"));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Runs `work` on a worker thread with the GIL released, while this thread wakes every
/// [`SIGNAL_POLL`] to take the GIL briefly and run Python's signal handlers
/// (`PyErr_CheckSignals`). A pending `KeyboardInterrupt` (or any exception a handler
/// raises) sets `cancel`, so the run checkpoints at the end of its current flow iteration;
/// once `work` returns, that exception is returned instead of its result. Signals reach
/// only the main thread, so a run in another thread is never interrupted this way, and no
/// signal handler is installed.
pub fn with_signals<T: Send>(
    py: Python<'_>,
    cancel: &Cancel,
    work: impl FnOnce() -> T + Send,
) -> PyResult<(T, Option<PyErr>)> {
    let mut raised: Option<PyErr> = None;
    let joined = py.allow_threads(|| {
        let (done_tx, done_rx) = mpsc::channel::<()>();
        std::thread::scope(|s| {
            let worker = s.spawn(move || {
                let out = work();
                let _ = done_tx.send(());
                out
            });
            loop {
                match done_rx.recv_timeout(SIGNAL_POLL) {
                    Ok(()) | Err(RecvTimeoutError::Disconnected) => break,
                    Err(RecvTimeoutError::Timeout) => {}
                }
                if raised.is_none() {
                    if let Err(e) = Python::with_gil(|py| py.check_signals()) {
                        cancel.request();
                        raised = Some(e);
                    }
                }
            }
            worker.join()
        })
    });
    match joined {
        Ok(v) => Ok((v, raised)),
        Err(panic) => std::panic::resume_unwind(panic),
    }
}

/// The outcome of a run or resume as Python sees it: the folder, the exception raised by
/// a signal (a KeyboardInterrupt carrying the driver's "state is saved" message), or the
/// driver's error.
fn outcome(
    result: Result<sanding::run_folder::RunSummary, RunError>,
    raised: Option<PyErr>,
    out: PathBuf,
) -> PyResult<PathBuf> {
    match (result, raised) {
        (Err(e @ RunError::Interrupted { .. }), Some(sig)) => Python::with_gil(|py| {
            if sig.is_instance_of::<PyKeyboardInterrupt>(py) {
                Err(PyKeyboardInterrupt::new_err(e.to_string()))
            } else {
                Err(sig)
            }
        }),
        (_, Some(sig)) => Err(sig),
        (Err(e), None) => Err(errors::run(e)),
        (Ok(_), None) => Ok(out),
    }
}

/// A stop token for runs: `request()` from any thread makes the runs given it checkpoint
/// at the end of their current flow iteration and raise RunError ("interrupted ...").
/// Each run without one gets a fresh token of its own.
#[pyclass(module = "sanding", name = "Cancel", frozen)]
#[derive(Clone, Default)]
pub struct CancelToken {
    inner: Cancel,
}

#[pymethods]
impl CancelToken {
    #[new]
    fn new() -> Self {
        Self::default()
    }

    /// Asks the runs holding this token to stop; returns whether this was the first request.
    fn request(&self) -> bool {
        self.inner.request()
    }

    /// Whether a stop was asked for.
    fn is_requested(&self) -> bool {
        self.inner.is_requested()
    }

    /// Clears the request, so that the token can serve a new run.
    fn reset(&self) {
        self.inner.reset()
    }

    fn __repr__(&self) -> String {
        format!("<sanding.Cancel requested={}>", self.inner.is_requested())
    }
}

/// Runs `scenario` into `out` as `sanding run` does; returns the folder. See the Python
/// wrapper `sanding.run` for the arguments.
#[pyfunction]
#[pyo3(signature = (scenario, out, threads=None, progress=true, force=false, specimen_cache=None, stop_after=None, cancel=None))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    scenario: &Scenario,
    out: PathBuf,
    threads: Option<usize>,
    progress: bool,
    force: bool,
    specimen_cache: Option<PathBuf>,
    stop_after: Option<u64>,
    cancel: Option<&CancelToken>,
) -> PyResult<PathBuf> {
    let scn = scenario.inner.clone();
    // Refused before any file or thread, with the key named.
    scn.validate().map_err(errors::scenario)?;
    let pool = pool(threads)?;
    let opts = RunOptions {
        stop_after_iterations: stop_after,
        quiet: !progress,
        specimen_cache,
        force,
        cancel: cancel.map(|c| c.inner.clone()).unwrap_or_default(),
        ..RunOptions::default()
    };
    let (result, raised) = with_signals(py, &opts.cancel, || {
        pool.install(|| driver::run(&scn, &out, &opts))
    })?;
    outcome(result, raised, out)
}

/// Continues the run in `path` from its last checkpoint, as `sanding resume` does.
#[pyfunction]
#[pyo3(signature = (path, threads=None, progress=true, previous=false, stop_after=None, cancel=None))]
fn resume(
    py: Python<'_>,
    path: PathBuf,
    threads: Option<usize>,
    progress: bool,
    previous: bool,
    stop_after: Option<u64>,
    cancel: Option<&CancelToken>,
) -> PyResult<PathBuf> {
    let pool = pool(threads)?;
    let opts = RunOptions {
        stop_after_iterations: stop_after,
        quiet: !progress,
        checkpoint: if previous {
            Which::Previous
        } else {
            Which::Newest
        },
        cancel: cancel.map(|c| c.inner.clone()).unwrap_or_default(),
        ..RunOptions::default()
    };
    let (result, raised) = with_signals(py, &opts.cancel, || {
        pool.install(|| driver::resume(&path, &opts))
    })?;
    outcome(result, raised, path)
}

/// A run folder read through the library's typed readers (`RunFolder`).
#[pyclass(module = "sanding._sanding", frozen)]
struct Folder {
    dir: PathBuf,
}

impl Folder {
    fn open(&self) -> PyResult<RunFolder> {
        RunFolder::open(&self.dir).map_err(errors::run)
    }
}

#[pymethods]
impl Folder {
    #[new]
    fn new(dir: PathBuf) -> PyResult<Self> {
        RunFolder::open(&dir).map_err(errors::run)?;
        Ok(Self { dir })
    }

    /// The folder's path.
    #[getter]
    fn path(&self) -> PathBuf {
        self.dir.clone()
    }

    /// Whether the run finished (it has summary.json).
    fn finished(&self) -> PyResult<bool> {
        Ok(self.open()?.finished())
    }

    /// scenario.toml, the resolved scenario of the run.
    fn scenario(&self) -> PyResult<Scenario> {
        Ok(Scenario {
            inner: self.open()?.scenario().map_err(errors::run)?,
        })
    }

    /// summary.json's text.
    fn summary_json(&self) -> PyResult<String> {
        Ok(self.open()?.summary().map_err(errors::run)?.to_json())
    }

    /// One table as columns: series, blocks, rings, breaks, produced or breakout.
    fn table<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
        let f = self.open()?;
        let e = errors::run;
        match name {
            "series" => columns::to_dict(py, &f.series().map_err(e)?),
            "blocks" => columns::to_dict(py, &f.blocks().map_err(e)?),
            "rings" => columns::to_dict(py, &f.rings().map_err(e)?),
            "breaks" => columns::to_dict(py, &f.break_rows().map_err(e)?),
            "produced" => columns::to_dict(py, &f.produced().map_err(e)?),
            "breakout" => columns::to_dict(py, &f.breakout().map_err(e)?.unwrap_or_default()),
            other => Err(PyKeyError::new_err(format!(
                "no table {other:?}: series, blocks, rings, breaks, produced or breakout"
            ))),
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Folder>()?;
    m.add_class::<CancelToken>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(resume, m)?)?;
    Ok(())
}
