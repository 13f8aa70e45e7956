//! The virtual laboratory: unconfined and triaxial compression of a bonded
//! cylinder, the Mohr–Coulomb envelope from several confinements, and the calibration of
//! micro-properties (paper Table 2) against macro-properties (paper Table 1, §3.2).
//!
//! A test follows the PFC practice of Potyondy & Cundall (2004) on the engine of docs/physics.md §1–§4:
//!
//! 1. **Packing** ([`prepare`]): [`specimen::generate`] grows a cylinder of balls (radii
//!    U(0.4, 1.3) mm, Table 2) frictionless and seats it on servo walls at 1 MPa (docs/physics.md §4.1).
//!    The packing does not depend on the micro-properties under test, so one packing serves
//!    every test of an envelope and every evaluation of a calibration: differences between
//!    them come from the properties alone, not from a new random packing.
//! 2. **Material** (in [`compression_test_on`]): contact stiffness, friction and damping are
//!    applied, the walls get `kn_w = 4 R_mean E_c` (docs/physics.md §1.3), the specimen is re-seated,
//!    and a fraction of the contacts is bonded ([`specimen::bond`], docs/physics.md §2.4).
//! 3. **Confinement**: for σ3 > 0 the cylinder wall and the platens are servoed to σ3
//!    (isotropic, [`specimen::load`]). For an unconfined test the cylinder wall loses its
//!    servo and is moved to three times its radius, so it can never touch the specimen [CHOICE:
//!    a servo with target 0 keeps touching and pushing on a bulging specimen], and the
//!    specimen relaxes between fixed platens.
//! 4. **Axial loading**: both platens move toward each other at a constant speed (strain
//!    control) while the cylinder wall stays on its servo at σ3. The masses are
//!    density-scaled (docs/physics.md §3, allowed in quasi-static stages) so that every ball's safe time
//!    step is [`TestParams::scaled_dt`]; the strain rate is therefore a strain per step in
//!    disguise, and [`TestParams::strain_rate`] is quoted in that scaled time.
//!
//! **Quasi-static loading.** The default rate, 1.25 /s (1.25e-7 strain per step), is chosen
//! by docs/physics.md §4.3's criterion, recorded for every test ([`TestResult::unbalanced_ratio_mean`]):
//! from the start of loading to the peak, the mean unbalanced force stays below 1 % of the
//! mean contact force. The wave transit time (tens of steps across the specimen) is already
//! tiny against the loading time (10⁵ steps), so this ratio is the binding limit. With
//! Table 2's material, unconfined (the hardest case), it is 0.70 % on `--small` and 0.54 %
//! on R = 10 mm at 1.25 /s, against 1.13 % and 0.95 % at the former 2.5 /s; it falls about
//! in proportion to the rate. The peak of Table 2's unconfined specimen is *not* converged
//! in rate to 2 %, and no rate we tried (0.156–2.5 /s) makes it so: its bonds barely
//! percolate (fewer bonds than balls), the curve is a saw-tooth of bond-cascade slips, and
//! which tooth becomes the peak is chaotic. Changing the rate by 0.04 % (2.5 → 2.501 /s,
//! R = 10 mm) moves the UCS by 8 %; between 0.3125 and 2.5 /s it scatters over 1.60–2.34
//! MPa with no trend (full size, three runs: 3.24–3.42 MPa). Even the bond-controlled
//! material of tests/lab.rs has a bimodal peak (15.3 or 16.2 MPa); what halving the rate
//! leaves unchanged to < 2 % there is the stress–strain curve up to the peak.
//!
//! Measured on the way (compression positive, geomechanics convention of the spec):
//! axial stress = mean force of the two platens / initial cross-section; axial strain from
//! the platen gap; radial strain from the cylinder wall's radius when confined, otherwise
//! from the best-fit displacement gradient of all balls (as docs/physics.md §5's strain rate, applied
//! to displacements); volumetric strain `εa + 2 εr`; bonds broken in tension and shear.
//!
//! E is the **secant** modulus from the start of axial loading to 50 % of the peak deviator
//! stress (E50, Schanz et al. 1999, the definition the paper's §3.2 quotes for Rahmati's
//! calibration); ν = −Δεr/Δεa over the same range, always from the ball displacement fit.

mod calibrate;
mod envelope;
mod options;
mod plot;

pub use calibrate::{
    calibrate, CalParam, CalibrateParams, Calibration, Evaluation, Residual, Targets,
};
pub use envelope::{envelope, envelope_on, fit_mohr_coulomb, EnvelopeResult, MohrFit};
pub use options::LabOptions;
pub use plot::{CurveFigure, MohrFigure};

use std::path::Path;

