//! The virtual laboratory with the command line's options (`sanding lab ucs|triaxial|
//! envelope`), returning its `--json` record as JSON text.

use std::path::PathBuf;

use pyo3::prelude::*;

use crate::errors::LabError;
use crate::runs::pool;
use sanding::lab::{
    calibrate, compression_test, envelope, CalParam, CalibrateParams, Material, SpecimenParams,
    Targets, TestParams,
};

/// The options of `sanding lab` common to every test, in its units.
#[derive(Clone, Debug, FromPyObject)]
#[pyo3(from_item_all)]
pub struct Common {
    small: bool,
    radius_mm: Option<f64>,
    height_mm: Option<f64>,
    seed: u64,
    strain_rate: f64,
    strain_cap_pct: f64,
    material: Option<PathBuf>,
    contact_modulus_gpa: Option<f64>,
    stiffness_ratio: Option<f64>,
    friction: Option<f64>,
    bond_modulus_gpa: Option<f64>,
    bond_stiffness_ratio: Option<f64>,
    bond_tensile_mpa: Option<f64>,
    bond_shear_mpa: Option<f64>,
    bond_strength_scale: f64,
    bond_fraction: Option<f64>,
    bond_radius_multiplier: Option<(f64, f64)>,
    porosity: Option<f64>,
    seat_stress_mpa: Option<f64>,
    threads: Option<usize>,
}

fn lab_err(e: impl std::fmt::Display) -> PyErr {
    LabError::new_err(e.to_string())
}

impl Common {
    /// The test's parameters, as `sanding lab` builds them from the same options.
    fn params(&self) -> PyResult<TestParams> {
        let mut sp = if self.small {
            SpecimenParams::small()
        } else {
            SpecimenParams::standard()
        };
        if let Some(r) = self.radius_mm {
            sp.radius = r * 1e-3;
            sp.height = 2.0 * sp.radius;
        }
        if let Some(h) = self.height_mm {
            sp.height = h * 1e-3;
        }
        sp.seed = self.seed;
        if let Some(n) = self.porosity {
            sp.porosity = n;
        }
        if let Some(s) = self.seat_stress_mpa {
            if !(s > 0.0 && s <= 100.0) {
                return Err(lab_err(format!(
                    "seat_stress_mpa must be in (0, 100] MPa, got {s}"
                )));
            }
            sp.seat_stress = s * 1e6;
        }
        let mut m = Material::default();
        if let Some(f) = &self.material {
            let text = std::fs::read_to_string(f)
                .map_err(|e| lab_err(format!("reading {}: {e}", f.display())))?;
            m = Material::from_toml(&text, &m)
                .map_err(|e| lab_err(format!("{}: {e}", f.display())))?;
        }
        let set = |dst: &mut f64, v: Option<f64>, unit: f64| {
            if let Some(v) = v {
                *dst = v * unit;
            }
        };
        set(&mut m.contact_modulus, self.contact_modulus_gpa, 1e9);
        set(&mut m.stiffness_ratio, self.stiffness_ratio, 1.0);
        set(&mut m.friction, self.friction, 1.0);
        set(&mut m.bond_modulus, self.bond_modulus_gpa, 1e9);
        set(&mut m.bond_stiffness_ratio, self.bond_stiffness_ratio, 1.0);
        set(&mut m.bond_tensile_strength, self.bond_tensile_mpa, 1e6);
        set(&mut m.bond_shear_strength, self.bond_shear_mpa, 1e6);
        set(&mut m.bond_fraction, self.bond_fraction, 1.0);
        if let Some((lo, hi)) = self.bond_radius_multiplier {
            m.radius_multiplier_min = lo;
            m.radius_multiplier_max = hi;
        }
        if self.bond_strength_scale.is_nan() || self.bond_strength_scale <= 0.0 {
            return Err(lab_err("bond_strength_scale must be > 0"));
        }
        m = m.with_strength_scale(self.bond_strength_scale);
        m.validate().map_err(lab_err)?;
        Ok(TestParams {
            material: m,
            specimen: sp,
            strain_rate: self.strain_rate,
            strain_cap: self.strain_cap_pct / 100.0,
            ..TestParams::default()
        })
    }
}

/// One compression test at `confining_mpa` (0: UCS), as `sanding lab ucs|triaxial --json`.
#[pyfunction]
fn compression_json(py: Python<'_>, common: Common, confining_mpa: f64) -> PyResult<String> {
    if confining_mpa.is_nan() || confining_mpa < 0.0 {
        return Err(lab_err("confining must be >= 0 MPa"));
    }
    let p = TestParams {
        confining: confining_mpa * 1e6,
        ..common.params()?
    };
    let pool = pool(common.threads)?;
    let r = py
        .allow_threads(|| pool.install(|| compression_test(&p)))
        .map_err(lab_err)?;
    serde_json::to_string(&r).map_err(lab_err)
}

/// Tests at each confinement and the Mohr–Coulomb fit, as `sanding lab envelope --json`.
#[pyfunction]
fn envelope_json(py: Python<'_>, common: Common, confining_mpa: Vec<f64>) -> PyResult<String> {
    let p = common.params()?;
    let conf: Vec<f64> = confining_mpa.iter().map(|v| v * 1e6).collect();
    let pool = pool(common.threads)?;
    let env = py
        .allow_threads(|| pool.install(|| envelope(&p, &conf)))
        .map_err(lab_err)?;
    serde_json::to_string(&env).map_err(lab_err)
}

/// The calibration's own options, in `sanding lab calibrate`'s units.
#[derive(Clone, Debug, FromPyObject)]
#[pyo3(from_item_all)]
pub struct Calibration {
    target_e_gpa: Option<f64>,
    target_nu: Option<f64>,
    target_ucs_mpa: Option<f64>,
    target_c_mpa: Option<f64>,
    target_phi_deg: Option<f64>,
    table1: bool,
    params: Vec<String>,
    envelope_confining: Vec<f64>,
    max_evals: usize,
    tolerance: f64,
}

/// Searches micro-properties for the targets, as `sanding lab calibrate --json` (which also
/// writes the calibrated [material] file; here the record's `material` holds it).
#[pyfunction]
fn calibrate_json(py: Python<'_>, common: Common, cal: Calibration) -> PyResult<String> {
    let base = common.params()?;
    // Targets given override Table 1's when `table1` is set, as on the command line.
    let targets = Targets::from_user_units(
        cal.table1,
        cal.target_e_gpa,
        cal.target_nu,
        cal.target_ucs_mpa,
        cal.target_c_mpa,
        cal.target_phi_deg,
    );
    let params = cal
        .params
        .iter()
        .map(|s| {
            CalParam::parse(s.trim()).ok_or_else(|| lab_err(format!("unknown params entry {s:?}")))
        })
        .collect::<PyResult<Vec<_>>>()?;
    let cp = CalibrateParams {
        base,
        targets,
        params,
        confinements: cal.envelope_confining.iter().map(|v| v * 1e6).collect(),
        max_evals: cal.max_evals,
        tolerance: cal.tolerance,
    };
    let pool = pool(common.threads)?;
    let out = py
        .allow_threads(|| pool.install(|| calibrate(&cp)))
        .map_err(lab_err)?;
    serde_json::to_string(&out).map_err(lab_err)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(calibrate_json, m)?)?;
    m.add_function(wrap_pyfunction!(compression_json, m)?)?;
    m.add_function(wrap_pyfunction!(envelope_json, m)?)?;
    Ok(())
}
