//! Editing the assembly: installing bonds (one or a random fraction of the contacts,
//! docs/physics.md §2.1, §2.4–§2.5), softening balls and deleting them (drilling,
//! docs/physics.md §4.4).

use std::collections::HashSet;

use glam::DVec3;
use rand::Rng;

use super::bond::{sort_by_ids, Bond, BondState, BreakEvent, BreakMode};
use super::contact::series;
use super::params::{positive, BondMaterial};
use super::sim::{contact_point, Simulation};
use super::step::Outputs;
use super::DemError;
use crate::exact::ExactSum;

impl Simulation {
    /// Installs a parallel bond between balls `ia` and `ib` (indices) with radius multiplier
    /// `multiplier` (docs/physics.md §2.1), stress-free (P&C's zero reference state).
    pub fn install_bond(
        &mut self,
        ia: usize,
        ib: usize,
        multiplier: f64,
        mat: &BondMaterial,
    ) -> Result<(), DemError> {
        mat.validate()?;
        positive("bond.radius_multiplier", multiplier)?;
        let n = self.particles.len();
        if ia >= n || ib >= n || ia == ib {
            return Err(DemError::Invalid {
                field: "bond.balls".into(),
                message: format!("indices {ia}, {ib} must be distinct and below {n}"),
            });
        }
        let p = &self.particles;
        let (a, b) = if p.id[ia] < p.id[ib] {
            (ia, ib)
        } else {
            (ib, ia)
        };
        let (ra, rb) = (p.radius[a], p.radius[b]);
        let kn = mat.modulus / (ra + rb);
        self.bonds.push(Bond {
            a: a as u32,
            b: b as u32,
            radius: multiplier * ra.min(rb),
            kn,
            ks: mat.stiffness_ratio * kn,
            sigma_c: mat.tensile_strength,
            tau_c: mat.shear_strength,
            fn_: 0.0,
            fs: DVec3::ZERO,
            mt: DVec3::ZERO,
            mb: DVec3::ZERO,
            state: BondState::Intact,
        });
        self.scratch.bond_inc_dirty = true;
        Ok(())
    }

    /// Bonds exactly `round(fraction × N)` of the N ball–ball contacts with a gap of at most
    /// `gap_tolerance` (m) that are not bonded yet, chosen uniformly at random with the
    /// engine's seeded RNG; each bond's radius multiplier is drawn from U(λ_min, λ_max)
    /// (docs/physics.md §2.4–§2.5). Returns the number of bonds installed.
    pub fn bond_random_contacts(
        &mut self,
        fraction: f64,
        multiplier: (f64, f64),
        gap_tolerance: f64,
        mat: &BondMaterial,
    ) -> Result<usize, DemError> {
        if !(0.0..=1.0).contains(&fraction) {
            return Err(DemError::invalid("bond_fraction", fraction, "[0, 1]"));
        }
        let (lmin, lmax) = multiplier;
        if !(lmin > 0.0 && lmin <= lmax && lmax.is_finite()) {
            return Err(DemError::Invalid {
                field: "bond.radius_multiplier".into(),
                message: format!("range [{lmin}, {lmax}] must satisfy 0 < min <= max"),
            });
        }
        mat.validate()?;
        self.ensure_lists(Outputs::Zero);
        let bonded: HashSet<(u32, u32)> = self
            .bonds
            .iter()
            .filter(|b| b.is_intact())
            .map(|b| (b.a, b.b))
            .collect();
        let p = &self.particles;
        let mut cands: Vec<(u32, u32)> = self
            .pairs
            .iter()
            .filter(|q| {
                let (a, b) = (q.a as usize, q.b as usize);
                (p.pos[b] - p.pos[a]).length() - p.radius[a] - p.radius[b] <= gap_tolerance
                    && !bonded.contains(&(q.a, q.b))
            })
            .map(|q| (q.a, q.b))
            .collect();
        // The draw runs over the candidates in id order, so the chosen bonds and their
        // multipliers do not depend on the balls' memory order (pairs are id-oriented).
        cands.sort_unstable_by_key(|&(a, b)| (p.id[a as usize], p.id[b as usize]));
        let k = (fraction * cands.len() as f64).round() as usize;
        // Partial Fisher–Yates: the first k entries become a uniform random subset.
        for i in 0..k {
            let j = self.rng.gen_range(i..cands.len());
            cands.swap(i, j);
        }
        let mut chosen: Vec<(u32, u32, f64)> = cands[..k]
            .iter()
            .map(|&(a, b)| {
                let lambda = if lmax > lmin {
                    self.rng.gen_range(lmin..lmax)
                } else {
                    lmin
                };
                (a, b, lambda)
            })
            .collect();
        // Install in ball-index order, so the bond pass walks memory in order (a random
        // order made it 2× slower). Each bond and its multiplier are as drawn.
        chosen.sort_unstable_by_key(|&(a, b, _)| (a.min(b), a.max(b)));
        for (a, b, lambda) in chosen {
            self.install_bond(a as usize, b as usize, lambda, mat)?;
        }
        Ok(k)
    }

