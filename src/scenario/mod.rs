//! Scenario files: one readable TOML file describes a whole sanding study —
//! material, specimen, loading and drilling, flow, the schedule of load steps and outputs —
//! with units in the key names (`_mm`, `_mpa`, `_gpa`, `_darcy`, `_cp`). Every field has a
//! default: the paper's value where it gives one, the model's choice (docs/physics.md §9) where it does not.
//! Built-in presets cover every case of the paper (docs/physics.md §8.1).

pub mod cache;
pub mod checkpoint;
pub mod figures;
pub mod materials;
pub mod presets;
pub mod reanalyse;
pub mod record;
pub mod run;

use serde::{Deserialize, Serialize};

use crate::coupling::{CouplingParams, LoadStep, ProductionRule, SteadyParams};
use crate::dem::{BallMaterial, BondMaterial, DemParams, Stiffness};
use crate::flow::{
    FlowParams, PermeabilityParams, PorosityRateSource, RadialSpacing, SandingOnset, SeepageScale,
};
use crate::measure::{BlockPorosity, SphereSizing};
use crate::specimen::{
    BondingParams, DrillParams, EquilibriumCriterion, GenerationParams, Loading, Shape, ShapeParams,
};
use crate::units::{CENTIPOISE, DARCY, GPA, MM, MPA};

/// A scenario error: names the key and what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{0}")]
    Parse(String),
    #[error("{key}: {message}")]
    Invalid { key: String, message: String },
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// A TOML value as a folder or column label: strings bare, others as TOML writes them.
pub fn value_label(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn bad(key: &str, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.into(),
        message: message.into(),
    }
}

/// What a numeric scenario key must satisfy ([`Scenario::rules`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rule {
    /// > 0 and at most [`Rule::LARGEST`].
    Positive,
    /// >= 0 and at most [`Rule::LARGEST`].
    NonNegative,
    /// In the closed interval [lo, hi].
    In(f64, f64),
    /// In the open interval (lo, hi).
    Open(f64, f64),
    /// A count of at least this much.
    AtLeast(f64),
}

impl Rule {
    /// The largest value a scenario key takes: far beyond any physical one, and finite
    /// once converted to SI units (MPa and GPa to Pa).
    pub const LARGEST: f64 = 1e100;

    /// The refusal of `value` for `key`, naming the allowed range; NaN fails every rule.
    pub fn check(self, key: &str, value: f64) -> Result<(), ScenarioError> {
        let v = value;
        let ok = match self {
            Rule::Positive => v > 0.0 && v <= Self::LARGEST,
            Rule::NonNegative => (0.0..=Self::LARGEST).contains(&v),
            Rule::In(lo, hi) => (lo..=hi).contains(&v),
            Rule::Open(lo, hi) => v > lo && v < hi,
            Rule::AtLeast(n) => v >= n,
        };
        if ok {
            return Ok(());
        }
        Err(bad(
            key,
            match self {
                Rule::Positive if v > Self::LARGEST => {
                    format!("must be > 0 and at most 1e100, got {v:e}")
                }
                Rule::NonNegative if v > Self::LARGEST => {
                    format!("must be >= 0 and at most 1e100, got {v:e}")
                }
                Rule::Positive => format!("must be > 0, got {v}"),
                Rule::NonNegative => format!("must be >= 0, got {v}"),
                Rule::In(lo, hi) => format!("must be in [{lo}, {hi}], got {v}"),
                Rule::Open(lo, hi) => format!("must be in ({lo}, {hi}), got {v}"),
                Rule::AtLeast(n) => format!("must be >= {n}, got {v}"),
            },
        ))
    }
}

/// `[run]`: identification and randomness.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunSection {
    /// Name used in titles and the summary.
    pub name: String,
    /// Seed of everything random (generation, bonding).
    pub seed: u64,
    /// A seed ensemble: run the scenario once per seed, each into its own `seed=K/` folder
    /// (below each `KEY=VALUE/` folder of a sweep). Empty: one run with `seed`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub seeds: Vec<u64>,
    /// Free text.
    pub description: String,
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            name: "scenario".into(),
            seed: 1,
            seeds: Vec::new(),
            description: String::new(),
        }
    }
}

/// `[material]`: Table 2 micro-properties and damping (docs/physics.md §0–§2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaterialSection {
    /// A named material (`sanding material list`) whose values are this table's defaults;
    /// keys given here override it, key by key ([`materials`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    pub density_kg_m3: f64,
    /// Ball contact modulus E_c (PFC 4: kn = 4 R E_c).
    pub contact_modulus_gpa: f64,
    /// ks/kn.
    pub stiffness_ratio: f64,
    /// Ball friction coefficient μ.
    pub friction: f64,
    /// Parallel-bond modulus Ē_c.
    pub bond_modulus_gpa: f64,
    pub bond_stiffness_ratio: f64,
    pub bond_tensile_strength_mpa: f64,
    pub bond_shear_strength_mpa: f64,
    /// Fraction of contacts bonded (Table 2's "degree of bonding", docs/physics.md §2.5).
    pub bond_fraction: f64,
    /// Bond radius multiplier λ̄ ~ U(min, max) (paper: U(0, 1); spec: min 1e-3).
    pub radius_multiplier_min: f64,
    pub radius_multiplier_max: f64,
    /// PFC local damping α (docs/physics.md §1.4).
    pub local_damping: f64,
    /// Safety factor on the critical time step (docs/physics.md §3).
    pub timestep_safety: f64,
}

