//! Calibration of micro-properties against macro-properties: what a PFC user does
//! by hand, trial and error on Table 2 until the synthetic tests give Table 1.
//!
//! **Method** (choice): a damped Gauss–Newton (Levenberg–Marquardt) search in the logarithm
//! of the chosen micro-properties, with residuals `w_k (m_k − t_k)/t_k` (relative error of
//! each measured macro-property m_k against its target t_k, weight w_k). Log space because
//! BPM macro-properties scale roughly as powers of the micro-properties (E with the moduli,
//! strength with the bond strengths, P&C 2004 §3), so the problem is nearly linear there.
//! The Jacobian is taken once by forward differences (steps of +15 % in each parameter),
//! then updated by Broyden's rank-one rule after each step; a rejected step raises the
//! damping λ (×4) and re-takes the finite-difference Jacobian if it was stale. Steps are
//! capped at a factor 3 per parameter. It stops when every target is within `tolerance`,
//! or after `max_evals` evaluations (a failed or non-finite evaluation counts as a very
//! bad one).
//!
//! **Determinism**: every evaluation runs on the same packing (one [`prepare`] with the
//! specimen seed) and the same bond choice, so the objective is a deterministic function of
//! the micro-properties and the whole search is reproducible from the seed.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::{
    compression_test_on, envelope_on, prepare, LabError, Material, Prepared, SpecimenParams,
    TestParams, TestResult,
};

/// A micro-property the search may change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CalParam {
    /// Contact modulus E_c.
    ContactModulus,
    /// Bond modulus Ē_c.
    BondModulus,
    /// E_c and Ē_c together (their ratio kept).
    Moduli,
    /// Bond tensile strength σ̄_c.
    TensileStrength,
    /// Bond shear strength τ̄_c.
    ShearStrength,
    /// σ̄_c and τ̄_c together.
    Strengths,
    /// Particle friction μ.
    Friction,
    /// ks/kn of contacts and bonds together (mainly sets ν).
    StiffnessRatio,
    /// Fraction of contacts bonded (at most 1). Not a Table 1 target, but with Table 2's
    /// 30 % the bond network barely percolates and the strength hardly follows σ̄_c, τ̄_c.
    BondFraction,
}

impl CalParam {
    pub fn name(&self) -> &'static str {
        match self {
            CalParam::ContactModulus => "contact_modulus",
            CalParam::BondModulus => "bond_modulus",
            CalParam::Moduli => "moduli",
            CalParam::TensileStrength => "tensile_strength",
            CalParam::ShearStrength => "shear_strength",
            CalParam::Strengths => "strengths",
            CalParam::Friction => "friction",
            CalParam::StiffnessRatio => "stiffness_ratio",
            CalParam::BondFraction => "bond_fraction",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "contact_modulus" | "ec" => CalParam::ContactModulus,
            "bond_modulus" | "ebar" => CalParam::BondModulus,
            "moduli" => CalParam::Moduli,
            "tensile_strength" | "sigma" => CalParam::TensileStrength,
            "shear_strength" | "tau" => CalParam::ShearStrength,
            "strengths" => CalParam::Strengths,
            "friction" | "mu" => CalParam::Friction,
            "stiffness_ratio" | "ks" => CalParam::StiffnessRatio,
            "bond_fraction" | "fraction" => CalParam::BondFraction,
            _ => return None,
        })
    }

    /// Multiplies the parameter(s) by `f`, within physical bounds.
    fn scale(&self, m: &mut Material, f: f64) {
        match self {
            CalParam::ContactModulus => m.contact_modulus *= f,
            CalParam::BondModulus => m.bond_modulus *= f,
            CalParam::Moduli => {
                m.contact_modulus *= f;
                m.bond_modulus *= f;
            }
            CalParam::TensileStrength => m.bond_tensile_strength *= f,
            CalParam::ShearStrength => m.bond_shear_strength *= f,
            CalParam::Strengths => {
                m.bond_tensile_strength *= f;
                m.bond_shear_strength *= f;
            }
            CalParam::Friction => m.friction = (m.friction * f).clamp(0.01, 10.0),
            CalParam::StiffnessRatio => {
                m.stiffness_ratio = (m.stiffness_ratio * f).clamp(0.01, 1.0);
                m.bond_stiffness_ratio = (m.bond_stiffness_ratio * f).clamp(0.01, 1.0);
            }
            CalParam::BondFraction => m.bond_fraction = (m.bond_fraction * f).clamp(0.01, 1.0),
        }
    }
}

