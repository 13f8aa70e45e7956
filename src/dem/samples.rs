//! Measurements of the current state: per-pair and per-wall contact forces, contact and
//! bond counts per ball, and the equilibrium ratio (docs/physics.md §4.3).

use std::collections::{HashMap, HashSet};

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::sim::{contact_point, Simulation};
use crate::exact::ExactSum;

/// Ratio of unbalanced to contact force (docs/physics.md §4.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EquilibriumRatio {
    /// Mean unbalanced force / mean contact force; the paper's criterion is < 0.01.
    pub mean: f64,
    /// Maximum unbalanced force / mean contact force, as PFC also offers.
    pub max: f64,
}

/// The parts of an [`EquilibriumRatio`]: exact sums, so that they add up over ranks to
/// the whole state's, bit for bit.
#[derive(Clone, Debug, Default)]
pub(crate) struct EquilibriumSums {
    pub balls: u64,
    pub unbalanced: ExactSum,
    pub max_unbalanced: f64,
    pub contact: ExactSum,
    pub contacts: u64,
}

impl EquilibriumSums {
    pub fn ratio(&self) -> EquilibriumRatio {
        let (sum_u, sum_c) = (self.unbalanced.value(), self.contact.value());
        let max_u = self.max_unbalanced;
        if self.contacts == 0 || sum_c == 0.0 {
            return EquilibriumRatio {
                mean: if sum_u == 0.0 { 0.0 } else { f64::INFINITY },
                max: if max_u == 0.0 { 0.0 } else { f64::INFINITY },
            };
        }
        let mean_c = sum_c / self.contacts as f64;
        EquilibriumRatio {
            mean: sum_u / self.balls.max(1) as f64 / mean_c,
            max: max_u / mean_c,
        }
    }
}

/// One ball–ball contact or bond as seen by measurement: total (linear + bond) force.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactSample {
    pub a: u32,
    pub b: u32,
    pub point: DVec3,
    /// Force on ball b; ball a gets the opposite.
    pub force_on_b: DVec3,
}

/// One ball–wall contact as seen by measurement.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WallContactSample {
    pub ball: u32,
    pub point: DVec3,
    pub force_on_ball: DVec3,
}

impl Simulation {
    /// Number of active contacts (touching pairs, intact bonds of non-touching pairs and
    /// wall contacts) of each ball, from the current positions.
    pub fn contact_numbers(&self) -> Vec<u32> {
        let p = &self.particles;
        let mut c = vec![0u32; p.len()];
        let mut touching = HashSet::new();
        for q in &self.pairs {
            let (a, b) = (q.a as usize, q.b as usize);
            if (p.pos[b] - p.pos[a]).length() < p.radius[a] + p.radius[b] {
                c[a] += 1;
                c[b] += 1;
                touching.insert((q.a, q.b));
            }
        }
        for bd in self.bonds.iter().filter(|b| b.is_intact()) {
            if !touching.contains(&(bd.a, bd.b)) {
                c[bd.a as usize] += 1;
                c[bd.b as usize] += 1;
            }
        }
        for w in &self.walls {
            for &i in &w.candidates {
                if w.gap(p.pos[i as usize], p.radius[i as usize]).0 < 0.0 {
                    c[i as usize] += 1;
                }
            }
        }
        c
    }

    /// Mean and maximum unbalanced force over the mean contact force (docs/physics.md §4.3), from the
    /// last step's forces.
    pub fn equilibrium_ratio(&self) -> EquilibriumRatio {
        self.equilibrium_sums().ratio()
    }