impl Default for MaterialSection {
    fn default() -> Self {
        Self {
            preset: None,
            density_kg_m3: 2650.0,
            contact_modulus_gpa: 7.0,
            stiffness_ratio: 0.2,
            friction: 1.5,
            bond_modulus_gpa: 20.0,
            bond_stiffness_ratio: 0.2,
            bond_tensile_strength_mpa: 400.0,
            bond_shear_strength_mpa: 900.0,
            bond_fraction: 0.3,
            radius_multiplier_min: 1e-3,
            radius_multiplier_max: 1.0,
            local_damping: 0.7,
            timestep_safety: 0.8,
        }
    }
}

/// Specimen shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    Box,
    Cylinder,
}

/// `[specimen]`: geometry, radius distribution, porosity, seating (docs/physics.md §4.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpecimenSection {
    pub shape: ShapeKind,
    /// Box size (paper's block: 120 × 120 × 15 mm).
    pub size_x_mm: f64,
    pub size_y_mm: f64,
    pub size_z_mm: f64,
    /// Cylinder radius and height (paper's TWC: 80 mm, 15 mm).
    pub radius_mm: f64,
    pub height_mm: f64,
    /// Ball radii, uniform in [r_min, r_max] (Table 2: 0.4–1.3 mm).
    pub r_min_mm: f64,
    pub r_max_mm: f64,
    /// Target interior porosity (docs/physics.md §4.1: 0.36).
    pub porosity: f64,
    pub seat_stress_mpa: f64,
    /// Friction during growth; omit to find it from the target porosity.
    pub generation_friction: Option<f64>,
    /// Steps per growth stage and number of stages.
    pub growth_stages: usize,
    pub steps_per_stage: u64,
    /// Load a saved specimen (`.specimen`) instead of generating, bonding, loading, drilling.
    pub load_from: Option<String>,
    /// Install the bonds after loading to the target stress instead of before (docs/physics.md §4.1).
    pub bond_at_target_stress: bool,
    /// Grow the floaters (balls with fewer than three contacts) after seating, before
    /// bonding, as Potyondy & Cundall's genesis does (docs/physics.md §4.1 step 5). Written
    /// to a run's scenario.toml only when true.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub eliminate_floaters: bool,
}

impl Default for SpecimenSection {
    fn default() -> Self {
        Self {
            shape: ShapeKind::Box,
            size_x_mm: 120.0,
            size_y_mm: 120.0,
            size_z_mm: 15.0,
            radius_mm: 80.0,
            height_mm: 15.0,
            r_min_mm: 0.4,
            r_max_mm: 1.3,
            porosity: 0.36,
            seat_stress_mpa: 1.0,
            generation_friction: None,
            growth_stages: 10,
            steps_per_stage: 200,
            load_from: None,
            bond_at_target_stress: false,
            eliminate_floaters: false,
        }
    }
}

/// `[loading]`: in-situ stresses, drilling and the quasi-static criterion (docs/physics.md §4.2–§4.4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoadingSection {
    /// Box: effective stress on the x walls (σH), y walls (σh) and z walls (σv).
    pub sigma_x_mpa: f64,
    pub sigma_y_mpa: f64,
    pub sigma_z_mpa: f64,
    /// Box: after compaction the z walls are `fixed` (plane strain) or stay on `servo`.
    pub vertical: VerticalBc,
    /// Cylinder: radial stress on the outer wall; platens fixed (paper) or on servo at σz.
    pub sigma_r_mpa: f64,
    pub platens: VerticalBc,
    /// Largest wall speed of the servo (m/s).
    pub servo_speed_m_s: f64,
    /// Equilibrium criterion: mean unbalanced / mean contact force (paper: 1 %).
    pub equilibrium_ratio: f64,
    pub stress_tolerance: f64,
    pub max_steps: u64,
    /// Borehole radius (paper: 8 mm); 0 = no hole.
    pub hole_radius_mm: f64,
    pub drill_stages: usize,
    pub drill_steps_per_stage: u64,
    /// DEM steps with production checks after drilling and before the flow starts.
    pub preflow_steps: u64,
}

/// Boundary condition of the walls normal to the hole axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VerticalBc {
    Fixed,
    Servo,
}

impl Default for LoadingSection {
    fn default() -> Self {
        Self {
            sigma_x_mpa: 60.0,
            sigma_y_mpa: 60.0,
            sigma_z_mpa: 60.0,
            vertical: VerticalBc::Fixed,
            sigma_r_mpa: 60.0,
            platens: VerticalBc::Fixed,
            servo_speed_m_s: 0.5,
            equilibrium_ratio: 0.01,
            stress_tolerance: 0.02,
            max_steps: 200_000,
            hole_radius_mm: 8.0,
            drill_stages: 10,
            drill_steps_per_stage: 2000,
            preflow_steps: 2000,
        }
    }
}