/// Target macro-properties (SI units; `None` = not a target) and their weights.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Targets {
    /// E50 (Pa).
    pub youngs_modulus: Option<f64>,
    pub poisson_ratio: Option<f64>,
    /// UCS (Pa).
    pub ucs: Option<f64>,
    /// Cohesion c (Pa) of the envelope fit.
    pub cohesion: Option<f64>,
    /// Friction angle φ (degrees) of the envelope fit.
    pub friction_angle_deg: Option<f64>,
    /// Weights of E, ν, UCS, c, φ.
    pub weights: [f64; 5],
    /// ν as the mean over the envelope's confinements, as Table 1's ν was "averaged at
    /// different effective confining stresses" (paper §3.2), instead of the unconfined
    /// test's. Needs an envelope.
    #[serde(default)]
    pub nu_over_confinements: bool,
}

impl Targets {
    /// Table 1 of the paper for Castlegate sandstone: c = 4.3 MPa, φ = 46.5°, ν = 0.2, and
    /// the UCS those c and φ imply, 2c·cos φ/(1 − sin φ) = 21.56 MPa (docs/physics.md §11.10;
    /// §3.2's "about 20 MPa" rounds it). A UCS target of 20 would pull against c and φ. The
    /// paper gives no Young's modulus, so E is not a target.
    pub fn table1() -> Self {
        let (c, phi) = (4.3e6, 46.5_f64.to_radians());
        Self {
            youngs_modulus: None,
            poisson_ratio: Some(0.2),
            ucs: Some(2.0 * c * phi.cos() / (1.0 - phi.sin())),
            cohesion: Some(c),
            friction_angle_deg: Some(46.5),
            weights: [1.0; 5],
            nu_over_confinements: false,
        }
    }

    /// Targets in the units the user gives them (GPa, -, MPa, MPa, degrees): each given one
    /// set, the others from Table 1 when `table1` is true, else not targets. Equal weights.
    pub fn from_user_units(
        table1: bool,
        e_gpa: Option<f64>,
        nu: Option<f64>,
        ucs_mpa: Option<f64>,
        c_mpa: Option<f64>,
        phi_deg: Option<f64>,
    ) -> Self {
        let base = if table1 {
            Self::table1()
        } else {
            Self {
                youngs_modulus: None,
                poisson_ratio: None,
                ucs: None,
                cohesion: None,
                friction_angle_deg: None,
                weights: [1.0; 5],
                nu_over_confinements: false,
            }
        };
        let or = |v: Option<f64>, unit: f64, d: Option<f64>| v.map(|x| x * unit).or(d);
        Self {
            youngs_modulus: or(e_gpa, 1e9, base.youngs_modulus),
            poisson_ratio: or(nu, 1.0, base.poisson_ratio),
            ucs: or(ucs_mpa, 1e6, base.ucs),
            cohesion: or(c_mpa, 1e6, base.cohesion),
            friction_angle_deg: or(phi_deg, 1.0, base.friction_angle_deg),
            weights: [1.0; 5],
            nu_over_confinements: false,
        }
    }

    fn list(&self) -> Vec<(usize, f64)> {
        [
            self.youngs_modulus,
            self.poisson_ratio,
            self.ucs,
            self.cohesion,
            self.friction_angle_deg,
        ]
        .iter()
        .enumerate()
        .filter_map(|(k, t)| t.map(|t| (k, t)))
        .collect()
    }