use glam::{DMat3, DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::dem::wall::plane_gap;
use crate::dem::{BallMaterial, BondMaterial, DemError, Servo, Stiffness, WallShape};
use crate::output::OutputError;
use crate::scenario::MaterialSection;
use crate::specimen::{
    self, cycle_to_equilibrium, BondingParams, EquilibriumCriterion, FloaterElimination,
    FloaterOutcome, GenerationParams, Lateral, Loading, ShapeParams, Specimen,
};

const MPA: f64 = 1e6;
const GPA: f64 = 1e9;

/// Errors of the laboratory.
/// What ended a test's axial loading (written as its label in the result's JSON).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// The deviator stress fell below `stop_fraction` of its peak: the test found its strength.
    #[serde(rename = "post-peak drop")]
    PostPeakDrop,
    /// The axial strain reached the cap first: the peak may not have come.
    #[serde(rename = "strain cap")]
    StrainCap,
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::PostPeakDrop => "post-peak drop",
            Self::StrainCap => "strain cap",
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LabError {
    #[error(transparent)]
    Dem(#[from] DemError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}")]
    Invalid(String),
}

/// Micro-properties of the bonded-particle material (SI units), Table 2 by default.
/// [`Material::to_toml`] writes them as the scenario format's `[material]` table.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Grain density (kg/m³); Table 2: 2650.
    pub density: f64,
    /// Contact modulus E_c (Pa), PFC 4 convention `kn = 4 R E_c` (docs/physics.md §1.1); Table 2: 7 GPa.
    pub contact_modulus: f64,
    /// ks/kn of the contacts; Table 2: 0.2.
    pub stiffness_ratio: f64,
    /// Particle friction coefficient; Table 2: 1.5.
    pub friction: f64,
    /// Parallel-bond modulus Ē_c (Pa); Table 2: 20 GPa.
    pub bond_modulus: f64,
    /// k̄s/k̄n; Table 2: 0.2.
    pub bond_stiffness_ratio: f64,
    /// Bond tensile strength σ̄_c (Pa); Table 2: 400 MPa.
    pub bond_tensile_strength: f64,
    /// Bond shear strength τ̄_c (Pa); Table 2: 900 MPa.
    pub bond_shear_strength: f64,
    /// Fraction of contacts bonded; Table 2's "degree of bonding" 0.3 (docs/physics.md §2.5).
    pub bond_fraction: f64,
    /// Bond radius multiplier λ̄ ~ U(min, max) (paper §4.1; docs/physics.md §2.1: min = 1e-3).
    pub radius_multiplier_min: f64,
    pub radius_multiplier_max: f64,
    /// PFC local damping α (docs/physics.md §1.4); 0.7.
    pub local_damping: f64,
}

impl Default for Material {
    fn default() -> Self {
        Self {
            density: 2650.0,
            contact_modulus: 7.0 * GPA,
            stiffness_ratio: 0.2,
            friction: 1.5,
            bond_modulus: 20.0 * GPA,
            bond_stiffness_ratio: 0.2,
            bond_tensile_strength: 400.0 * MPA,
            bond_shear_strength: 900.0 * MPA,
            bond_fraction: 0.3,
            radius_multiplier_min: 1e-3,
            radius_multiplier_max: 1.0,
            local_damping: 0.7,
        }
    }
}

impl Material {
    /// The `[material]` table of a scenario file (scenario keys, engineering units; the
    /// default time-step safety factor).
    pub fn to_toml(&self) -> String {
        #[derive(Serialize)]
        struct File {
            material: MaterialSection,
        }
        toml::to_string(&File {
            material: self.to_section(),
        })
        .expect("a material always serialises")
    }

    /// The material of a scenario's `[material]` section (engineering units to SI; the
    /// time-step safety factor is not the lab's: its tests use a fixed step).
    pub fn from_section(m: &MaterialSection) -> Self {
        Self {
            density: m.density_kg_m3,
            contact_modulus: m.contact_modulus_gpa * GPA,
            stiffness_ratio: m.stiffness_ratio,
            friction: m.friction,
            bond_modulus: m.bond_modulus_gpa * GPA,
            bond_stiffness_ratio: m.bond_stiffness_ratio,
            bond_tensile_strength: m.bond_tensile_strength_mpa * MPA,
            bond_shear_strength: m.bond_shear_strength_mpa * MPA,
            bond_fraction: m.bond_fraction,
            radius_multiplier_min: m.radius_multiplier_min,
            radius_multiplier_max: m.radius_multiplier_max,
            local_damping: m.local_damping,
        }
    }

    /// This material as a scenario's `[material]` section (the default time-step safety).
    fn to_section(self) -> MaterialSection {
        MaterialSection {
            preset: None,
            density_kg_m3: self.density,
            contact_modulus_gpa: self.contact_modulus / GPA,
            stiffness_ratio: self.stiffness_ratio,
            friction: self.friction,
            bond_modulus_gpa: self.bond_modulus / GPA,
            bond_stiffness_ratio: self.bond_stiffness_ratio,
            bond_tensile_strength_mpa: self.bond_tensile_strength / MPA,
            bond_shear_strength_mpa: self.bond_shear_strength / MPA,
            bond_fraction: self.bond_fraction,
            radius_multiplier_min: self.radius_multiplier_min,
            radius_multiplier_max: self.radius_multiplier_max,
            local_damping: self.local_damping,
            ..MaterialSection::default()
        }
    }

    pub fn validate(&self) -> Result<(), LabError> {
        self.ball().validate()?;
        self.bond().validate()?;
        let bad = |what: &str, v: f64| Err(LabError::Invalid(format!("material: {what}, got {v}")));
        if !(0.0..=1.0).contains(&self.bond_fraction) {
            return bad("bond_fraction must be in [0, 1]", self.bond_fraction);
        }
        if !(self.radius_multiplier_min > 0.0 && self.radius_multiplier_min <= 1.0) {
            return bad(
                "radius_multiplier_min must be in (0, 1]",
                self.radius_multiplier_min,
            );
        }
        if !(self.radius_multiplier_min..=1.0).contains(&self.radius_multiplier_max) {
            return bad(
                "radius_multiplier_max must be in [radius_multiplier_min, 1]",
                self.radius_multiplier_max,
            );
        }
        if !(0.0..=1.0).contains(&self.local_damping) {
            return bad("local_damping must be in [0, 1]", self.local_damping);
        }
        Ok(())
    }

    pub fn ball(&self) -> BallMaterial {
        BallMaterial {
            density: self.density,
            stiffness: Stiffness::Pfc4 {
                modulus: self.contact_modulus,
                ratio: self.stiffness_ratio,
            },
            friction: self.friction,
        }
    }

    pub fn bond(&self) -> BondMaterial {
        BondMaterial {
            modulus: self.bond_modulus,
            stiffness_ratio: self.bond_stiffness_ratio,
            tensile_strength: self.bond_tensile_strength,
            shear_strength: self.bond_shear_strength,
        }
    }

    /// Both bond strengths multiplied by `s`.
    pub fn with_strength_scale(mut self, s: f64) -> Self {
        self.bond_tensile_strength *= s;
        self.bond_shear_strength *= s;
        self
    }
}

/// The packing: geometry, grain sizes, porosity, seed (SI units).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpecimenParams {
    pub radius: f64,
    pub height: f64,
    /// Radii U(r_min, r_max); Table 2: 0.4–1.3 mm.
    pub r_min: f64,
    pub r_max: f64,
    /// Target porosity of the generation (docs/physics.md §4.1: 0.36).
    pub porosity: f64,
    /// Seed of the packing and of the choice of bonded contacts.
    pub seed: u64,
    /// Isotropic seating stress (Pa), docs/physics.md §4.1 step 5: 1 MPa.
    pub seat_stress: f64,
    /// Floater elimination before bonding (docs/physics.md §4.1 step 5, off by default):
    /// balls with fewer than three contacts grow by 2 % a round, at most 50 rounds.
    #[serde(default)]
    pub eliminate_floaters: bool,
}