    /// Deletes the balls with `remove[i] == true`. Their intact bonds are logged as
    /// `removal`; the contact and bond history of the other balls is untouched.
    /// Returns the physical mass removed (kg).
    pub fn delete_balls(&mut self, remove: &[bool]) -> Result<f64, DemError> {
        let n = self.particles.len();
        if remove.len() != n {
            return Err(DemError::Invalid {
                field: "delete mask".into(),
                message: format!("has {} entries for {n} balls", remove.len()),
            });
        }
        let mut new_index = vec![u32::MAX; n];
        let mut k = 0u32;
        let mut mass = ExactSum::new();
        for i in 0..n {
            if remove[i] {
                mass.add(self.particles.true_mass[i]);
            } else {
                new_index[i] = k;
                k += 1;
            }
        }
        if k as usize == n {
            return Ok(0.0);
        }
        let parts = &self.particles;
        let logged = self.breaks.len();
        for bd in &self.bonds {
            if bd.is_intact() && (remove[bd.a as usize] || remove[bd.b as usize]) {
                self.breaks.push(BreakEvent {
                    time: self.time,
                    step: self.step,
                    point: contact_point(parts, bd.a as usize, bd.b as usize),
                    id_a: parts.id[bd.a as usize],
                    id_b: parts.id[bd.b as usize],
                    mode: BreakMode::Removal,
                });
                self.broken.count(BreakMode::Removal);
            }
        }
        sort_by_ids(&mut self.breaks[logged..]);
        self.bonds
            .retain(|b| b.is_intact() && !remove[b.a as usize] && !remove[b.b as usize]);
        for b in &mut self.bonds {
            b.a = new_index[b.a as usize];
            b.b = new_index[b.b as usize];
        }
        // The index map is monotone, so the pair list stays sorted by key.
        self.pairs
            .retain(|q| !remove[q.a as usize] && !remove[q.b as usize]);
        for q in &mut self.pairs {
            q.a = new_index[q.a as usize];
            q.b = new_index[q.b as usize];
        }
        let keep: Vec<bool> = remove.iter().map(|&r| !r).collect();
        self.particles.retain(&keep);
        self.watch.retain(&keep);
        self.scratch.bond_inc_dirty = true;
        self.rebuild(Outputs::Zero);
        Ok(mass.value())
    }

    /// Scales the stiffness of the marked balls by `factor` (drilling, docs/physics.md §4.4): their
    /// `kn`, `ks`, the stored shear force of their contacts in proportion to the new shear
    /// stiffness, and for each intact bond touching them its stiffness, stored force and
    /// moment, and strengths, so that the bond unloads without breaking spuriously.
    pub fn soften_balls(&mut self, mark: &[bool], factor: f64) -> Result<(), DemError> {
        if !(factor > 0.0 && factor <= 1.0) {
            return Err(DemError::invalid("softening factor", factor, "(0, 1]"));
        }
        if mark.len() != self.particles.len() {
            return Err(DemError::Invalid {
                field: "soften mask".into(),
                message: format!(
                    "has {} entries for {} balls",
                    mark.len(),
                    self.particles.len()
                ),
            });
        }
        let p = &mut self.particles;
        for q in &mut self.pairs {
            let (a, b) = (q.a as usize, q.b as usize);
            if mark[a] || mark[b] {
                let old = series(p.ks[a], p.ks[b]);
                let sa = if mark[a] { factor } else { 1.0 };
                let sb = if mark[b] { factor } else { 1.0 };
                let new = series(p.ks[a] * sa, p.ks[b] * sb);
                if old > 0.0 {
                    q.fs *= new / old;
                }
            }
        }
        for ((kn, ks), _) in
            p.kn.iter_mut()
                .zip(p.ks.iter_mut())
                .zip(mark)
                .filter(|(_, &m)| m)
        {
            *kn *= factor;
            *ks *= factor;
        }
        for b in &mut self.bonds {
            if b.is_intact() && (mark[b.a as usize] || mark[b.b as usize]) {
                b.kn *= factor;
                b.ks *= factor;
                b.fn_ *= factor;
                b.fs *= factor;
                b.mt *= factor;
                b.mb *= factor;
                b.sigma_c *= factor;
                b.tau_c *= factor;
            }
        }
        Ok(())
    }
}
