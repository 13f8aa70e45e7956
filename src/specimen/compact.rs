//! Compaction by servo walls and the equilibrium criterion (docs/physics.md §4.2–§4.3).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use std::rc::Rc;

use super::ranks::{stepping, Stepper};
use super::{Shape, Specimen};
use crate::dem::{DemError, Servo};
use crate::domain::comm::{Alone, Comm};

/// When a quasi-static stage is done (paper §3.2, §4.1; docs/physics.md §4.3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EquilibriumCriterion {
    /// Mean unbalanced force / mean contact force must fall below this (paper: 1 %).
    pub ratio: f64,
    /// Every servo wall's stress must be within this fraction of its target.
    pub stress_tolerance: f64,
    /// Check every this many steps (spec: 100).
    pub check_every: u64,
    /// Give up after this many steps and report that the criterion was not reached.
    pub max_steps: u64,
    /// Recompute the time step every this many steps (contacts change while compacting).
    pub timestep_every: u64,
}

impl Default for EquilibriumCriterion {
    fn default() -> Self {
        Self {
            ratio: 0.01,
            stress_tolerance: 0.02,
            check_every: 100,
            max_steps: 200_000,
            timestep_every: 1000,
        }
    }
}

/// How a quasi-static stage ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EquilibriumOutcome {
    pub steps: u64,
    /// Final mean unbalanced-force ratio.
    pub ratio: f64,
    /// Largest relative error of a servo wall's stress.
    pub stress_error: f64,
    /// Whether both conditions held before the step cap.
    pub reached: bool,
}

/// Cycles until the mean force ratio is below `crit.ratio` and every servo wall is within
/// `crit.stress_tolerance` of its target, or until `crit.max_steps`.
/// `sim` is one process's state or, in a stage split over ranks, a [`Stepper`] on them.
pub fn cycle_to_equilibrium<S: Stepper + ?Sized>(
    sim: &mut S,
    crit: &EquilibriumCriterion,
) -> Result<EquilibriumOutcome, DemError> {
    let mut steps = 0;
    sim.update_timestep();
    loop {
        let chunk = crit.check_every.max(1);
        sim.run(chunk)?;
        steps += chunk;
        if crit.timestep_every > 0 && steps % crit.timestep_every < chunk {
            sim.update_timestep();
        }
        let ratio = sim.equilibrium_ratio().mean;
        let stress_error = sim
            .walls()
            .iter()
            .filter_map(|w| {
                w.servo
                    .map(|s| ((w.stress - s.target) / s.target.max(1.0)).abs())
            })
            .fold(0.0, f64::max);
        let reached = ratio < crit.ratio && stress_error < crit.stress_tolerance;
        if std::env::var_os("SANDING_TRACE").is_some() && steps % 2000 < chunk {
            let st: Vec<String> = sim
                .walls()
                .iter()
                .map(|w| format!("{:.3}", w.stress / 1e6))
                .collect();
            eprintln!("  step {steps}: ratio {ratio:.4}, stress error {stress_error:.4}, walls [{}] MPa, dt {:.2e}", st.join(" "), sim.dt());
        }
        if reached || steps >= crit.max_steps {
            return Ok(EquilibriumOutcome {
                steps,
                ratio,
                stress_error,
                reached,
            });
        }
    }
}

/// Boundary stresses to load a specimen to (Pa, compression positive).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Loading {
    /// Box: σx on the x walls, σy on the y walls, σz on the z walls. With `vertical_fixed`
    /// the z walls are servoed to σz during compaction and then held fixed (plane strain,
    /// docs/physics.md §4.1 step 7).
    Box {
        sigma: [f64; 3],
        vertical_fixed: bool,
    },
    /// Cylinder: radial stress on the outer wall; `axial = None` keeps the platens fixed
    /// (the paper's TWC), `Some(σz)` servoes them.
    Cylinder { radial: f64, axial: Option<f64> },
}

/// Drives the walls to the `loading` stresses and cycles until equilibrium (docs/physics.md §4.1 step 7).
pub fn load(
    spec: &mut Specimen,
    loading: &Loading,
    servo_speed: f64,
    crit: &EquilibriumCriterion,
) -> Result<EquilibriumOutcome, DemError> {
    load_on(
        spec,
        loading,
        servo_speed,
        crit,
        &(Rc::new(Alone) as Rc<dyn Comm>),
    )
}

/// [`load`] with its cycling split over the ranks of `comm` (every rank calls it with the
/// same specimen and ends with the same loaded one, [`stepping`]).
pub fn load_on(
    spec: &mut Specimen,
    loading: &Loading,
    servo_speed: f64,
    crit: &EquilibriumCriterion,
    comm: &Rc<dyn Comm>,
) -> Result<EquilibriumOutcome, DemError> {
    let t0 = Instant::now();
    let servo = |t: f64| -> Result<Option<Servo>, DemError> {
        crate::dem::params::positive("loading stress", t)?;
        Ok(Some(Servo {
            max_speed: servo_speed,
            ..Servo::new(t)
        }))
    };
    let detail;
    match (spec.shape, loading) {
        (
            Shape::Box { .. },
            Loading::Box {
                sigma,
                vertical_fixed,
            },
        ) => {
            for (k, &s) in sigma[..2].iter().enumerate() {
                for &i in spec.shape.lateral().loaded_by(k) {
                    spec.sim.walls[i].servo = servo(s)?;
                }
            }
            for i in spec.shape.platens() {
                spec.sim.walls[i].servo = servo(sigma[2])?;
            }
            detail = format!(
                "box to σx {:.2}, σy {:.2}, σz {:.2} MPa{}",
                sigma[0] / 1e6,
                sigma[1] / 1e6,
                sigma[2] / 1e6,
                if *vertical_fixed {
                    ", then vertical walls fixed"
                } else {
                    ""
                }
            );
        }
        (Shape::Cylinder { .. }, Loading::Cylinder { radial, axial }) => {
            for &i in spec.shape.lateral().loaded_by(0) {
                spec.sim.walls[i].servo = servo(*radial)?;
            }
            for i in spec.shape.platens() {
                let w = &mut spec.sim.walls[i];
                w.servo = match axial {
                    Some(a) => servo(*a)?,
                    None => None,
                };
                w.velocity = 0.0;
            }
            detail = format!(
                "cylinder to σr {:.2} MPa, platens {}",
                radial / 1e6,
                match axial {
                    Some(a) => format!("at {:.2} MPa", a / 1e6),
                    None => "fixed".into(),
                }
            );
        }
        _ => {
            return Err(DemError::Invalid {
                field: "loading".into(),
                message: "box loading needs a box specimen, cylinder loading a cylinder".into(),
            })
        }
    }
    let out = stepping(&mut spec.sim, comm, |s| cycle_to_equilibrium(s, crit))?;
    if let Loading::Box {
        vertical_fixed: true,
        ..
    } = loading
    {
        for i in spec.shape.platens() {
            let w = &mut spec.sim.walls[i];
            w.servo = None;
            w.velocity = 0.0;
        }
    }
    let stresses: Vec<String> = spec
        .sim
        .walls
        .iter()
        .map(|w| format!("{:.2}", w.stress / 1e6))
        .collect();
    spec.record(
        "compaction",
        out.steps,
        t0.elapsed().as_secs_f64(),
        format!(
            "{detail}: wall stresses [{}] MPa, ratio {:.4}, worst stress error {:.2} %{}",
            stresses.join(", "),
            out.ratio,
            100.0 * out.stress_error,
            if out.reached {
                ""
            } else {
                " — equilibrium NOT reached within the step cap"
            }
        ),
    );
    Ok(out)
}