impl SpecimenParams {
    /// The default "full-size" specimen: a 1-inch plug, Ø 25 mm × 50 mm (h = 2 D, about
    /// 4,800 balls of Table 2's sizes, ~19 grains across). A Ø 38 × 76 mm core would take
    /// ~17,000 balls and 3–4× longer per test on two cores; use `--radius-mm 19`.
    pub fn standard() -> Self {
        Self {
            radius: 12.5e-3,
            height: 50e-3,
            r_min: 0.4e-3,
            r_max: 1.3e-3,
            porosity: 0.36,
            seed: 1,
            seat_stress: 1e6,
            eliminate_floaters: false,
        }
    }
    /// `--small`: R = 6 mm, h = 12 mm (about 260 balls), a test in seconds. Only ~5 grains
    /// across, so its figures are those of a coarse specimen, not of the rock.
    pub fn small() -> Self {
        Self {
            radius: 6e-3,
            height: 12e-3,
            ..Self::standard()
        }
    }
}

/// Inputs of one compression test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestParams {
    pub material: Material,
    pub specimen: SpecimenParams,
    /// Confining stress σ3 (Pa, compression positive); 0 = unconfined (UCS).
    pub confining: f64,
    /// Axial strain rate (1/s) in density-scaled time; the strain per step is
    /// `strain_rate × scaled_dt` (default 1.25 × 1e-7 = 1.25e-7). The default keeps the
    /// loading quasi-static by docs/physics.md §4.3 (unbalanced/contact force ratio < 1 % to the peak,
    /// see the module docs); 2.5 /s doubles the speed but reaches ~1 % on Table 2's UCS.
    pub strain_rate: f64,
    /// Time step of density scaling (s); every ball's mass is set so this is its safe step.
    pub scaled_dt: f64,
    /// Stop once the deviator stress falls below this fraction of its peak (0.7).
    pub stop_fraction: f64,
    /// Stop at this axial strain in any case (0.03).
    pub strain_cap: f64,
    /// Record a curve point every this much axial strain (5e-5).
    pub sample_strain: f64,
    /// Step cap of each preparation stage (seating, confinement, release).
    pub stage_max_steps: u64,
}

impl Default for TestParams {
    fn default() -> Self {
        Self {
            material: Material::default(),
            specimen: SpecimenParams::standard(),
            confining: 0.0,
            strain_rate: 1.25,
            scaled_dt: 1e-7,
            stop_fraction: 0.7,
            strain_cap: 0.03,
            sample_strain: 5e-5,
            stage_max_steps: 40_000,
        }
    }
}

/// One point of the curve (strains compression positive).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub step: u64,
    pub axial_strain: f64,
    /// Radial strain used for the volumetric strain (wall when confined, balls otherwise).
    pub radial_strain: f64,
    /// Radial strain from the ball displacement fit (used for ν).
    pub radial_strain_balls: f64,
    pub volumetric_strain: f64,
    /// Axial stress σ1 (Pa).
    pub axial_stress: f64,
    /// Lateral stress σ3 measured on the cylinder wall (Pa); 0 unconfined.
    pub lateral_stress: f64,
    /// Bonds broken so far (since bonding) in tension and in shear.
    pub broken_tension: u64,
    pub broken_shear: u64,
    /// Mean unbalanced force / mean contact force after the last step of the sample window
    /// (docs/physics.md §4.3's quasi-static ratio; 0 for the first point).
    #[serde(default)]
    pub unbalanced_ratio: f64,
}

impl Sample {
    pub fn deviator(&self) -> f64 {
        self.axial_stress - self.lateral_stress
    }
}

