//! Floaters: balls with fewer than three contacts, which carry no load and, when the bonds
//! are installed, get none (docs/physics.md §4.1 step 5). Potyondy & Cundall's (2004)
//! material genesis removes them before bonding by small radius increases; here that step
//! is optional ([`FloaterElimination`], off by default) and the count is always reported.

use std::rc::Rc;

use serde::{Deserialize, Serialize};

use super::compact::cycle_to_equilibrium;
use super::ranks::stepping;
use super::{EquilibriumCriterion, Specimen};
use crate::dem::{BallMaterial, DemError, Simulation};
use crate::domain::comm::Comm;

/// [`Specimen::floaters`]: the balls, and how many have no contact or fewer than three.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Floaters {
    pub balls: usize,
    pub contact_free: usize,
    pub fewer_than_three: usize,
}

/// How [`eliminate_floaters`] removes floaters: in rounds, each floater's radius grows by
/// `growth`, up to the packing's largest radius, and the packing is cycled back to
/// equilibrium under its servo walls, until no ball has fewer than `min_contacts` contacts,
/// no floater can grow, or `max_rounds` have run. The walls' servo keeps the seating stress.
/// The balls are frictionless while they grow (with friction the pushed neighbours lock in a
/// dilated state and lose contacts); their friction is restored afterwards. The count falls
/// over many rounds and need not reach zero: a floater within a factor `1 + growth` of the
/// largest radius cannot grow (docs/physics.md §4.1 gives the figures). The outcome's counts
/// use `min_contacts`; [`Specimen::floaters`] always counts below three, P&C's floater.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloaterElimination {
    /// A ball with fewer contacts (balls and walls) is a floater (Potyondy & Cundall: 3).
    pub min_contacts: u32,
    /// Relative radius increase of every floater per round, in [1e-4, 0.2] (a smaller one
    /// would leave a radius unchanged in floating point, or nearly, for every round).
    pub growth: f64,
    /// Rounds at most; the outcome says how many floaters are left.
    pub max_rounds: usize,
}

impl Default for FloaterElimination {
    fn default() -> Self {
        Self {
            min_contacts: 3,
            growth: 0.02,
            max_rounds: 50,
        }
    }
}

impl FloaterElimination {
    pub fn validate(&self) -> Result<(), DemError> {
        let bad = |field: &str, message: String| DemError::Invalid {
            field: field.into(),
            message,
        };
        if !(1..=12).contains(&self.min_contacts) {
            return Err(bad(
                "floaters.min_contacts",
                format!("must be in [1, 12], got {}", self.min_contacts),
            ));
        }
        if !(1e-4..=0.2).contains(&self.growth) {
            return Err(bad(
                "floaters.growth",
                format!("must be in [1e-4, 0.2], got {}", self.growth),
            ));
        }
        if !(1..=1000).contains(&self.max_rounds) {
            return Err(bad(
                "floaters.max_rounds",
                format!("must be in [1, 1000], got {}", self.max_rounds),
            ));
        }
        Ok(())
    }
}

/// What [`eliminate_floaters`] did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FloaterOutcome {
    /// Rounds of growth (0: there were no floaters, or none could grow).
    pub rounds: usize,
    /// Balls with fewer than `min_contacts` contacts before the first round and after
    /// the last.
    pub before: usize,
    pub after: usize,
    /// Balls whose radius grew, and the largest factor any radius grew by.
    pub grown: usize,
    pub largest_growth: f64,
    /// DEM steps cycled to equilibrium over all rounds.
    pub steps: u64,
}

impl Specimen {
    /// Balls by their number of contacts (with balls or walls, an intact bond counting as
    /// one, as [`Simulation::contact_numbers`] counts them): Potyondy & Cundall's (2004)
    /// material genesis calls a ball with fewer than three a floater.
    pub fn floaters(&self) -> Floaters {
        let c = self.sim.contact_numbers();
        Floaters {
            balls: c.len(),
            contact_free: c.iter().filter(|&&k| k == 0).count(),
            fewer_than_three: c.iter().filter(|&&k| k < 3).count(),
        }
    }
}

