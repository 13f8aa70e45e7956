//! Measurement spheres (docs/physics.md §5): count, porosity, stress, strain rate, coordination.
//!
//! The DEM engine hands over plain slices ([`ParticleView`], [`ContactSample`],
//! [`WallContactSample`]); nothing here depends on DEM types. A [`MeasureSet`] evaluates
//! many spheres at once, either on the cheap path the flow coupling calls every ~10 DEM steps
//! (count and velocity gradient, docs/physics.md §6.6 Eq. 14) or on the full path (porosity, stress,
//! coordination as well).
//!
//! Conventions (PFC): the set P of a sphere is the balls whose **centroid** lies strictly
//! inside it; stress is tension positive (use [`compression_positive`] for σ_comp); strain
//! rate is extension positive; porosity counts every ball the sphere cuts, by the exact
//! sphere–sphere intersection volume.

mod geometry;
mod index;
mod lists;
mod ranks;
pub mod rings;
mod set;
mod tensor;

pub use geometry::{
    ball_volume, sphere_intersection_volume, sphere_radius_for_block, BlockPorosity, SphereSizing,
};
pub use index::BallIndex;
pub use lists::SphereLists;
pub use rings::{Ring, RingLayout};
pub use set::{
    ContactSample, CountAndStrainRate, FlowDomain, MeasureOptions, MeasureSet, MeasureSphere,
    ParticleView, SphereMeasurement, WallContactSample,
};
pub use tensor::{
    best_fit_velocity_gradient, compression_positive, cylindrical_components, outer,
    strain_rate_tensor, symmetric_eigenvalues, symmetric_part, volumetric_strain_rate,
    CylindricalStress, MAX_CONDITION_NUMBER, MIN_BALLS_FOR_STRAIN_RATE,
};