/// What one compression test gives. The JSON form has no wall-clock figures, so identical
/// runs print identical JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestResult {
    pub confining_mpa: f64,
    /// Peak axial stress σ1 (MPa) — the UCS when unconfined.
    pub peak_stress_mpa: f64,
    pub peak_deviator_mpa: f64,
    /// σ3 measured on the cylinder wall at the peak (MPa).
    pub lateral_stress_at_peak_mpa: f64,
    pub axial_strain_at_peak: f64,
    /// Secant modulus to 50 % of the peak deviator (GPa).
    pub youngs_modulus_gpa: f64,
    pub poisson_ratio: f64,
    pub bonds_installed: usize,
    /// Bonds broken from bonding to the end of the test.
    pub bonds_broken_tension: u64,
    pub bonds_broken_shear: u64,
    /// Of those, broken before the axial stage (release or confinement).
    pub bonds_broken_before_loading: u64,
    pub balls: usize,
    pub specimen_radius_mm: f64,
    pub specimen_height_mm: f64,
    /// Porosity inside the walls after bonding, before confinement or release.
    pub porosity: f64,
    /// Mean coordination number of the non-rattlers (two or more contacts, walls counted as
    /// PFC counts them) after bonding.
    #[serde(default)]
    pub coordination: f64,
    /// Share of the balls that hold no intact bond after bonding (docs/physics.md §4.1 step 6).
    #[serde(default)]
    pub unbonded_share: f64,
    pub strain_rate: f64,
    pub strain_per_step: f64,
    pub loading_steps: u64,
    /// Mean and largest [`Sample::unbalanced_ratio`] from the start of loading to the peak:
    /// the quasi-static check of docs/physics.md §4.3 (PFC: the loading is quasi-static while the
    /// unbalanced forces stay small against the contact forces).
    #[serde(default)]
    pub unbalanced_ratio_mean: f64,
    #[serde(default)]
    pub unbalanced_ratio_max: f64,
    /// What ended the axial loading.
    pub stopped_by: StopReason,
    pub seed: u64,
    #[serde(skip)]
    pub curve: Vec<Sample>,
}

impl TestResult {
    /// The curve as CSV (strains in %, stresses in MPa).
    pub fn curve_csv(&self) -> String {
        let mut s = String::from(
            "step,axial_strain_pct,radial_strain_pct,radial_strain_balls_pct,\
             volumetric_strain_pct,axial_stress_mpa,lateral_stress_mpa,deviator_mpa,\
             broken_tension,broken_shear,unbalanced_ratio\n",
        );
        for p in &self.curve {
            s.push_str(&format!(
                "{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{:.6}\n",
                p.step,
                100.0 * p.axial_strain,
                100.0 * p.radial_strain,
                100.0 * p.radial_strain_balls,
                100.0 * p.volumetric_strain,
                p.axial_stress / MPA,
                p.lateral_stress / MPA,
                p.deviator() / MPA,
                p.broken_tension,
                p.broken_shear,
                p.unbalanced_ratio
            ));
        }
        s
    }

    /// Writes `STEM.csv`, `STEM.png` and `STEM.svg`, and `STEM.json`.
    pub fn write(&self, dir: &Path, stem: &str, title: &str) -> Result<(), LabError> {
        std::fs::create_dir_all(dir).map_err(|source| LabError::Io {
            path: dir.display().to_string(),
            source,
        })?;
        write(
            &dir.join(format!("{stem}.csv")),
            self.curve_csv().as_bytes(),
        )?;
        write(
            &dir.join(format!("{stem}.json")),
            (serde_json::to_string_pretty(self).unwrap_or_default() + "\n").as_bytes(),
        )?;
        use crate::output::plot::Figure;
        CurveFigure {
            result: self,
            title: title.to_string(),
        }
        .save(&dir.join(stem))?;
        Ok(())
    }
}