/// `[flow]`: grid, fluid, coupling switches (docs/physics.md §6).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlowSection {
    /// Run the coupled flow stage at all (false: a dry run that stops after drilling and the
    /// pre-flow stage, like the TWC verification without flow).
    pub enabled: bool,
    pub nr: usize,
    pub ntheta: usize,
    pub nz: usize,
    /// Outer flow radius (box: 60 mm [docs/physics.md §8.2]; TWC: 80 mm).
    pub outer_radius_mm: f64,
    pub spacing: RadialSpacing,
    pub permeability_darcy: f64,
    pub viscosity_cp: f64,
    pub compressibility_1_pa: f64,
    pub p_inner_mpa: f64,
    pub dem_steps_per_iteration: u64,
    pub seepage_interval: u64,
    /// Recompute a ball's seepage force once it moved this fraction of its radius (0: always).
    pub seepage_tolerance: f64,
    pub porosity_rate_source: PorosityRateSource,
    pub seepage_scale: SeepageScale,
    pub production_rule: ProductionRule,
    /// Sanded-zone permeability (paper: 100 D).
    pub k_sanded_darcy: f64,
    /// Fully-sanded threshold on the measured porosity (paper: 0.85).
    pub sanded_porosity_threshold: f64,
    pub sanded_assigned_porosity: f64,
    pub sphere_sizing: SphereSizing,
    /// Where the block spheres measure porosity: `whole_sphere` (the paper's rule, default)
    /// or `clipped_to_flow_domain` (docs/physics.md §5, near-wall bias).
    #[serde(skip_serializing_if = "is_default")]
    pub block_porosity: BlockPorosity,
    /// When a block starts sanding: `count_decrease` (the paper's rule, default: its
    /// sphere's count fell) or `produced_grains` (only grains produced from inside its
    /// sphere; docs/physics.md §6.6).
    #[serde(skip_serializing_if = "is_default")]
    pub sanding_onset: SandingOnset,
    pub steady_iterations: u32,
    pub steady_tolerance: f64,
    pub steady_mass_tolerance: f64,
}

impl Default for FlowSection {
    fn default() -> Self {
        Self {
            enabled: true,
            nr: 9,
            ntheta: 18,
            nz: 2,
            outer_radius_mm: 60.0,
            spacing: RadialSpacing::Geometric,
            permeability_darcy: 0.5,
            viscosity_cp: 1.0,
            compressibility_1_pa: 4.5e-10,
            p_inner_mpa: 0.0,
            dem_steps_per_iteration: 10_000,
            seepage_interval: 1,
            seepage_tolerance: 0.01,
            porosity_rate_source: PorosityRateSource::DeformationOnly,
            seepage_scale: SeepageScale::Paper,
            production_rule: ProductionRule::Default,
            k_sanded_darcy: 100.0,
            sanded_porosity_threshold: 0.85,
            sanded_assigned_porosity: 0.95,
            sphere_sizing: SphereSizing::Circumscribing,
            block_porosity: BlockPorosity::WholeSphere,
            sanding_onset: SandingOnset::CountDecrease,
            steady_iterations: 3,
            steady_tolerance: 0.05,
            steady_mass_tolerance: 1e-3,
        }
    }
}

/// One `[[schedule]]` entry: a load step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleStep {
    /// Box: effective stress on the x walls (σH); cylinder: radial stress. Default: loading.
    #[serde(default)]
    pub sigma_h_max_mpa: Option<f64>,
    /// Box: effective stress on the y walls (σh). Default: loading.
    #[serde(default)]
    pub sigma_h_min_mpa: Option<f64>,
    /// Outer boundary pore pressure P0 (required).
    pub p0_mpa: f64,
    /// Longest simulated time of this step (required, > 0).
    pub max_time_s: f64,
    /// Fewest iterations before a steady state may end the step.
    #[serde(default = "one")]
    pub min_iterations: u32,
}

fn one() -> u32 {
    1
}

/// `[output]`: what is written and how often.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputSection {
    /// VTK frames every this many flow iterations (0: only the last).
    pub vtk_every: u64,
    /// Checkpoint every this many flow iterations (also on Ctrl-C and at the end).
    pub checkpoint_every: u64,
    /// Radial spacing of the rings of measurement spheres (≤ 1 mm).
    pub ring_spacing_mm: f64,
    /// Radius of the ring spheres.
    pub ring_sphere_radius_mm: f64,
    /// Figures at the end of the run.
    pub figures: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            vtk_every: 5,
            checkpoint_every: 5,
            ring_spacing_mm: 1.0,
            ring_sphere_radius_mm: 2.0,
            figures: true,
        }
    }
}

/// A whole scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    #[serde(default)]
    pub run: RunSection,
    #[serde(default)]
    pub material: MaterialSection,
    #[serde(default)]
    pub specimen: SpecimenSection,
    #[serde(default)]
    pub loading: LoadingSection,
    #[serde(default)]
    pub flow: FlowSection,
    #[serde(default)]
    pub schedule: Vec<ScheduleStep>,
    #[serde(default)]
    pub output: OutputSection,
    /// Optional series of runs that differ in one key (e.g. the outer-pressure series).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<Sweep>,
}