    fn needs_envelope(&self) -> bool {
        self.cohesion.is_some() || self.friction_angle_deg.is_some() || self.nu_over_confinements
    }
}

const NAMES: [&str; 5] = [
    "youngs_modulus",
    "poisson_ratio",
    "ucs",
    "cohesion",
    "friction_angle",
];
/// Display factor of each target (to GPa, 1, MPa, MPa, degrees).
const DISPLAY: [f64; 5] = [1e-9, 1.0, 1e-6, 1e-6, 1.0];

/// Inputs of [`calibrate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrateParams {
    /// Test settings and the starting material.
    pub base: TestParams,
    pub targets: Targets,
    pub params: Vec<CalParam>,
    /// Confinements (Pa) of the envelope when c or φ is a target; the first should be 0.
    pub confinements: Vec<f64>,
    pub max_evals: usize,
    /// Stop when every |relative residual| is below this.
    pub tolerance: f64,
    /// Packing seeds the objective averages over: each evaluation tests every seed's
    /// specimen and compares the means with the targets. Empty: the specimen's own seed.
    pub seeds: Vec<u64>,
}

impl Default for CalibrateParams {
    fn default() -> Self {
        Self {
            base: TestParams::default(),
            targets: Targets::table1(),
            params: vec![
                CalParam::Strengths,
                CalParam::ShearStrength,
                CalParam::StiffnessRatio,
            ],
            confinements: vec![0.0, 5e6, 10e6],
            max_evals: 16,
            tolerance: 0.03,
            seeds: Vec::new(),
        }
    }
}

/// One evaluation of the search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub index: usize,
    /// Log multipliers of the parameters relative to the start.
    pub log_factors: Vec<f64>,
    pub material: Material,
    /// Measured E (GPa), ν, UCS (MPa), c (MPa), φ (°), the mean over the seeds — NaN
    /// where not measured.
    pub measured: [f64; 5],
    /// The same figures for each seed, in the order of [`CalibrateParams::seeds`].
    #[serde(default)]
    pub per_seed: Vec<[f64; 5]>,
    /// Each seed's unconfined ν (`None`, JSON null, without an unconfined test or where the
    /// seed's tests failed), also when the target ν is the mean over the confinements.
    #[serde(default)]
    pub unconfined_nu_per_seed: Vec<Option<f64>>,
    /// Whether every test of every seed stopped after its peak (70 % post-peak drop), not at
    /// the strain cap.
    #[serde(default)]
    pub every_test_peaked: bool,
    pub objective: f64,
}

/// A target's final residual.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    pub name: String,
    /// Target and achieved value in display units (GPa, –, MPa, MPa, °).
    pub target: f64,
    pub achieved: f64,
    /// (achieved − target) / target.
    pub relative: f64,
}

/// Result of [`calibrate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub material: Material,
    pub residuals: Vec<Residual>,
    pub objective: f64,
    pub converged: bool,
    pub evaluations: Vec<Evaluation>,
    pub params: Vec<String>,
}

/// What one seed's tests give at one evaluation.
struct SeedFigures {
    /// E (Pa), ν, UCS (Pa), c (Pa), φ (°), as the targets compare them.
    figures: [f64; 5],
    unconfined_nu: Option<f64>,
    every_test_peaked: bool,
}

struct Search<'a> {
    cp: &'a CalibrateParams,
    /// One prepared packing per seed.
    preps: Vec<Prepared>,
    targets: Vec<(usize, f64)>,
    evals: Vec<Evaluation>,
}