pub(crate) fn write(path: &Path, data: &[u8]) -> Result<(), LabError> {
    crate::fsutil::write_atomic(path, data).map_err(|source| LabError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// A generated, seated, unbonded packing ready for any number of tests.
#[derive(Clone, Debug)]
pub struct Prepared {
    pub specimen: Specimen,
    pub params: SpecimenParams,
}

/// Generates and seats the packing (docs/physics.md §4.1 steps 1–5), frictionless growth, reference
/// stiffness of Table 2 (the tested stiffness is applied per test).
pub fn prepare(sp: &SpecimenParams) -> Result<Prepared, LabError> {
    let g = GenerationParams {
        shape: ShapeParams::Cylinder {
            radius: sp.radius,
            height: sp.height,
        },
        r_min: sp.r_min,
        r_max: sp.r_max,
        porosity: sp.porosity,
        seed: sp.seed,
        seat_stress: sp.seat_stress,
        // P&C 2004: grow frictionless for a dense isotropic packing; no pilot search.
        generation_friction: Some(0.0),
        criterion: EquilibriumCriterion {
            max_steps: 60_000,
            ..Default::default()
        },
        ..Default::default()
    };
    let specimen = specimen::generate(&g)?;
    Ok(Prepared {
        specimen,
        params: *sp,
    })
}

/// Runs one compression test on a new packing ([`prepare`] then [`compression_test_on`]).
pub fn compression_test(p: &TestParams) -> Result<TestResult, LabError> {
    let prep = prepare(&p.specimen)?;
    compression_test_on(&prep, p)
}

/// The cylinder's side wall (the lab's specimens are cylinders).
fn side(spec: &Specimen) -> usize {
    match spec.shape.lateral() {
        Lateral::Cylinder { side } => side,
        Lateral::Box { x, .. } => x[0],
    }
}

fn cylinder_radius(spec: &Specimen) -> f64 {
    match spec.sim.walls[side(spec)].shape {
        WallShape::Cylinder { radius, .. } => radius,
        WallShape::Plane { .. } => f64::NAN,
    }
}

fn criterion(p: &TestParams) -> EquilibriumCriterion {
    EquilibriumCriterion {
        max_steps: p.stage_max_steps,
        ..Default::default()
    }
}

/// How fast the lab's servo walls may move (m/s in scaled time).
const SERVO_SPEED: f64 = 0.5;

/// Applies the material to a clone of the packing, re-seats it and bonds it at the seating
/// stress (docs/physics.md §4.1 steps 5–6): the specimen every test starts from, and the
/// number of bonds installed.
fn bonded_specimen(prep: &Prepared, p: &TestParams) -> Result<Bonded, LabError> {
    let sp = &prep.params;
    let m = &p.material;
    let mut spec = prep.specimen.clone();
    let crit = criterion(p);

    // Material: stiffness, mass, friction, damping; walls as stiff as a mean ball.
    let ball = m.ball();
    let radii = spec.sim.particles.radius.clone();
    spec.sim.set_radii(&radii, &ball)?;
    spec.sim.particles.friction.fill(m.friction);
    spec.sim.params.local_damping = m.local_damping;
    let kw = ball.stiffness.ball(0.5 * (sp.r_min + sp.r_max)).0;
    for w in &mut spec.sim.walls {
        w.kn = kw;
    }
    spec.sim.force_rebuild();
    let seat = Servo {
        max_speed: SERVO_SPEED,
        ..Servo::new(sp.seat_stress)
    };
    for w in &mut spec.sim.walls {
        w.servo = Some(seat);
    }
    scale_density(&mut spec.sim, p.scaled_dt)?;
    cycle_to_equilibrium(&mut spec.sim, &crit)?;
    // With the material's stiffness, as the bonds will find the packing.
    let floaters = if sp.eliminate_floaters {
        let alone: std::rc::Rc<dyn crate::domain::comm::Comm> =
            std::rc::Rc::new(crate::domain::comm::Alone);
        let dt = p.scaled_dt;
        let out = specimen::eliminate_floaters(
            &mut spec,
            &FloaterElimination::default(),
            &ball,
            &crit,
            &alone,
            |sim| scale_density(sim, dt),
        )?;
        Some(out)
    } else {
        None
    };

    // Bonds at the seating stress (docs/physics.md §4.1 step 6).
    let bonds = specimen::bond(
        &mut spec,
        &BondingParams {
            fraction: m.bond_fraction,
            multiplier_min: m.radius_multiplier_min,
            multiplier_max: m.radius_multiplier_max,
            material: m.bond(),
            ..Default::default()
        },
    )?;
    scale_density(&mut spec.sim, p.scaled_dt)?;
    Ok(Bonded {
        spec,
        bonds,
        floaters,
    })
}

/// What [`bonded_specimen`] makes: the specimen, the bonds it installed and, when asked
/// for, what the floater elimination did.
struct Bonded {
    spec: Specimen,
    bonds: usize,
    floaters: Option<FloaterOutcome>,
}

/// The bonded specimen a test starts from (as [`compression_test_on`] makes it) and its
/// structure: porosity, coordination, the balls without a bond, and those at the wall of a
/// hole drilled on its axis.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SpecimenReport {
    pub balls: usize,
    pub specimen_radius_mm: f64,
    pub specimen_height_mm: f64,
    /// Porosity inside the walls after bonding.
    pub porosity: f64,
    /// Mean coordination number of the non-rattlers, as [`TestResult::coordination`].
    pub coordination: f64,
    pub bonds_installed: usize,
    /// Share of the balls that hold no intact bond.
    pub unbonded_share: f64,
    /// Share of the balls without a contact (ball or wall). With
    /// [`Self::floater_share`], Potyondy & Cundall's floaters, which their genesis removes
    /// before bonding ([`crate::specimen::Specimen::floaters`]).
    pub contact_free_share: f64,
    /// Share of the balls with fewer than three contacts (an intact bond counting as one).
    pub floater_share: f64,
    /// What the floater elimination did, when it was asked for (`--eliminate-floaters`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floater_elimination: Option<FloaterOutcome>,
    /// The hole: the balls whose centres lie within this radius of the axis are taken out
    /// with their bonds, as drilling takes them out (docs/physics.md §4.4), without stepping.
    pub hole_radius_mm: f64,
    pub hole_removed: usize,
    /// The band at the hole wall: balls whose centres lie within two of the largest radii
    /// outside the hole, the band the drilling stage of a run reports on.
    pub hole_wall_band_mm: f64,
    pub hole_wall_balls: usize,
    /// Share of the band's balls that hold no intact bond to a ball left in place.
    pub hole_wall_unbonded_share: f64,
    pub seed: u64,
    /// The commit of the build that made it ([`crate::BUILD`]).
    pub build: String,
}

/// [`SpecimenReport`] of the specimen a test with `p` starts from, with a hole of
/// `hole_radius` (m) on its axis.
pub fn specimen_report(
    prep: &Prepared,
    p: &TestParams,
    hole_radius: f64,
) -> Result<SpecimenReport, LabError> {
    p.material.validate()?;
    let r = cylinder_radius(&prep.specimen);
    let band = 2.0 * prep.params.r_max;
    if !(hole_radius > 0.0 && hole_radius + band < r) {
        return Err(LabError::Invalid(format!(
            "--hole-radius-mm must be > 0 and leave its wall band (2 r_max = {:.2} mm) inside \
             the specimen's radius of {:.2} mm; got {} mm",
            band * 1e3,
            r * 1e3,
            hole_radius * 1e3
        )));
    }
    let Bonded {
        spec,
        bonds,
        floaters: eliminated,
    } = bonded_specimen(prep, p)?;
    let (free, n) = spec.unbonded(f64::INFINITY);
    let wall = spec.unbonded_at_hole_wall(hole_radius, band);
    let floaters = spec.floaters();
    let [bottom, top] = spec.shape.platens();
    Ok(SpecimenReport {
        balls: n,
        specimen_radius_mm: cylinder_radius(&spec) * 1e3,
        specimen_height_mm: plane_gap(&spec.sim.walls[bottom], &spec.sim.walls[top]) * 1e3,
        porosity: spec.porosity(),
        coordination: spec.mean_coordination(2),
        bonds_installed: bonds,
        unbonded_share: free as f64 / n.max(1) as f64,
        contact_free_share: floaters.contact_free as f64 / floaters.balls.max(1) as f64,
        floater_share: floaters.fewer_than_three as f64 / floaters.balls.max(1) as f64,
        floater_elimination: eliminated,
        hole_radius_mm: hole_radius * 1e3,
        hole_removed: wall.removed,
        hole_wall_band_mm: band * 1e3,
        hole_wall_balls: wall.balls,
        hole_wall_unbonded_share: wall.unbonded as f64 / wall.balls.max(1) as f64,
        seed: prep.params.seed,
        build: crate::BUILD.into(),
    })
}

/// Applies the material to a clone of the packing, re-seats, bonds, confines or releases,
/// then loads axially at constant strain rate until the post-peak drop or the strain cap.
pub fn compression_test_on(prep: &Prepared, p: &TestParams) -> Result<TestResult, LabError> {
    p.material.validate()?;
    let check = |ok: bool, what: &str| {
        if ok {
            Ok(())
        } else {
            Err(LabError::Invalid(what.to_string()))
        }
    };
    check(
        p.confining >= 0.0 && p.confining.is_finite(),
        "confining stress must be >= 0",
    )?;
    check(
        p.strain_rate > 0.0 && p.scaled_dt > 0.0,
        "strain rate and scaled dt must be > 0",
    )?;
    check(
        p.strain_cap > 0.0 && p.sample_strain > 0.0,
        "strain cap and sampling must be > 0",
    )?;
    check(
        p.stop_fraction > 0.0 && p.stop_fraction < 1.0,
        "stop fraction must be in (0, 1)",
    )?;
    let sp = &prep.params;
    let crit = criterion(p);
    let Bonded {
        mut spec, bonds, ..
    } = bonded_specimen(prep, p)?;
    let servo_speed = SERVO_SPEED;

    // Confinement or release.
    let r_seated = cylinder_radius(&spec);
    let porosity = spec.porosity();
    let coordination = spec.mean_coordination(2);
    let unbonded_share = {
        let (free, n) = spec.unbonded(f64::INFINITY);
        free as f64 / n.max(1) as f64
    };
    let confined = p.confining > 0.0;
    if confined {
        specimen::load(
            &mut spec,
            &Loading::Cylinder {
                radial: p.confining,
                axial: Some(p.confining),
            },
            servo_speed,
            &crit,
        )?;
    } else {
        let i = side(&spec);
        let w = &mut spec.sim.walls[i];
        w.servo = None;
        w.velocity = 0.0;
        w.shape = WallShape::Cylinder {
            axis: DVec2::ZERO,
            radius: 3.0 * r_seated,
            inside: true,
        };
        for i in spec.shape.platens() {
            let w = &mut spec.sim.walls[i];
            w.servo = None;
            w.velocity = 0.0;
        }
        spec.sim.force_rebuild();
        cycle_to_equilibrium(&mut spec.sim, &crit)?;
    }

    // Axial loading, strain controlled.
    scale_density(&mut spec.sim, p.scaled_dt)?;
    let dt = spec.sim.dt();
    let [bottom, top] = spec.shape.platens();
    let h0 = plane_gap(&spec.sim.walls[bottom], &spec.sim.walls[top]);
    let r0 = if confined {
        cylinder_radius(&spec)
    } else {
        r_seated
    };
    let area = std::f64::consts::PI * r0 * r0;
    let speed = 0.5 * p.strain_rate * h0;
    for i in [bottom, top] {
        let w = &mut spec.sim.walls[i];
        w.servo = None;
        w.velocity = speed;
    }
    let side_wall = side(&spec);
    let broken_before = spec.sim.broken().by_load();
    // The strain fits hold ball indices from here on, so the balls keep their memory slots.
    spec.sim.set_reorder_every(0);
    let pos0 = spec.sim.particles.pos.clone();
    let core = core_balls(&spec, &pos0, r0, sp.r_max);
    let per_sample = ((p.sample_strain / (p.strain_rate * dt)).round() as u64).max(1);
    let rescale_every = 200u64;
    let mut curve = vec![sample(&spec, &pos0, &core, h0, r0, confined, 0, 0.0, 0.0)];
    let (mut peak, mut peak_at) = (f64::NEG_INFINITY, 0usize);
    let mut steps = 0u64;
    let stopped_by: StopReason;
    loop {
        let (mut fsum, mut ssum, mut ratio) = (0.0, 0.0, 0.0);
        for k in 0..per_sample {
            spec.sim.step()?;
            steps += 1;
            let w = &spec.sim.walls;
            fsum += 0.5 * (w[bottom].normal_force + w[top].normal_force);
            ssum += if confined { w[side_wall].stress } else { 0.0 };
            if k + 1 == per_sample {
                // Before any rescaling: that may rebuild the lists and drop the forces.
                ratio = spec.sim.equilibrium_ratio().mean;
            }
            if steps.is_multiple_of(rescale_every) {
                // New contacts near the platens stiffen balls: keep every one stable.
                scale_density(&mut spec.sim, dt)?;
            }
        }
        let n = per_sample as f64;
        let mut s = sample(
            &spec,
            &pos0,
            &core,
            h0,
            r0,
            confined,
            steps,
            fsum / n / area,
            ssum / n,
        );
        s.unbalanced_ratio = ratio;
        curve.push(s);
        let d = s.deviator();
        if d > peak {
            peak = d;
            peak_at = curve.len() - 1;
        }
        if s.axial_strain >= p.strain_cap {
            stopped_by = StopReason::StrainCap;
            break;
        }
        if peak > 0.0 && d < p.stop_fraction * peak && curve.len() > peak_at + 2 {
            stopped_by = StopReason::PostPeakDrop;
            break;
        }
    }
    let pk = curve[peak_at];
    let (e, nu) = elastic_at_half_peak(&curve, peak_at);
    let last = curve.last().copied().unwrap_or(pk);
    let to_peak = &curve[1.min(peak_at)..=peak_at];
    let ratio_mean = to_peak.iter().map(|s| s.unbalanced_ratio).sum::<f64>() / to_peak.len() as f64;
    let ratio_max = to_peak
        .iter()
        .map(|s| s.unbalanced_ratio)
        .fold(0.0, f64::max);
    Ok(TestResult {
        confining_mpa: p.confining / MPA,
        peak_stress_mpa: pk.axial_stress / MPA,
        peak_deviator_mpa: pk.deviator() / MPA,
        lateral_stress_at_peak_mpa: pk.lateral_stress / MPA,
        axial_strain_at_peak: pk.axial_strain,
        youngs_modulus_gpa: e / GPA,
        poisson_ratio: nu,
        bonds_installed: bonds,
        bonds_broken_tension: last.broken_tension,
        bonds_broken_shear: last.broken_shear,
        bonds_broken_before_loading: broken_before,
        balls: spec.sim.particles.len(),
        specimen_radius_mm: r0 * 1e3,
        specimen_height_mm: h0 * 1e3,
        porosity,
        coordination,
        unbonded_share,
        strain_rate: p.strain_rate,
        strain_per_step: p.strain_rate * dt,
        loading_steps: steps,
        unbalanced_ratio_mean: ratio_mean,
        unbalanced_ratio_max: ratio_max,
        stopped_by,
        seed: sp.seed,
        curve,
    })
}

/// Density scaling (docs/physics.md §3) with a floor: `Simulation::scale_density` gives a ball held
/// only by a tiny bond (λ̄ near 1e-3) a tiny mass, which the next contact to form makes
/// unstable; here no ball is lighter than `kn_i Δt²/f²` (its own spring, the floor the
/// engine uses for a free ball), and the inertia not below `2/5 m R²` nor below
/// `ks_i R_i² Δt²/f²`, the rotational stiffness of one new contact (docs/physics.md §3).
/// The second floor acts only above ks/kn = 0.4, where `2/5 m R²` no longer covers it.
fn scale_density(sim: &mut crate::dem::Simulation, dt: f64) -> Result<(), DemError> {
    sim.scale_density(dt)?;
    mass_floors(sim, dt);
    Ok(())
}

/// The floors of [`scale_density`] on balls already density-scaled for step `dt`.
fn mass_floors(sim: &mut crate::dem::Simulation, dt: f64) {
    let f = sim.params().timestep_safety;
    let s = dt * dt / (f * f);
    let p = &mut sim.particles;
    for i in 0..p.len() {
        let r2 = p.radius[i] * p.radius[i];
        p.mass[i] = p.mass[i].max(p.kn[i] * s);
        p.inertia[i] = p.inertia[i].max(0.4 * p.mass[i] * r2).max(p.ks[i] * r2 * s);
    }
}

/// Radial strain (compression positive) from the best-fit displacement gradient of the
/// core balls `core` (indices): `L = (Σ ũ⊗x̃)(Σ x̃⊗x̃)⁻¹` (docs/physics.md §5's fit, on displacements),
/// εr = −(L_xx + L_yy)/2. The core excludes the surface layer, whose unbonded balls with
/// no contact left drift away undamped once the cylinder wall is gone.
fn radial_strain_fit(pos0: &[DVec3], pos: &[DVec3], core: &[usize]) -> f64 {
    let n = core.len();
    if n < 4 {
        return 0.0;
    }
    let inv = 1.0 / n as f64;
    let x_mean = core.iter().map(|&i| pos0[i]).sum::<DVec3>() * inv;
    let u_mean = core.iter().map(|&i| pos[i] - pos0[i]).sum::<DVec3>() * inv;
    let (mut a, mut b) = (DMat3::ZERO, DMat3::ZERO);
    for &i in core {
        let x = pos0[i] - x_mean;
        let u = pos[i] - pos0[i] - u_mean;
        // outer(p, q) has column j equal to p q_j.
        a += DMat3::from_cols(u * x.x, u * x.y, u * x.z);
        b += DMat3::from_cols(x * x.x, x * x.y, x * x.z);
    }
    if b.determinant().abs() < 1e-30 {
        return 0.0;
    }
    let l = a * b.inverse();
    -0.5 * (l.x_axis.x + l.y_axis.y)
}

/// Balls more than `2 r_max` inside the seated radius and clear of both platens (for a
/// specimen too small to have 20 such balls, the inner half of the radius and height).
fn core_balls(spec: &Specimen, pos0: &[DVec3], r0: f64, r_max: f64) -> Vec<usize> {
    let w = &spec.sim.walls;
    let [bottom, top] = spec.shape.platens();
    let (z0, z1) = match (w[bottom].shape, w[top].shape) {
        (WallShape::Plane { point: a, .. }, WallShape::Plane { point: b, .. }) => (a.z, b.z),
        _ => (f64::NEG_INFINITY, f64::INFINITY),
    };
    let pick = |dr: f64, dz: f64| -> Vec<usize> {
        (0..pos0.len())
            .filter(|&i| {
                let x = pos0[i];
                x.x.hypot(x.y) < r0 - dr && x.z > z0 + dz && x.z < z1 - dz
            })
            .collect()
    };
    let c = pick(2.0 * r_max, 2.0 * r_max);
    if c.len() >= 20 {
        c
    } else {
        pick(0.5 * r0, 0.25 * (z1 - z0))
    }
}

#[allow(clippy::too_many_arguments)]
fn sample(
    spec: &Specimen,
    pos0: &[DVec3],
    core: &[usize],
    h0: f64,
    r0: f64,
    confined: bool,
    step: u64,
    axial_stress: f64,
    lateral_stress: f64,
) -> Sample {
    let w = &spec.sim.walls;
    let [bottom, top] = spec.shape.platens();
    let ea = (h0 - plane_gap(&w[bottom], &w[top])) / h0;
    let er_balls = radial_strain_fit(pos0, &spec.sim.particles.pos, core);
    let er = if confined {
        (r0 - cylinder_radius(spec)) / r0
    } else {
        er_balls
    };
    Sample {
        step,
        axial_strain: ea,
        radial_strain: er,
        radial_strain_balls: er_balls,
        volumetric_strain: ea + 2.0 * er,
        axial_stress,
        lateral_stress,
        broken_tension: spec.sim.broken().tension,
        broken_shear: spec.sim.broken().shear,
        unbalanced_ratio: 0.0,
    }
}

/// Secant E and ν from the first point to where the deviator first reaches 50 % of the
/// peak (linear interpolation between the two bracketing points).
fn elastic_at_half_peak(curve: &[Sample], peak_at: usize) -> (f64, f64) {
    let s0 = curve[0];
    let d0 = s0.deviator();
    let half = 0.5 * curve[peak_at].deviator();
    let Some(k) = (1..=peak_at).find(|&k| curve[k].deviator() >= half) else {
        return (f64::NAN, f64::NAN);
    };
    let (a, b) = (curve[k - 1], curve[k]);
    let t = if b.deviator() > a.deviator() {
        ((half - a.deviator()) / (b.deviator() - a.deviator())).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let ea = a.axial_strain + t * (b.axial_strain - a.axial_strain);
    let er = a.radial_strain_balls + t * (b.radial_strain_balls - a.radial_strain_balls);
    let dea = ea - s0.axial_strain;
    if dea <= 0.0 {
        return (f64::NAN, f64::NAN);
    }
    ((half - d0) / dea, -(er - s0.radial_strain_balls) / dea)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::{DemParams, Simulation};

    /// After the floors, a free ball stays stable when its first contact forms, whatever
    /// ks/kn: m ≥ kn Δt²/f² for the translation and I ≥ ks R² Δt²/f² for the rotation
    /// about the contact (docs/physics.md §3). At ks/kn = 0.8 the second floor is needed:
    /// 2/5 m R² alone gives 0.4 kn R² Δt²/f².
    #[test]
    fn floors_keep_a_first_contact_stable_at_any_stiffness_ratio() {
        for ratio in [0.2, 0.4, 0.8, 1.0] {
            let mut sim = Simulation::new(DemParams::default(), 1).unwrap();
            let mat = Material {
                stiffness_ratio: ratio,
                ..Material::default()
            }
            .ball();
            for (k, r) in [0.4e-3, 1.3e-3].into_iter().enumerate() {
                sim.add_ball(DVec3::new(0.01 * k as f64, 0.0, 0.0), r, &mat)
                    .unwrap();
            }
            let dt = 1e-7;
            scale_density(&mut sim, dt).unwrap();
            let f = sim.params().timestep_safety;
            let p = &sim.particles;
            for i in 0..p.len() {
                let (kn, ks, r) = (p.kn[i], p.ks[i], p.radius[i]);
                assert!((ks / kn - ratio).abs() < 1e-12);
                assert!(f * (p.mass[i] / kn).sqrt() >= dt * (1.0 - 1e-12));
                assert!(
                    f * (p.inertia[i] / (ks * r * r)).sqrt() >= dt * (1.0 - 1e-12),
                    "ks/kn {ratio}: rotation unstable"
                );
            }
        }
    }
}
