//! Specimen preparation split over ranks (docs/physics.md §1.7). Every rank holds the whole
//! specimen and makes the stages' edits to it alike: growing the radii, softening and
//! deleting the balls in the hole, bonding (its draws are keyed by ids). The stepping
//! between the edits, where the time goes, runs on a [`Domain`] distributed from that state
//! and gathered back to every rank after ([`stepping`]). The domain's steps are bitwise one
//! process's, and so is the prepared specimen, on any number of ranks.

use std::rc::Rc;

use crate::dem::{DemError, EquilibriumRatio, Simulation, Wall};
use crate::domain::comm::Comm;
use crate::domain::Domain;

/// What the quasi-static stages need of a DEM state: one process's [`Simulation`] or a
/// [`Domain`], called alike on every rank.
pub trait Stepper {
    /// Advances `n` time steps.
    fn run(&mut self, n: u64) -> Result<(), DemError>;
    /// Recomputes the time step from the critical one.
    fn update_timestep(&mut self) -> f64;
    /// The equilibrium ratio of the last step's forces (docs/physics.md §4.3).
    fn equilibrium_ratio(&self) -> EquilibriumRatio;
    /// The walls, the same on every rank.
    fn walls(&self) -> &[Wall];
    fn dt(&self) -> f64;
}

impl Stepper for Simulation {
    fn run(&mut self, n: u64) -> Result<(), DemError> {
        Simulation::run(self, n)
    }
    fn update_timestep(&mut self) -> f64 {
        Simulation::update_timestep(self)
    }
    fn equilibrium_ratio(&self) -> EquilibriumRatio {
        Simulation::equilibrium_ratio(self)
    }
    fn walls(&self) -> &[Wall] {
        Simulation::walls(self)
    }
    fn dt(&self) -> f64 {
        Simulation::dt(self)
    }
}

impl Stepper for Domain {
    fn run(&mut self, n: u64) -> Result<(), DemError> {
        Domain::run(self, n)
    }
    fn update_timestep(&mut self) -> f64 {
        Domain::update_timestep(self)
    }
    fn equilibrium_ratio(&self) -> EquilibriumRatio {
        Domain::equilibrium_ratio(self)
    }
    fn walls(&self) -> &[Wall] {
        Domain::walls(self)
    }
    fn dt(&self) -> f64 {
        Domain::dt(self)
    }
}

/// Runs `f` on `sim`: in this process when `comm` has one rank, otherwise on a [`Domain`]
/// split from `sim` (the same whole state on every rank), whose end state then replaces
/// `sim` on every rank. An error inside `f` is every rank's ([`Domain::step`]).
pub fn stepping<T>(
    sim: &mut Simulation,
    comm: &Rc<dyn Comm>,
    f: impl FnOnce(&mut dyn Stepper) -> Result<T, DemError>,
) -> Result<T, DemError> {
    if comm.size() == 1 {
        return f(sim);
    }
    let reorder_every = sim.reorder_every;
    let mut d = Domain::distribute(sim.clone(), comm.clone())?;
    let out = f(&mut d)?;
    *sim = d.gather_everywhere()?;
    // The split engine keeps its own order; one process's re-sorting setting comes back.
    sim.reorder_every = reorder_every;
    Ok(out)
}