impl Search<'_> {
    fn material(&self, x: &[f64]) -> Material {
        let mut m = self.cp.base.material;
        for (p, &xi) in self.cp.params.iter().zip(x) {
            p.scale(&mut m, xi.exp());
        }
        m
    }

    /// The figures (SI, degrees) of material `m` on one prepared packing, its unconfined ν
    /// and whether every test peaked, or an error.
    fn measure(&self, prep: &Prepared, m: Material) -> Result<SeedFigures, LabError> {
        let p = TestParams {
            material: m,
            specimen: prep.params,
            ..self.cp.base
        };
        let mut measured = [f64::NAN; 5];
        let peaked = |t: &TestResult| t.stopped_by == super::StopReason::PostPeakDrop;
        if self.cp.targets.needs_envelope() {
            let env = envelope_on(prep, &p, &self.cp.confinements)?;
            let unconfined_nu = env
                .tests
                .iter()
                .find(|t| t.confining_mpa == 0.0)
                .map(|t| t.poisson_ratio);
            let all_peaked = env.tests.iter().all(peaked);
            if let Some(u) = env.tests.iter().find(|t| t.confining_mpa == 0.0) {
                measured[0] = u.youngs_modulus_gpa * 1e9;
                measured[1] = u.poisson_ratio;
                measured[2] = u.peak_stress_mpa * 1e6;
            } else if let Some(f) = &env.fit {
                measured[2] = f.c0_mpa * 1e6;
            }
            if measured[0].is_nan() {
                // No unconfined test: E and ν from the least-confined one.
                let t = &env.tests[0];
                measured[0] = t.youngs_modulus_gpa * 1e9;
                measured[1] = t.poisson_ratio;
            }
            if self.cp.targets.nu_over_confinements {
                let n = env.tests.len() as f64;
                measured[1] = env.tests.iter().map(|t| t.poisson_ratio).sum::<f64>() / n;
            }
            if let Some(f) = &env.fit {
                measured[3] = f.cohesion_mpa * 1e6;
                measured[4] = f.friction_angle_deg;
            }
            Ok(SeedFigures {
                figures: measured,
                unconfined_nu,
                every_test_peaked: all_peaked,
            })
        } else {
            let t = compression_test_on(
                prep,
                &TestParams {
                    confining: 0.0,
                    ..p
                },
            )?;
            measured[0] = t.youngs_modulus_gpa * 1e9;
            measured[1] = t.poisson_ratio;
            measured[2] = t.peak_stress_mpa * 1e6;
            Ok(SeedFigures {
                figures: measured,
                unconfined_nu: Some(t.poisson_ratio),
                every_test_peaked: peaked(&t),
            })
        }
    }

    /// Runs the tests at `x` on every seed's packing; returns the residual vector of the
    /// seed means (relative errors × weights).
    fn eval(&mut self, x: &[f64]) -> Vec<f64> {
        let m = self.material(x);
        // The seeds' packings at once: each result is the same on any number of threads.
        let runs: Vec<Result<SeedFigures, LabError>> =
            self.preps.par_iter().map(|p| self.measure(p, m)).collect();
        let ok = runs.iter().all(Result::is_ok);
        let per_seed: Vec<[f64; 5]> = runs
            .iter()
            .map(|r| r.as_ref().map_or([f64::NAN; 5], |v| v.figures))
            .collect();
        let unconfined_nu_per_seed: Vec<Option<f64>> = runs
            .iter()
            .map(|r| r.as_ref().ok().and_then(|v| v.unconfined_nu))
            .collect();
        let every_test_peaked = runs
            .iter()
            .all(|r| r.as_ref().is_ok_and(|v| v.every_test_peaked));
        let n = per_seed.len().max(1) as f64;
        let mut measured = [0.0; 5];
        for (k, v) in measured.iter_mut().enumerate() {
            *v = per_seed.iter().map(|f| f[k]).sum::<f64>() / n;
        }
        let w = self.cp.targets.weights;
        let r: Vec<f64> = self
            .targets
            .iter()
            .map(|&(k, t)| {
                let e = w[k] * (measured[k] - t) / t;
                // A failed test or an envelope without a fit: a large, finite residual.
                if ok && e.is_finite() {
                    e
                } else {
                    10.0
                }
            })
            .collect();
        let objective = r.iter().map(|v| v * v).sum();
        let display = |f: &[f64; 5]| {
            let mut d = *f;
            for (v, u) in d.iter_mut().zip(DISPLAY) {
                *v *= u;
            }
            d
        };
        let shown = display(&measured);
        if std::env::var_os("SANDING_QUIET").is_none() {
            eprintln!(
                "[calibrate] eval {}: {} -> E {:.3} GPa, ν {:.3}, UCS {:.2} MPa, c {:.2} MPa, \
                 φ {:.1}°, objective {objective:.4e}",
                self.evals.len() + 1,
                self.cp
                    .params
                    .iter()
                    .zip(x)
                    .map(|(p, v)| format!("{} ×{:.4}", p.name(), v.exp()))
                    .collect::<Vec<_>>()
                    .join(", "),
                shown[0],
                shown[1],
                shown[2],
                shown[3],
                shown[4]
            );
        }
        self.evals.push(Evaluation {
            index: self.evals.len(),
            log_factors: x.to_vec(),
            material: m,
            measured: shown,
            per_seed: per_seed.iter().map(display).collect(),
            unconfined_nu_per_seed,
            every_test_peaked,
            objective,
        });
        r
    }
}

