//! Typed table rows to columns: a dict of numpy arrays (float64, int64, uint64, bool) or,
//! for words, lists of str, in the file's column order.

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde::Serialize;
use serde_json::Value;

/// The columns of `rows`: each field of the row type, in declaration order (the CSV writer's
/// header gives it, since serde_json's maps are sorted). An empty table has no columns.
pub fn to_dict<'py, T: Serialize>(py: Python<'py>, rows: &[T]) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    if rows.is_empty() {
        return Ok(out);
    }
    let head = sanding::output::table::to_csv(&rows[..1])
        .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
    let head = String::from_utf8_lossy(&head);
    let names: Vec<&str> = head.lines().next().unwrap_or("").split(',').collect();
    let objs: Vec<serde_json::Map<String, Value>> = rows
        .iter()
        .map(|r| match serde_json::to_value(r) {
            Ok(Value::Object(m)) => Ok(m),
            Ok(_) => Err(pyo3::exceptions::PyTypeError::new_err(
                "a row is not a record",
            )),
            Err(e) => Err(pyo3::exceptions::PyValueError::new_err(e.to_string())),
        })
        .collect::<PyResult<_>>()?;
    for name in names {
        let col: Vec<&Value> = objs
            .iter()
            .map(|o| o.get(name).unwrap_or(&Value::Null))
            .collect();
        out.set_item(name, column(py, &col)?)?;
    }
    Ok(out)
}

fn column<'py>(py: Python<'py>, col: &[&Value]) -> PyResult<Bound<'py, PyAny>> {
    let all = |f: fn(&Value) -> bool| col.iter().all(|v| f(v));
    if all(|v| v.is_boolean()) {
        let v: Vec<bool> = col.iter().map(|v| v.as_bool().unwrap_or(false)).collect();
        return Ok(v.into_pyarray(py).into_any());
    }
    if all(|v| v.is_u64()) {
        let v: Vec<u64> = col.iter().map(|v| v.as_u64().unwrap_or(0)).collect();
        return Ok(v.into_pyarray(py).into_any());
    }
    if all(|v| v.is_i64()) {
        let v: Vec<i64> = col.iter().map(|v| v.as_i64().unwrap_or(0)).collect();
        return Ok(v.into_pyarray(py).into_any());
    }
    // Numbers with gaps: serde_json writes a non-finite float or a missing value as null,
    // both NaN here (an empty cell of the CSV).
    if all(|v| v.is_number() || v.is_null()) {
        let v: Vec<f64> = col.iter().map(|v| v.as_f64().unwrap_or(f64::NAN)).collect();
        return Ok(v.into_pyarray(py).into_any());
    }
    let v: Vec<String> = col
        .iter()
        .map(|v| match v {
            Value::String(s) => s.clone(),
            Value::Null => String::new(),
            other => other.to_string(),
        })
        .collect();
    Ok(v.into_pyobject(py)?.into_any())
}
