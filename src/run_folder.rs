//! The files of a run folder as types: `summary.json` ([`RunSummary`]), written by the run
//! driver ([`crate::scenario::run`]) and read back through [`RunFolder`] by `sanding plot`,
//! `sanding resume` and the report ([`crate::reproduce`]).

use std::cell::OnceCell;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::coupling::CouplingTimes;
use crate::dem::BreakMode;
use crate::dem::StageTimes;
use crate::output::breakout::{BreakoutMetrics, BreakoutRow};
use crate::output::table::{csv_exists, read_csv, BlockRow, BreakRow, ProducedRow, RingRow};
use crate::output::{BreakPoint, SeriesRow};
use crate::scenario::reanalyse::break_metrics;
use crate::scenario::run::RunError;
use crate::scenario::Scenario;

/// A run folder (`sanding run --out DIR`, or one case of a sweep), read through the types
/// of its files. Tables are read from `NAME.csv` or, if absent, `NAME.csv.gz`. Every error
/// names the file, and the field or row at fault. `scenario.toml` and `summary.json` are
/// read once.
#[derive(Debug)]
pub struct RunFolder {
    dir: PathBuf,
    scenario: OnceCell<Scenario>,
    summary: OnceCell<RunSummary>,
}

impl RunFolder {
    /// The run folder `dir`; an error if it is not a directory.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, RunError> {
        let dir = dir.as_ref().to_path_buf();
        if !dir.is_dir() {
            return Err(RunError::Refused(format!(
                "{}: not a run folder (no such directory)",
                dir.display()
            )));
        }
        Ok(Self {
            dir,
            scenario: OnceCell::new(),
            summary: OnceCell::new(),
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Whether the run finished: it has a `summary.json`.
    pub fn finished(&self) -> bool {
        self.dir.join("summary.json").exists()
    }

    /// `scenario.toml`: the resolved scenario the run was made with.
    pub fn scenario(&self) -> Result<Scenario, RunError> {
        if let Some(s) = self.scenario.get() {
            return Ok(s.clone());
        }
        let p = self.dir.join("scenario.toml");
        let text = std::fs::read_to_string(&p).map_err(|source| RunError::Io {
            path: p.display().to_string(),
            source,
        })?;
        let s = Scenario::from_toml(&text)
            .map_err(|e| RunError::Refused(format!("{}: {e}", p.display())))?;
        Ok(self.scenario.get_or_init(|| s).clone())
    }

    /// `summary.json`.
    pub fn summary(&self) -> Result<RunSummary, RunError> {
        if let Some(s) = self.summary.get() {
            return Ok(s.clone());
        }
        let p = self.dir.join("summary.json");
        let text = std::fs::read_to_string(&p).map_err(|source| RunError::Io {
            path: p.display().to_string(),
            source,
        })?;
        let s: RunSummary = serde_json::from_str(&text)
            .map_err(|e| RunError::Refused(format!("{}: {e}", p.display())))?;
        Ok(self.summary.get_or_init(|| s).clone())
    }

    /// `series.csv`: one row per flow iteration (none for a dry run).
    pub fn series(&self) -> Result<Vec<SeriesRow>, RunError> {
        Ok(read_csv(&self.dir.join("series.csv"))?)
    }

    /// The tension and shear breaks of `breaks.csv`, from preparation on (removals are not
    /// breaks of the rock); any other mode is an error naming the file and the row.
    pub fn breaks(&self) -> Result<Vec<BreakPoint>, RunError> {
        let rows: Vec<BreakRow> = read_csv(&self.dir.join("breaks.csv"))?;
        Ok(rows
            .iter()
            .map(BreakPoint::from)
            .filter(|b| b.mode != BreakMode::Removal)
            .collect())
    }

    /// Every row of `breaks.csv` as written, removals and ball ids included (for readers
    /// that want the table itself, such as the Python package).
    pub fn break_rows(&self) -> Result<Vec<BreakRow>, RunError> {
        Ok(read_csv(&self.dir.join("breaks.csv"))?)
    }

    /// `breakout.csv`: the breakout metrics at every flow iteration; `None` if the folder
    /// has none (older folders).
    pub fn breakout(&self) -> Result<Option<Vec<BreakoutRow>>, RunError> {
        let p = self.dir.join("breakout.csv");
        if !csv_exists(&p) {
            return Ok(None);
        }
        Ok(Some(read_csv(&p)?))
    }

    /// [`Self::breaks`] since drilling began (`drill_time_s`; all of them for older folders
    /// without it): those of loading the specimen are left out.
    pub fn breaks_since_drilling(&self) -> Result<Vec<BreakPoint>, RunError> {
        let t_drill = self.summary()?.drill_time_s.unwrap_or(0.0);
        let mut b = self.breaks()?;
        b.retain(|b| b.time >= t_drill);
        Ok(b)
    }

    /// `produced.csv`: every grain counted as produced.
    pub fn produced(&self) -> Result<Vec<ProducedRow>, RunError> {
        Ok(read_csv(&self.dir.join("produced.csv"))?)
    }

    /// `rings.csv`: the ring stresses of every iteration.
    pub fn rings(&self) -> Result<Vec<RingRow>, RunError> {
        Ok(read_csv(&self.dir.join("rings.csv"))?)
    }

    /// `blocks.csv`: the flow grid's blocks at every iteration.
    pub fn blocks(&self) -> Result<Vec<BlockRow>, RunError> {
        Ok(read_csv(&self.dir.join("blocks.csv"))?)
    }

    /// Simulated time (s) at which the coupled flow began: `flow_start_time_s` of
    /// `summary.json`, or for folders of older builds the first `series.csv` record (written
    /// at the end of the first iteration) less one iteration, `flow.dem_steps_per_iteration`
    /// × that record's Δt (exact to rounding: the iteration runs at one Δt). `None` without
    /// a flow record (a dry run, or one stopped before its first iteration ended).
    pub fn flow_start_time_s(&self) -> Option<f64> {
        if let Some(t) = self.summary().ok().and_then(|s| s.flow_start_time_s) {
            return Some(t);
        }
        let first = *self.series().ok()?.first()?;
        let steps = self.scenario().ok()?.flow.dem_steps_per_iteration;
        Some(first.time_s - steps as f64 * first.dt_s)
    }

    /// A time bound that takes the breaks of the DEM steps before simulated time `t` and
    /// none from the step that starts at `t`: a break is stamped with the time at the start
    /// of its step, so those of the step starting at `t` carry `t` itself. Half the run's Δt
    /// below `t`.
    pub fn before(&self, t: f64) -> f64 {
        t - 0.5 * self.summary().map_or(0.0, |s| s.dt_s)
    }

    /// The break-derived metrics from the breaks since drilling up to simulated time `upto`
    /// (s), inclusive (see [`Self::before`] for a bound at a record's time). Ellipse, plastic
    /// width and onset need the balls, rings and series and are not made (`None`).
    pub fn metrics_upto(&self, upto: f64) -> Result<BreakoutMetrics, RunError> {
        Ok(break_metrics(
            &self.scenario()?,
            &self.breaks_since_drilling()?,
            upto,
        ))
    }

    /// The break-derived metrics before the flow began: the cracks of drilling and of the
    /// equilibrium cycles after it, which is what the paper's "dry" plastic thickness
    /// measures (§4.3: 3 mm isotropic, 8 mm anisotropic; docs/physics.md §8.1 S4). The
    /// end-of-run metrics of `summary.json` include the growth once flow starts. A dry run
    /// counts every break since drilling; a run with flow but no flow record is refused.
    pub fn preflow_metrics(&self) -> Result<BreakoutMetrics, RunError> {
        if !self.scenario()?.flow.enabled {
            return self.metrics_upto(f64::INFINITY);
        }
        let t0 = self.flow_start_time_s().ok_or_else(|| {
            RunError::Refused(format!(
                "{}: no flow start time (summary.json or series.csv) for the pre-flow cracks",
                self.dir.display()
            ))
        })?;
        self.metrics_upto(self.before(t0))
    }
}

/// A run folder's `summary.json`: the run's final figures and, in the same object, its
/// breakout metrics. Keys that folders of older builds lack are `Option`, read as `None`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub name: String,
    pub version: String,
    /// The commit of the build that wrote it ([`crate::BUILD`]).
    #[serde(default)]
    pub build: Option<String>,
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
    /// it are the dry state ([`crate::run_folder::RunFolder::preflow_metrics`]).
    #[serde(default)]
    pub flow_start_time_s: Option<f64>,
    /// Wall-clock seconds of the coupled iterations alone (preparation excluded).
    #[serde(default)]
    pub flow_wall_time_s: Option<f64>,
    /// DEM steps of the coupled iterations; with `flow_wall_time_s`, the flow phase's speed.
    #[serde(default)]
    pub flow_steps: Option<u64>,
    /// CPU seconds of the process (all threads; rank 0's under MPI) over the coupled
    /// iterations: about `flow_wall_time_s` × threads when the run had its cores, less on
    /// a busy machine. `None` where the CPU clock cannot be read (off Linux).
    #[serde(default)]
    pub flow_cpu_time_s: Option<f64>,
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