fn sumsq(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// Solves `a x = b` (n ≤ 8) by Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            let pivot = a[c].clone();
            for (x, y) in a[r].iter_mut().zip(&pivot).skip(c) {
                *x -= f * y;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    Some(x)
}

/// Finds micro-properties that reproduce `cp.targets` (see the module docs for the method).
pub fn calibrate(cp: &CalibrateParams) -> Result<Calibration, LabError> {
    if cp.params.is_empty() {
        return Err(LabError::Invalid(
            "calibrate: no parameters to search".into(),
        ));
    }
    let targets = cp.targets.list();
    if targets.is_empty() {
        return Err(LabError::Invalid("calibrate: no targets".into()));
    }
    // What each target can be: E, UCS and c positive, ν in (-1, 0.5), φ in (0, 90)°.
    const RANGES: [(f64, f64); 5] = [
        (0.0, f64::MAX),
        (-1.0, 0.5),
        (0.0, f64::MAX),
        (0.0, f64::MAX),
        (0.0, 90.0),
    ];
    for &(k, t) in &targets {
        let (lo, hi) = RANGES[k];
        if !(t > lo && t < hi) || t == 0.0 {
            let range = if hi == f64::MAX {
                "> 0".to_string()
            } else {
                format!("in ({lo}, {hi}), not 0")
            };
            return Err(LabError::Invalid(format!(
                "calibrate: the {} target must be {range}, got {t}",
                NAMES[k]
            )));
        }
    }
    if !(cp.tolerance > 0.0 && cp.tolerance < 1.0) {
        return Err(LabError::Invalid(format!(
            "calibrate: the tolerance must be in (0, 1), got {}",
            cp.tolerance
        )));
    }
    let fitted = cp.targets.cohesion.is_some() || cp.targets.friction_angle_deg.is_some();
    if fitted && cp.confinements.len() < 2 {
        return Err(LabError::Invalid(format!(
            "calibrate: c and φ targets need an envelope of at least two confinements, got {}",
            cp.confinements.len()
        )));
    }
    if cp.max_evals == 0 {
        return Err(LabError::Invalid(
            "calibrate: max_evals must be at least 1".into(),
        ));
    }
    cp.base.material.validate()?;
    let seeds = if cp.seeds.is_empty() {
        vec![cp.base.specimen.seed]
    } else {
        cp.seeds.clone()
    };
    let preps = seeds
        .iter()
        .map(|&seed| {
            prepare(&SpecimenParams {
                seed,
                ..cp.base.specimen
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut s = Search {
        cp,
        preps,
        targets,
        evals: Vec::new(),
    };
    let np = cp.params.len();
    let h = 0.15f64.ln_1p();
    let cap = 3f64.ln();
    let mut x = vec![0.0; np];
    let mut r = s.eval(&x);
    let done = |r: &[f64], s: &Search| {
        r.iter()
            .zip(&s.targets)
            .all(|(v, &(k, _))| (v / cp.targets.weights[k].max(1e-12)).abs() < cp.tolerance)
    };
    let jacobian = |s: &mut Search, x: &[f64], r: &[f64]| -> Vec<Vec<f64>> {
        // j[k][i] = d r_k / d x_i
        let mut j = vec![vec![0.0; np]; r.len()];
        for i in 0..np {
            let mut xi = x.to_vec();
            xi[i] += h;
            let ri = s.eval(&xi);
            for k in 0..r.len() {
                j[k][i] = (ri[k] - r[k]) / h;
            }
        }
        j
    };
    let mut converged = done(&r, &s);
    let mut j = Vec::new();
    let mut fresh = false;
    let mut lambda = 1e-2;
    while !converged && s.evals.len() < cp.max_evals {
        if !fresh && j.is_empty() {
            j = jacobian(&mut s, &x, &r);
            fresh = true;
            continue;
        }
        // (JᵀJ + λ diag(JᵀJ)) δ = −Jᵀ r
        let mut a = vec![vec![0.0; np]; np];
        let mut g = vec![0.0; np];
        for (k, rk) in r.iter().enumerate() {
            for i in 0..np {
                g[i] -= j[k][i] * rk;
                for l in 0..np {
                    a[i][l] += j[k][i] * j[k][l];
                }
            }
        }
        for (i, row) in a.iter_mut().enumerate() {
            row[i] += lambda * row[i].max(1e-6);
        }
        let Some(mut d) = solve(a, g) else {
            lambda *= 4.0;
            continue;
        };
        let big = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if big > cap {
            d.iter_mut().for_each(|v| *v *= cap / big);
        }
        let xn: Vec<f64> = x.iter().zip(&d).map(|(a, b)| a + b).collect();
        let rn = s.eval(&xn);
        if sumsq(&rn) < sumsq(&r) {
            // Broyden: J += (Δr − J δ) δᵀ / δᵀδ
            let dd: f64 = d.iter().map(|v| v * v).sum();
            for k in 0..r.len() {
                let jd: f64 = (0..np).map(|i| j[k][i] * d[i]).sum();
                let u = (rn[k] - r[k] - jd) / dd;
                for i in 0..np {
                    j[k][i] += u * d[i];
                }
            }
            x = xn;
            r = rn;
            fresh = false;
            lambda = (lambda / 3.0).max(1e-4);
            converged = done(&r, &s);
        } else {
            lambda *= 4.0;
            if !fresh {
                j.clear();
            }
        }
    }
    let best = s
        .evals
        .iter()
        .min_by(|a, b| a.objective.total_cmp(&b.objective))
        .cloned()
        .ok_or_else(|| LabError::Invalid("calibrate: no evaluation".into()))?;
    // A search whose every test failed has found nothing: say so rather than write a
    // material from it.
    if s.targets
        .iter()
        .any(|&(k, _)| !best.measured[k].is_finite())
    {
        return Err(LabError::Invalid(format!(
            "calibrate: no evaluation measured every target ({} evaluations; the best measured \
             {:?}, NaN where its tests failed)",
            s.evals.len(),
            best.measured
        )));
    }
    let residuals = s
        .targets
        .iter()
        .map(|&(k, t)| {
            let target = t * DISPLAY[k];
            let achieved = best.measured[k];
            Residual {
                name: NAMES[k].to_string(),
                target,
                achieved,
                relative: (achieved - target) / target,
            }
        })
        .collect();
    Ok(Calibration {
        material: best.material,
        residuals,
        objective: best.objective,
        converged,
        evaluations: s.evals,
        params: cp.params.iter().map(|p| p.name().to_string()).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve_small_system() {
        let a = vec![vec![2.0, 1.0], vec![1.0, 3.0]];
        let x = solve(a, vec![3.0, 5.0]).unwrap();
        assert!((x[0] - 0.8).abs() < 1e-12 && (x[1] - 1.4).abs() < 1e-12);
    }
}
