//! The discrete element engine (docs/physics.md §1–§4.2): balls with linear frictional contacts,
//! parallel bonds that break in tension or shear, rigid walls with servo control, PFC local
//! damping and the centred-difference time integration.
//!
//! [`Simulation`] holds the whole state and is advanced by [`Simulation::step`], whose named
//! stages follow PFC's cycle (paper §2.1). Results are bitwise identical for any number of
//! threads: per-pair forces are computed in parallel and then summed per ball in ascending
//! order of the partner's id.
//!
//! ## Performance
//!
//! What makes the step fast, without changing what it computes:
//! - **Vectorised contact kernel** ([`kernel`]): the linear contact law runs on blocks of
//!   8 pairs in vector registers (AVX-512 or AVX2, picked at run time), reading the balls'
//!   data with gathers. The lanes do the scalar path's operations in the same order, so the
//!   results are bitwise those of the scalar code (unit test, golden file unchanged).
//! - **Half Verlet list with stored per-pair forces**, summed per ball in partner-id order
//!   (deterministic, layout-independent); the gather and the damping are branch-free, since
//!   the side of a pair and the sign of a velocity are unpredictable.
//! - **Neighbour rebuild in one pass** over the cell list into reused per-block buffers,
//!   history merged in parallel, incidence lists sorted in place without allocation.
//! - **Memory order**: `reorder_spatially` (Morton order) before stepping, and bonds
//!   installed by `bond_random_contacts` in ball-index order (a random bond order halved the
//!   speed of the bond pass).
//! - Every stage is a parallel pass over contiguous data; stage timers cost two clock reads
//!   per stage and step ([`StageTimes`]).

pub mod bond;
pub mod contact;
mod edit;
mod hash;
mod integrate;
pub mod kernel;
pub mod neighbours;
pub mod params;
pub mod particles;
mod samples;
mod sim;
mod state;
mod step;
mod timestep;
pub mod wall;
mod watch;

pub use bond::{Bond, BondState, BreakEvent, BreakMode, BrokenCounts};
pub use params::{BallMaterial, BondMaterial, DemParams, Stiffness};
pub use particles::Particles;
pub(crate) use samples::EquilibriumSums;
pub use samples::{ContactSample, EquilibriumRatio, WallContactSample};
pub use sim::Simulation;
pub use state::FORMAT_VERSION;
pub(crate) use step::Outputs;
pub use step::{StageTimes, StepReduce, WallSums};
pub use wall::{box_walls, Servo, Wall, WallArea, WallShape};
pub use watch::moved_beyond;

/// Errors of the DEM engine. Each names the offending field or where the run failed.
#[derive(Debug, thiserror::Error)]
pub enum DemError {
    #[error("invalid {field}: {message}")]
    Invalid { field: String, message: String },
    #[error(
        "the run went unstable at step {step} (t = {time:.6e} s): ball id {id} at \
         ({:.6e}, {:.6e}, {:.6e}) m has speed {speed:.3e} m/s; reduce the time step",
        position[0], position[1], position[2]
    )]
    Unstable {
        step: u64,
        time: f64,
        id: u64,
        position: [f64; 3],
        speed: f64,
    },
    #[error("time step {dt:.3e} s is above the critical time step {critical:.3e} s")]
    TimestepTooLarge { dt: f64, critical: f64 },
    /// An error on another rank of a domain (`crate::domain`), with its message.
    #[error("on another rank: {0}")]
    Remote(String),
    #[error("state file: {0}")]
    Format(String),
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

impl DemError {
    pub(crate) fn invalid(field: &str, value: f64, allowed: &str) -> Self {
        DemError::Invalid {
            field: field.to_string(),
            message: format!("got {value}, allowed {allowed}"),
        }
    }
}