/// `[sweep]`: run the scenario once per value of one key, each into its own sub-folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// Dotted key, e.g. `flow.dem_steps_per_iteration`; `schedule.KEY` sets KEY in every
    /// load step.
    pub key: String,
    pub values: Vec<toml::Value>,
}

impl Scenario {
    /// The runs of a sweep and of a seed ensemble as (sub-folder name, scenario): one per
    /// sweep value (`KEY=VALUE`), each once per seed (`seed=K`, or `KEY=VALUE/seed=K`); or the
    /// scenario itself with an empty name.
    pub fn expand(&self) -> Result<Vec<(String, Scenario)>, ScenarioError> {
        let cases = self.expand_sweep()?;
        if self.run.seeds.is_empty() {
            return Ok(cases);
        }
        let mut out = Vec::with_capacity(cases.len() * self.run.seeds.len());
        for (sub, case) in cases {
            for &seed in &self.run.seeds {
                let mut c = case.clone();
                c.run.seeds.clear();
                c.run.seed = seed;
                c.run.name = format!("{} seed={seed}", case.run.name);
                let folder = if sub.is_empty() {
                    format!("seed={seed}")
                } else {
                    format!("{sub}/seed={seed}")
                };
                out.push((folder, c));
            }
        }
        Ok(out)
    }

    fn expand_sweep(&self) -> Result<Vec<(String, Scenario)>, ScenarioError> {
        let Some(sw) = &self.sweep else {
            return Ok(vec![(String::new(), self.clone())]);
        };
        if sw.values.is_empty() {
            return Err(bad("sweep.values", "needs at least one value"));
        }
        let mut base = self.clone();
        base.sweep = None;
        let key = sw.key.split_once('.').map_or("", |k| k.1);
        let mut out: Vec<(String, Scenario)> = Vec::new();
        for v in &sw.values {
            // Each value names its case's folder inside the run's: one path component, and
            // one folder per value.
            let label = value_label(v);
            if label.is_empty() || label.contains(['/', '\\', '\0']) {
                return Err(bad(
                    "sweep.values",
                    format!("{label:?} cannot name a folder: no '/', '\\' or empty values"),
                ));
            }
            let folder = format!("{key}={label}");
            if out.iter().any(|(f, _)| *f == folder) {
                return Err(bad(
                    "sweep.values",
                    format!("{label:?} appears twice; each value runs into its own folder"),
                ));
            }
            let mut scn = base
                .with_overrides(&[(sw.key.clone(), v.clone())])
                .map_err(|e| match e {
                    ScenarioError::Invalid { key, message } if key == "override" => {
                        bad("sweep.key", message)
                    }
                    ScenarioError::Invalid { key, message } if key == "override.value" => {
                        bad("sweep.values", message)
                    }
                    e => e,
                })?;
            scn.run.name = format!("{} {}={}", self.run.name, sw.key, label);
            out.push((folder, scn));
        }
        Ok(out)
    }

    /// This scenario with each `(SECTION.KEY, value)` set, by the keys' TOML path
    /// (`schedule.KEY` sets KEY in every load step), validated. A key the section does not
    /// have is refused ("override"), as is a value of the wrong type ("override.value").
    pub fn with_overrides(&self, kv: &[(String, toml::Value)]) -> Result<Scenario, ScenarioError> {
        let mut t = toml::Value::try_from(self).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        for (path, v) in kv {
            let (section, key) = path
                .split_once('.')
                .ok_or_else(|| bad("override", format!("{path:?} must be SECTION.KEY")))?;
            let sec = t
                .get_mut(section)
                .ok_or_else(|| bad("override", format!("no section [{section}]")))?;
            match sec {
                toml::Value::Array(steps) => {
                    for st in steps {
                        if let Some(tab) = st.as_table_mut() {
                            tab.insert(key.to_string(), v.clone());
                        }
                    }
                }
                // A named material replaces the whole table; later overrides apply on top.
                toml::Value::Table(tab) if section == "material" && key == "preset" => {
                    let named = toml::Table::from_iter([("preset".to_string(), v.clone())]);
                    *tab = materials::resolve(&named)
                        .map_err(|e| bad("override", format!("{path} = {v}: {e}")))?;
                }
                toml::Value::Table(tab) => {
                    if !tab.contains_key(key) && section != "specimen" && key != "seeds" {
                        return Err(bad("override", format!("[{section}] has no key {key:?}")));
                    }
                    tab.insert(key.to_string(), v.clone());
                }
                _ => return Err(bad("override", format!("{section} is not a table"))),
            }
        }
        let text = toml::to_string(&t).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        let scn: Scenario = toml::from_str(&text).map_err(|e| {
            let what: Vec<String> = kv.iter().map(|(k, v)| format!("{k} = {v}")).collect();
            bad("override.value", format!("{}: {e}", what.join(", ")))
        })?;
        scn.validate()?;
        Ok(scn)
    }

