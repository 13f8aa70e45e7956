//! Partial bonding (paper §4.1; docs/physics.md §2.4–§2.5).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::Specimen;
use crate::dem::{BondMaterial, DemError};

/// Which contacts get a parallel bond and how big it is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BondingParams {
    /// Fraction of ball–ball contacts bonded (Table 2's "degree of bonding" 0.3; docs/physics.md §2.5).
    pub fraction: f64,
    /// Range of the bond radius multiplier λ̄, drawn uniformly per bond (paper §4.1:
    /// U(0, 1); docs/physics.md §2.1: the lower end is 1e-3 to avoid zero-area bonds).
    pub multiplier_min: f64,
    pub multiplier_max: f64,
    /// Contacts with a gap up to this fraction of the smallest radius count (docs/physics.md §2.4).
    pub gap_tolerance: f64,
    pub material: BondMaterial,
}

impl Default for BondingParams {
    fn default() -> Self {
        Self {
            fraction: 0.3,
            multiplier_min: 1e-3,
            multiplier_max: 1.0,
            gap_tolerance: 1e-6,
            material: BondMaterial::default(),
        }
    }
}

/// Bonds a random `fraction` of the current ball–ball contacts with the specimen's seeded RNG.
/// Returns the number of bonds installed.
pub fn bond(spec: &mut Specimen, p: &BondingParams) -> Result<usize, DemError> {
    let t0 = Instant::now();
    let rmin = spec
        .sim
        .particles
        .radius
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let k = spec.sim.bond_random_contacts(
        p.fraction,
        (p.multiplier_min, p.multiplier_max),
        p.gap_tolerance * rmin,
        &p.material,
    )?;
    let (free, n) = spec.unbonded(f64::INFINITY);
    spec.record(
        "bonding",
        0,
        t0.elapsed().as_secs_f64(),
        format!(
            "{k} bonds on {:.1} % of contacts, λ̄ ~ U({}, {}); {free} of {n} balls ({:.1} %) hold \
             no bond",
            100.0 * p.fraction,
            p.multiplier_min,
            p.multiplier_max,
            100.0 * free as f64 / n.max(1) as f64
        ),
    );
    Ok(k)
}
