//! Each measurement sphere's candidate balls kept between samples, as a Verlet list keeps a
//! ball's neighbours: the flow coupling samples counts and strain rates every ~10 DEM steps
//! (docs/physics.md §6.6), while the balls move a small fraction of a sphere's radius in that
//! time, so binning every ball and sorting each sphere's balls by id at every sample is
//! wasted work.
//!
//! A list holds, for each sphere, the balls whose centre lay within `R + skin` of its centre
//! when the list was built, in ascending id order. While no ball has moved more than `skin`
//! since then, every ball now strictly inside a sphere is in its list, so filtering the list
//! by the exact distance gives the same balls, in the same order, as a fresh search: results
//! are bit-identical to [`MeasureSet::count_and_strain_rate`]. The list is rebuilt when a
//! ball has moved further, or when the balls changed (deleted, or re-sorted in memory).

use glam::DVec3;
use rayon::prelude::*;

use super::set::{fit, CountAndStrainRate, MeasureSet, ParticleView};

/// Candidate balls of every sphere of one [`MeasureSet`], reused between samples.
#[derive(Clone, Debug, Default)]
pub struct SphereLists {
    skin: f64,
    /// Ball ids and positions when the lists were built.
    ids: Vec<u64>,
    pos0: Vec<DVec3>,
    /// Per sphere: candidates (ball indices, ascending id) and the scratch of the balls inside.
    rows: Vec<Row>,
    rebuilds: u64,
}

#[derive(Clone, Debug, Default)]
struct Row {
    candidates: Vec<u32>,
    inside: Vec<u32>,
}

impl SphereLists {
    /// Empty lists with this skin (m); built at the first sample. A skin of a tenth of the
    /// smallest sphere radius ([`SphereLists::for_set`]) keeps about a third more candidates than
    /// balls inside and rebuilds rarely.
    pub fn new(skin: f64) -> Self {
        assert!(
            skin.is_finite() && skin > 0.0,
            "sphere list skin must be positive, got {skin}"
        );
        Self {
            skin,
            ..Default::default()
        }
    }

    /// Lists for `set` with a skin of a tenth of its smallest sphere radius.
    pub fn for_set(set: &MeasureSet) -> Self {
        let r = set
            .spheres()
            .iter()
            .map(|s| s.radius)
            .fold(f64::INFINITY, f64::min);
        Self::new(if r.is_finite() { 0.1 * r } else { 1.0 })
    }

    /// How many times the lists have been built.
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    fn valid_for(&self, view: &ParticleView) -> bool {
        if self.ids.as_slice() != view.id || self.pos0.len() != view.pos.len() {
            return false;
        }
        let s2 = self.skin * self.skin;
        // A maximum does not depend on the order it is taken in.
        view.pos
            .par_iter()
            .zip(self.pos0.par_iter())
            .with_min_len(4096)
            .all(|(x, x0)| (*x - *x0).length_squared() <= s2)
    }

    fn rebuild(&mut self, set: &MeasureSet, view: &ParticleView) {
        let index = set.build_index(view);
        self.rows.resize_with(set.spheres().len(), Row::default);
        let skin = self.skin;
        set.spheres()
            .par_iter()
            .zip(self.rows.par_iter_mut())
            .for_each(|(s, row)| {
                row.candidates.clear();
                index.candidates(s.centre, s.radius + skin, &mut row.candidates);
                let reach2 = (s.radius + skin) * (s.radius + skin);
                row.candidates
                    .retain(|&i| (view.pos[i as usize] - s.centre).length_squared() < reach2);
                row.candidates
                    .sort_unstable_by_key(|&i| view.id[i as usize]);
            });
        self.ids.clear();
        self.ids.extend_from_slice(view.id);
        self.pos0.clear();
        self.pos0.extend_from_slice(view.pos);
        self.rebuilds += 1;
    }
}

impl MeasureSet {
    /// [`MeasureSet::count_and_strain_rate`] through `lists`, into `out` (reusing its
    /// allocation): the same results, bit for bit.
    pub fn count_and_strain_rate_listed(
        &self,
        view: &ParticleView,
        lists: &mut SphereLists,
        out: &mut Vec<CountAndStrainRate>,
    ) {
        if lists.rows.len() != self.spheres().len() || !lists.valid_for(view) {
            lists.rebuild(self, view);
        }
        self.spheres()
            .par_iter()
            .zip(lists.rows.par_iter_mut())
            .map(|(s, row)| {
                let r2 = s.radius * s.radius;
                row.inside.clear();
                row.inside.extend(
                    row.candidates
                        .iter()
                        .copied()
                        .filter(|&i| (view.pos[i as usize] - s.centre).length_squared() < r2),
                );
                CountAndStrainRate {
                    count: row.inside.len() as u32,
                    velocity_gradient: fit(view, &row.inside),
                }
            })
            .collect_into_vec(out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::{MeasureOptions, MeasureSphere};
    use rand::Rng;
    use rand_pcg::Pcg64;

    /// Listed samples equal fresh ones bit for bit while balls drift, jump past the skin,
    /// are deleted and are re-sorted in memory.
    #[test]
    fn listed_samples_equal_fresh_ones() {
        let mut rng = Pcg64::new(3, 5);
        let n = 3000;
        let mut pos: Vec<DVec3> = (0..n)
            .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 0.02)
            .collect();
        let mut vel: Vec<DVec3> = (0..n)
            .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5)
            .collect();
        let mut radius = vec![4e-4; n];
        let mut id: Vec<u64> = (0..n as u64).map(|k| 7 * k + 1).collect();
        let spheres: Vec<MeasureSphere> = (0..27)
            .map(|k| MeasureSphere {
                centre: DVec3::new((k % 3) as f64, ((k / 3) % 3) as f64, (k / 9) as f64) * 0.007
                    + 0.003,
                radius: 0.003,
            })
            .collect();
        let set = MeasureSet::new(spheres, MeasureOptions::default());
        let mut lists = SphereLists::for_set(&set);
        let mut out = Vec::new();
        for round in 0..40 {
            let view = ParticleView {
                pos: &pos,
                vel: &vel,
                radius: &radius,
                id: &id,
            };
            set.count_and_strain_rate_listed(&view, &mut lists, &mut out);
            assert_eq!(out, set.count_and_strain_rate(&view), "round {round}");
            // Drift by a tenth of the skin; every 10th round one ball jumps far.
            for x in pos.iter_mut() {
                *x += (DVec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5) * 3e-5;
            }
            if round % 10 == 9 {
                pos[round] += DVec3::splat(2e-3);
            }
            if round == 15 {
                pos.remove(100);
                vel.remove(100);
                radius.remove(100);
                id.remove(100);
            }
            if round == 25 {
                // Re-sort in memory: reverse every array.
                pos.reverse();
                vel.reverse();
                radius.reverse();
                id.reverse();
            }
            vel[round] = -vel[round];
        }
        // Built at the start, after the jumps, the deletion and the re-sort; not every round.
        assert_eq!(lists.rebuilds(), 6);
    }
}
