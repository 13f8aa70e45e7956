//! The native part of the Python package `sanding` (`sanding._sanding`): thin wrappers of
//! the library's scenario, run driver, run folder, analytical solutions and lab. The
//! pure-Python layer (`python/sanding/`) turns columns into DataFrames and adds the
//! conveniences; everything that computes is the Rust library's.

use pyo3::prelude::*;

mod analytical;
mod columns;
mod engine;
mod errors;
mod lab;
mod runs;
mod scenario;
mod values;

#[pymodule]
fn _sanding(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("ScenarioError", py.get_type::<errors::ScenarioError>())?;
    m.add("RunError", py.get_type::<errors::RunError>())?;
    m.add("AnalyticalError", py.get_type::<errors::AnalyticalError>())?;
    m.add("LabError", py.get_type::<errors::LabError>())?;
    scenario::register(m)?;
    runs::register(m)?;
    analytical::register(m)?;
    lab::register(m)?;
    engine::register(m)?;
    Ok(())
}
