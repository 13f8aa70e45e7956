//! Python exceptions carrying the library's messages.

use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

create_exception!(
    sanding,
    ScenarioError,
    PyValueError,
    "A scenario that cannot be run: the message names the key and what it allows (the \
     command line's message); `key` holds the dotted key, or None for a parse error."
);
create_exception!(
    sanding,
    RunError,
    PyRuntimeError,
    "A run that could not start or go on (a refused folder, an engine or output error)."
);
create_exception!(
    sanding,
    AnalyticalError,
    PyValueError,
    "Bad input to an analytical solution, or a case it does not solve."
);
create_exception!(
    sanding,
    LabError,
    PyRuntimeError,
    "A virtual laboratory test that could not be run."
);

/// A [`ScenarioError`] with its `key` attribute set.
pub fn scenario(e: sanding::scenario::ScenarioError) -> PyErr {
    use sanding::scenario::ScenarioError as E;
    let key = match &e {
        E::Invalid { key, .. } => Some(key.clone()),
        E::Parse(_) => None,
    };
    let err = ScenarioError::new_err(e.to_string());
    Python::with_gil(|py| {
        // Setting an attribute on a fresh exception object cannot fail in practice; if it
        // did, the message still names the key.
        let _ = err.value(py).setattr("key", key);
    });
    err
}

/// A run error as the matching Python exception: scenario errors stay `ScenarioError`.
pub fn run(e: sanding::scenario::run::RunError) -> PyErr {
    use sanding::scenario::run::RunError as E;
    match e {
        E::Scenario(s) => scenario(s),
        E::Io { path, source } => pyo3::exceptions::PyOSError::new_err(format!("{path}: {source}")),
        other => RunError::new_err(other.to_string()),
    }
}