/// Removes floaters by radius increases (docs/physics.md §4.1 step 5; P&C 2004's floater
/// elimination). Each round takes the balls with fewer than `p.min_contacts` contacts from
/// the last equilibrium, multiplies their radii by `1 + p.growth` where that stays within
/// the largest radius at the start (every ball's mass, inertia and stiffness are reset
/// from `mat` by [`Simulation::set_radii`]), calls `after_resize` (which restores what a resize undoes,
/// such as density scaling or the time step), and cycles to `crit`, frictionless.
/// Deterministic: floaters are found from the state alone, in ball order.
pub fn eliminate_floaters(
    spec: &mut Specimen,
    p: &FloaterElimination,
    mat: &BallMaterial,
    crit: &EquilibriumCriterion,
    comm: &Rc<dyn Comm>,
    mut after_resize: impl FnMut(&mut Simulation) -> Result<(), DemError>,
) -> Result<FloaterOutcome, DemError> {
    p.validate()?;
    // Radii by id: the engine may re-sort the balls while it cycles.
    let by_id = |sim: &Simulation| -> std::collections::BTreeMap<u64, f64> {
        let p = &sim.particles;
        p.id.iter().copied().zip(p.radius.iter().copied()).collect()
    };
    let start = by_id(&spec.sim);
    let r_max = start.values().copied().fold(0.0, f64::max);
    let friction: std::collections::BTreeMap<u64, f64> = {
        let p = &spec.sim.particles;
        p.id.iter()
            .copied()
            .zip(p.friction.iter().copied())
            .collect()
    };
    spec.sim.particles.friction.fill(0.0);
    let mut out = FloaterOutcome {
        rounds: 0,
        before: 0,
        after: 0,
        grown: 0,
        largest_growth: 1.0,
        steps: 0,
    };
    loop {
        let floaters: Vec<usize> = spec
            .sim
            .contact_numbers()
            .iter()
            .enumerate()
            .filter(|&(_, &k)| k < p.min_contacts)
            .map(|(i, _)| i)
            .collect();
        if out.rounds == 0 {
            out.before = floaters.len();
        }
        out.after = floaters.len();
        if floaters.is_empty() || out.rounds == p.max_rounds {
            break;
        }
        // The largest ball bounds the growth, so the radii stay within the packing's range.
        let mut radii = spec.sim.particles.radius.clone();
        let mut grew = false;
        for &i in &floaters {
            let r = radii[i] * (1.0 + p.growth);
            if r <= r_max {
                radii[i] = r;
                grew = true;
            }
        }
        if !grew {
            break;
        }
        spec.sim.set_radii(&radii, mat)?;
        after_resize(&mut spec.sim)?;
        spec.sim.force_rebuild();
        let eq = stepping(&mut spec.sim, comm, |s| cycle_to_equilibrium(s, crit))?;
        out.steps += eq.steps;
        out.rounds += 1;
    }
    let p = &mut spec.sim.particles;
    for (f, id) in p.friction.iter_mut().zip(&p.id) {
        *f = friction[id];
    }
    let growth: Vec<f64> = by_id(&spec.sim)
        .iter()
        .map(|(id, r)| r / start[id])
        .collect();
    out.grown = growth.iter().filter(|&&g| g > 1.0).count();
    out.largest_growth = growth.iter().copied().fold(1.0, f64::max);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each parameter out of range is refused, naming its field and the allowed range.
    #[test]
    fn bad_parameters_name_the_field_and_the_range() {
        assert!(FloaterElimination::default().validate().is_ok());
        let cases = [
            (
                FloaterElimination {
                    min_contacts: 0,
                    ..Default::default()
                },
                "floaters.min_contacts",
                "[1, 12]",
            ),
            (
                FloaterElimination {
                    min_contacts: 13,
                    ..Default::default()
                },
                "floaters.min_contacts",
                "[1, 12]",
            ),
            (
                FloaterElimination {
                    growth: 1e-17,
                    ..Default::default()
                },
                "floaters.growth",
                "[1e-4, 0.2]",
            ),
            (
                FloaterElimination {
                    growth: 0.3,
                    ..Default::default()
                },
                "floaters.growth",
                "[1e-4, 0.2]",
            ),
            (
                FloaterElimination {
                    growth: f64::NAN,
                    ..Default::default()
                },
                "floaters.growth",
                "[1e-4, 0.2]",
            ),
            (
                FloaterElimination {
                    max_rounds: 0,
                    ..Default::default()
                },
                "floaters.max_rounds",
                "[1, 1000]",
            ),
        ];
        for (p, field, range) in cases {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.contains(field) && e.contains(range), "{p:?}: {e}");
        }
    }
}
