//! What "produced sand" is and when a grain is removed (docs/physics.md §6.7).

use serde::{Deserialize, Serialize};

/// When a ball whose centre is in the borehole counts as produced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ProductionRule {
    /// (default) Centre inside the hole and either no intact bond, or wholly inside the hole
    /// (so a bonded flake falling in is produced once it is in, and nothing drifts for ever).
    #[default]
    Default,
    /// Any centre inside the hole.
    Centroid,
    /// Only grains without intact bonds.
    UnbondedOnly,
    /// Only grains lying wholly inside the hole.
    WhollyInside,
}

impl ProductionRule {
    /// `rho`: distance of the centre from the hole axis; `hole`: the initial hole radius.
    pub fn produced(&self, rho: f64, radius: f64, hole: f64, bonded: bool) -> bool {
        if rho >= hole {
            return false;
        }
        let wholly = rho < hole - radius;
        match self {
            ProductionRule::Default => !bonded || wholly,
            ProductionRule::Centroid => true,
            ProductionRule::UnbondedOnly => !bonded,
            ProductionRule::WhollyInside => wholly,
        }
    }
}

/// One produced grain (time, mass, size and position of origin).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProducedGrain {
    pub time: f64,
    pub id: u64,
    pub radius: f64,
    /// Physical mass (kg).
    pub mass: f64,
    /// Position when the coupled model was set up (m).
    pub origin: [f64; 3],
    /// Produced before the flow was switched on.
    pub preflow: bool,
}