    /// The sums [`Simulation::equilibrium_ratio`] is made of, over the owned balls and the
    /// pairs, bonds and wall contacts this state counts (a pair or bond by the holder of its
    /// lower-id ball), so that a split state's parts add up to the whole.
    pub(crate) fn equilibrium_sums(&self) -> EquilibriumSums {
        let p = &self.particles;
        let n = self.owned();
        // Exact sums: compaction stops on this ratio, so it must not depend on memory order.
        let mut s = EquilibriumSums {
            balls: n as u64,
            ..EquilibriumSums::default()
        };
        for f in &p.force[..n] {
            let l = f.length();
            s.unbalanced.add(l);
            s.max_unbalanced = s.max_unbalanced.max(l);
        }
        let lower = |a: u32, b: u32| {
            if p.id[a as usize] < p.id[b as usize] {
                a
            } else {
                b
            }
        };
        let mut contact = |l: f64| {
            if l > 0.0 {
                s.contact.add(l);
                s.contacts += 1;
            }
        };
        for (q, o) in self.pairs.iter().zip(&self.scratch.pair_out) {
            if (lower(q.a, q.b) as usize) < n {
                contact(o.f.length());
            }
        }
        for (b, o) in self.bonds.iter().zip(&self.scratch.bond_out) {
            if (lower(b.a, b.b) as usize) < n {
                contact(o.f.length());
            }
        }
        for w in &self.walls {
            for &f in &w.cand_force {
                contact(f);
            }
        }
        s
    }

    /// Ball–ball contacts and bonds with their total force from the last step: one sample
    /// per touching or bonded pair (linear and bond forces of the same pair added).
    pub fn contact_samples(&self) -> Vec<ContactSample> {
        let p = &self.particles;
        let mut bond_of = HashMap::new();
        for (k, b) in self.bonds.iter().enumerate() {
            if b.is_intact() {
                bond_of.insert((b.a, b.b), k);
            }
        }
        let mut out = Vec::new();
        let mut used = vec![false; self.bonds.len()];
        for (q, o) in self.pairs.iter().zip(&self.scratch.pair_out) {
            let bk = bond_of.get(&(q.a, q.b)).copied();
            let touching = o.f != DVec3::ZERO
                || (p.pos[q.b as usize] - p.pos[q.a as usize]).length()
                    < p.radius[q.a as usize] + p.radius[q.b as usize];
            if !touching && bk.is_none() {
                continue;
            }
            let mut f = o.f;
            if let Some(k) = bk {
                f += self.scratch.bond_out.get(k).map_or(DVec3::ZERO, |b| b.f);
                used[k] = true;
            }
            out.push(ContactSample {
                a: q.a,
                b: q.b,
                point: contact_point(p, q.a as usize, q.b as usize),
                force_on_b: f,
            });
        }
        for (k, b) in self.bonds.iter().enumerate() {
            if b.is_intact() && !used[k] {
                out.push(ContactSample {
                    a: b.a,
                    b: b.b,
                    point: contact_point(p, b.a as usize, b.b as usize),
                    force_on_b: self.scratch.bond_out.get(k).map_or(DVec3::ZERO, |o| o.f),
                });
            }
        }
        out
    }

    /// Ball–wall contacts with their force from the last step.
    pub fn wall_contact_samples(&self) -> Vec<WallContactSample> {
        self.wall_contact_samples_by_wall()
            .map(|(_, s)| s)
            .collect()
    }

    /// [`Simulation::wall_contact_samples`] with each one's wall index, wall by wall.
    pub(crate) fn wall_contact_samples_by_wall(
        &self,
    ) -> impl Iterator<Item = (usize, WallContactSample)> + '_ {
        let p = &self.particles;
        self.walls.iter().enumerate().flat_map(move |(k, w)| {
            w.candidates
                .iter()
                .zip(&w.cand_force)
                .filter(|(_, &f)| f > 0.0)
                .map(move |(&i, &f)| {
                    let (gap, dir) = w.gap(p.pos[i as usize], p.radius[i as usize]);
                    let s = WallContactSample {
                        ball: i,
                        point: p.pos[i as usize] - dir * (p.radius[i as usize] + 0.5 * gap),
                        force_on_ball: dir * f,
                    };
                    (k, s)
                })
        })
    }

    /// Number of intact bonds of each ball.
    pub fn bond_counts(&self) -> Vec<u32> {
        let mut c = vec![0u32; self.particles.len()];
        for b in self.bonds.iter().filter(|b| b.is_intact()) {
            c[b.a as usize] += 1;
            c[b.b as usize] += 1;
        }
        c
    }
}
