//! The files of a run folder as types: `summary.json` ([`RunSummary`]), written by the run
//! driver ([`crate::scenario::run`]) and read back by `sanding plot`, `sanding resume` and
//! the report ([`crate::reproduce`]).

use serde::{Deserialize, Serialize};

use crate::coupling::CouplingTimes;
use crate::dem::StageTimes;
use crate::output::breakout::BreakoutMetrics;

/// A run folder's `summary.json`: the run's final figures and, in the same object, its
/// breakout metrics. Keys that folders of older builds lack are `Option`, read as `None`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub name: String,
    pub version: String,
    pub seed: u64,
    pub initial_mass_g: f64,
    pub drilled_mass_g: f64,
    pub produced_mass_g: f64,
    pub produced_mass_preflow_g: f64,
    pub remaining_mass_g: f64,
    pub produced_count: u64,
    pub bonds_broken_tension: u64,
    pub bonds_broken_shear: u64,
    pub bonds_broken_tension_preflow: u64,
    pub bonds_broken_shear_preflow: u64,
    pub flow_iterations: u64,
    pub simulated_time_s: f64,
    pub dt_s: f64,
    pub damping: f64,
    pub wall_time_s: f64,
    pub balls: usize,
    /// Simulated time at which drilling began: breaks before it come from loading.
    pub drill_time_s: Option<f64>,
    /// Simulated time at which the coupled flow began (`None` for a dry run): breaks before
    /// it are the dry state ([`crate::scenario::run::preflow_metrics`]).
    #[serde(default)]
    pub flow_start_time_s: Option<f64>,
    /// Wall-clock seconds of the coupled iterations alone (preparation excluded).
    #[serde(default)]
    pub flow_wall_time_s: Option<f64>,
    /// DEM steps of the coupled iterations; with `flow_wall_time_s`, the flow phase's speed.
    #[serde(default)]
    pub flow_steps: Option<u64>,
    /// Balls in the fewest-filled measurement sphere of the flow grid at the end of the run
    /// (paper §4.2: a sphere needs ≥ 6 balls); spheres at the hole lose balls to production.
    #[serde(default)]
    pub sphere_balls_min: Option<u32>,
    /// Median balls per measurement sphere of the flow grid at the end of the run.
    #[serde(default)]
    pub sphere_balls_median: Option<f64>,
    /// Wall-clock seconds per stage of the flow phase since the run started or resumed.
    #[serde(default)]
    pub flow_stage_seconds: Option<StageSeconds>,
    /// The breakout metrics at the end of the run (`output::breakout::compute`).
    #[serde(flatten)]
    pub metrics: BreakoutMetrics,
}

impl RunSummary {
    /// The text of `summary.json`: pretty JSON with the keys sorted (through a
    /// `serde_json::Value`, whose objects are ordered maps), as every run folder has them.
    pub fn to_json(&self) -> String {
        let v = serde_json::to_value(self).expect("a summary serialises");
        serde_json::to_string_pretty(&v).expect("json")
    }
}

/// Wall-clock seconds per stage of the flow phase: the coupling stages and, within `dem`,
/// the DEM stages of `step()` (`dem_*`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageSeconds {
    pub update_blocks: f64,
    pub pressure_solve: f64,
    pub seepage: f64,
    pub dem: f64,
    pub strain: f64,
    pub production: f64,
    pub dem_neighbours: f64,
    pub dem_contacts: f64,
    pub dem_bonds: f64,
    pub dem_walls: f64,
    pub dem_gather: f64,
    pub dem_body_forces: f64,
    pub dem_motion: f64,
    /// The fused gather, body-force and motion pass; older folders lack it.
    #[serde(
        default,
        rename = "dem_gather+body+motion",
        skip_serializing_if = "Option::is_none"
    )]
    pub dem_gather_motion: Option<f64>,
}

impl StageSeconds {
    /// From the coupling's and the DEM's stage timers.
    pub fn new(c: &CouplingTimes, d: &StageTimes) -> Self {
        Self {
            update_blocks: c.update_blocks,
            pressure_solve: c.pressure_solve,
            seepage: c.seepage,
            dem: c.dem,
            strain: c.strain,
            production: c.production,
            dem_neighbours: d.neighbours,
            dem_contacts: d.contacts,
            dem_bonds: d.bonds,
            dem_walls: d.walls,
            dem_gather: d.gather,
            dem_body_forces: d.body_forces,
            dem_motion: d.motion,
            dem_gather_motion: Some(d.gather_motion),
        }
    }
}