    /// Parses and validates a scenario; errors name the key.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let blank = |l: &str| l.trim().is_empty() || l.trim_start().starts_with('#');
        if text.lines().all(blank) {
            return Err(ScenarioError::Parse(
                "the scenario is empty (see `sanding preset show demo` for a complete one)".into(),
            ));
        }
        let mut s: Scenario =
            toml::from_str(text).map_err(|e| ScenarioError::Parse(bounded(&e.to_string())))?;
        if s.material.preset.is_some() {
            // The named material under the keys the file sets itself.
            let raw: toml::Table = toml::from_str(text).expect("parsed once already");
            let own = raw.get("material").and_then(|m| m.as_table()).cloned();
            let table = materials::resolve(&own.unwrap_or_default())?;
            s.material = toml::Value::Table(table)
                .try_into()
                .map_err(|e| ScenarioError::Parse(bounded(&e.to_string())))?;
        }
        s.validate()?;
        Ok(s)
    }

    /// The full resolved scenario, defaults filled in.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a scenario always serialises")
    }

    /// Checks every value before any work or any file: each key against its rule
    /// ([`Scenario::rules`]), then the geometry across keys, then the parameter structs the
    /// engine, specimen and flow are built from through their own validators, so that
    /// `sanding check` refuses whatever `sanding run` would.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        for (key, value, rule) in self.rules() {
            rule.check(&key, value)?;
        }
        self.check_geometry()?;
        self.check_built_parameters()?;
        let mut seen = std::collections::BTreeSet::new();
        if let Some(dup) = self.run.seeds.iter().find(|s| !seen.insert(**s)) {
            return Err(bad(
                "run.seeds",
                format!("seed {dup} appears twice; each seed is one run"),
            ));
        }
        if self.sweep.is_some() {
            self.expand()?;
        }
        Ok(())
    }

    /// Whether the scenario stands for several runs (a sweep, a seed ensemble or both),
    /// each into its own sub-folder ([`Scenario::expand`]).
    pub fn is_multi(&self) -> bool {
        self.sweep.is_some() || !self.run.seeds.is_empty()
    }

    /// Every numeric key with the rule it must satisfy (the specimen's only when it is
    /// generated, the flow's only when the flow is on).
    pub fn rules(&self) -> Vec<(String, f64, Rule)> {
        use Rule::*;
        let mut t: Vec<(String, f64, Rule)> = Vec::new();
        let mut put = |k: &str, v: f64, r: Rule| t.push((k.to_string(), v, r));
        let m = &self.material;
        put("material.density_kg_m3", m.density_kg_m3, Positive);
        put(
            "material.contact_modulus_gpa",
            m.contact_modulus_gpa,
            Positive,
        );
        put("material.stiffness_ratio", m.stiffness_ratio, NonNegative);
        put("material.friction", m.friction, NonNegative);
        put("material.bond_modulus_gpa", m.bond_modulus_gpa, Positive);
        put(
            "material.bond_stiffness_ratio",
            m.bond_stiffness_ratio,
            NonNegative,
        );
        let (sn, ss) = (m.bond_tensile_strength_mpa, m.bond_shear_strength_mpa);
        put("material.bond_tensile_strength_mpa", sn, Positive);
        put("material.bond_shear_strength_mpa", ss, Positive);
        put("material.bond_fraction", m.bond_fraction, In(0.0, 1.0));
        let lmin = m.radius_multiplier_min;
        put("material.radius_multiplier_min", lmin, In(1e-6, 1.0));
        let lmax = m.radius_multiplier_max;
        put("material.radius_multiplier_max", lmax, In(lmin, 1.0));
        put("material.local_damping", m.local_damping, In(0.0, 1.0));
        put("material.timestep_safety", m.timestep_safety, In(0.01, 1.0));
        let sp = &self.specimen;
        if sp.load_from.is_none() {
            match sp.shape {
                ShapeKind::Box => {
                    put("specimen.size_x_mm", sp.size_x_mm, Positive);
                    put("specimen.size_y_mm", sp.size_y_mm, Positive);
                    put("specimen.size_z_mm", sp.size_z_mm, Positive);
                }
                ShapeKind::Cylinder => {
                    put("specimen.radius_mm", sp.radius_mm, Positive);
                    put("specimen.height_mm", sp.height_mm, Positive);
                }
            }
            put("specimen.r_min_mm", sp.r_min_mm, Positive);
            put("specimen.r_max_mm", sp.r_max_mm, Positive);
            let (lo, hi) = crate::specimen::REACHABLE_POROSITY;
            put("specimen.porosity", sp.porosity, In(lo, hi));
            put("specimen.seat_stress_mpa", sp.seat_stress_mpa, Positive);
            if let Some(mu) = sp.generation_friction {
                put("specimen.generation_friction", mu, In(0.0, 10.0));
            }
            put(
                "specimen.growth_stages",
                sp.growth_stages as f64,
                AtLeast(1.0),
            );
            put(
                "specimen.steps_per_stage",
                sp.steps_per_stage as f64,
                AtLeast(1.0),
            );
        }
        let l = &self.loading;
        put("loading.sigma_x_mpa", l.sigma_x_mpa, Positive);
        put("loading.sigma_y_mpa", l.sigma_y_mpa, Positive);
        put("loading.sigma_z_mpa", l.sigma_z_mpa, Positive);
        put("loading.sigma_r_mpa", l.sigma_r_mpa, Positive);
        put("loading.servo_speed_m_s", l.servo_speed_m_s, Positive);
        put(
            "loading.equilibrium_ratio",
            l.equilibrium_ratio,
            In(1e-6, 1.0),
        );
        put(
            "loading.stress_tolerance",
            l.stress_tolerance,
            In(1e-6, 1.0),
        );
        put("loading.max_steps", l.max_steps as f64, AtLeast(1.0));
        put("loading.hole_radius_mm", l.hole_radius_mm, NonNegative);
        if l.hole_radius_mm > 0.0 {
            put("loading.drill_stages", l.drill_stages as f64, AtLeast(1.0));
        }
        let f = &self.flow;
        if f.enabled {
            put("flow.nr", f.nr as f64, AtLeast(1.0));
            put("flow.ntheta", f.ntheta as f64, AtLeast(3.0));
            put("flow.nz", f.nz as f64, AtLeast(1.0));
            put("flow.outer_radius_mm", f.outer_radius_mm, Positive);
            put("flow.permeability_darcy", f.permeability_darcy, Positive);
            put("flow.viscosity_cp", f.viscosity_cp, Positive);
            put(
                "flow.compressibility_1_pa",
                f.compressibility_1_pa,
                Positive,
            );
            put("flow.p_inner_mpa", f.p_inner_mpa, NonNegative);
            let steps = f.dem_steps_per_iteration as f64;
            put("flow.dem_steps_per_iteration", steps, AtLeast(1.0));
            put(
                "flow.seepage_interval",
                f.seepage_interval as f64,
                AtLeast(1.0),
            );
            put("flow.seepage_tolerance", f.seepage_tolerance, In(0.0, 1.0));
            put("flow.k_sanded_darcy", f.k_sanded_darcy, Positive);
            let (t, a) = (f.sanded_porosity_threshold, f.sanded_assigned_porosity);
            put("flow.sanded_porosity_threshold", t, Open(0.0, 1.0));
            put("flow.sanded_assigned_porosity", a, Open(0.0, 1.0));
            put(
                "flow.steady_iterations",
                f.steady_iterations as f64,
                AtLeast(1.0),
            );
            put("flow.steady_tolerance", f.steady_tolerance, NonNegative);
            put(
                "flow.steady_mass_tolerance",
                f.steady_mass_tolerance,
                NonNegative,
            );
            for (k, st) in self.schedule.iter().enumerate() {
                put(&format!("schedule[{k}].p0_mpa"), st.p0_mpa, NonNegative);
                put(
                    &format!("schedule[{k}].max_time_s"),
                    st.max_time_s,
                    Positive,
                );
                if let Some(v) = st.sigma_h_max_mpa {
                    put(&format!("schedule[{k}].sigma_h_max_mpa"), v, Positive);
                }
                if let Some(v) = st.sigma_h_min_mpa {
                    put(&format!("schedule[{k}].sigma_h_min_mpa"), v, Positive);
                }
            }
        }
        let o = &self.output;
        put("output.ring_spacing_mm", o.ring_spacing_mm, In(1e-3, 1.0));
        put(
            "output.ring_sphere_radius_mm",
            o.ring_sphere_radius_mm,
            Positive,
        );
        t
    }

    /// The rules that tie keys together: radii, the specimen, the hole and the flow grid.
    fn check_geometry(&self) -> Result<(), ScenarioError> {
        let (sp, l, f) = (&self.specimen, &self.loading, &self.flow);
        if sp.load_from.is_none() {
            if sp.r_max_mm < sp.r_min_mm {
                return Err(bad(
                    "specimen.r_max_mm",
                    format!(
                        "radius range is inverted: r_min_mm {} > r_max_mm {}",
                        sp.r_min_mm, sp.r_max_mm
                    ),
                ));
            }
            let shape = self.nominal_shape();
            // The generator needs room for a few of the largest balls across the thinnest
            // dimension (the same rule as `GenerationParams::validate`).
            let thin = match shape {
                Shape::Box { size } => size[0].min(size[1]).min(size[2]),
                Shape::Cylinder { radius, height } => (2.0 * radius).min(height),
            };
            if thin < 4.0 * sp.r_max_mm {
                return Err(bad(
                    "specimen.r_max_mm",
                    format!(
                        "{} mm is too large for the specimen: its smallest dimension {thin} mm \
                         must be at least 4 r_max_mm = {} mm",
                        sp.r_max_mm,
                        4.0 * sp.r_max_mm
                    ),
                ));
            }
            let half = match shape {
                Shape::Box { size } => 0.5 * size[0].min(size[1]),
                Shape::Cylinder { radius, .. } => radius,
            };
            if l.hole_radius_mm >= half {
                return Err(bad(
                    "loading.hole_radius_mm",
                    format!(
                        "{} mm is not smaller than the specimen's half width {half} mm",
                        l.hole_radius_mm
                    ),
                ));
            }
        }
        if !f.enabled {
            return Ok(());
        }
        if l.hole_radius_mm == 0.0 {
            return Err(bad(
                "loading.hole_radius_mm",
                "the flow needs a borehole (> 0)",
            ));
        }
        if f.outer_radius_mm <= l.hole_radius_mm {
            return Err(bad(
                "flow.outer_radius_mm",
                format!(
                    "{} mm must exceed the hole radius {} mm",
                    f.outer_radius_mm, l.hole_radius_mm
                ),
            ));
        }
        if sp.load_from.is_none() {
            let fits = self.nominal_shape().max_flow_radius();
            if f.outer_radius_mm > fits * (1.0 + 1e-12) {
                return Err(bad(
                    "flow.outer_radius_mm",
                    format!(
                        "{} mm reaches outside the rock (at most {fits} mm, the largest \
                         circle inside the specimen)",
                        f.outer_radius_mm
                    ),
                ));
            }
        }
        if self.schedule.is_empty() {
            return Err(bad(
                "schedule",
                "the flow needs at least one [[schedule]] step",
            ));
        }
        Ok(())
    }

    /// The specimen's shape as the scenario states it, in mm.
    fn nominal_shape(&self) -> Shape {
        let sp = &self.specimen;
        match sp.shape {
            ShapeKind::Box => Shape::Box {
                size: [sp.size_x_mm, sp.size_y_mm, sp.size_z_mm],
            },
            ShapeKind::Cylinder => Shape::Cylinder {
                radius: sp.radius_mm,
                height: sp.height_mm,
            },
        }
    }

    /// The parameter structs a run builds, checked by their own validators: whatever the
    /// table above misses, the run would refuse later, so it is refused here, under the
    /// library's name for the field.
    fn check_built_parameters(&self) -> Result<(), ScenarioError> {
        let lib = |e: &dyn std::fmt::Display| ScenarioError::Invalid {
            key: "scenario".into(),
            message: e.to_string(),
        };
        self.dem_params().validate().map_err(|e| lib(&e))?;
        self.ball_material().validate().map_err(|e| lib(&e))?;
        self.bonding().material.validate().map_err(|e| lib(&e))?;
        if self.specimen.load_from.is_none() {
            self.generation().validate().map_err(|e| lib(&e))?;
        }
        if self.flow.enabled {
            let c = self.coupling();
            c.permeability.validate().map_err(|e| lib(&e))?;
            let mut flow = c.flow;
            flow.r_inner = self.loading.hole_radius_mm * MM;
            flow.height = match self.specimen.shape {
                ShapeKind::Box => self.specimen.size_z_mm,
                ShapeKind::Cylinder => self.specimen.height_mm,
            } * MM;
            if self.specimen.load_from.is_none() {
                flow.validate().map_err(|e| lib(&e))?;
            }
        }
        Ok(())
    }

    /// Estimated peak memory of the run (bytes): balls, listed pairs, bonds, spheres.
    pub fn memory_estimate(&self) -> u64 {
        let balls = self.ball_count() as u64;
        // Per ball: SoA fields (~250 B), ~3 listed pairs (~40 B + ~72 B out), incidence,
        // bonds (~150 B × 0.5), checkpoint copies (×2). Measured ~1.5 kB per ball.
        balls * 1500 * 2 + 64 * 1024 * 1024
    }

    /// Number of balls this scenario generates.
    pub fn ball_count(&self) -> usize {
        match &self.specimen.load_from {
            Some(_) => 0,
            None => self.generation().ball_count(),
        }
    }

    pub fn ball_material(&self) -> BallMaterial {
        let m = &self.material;
        BallMaterial {
            density: m.density_kg_m3,
            stiffness: Stiffness::Pfc4 {
                modulus: m.contact_modulus_gpa * GPA,
                ratio: m.stiffness_ratio,
            },
            friction: m.friction,
        }
    }

    pub fn dem_params(&self) -> DemParams {
        DemParams {
            local_damping: self.material.local_damping,
            timestep_safety: self.material.timestep_safety,
            ..DemParams::default()
        }
    }

    pub fn bonding(&self) -> BondingParams {
        let m = &self.material;
        BondingParams {
            fraction: m.bond_fraction,
            multiplier_min: m.radius_multiplier_min,
            multiplier_max: m.radius_multiplier_max,
            material: BondMaterial {
                modulus: m.bond_modulus_gpa * GPA,
                stiffness_ratio: m.bond_stiffness_ratio,
                tensile_strength: m.bond_tensile_strength_mpa * MPA,
                shear_strength: m.bond_shear_strength_mpa * MPA,
            },
            ..BondingParams::default()
        }
    }

    pub fn criterion(&self) -> EquilibriumCriterion {
        EquilibriumCriterion {
            ratio: self.loading.equilibrium_ratio,
            stress_tolerance: self.loading.stress_tolerance,
            max_steps: self.loading.max_steps,
            ..EquilibriumCriterion::default()
        }
    }

    pub fn generation(&self) -> GenerationParams {
        let sp = &self.specimen;
        GenerationParams {
            shape: match sp.shape {
                ShapeKind::Box => ShapeParams::Box {
                    x: sp.size_x_mm * MM,
                    y: sp.size_y_mm * MM,
                    z: sp.size_z_mm * MM,
                },
                ShapeKind::Cylinder => ShapeParams::Cylinder {
                    radius: sp.radius_mm * MM,
                    height: sp.height_mm * MM,
                },
            },
            r_min: sp.r_min_mm * MM,
            r_max: sp.r_max_mm * MM,
            porosity: sp.porosity,
            seed: self.run.seed,
            seat_stress: sp.seat_stress_mpa * MPA,
            generation_friction: sp.generation_friction,
            growth_stages: sp.growth_stages,
            steps_per_stage: sp.steps_per_stage,
            servo_speed: self.loading.servo_speed_m_s,
            criterion: EquilibriumCriterion {
                max_steps: self.loading.max_steps.min(50_000),
                ..self.criterion()
            },
            material: self.ball_material(),
            params: self.dem_params(),
            floaters: sp
                .eliminate_floaters
                .then(crate::specimen::FloaterElimination::default),
            ..GenerationParams::default()
        }
    }

    pub fn loading(&self) -> Loading {
        let l = &self.loading;
        match self.specimen.shape {
            ShapeKind::Box => Loading::Box {
                sigma: [
                    l.sigma_x_mpa * MPA,
                    l.sigma_y_mpa * MPA,
                    l.sigma_z_mpa * MPA,
                ],
                vertical_fixed: l.vertical == VerticalBc::Fixed,
            },
            ShapeKind::Cylinder => Loading::Cylinder {
                radial: l.sigma_r_mpa * MPA,
                axial: match l.platens {
                    VerticalBc::Fixed => None,
                    VerticalBc::Servo => Some(l.sigma_z_mpa * MPA),
                },
            },
        }
    }

    pub fn drilling(&self) -> DrillParams {
        DrillParams {
            radius: self.loading.hole_radius_mm * MM,
            stages: self.loading.drill_stages,
            steps_per_stage: self.loading.drill_steps_per_stage,
            criterion: self.criterion(),
        }
    }

    pub fn coupling(&self) -> CouplingParams {
        let f = &self.flow;
        CouplingParams {
            flow: FlowParams {
                nr: f.nr,
                ntheta: f.ntheta,
                nz: f.nz,
                r_outer: f.outer_radius_mm * MM,
                spacing: f.spacing,
                permeability: f.permeability_darcy * DARCY,
                porosity: self.specimen.porosity,
                viscosity: f.viscosity_cp * CENTIPOISE,
                compressibility: f.compressibility_1_pa,
                p_inner: f.p_inner_mpa * MPA,
                porosity_rate_source: f.porosity_rate_source,
                ..FlowParams::default()
            },
            dem_steps_per_iteration: f.dem_steps_per_iteration,
            seepage_interval: f.seepage_interval,
            seepage_tolerance: f.seepage_tolerance,
            production_rule: f.production_rule,
            seepage_scale: f.seepage_scale,
            permeability: PermeabilityParams {
                threshold: f.sanded_porosity_threshold,
                k_max: f.k_sanded_darcy * DARCY,
                assigned_porosity: f.sanded_assigned_porosity,
                onset: f.sanding_onset,
                ..PermeabilityParams::default()
            },
            sphere_sizing: f.sphere_sizing,
            block_porosity: f.block_porosity,
            steady: SteadyParams {
                iterations: f.steady_iterations,
                tolerance: f.steady_tolerance,
                mass_tolerance: f.steady_mass_tolerance,
            },
            ..CouplingParams::default()
        }
    }

    pub fn schedule(&self) -> Vec<LoadStep> {
        let l = &self.loading;
        let (hmax, hmin) = match self.specimen.shape {
            ShapeKind::Box => (l.sigma_x_mpa, l.sigma_y_mpa),
            ShapeKind::Cylinder => (l.sigma_r_mpa, l.sigma_r_mpa),
        };
        self.schedule
            .iter()
            .map(|s| LoadStep {
                sigma: [
                    s.sigma_h_max_mpa.unwrap_or(hmax) * MPA,
                    s.sigma_h_min_mpa.unwrap_or(hmin) * MPA,
                ],
                p0: s.p0_mpa * MPA,
                max_time: s.max_time_s,
                min_iterations: s.min_iterations,
            })
            .collect()
    }
}

/// A parser message with every quoted input line cut to [`QUOTE_CHARS`] characters, so that
/// a huge one-line file cannot produce a huge error.
pub(crate) fn bounded(msg: &str) -> String {
    msg.lines()
        .map(|l| match l.char_indices().nth(QUOTE_CHARS) {
            Some((i, _)) => format!("{} … ({} more characters)", &l[..i], l[i..].chars().count()),
            None => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// How much of an input line an error message quotes.
const QUOTE_CHARS: usize = 200;
