//! Measurement spheres over balls split between ranks (docs/physics.md §1.7, §5): each
//! sphere is evaluated by one rank, from the balls every rank sends it, with the code and
//! the id order one process uses, so every result is bitwise that of one process. The
//! results then go to every rank.
//!
//! A rank sends each of its balls once to each rank that evaluates a sphere the ball
//! reaches: O(balls per rank) per evaluation, point to point.

use glam::DVec3;
use rayon::prelude::*;
use serde::{de::DeserializeOwned, Deserialize, Serialize};

use super::set::{count_one, ContactTable, CountAndStrainRate, SphereMeasurement};
use super::{MeasureSet, ParticleView};
use crate::domain::comm::Comm;

/// Balls as sent to an evaluating rank.
#[derive(Default, Serialize, Deserialize)]
struct Balls {
    id: Vec<u64>,
    pos: Vec<DVec3>,
    vel: Vec<DVec3>,
    radius: Vec<f64>,
}

impl Balls {
    fn view(&self) -> ParticleView<'_> {
        ParticleView {
            pos: &self.pos,
            vel: &self.vel,
            radius: &self.radius,
            id: &self.id,
        }
    }
}

/// The rank that evaluates sphere `k`.
fn evaluator(k: usize, size: usize) -> usize {
    k % size
}

impl MeasureSet {
    /// [`MeasureSet::count_and_strain_rate`] of every sphere, on every rank, over the balls
    /// of all ranks; `view` holds this rank's own balls (no ghosts). Collective.
    pub fn count_and_strain_rate_ranks(
        &self,
        view: &ParticleView,
        comm: &dyn Comm,
    ) -> Vec<CountAndStrainRate> {
        let got = self.send_balls(view, comm, false);
        let index = self.build_index(&got.view());
        let v = got.view();
        let mine = self.mine(comm);
        let out: Vec<CountAndStrainRate> = mine
            .par_iter()
            .map_init(
                || (Vec::new(), Vec::new()),
                |(cand, inside), &k| count_one(&self.spheres()[k], &v, &index, cand, inside),
            )
            .collect();
        share(self.spheres().len(), out, comm)
    }

    /// [`MeasureSet::evaluate`] without contact samples (counts, porosity, velocity
    /// gradient) of every sphere, on every rank, over the balls of all ranks; `view` holds
    /// this rank's own balls. Collective.
    pub fn evaluate_ranks(&self, view: &ParticleView, comm: &dyn Comm) -> Vec<SphereMeasurement> {
        let got = self.send_balls(view, comm, true);
        let v = got.view();
        let index = self.build_index(&v);
        let table = ContactTable::build(v.id, &[], &[]);
        let mine = self.mine(comm);
        let out: Vec<SphereMeasurement> = mine
            .par_iter()
            .map_init(
                || (Vec::new(), Vec::new(), Vec::new()),
                |(cand, cut, inside), &k| {
                    let s = &self.spheres()[k];
                    self.full_one(s, &v, &[], &[], &index, &table, cand, cut, inside)
                },
            )
            .collect();
        share(self.spheres().len(), out, comm)
    }

    /// The spheres this rank evaluates.
    fn mine(&self, comm: &dyn Comm) -> Vec<usize> {
        (0..self.spheres().len())
            .filter(|&k| evaluator(k, comm.size()) == comm.rank())
            .collect()
    }

    /// Sends each rank the balls of `view` whose centre lies strictly inside one of its
    /// spheres (`cut`: whose body the sphere cuts), and returns those received, in id
    /// order.
    fn send_balls(&self, view: &ParticleView, comm: &dyn Comm, cut: bool) -> Balls {
        let size = comm.size();
        let index = self.build_index(view);
        let reached: Vec<Vec<u32>> = self
            .spheres()
            .par_iter()
            .map_init(Vec::new, |cand, s| {
                cand.clear();
                let reach = s.radius + if cut { index.r_max() } else { 0.0 };
                index.candidates(s.centre, reach, cand);
                cand.iter()
                    .copied()
                    .filter(|&i| {
                        let d2 = (view.pos[i as usize] - s.centre).length_squared();
                        let r = s.radius + if cut { view.radius[i as usize] } else { 0.0 };
                        d2 < r * r
                    })
                    .collect()
            })
            .collect();
        let mut to: Vec<Vec<u32>> = vec![Vec::new(); size];
        for (k, r) in reached.into_iter().enumerate() {
            to[evaluator(k, size)].extend(r);
        }
        let send: Vec<Vec<u8>> = to
            .into_iter()
            .map(|mut idx| {
                idx.sort_unstable();
                idx.dedup();
                let b = Balls {
                    id: idx.iter().map(|&i| view.id[i as usize]).collect(),
                    pos: idx.iter().map(|&i| view.pos[i as usize]).collect(),
                    vel: idx.iter().map(|&i| view.vel[i as usize]).collect(),
                    radius: idx.iter().map(|&i| view.radius[i as usize]).collect(),
                };
                encode(&b)
            })
            .collect();
        let mut all = Balls::default();
        for b in comm.all_to_all(&send) {
            let b: Balls = decode(&b);
            all.id.extend(b.id);
            all.pos.extend(b.pos);
            all.vel.extend(b.vel);
            all.radius.extend(b.radius);
        }
        let mut order: Vec<usize> = (0..all.id.len()).collect();
        order.sort_unstable_by_key(|&i| all.id[i]);
        Balls {
            id: order.iter().map(|&i| all.id[i]).collect(),
            pos: order.iter().map(|&i| all.pos[i]).collect(),
            vel: order.iter().map(|&i| all.vel[i]).collect(),
            radius: order.iter().map(|&i| all.radius[i]).collect(),
        }
    }
}

/// Every sphere's result on every rank, from this rank's results for its own spheres
/// ([`MeasureSet::mine`], in order).
fn share<T: Serialize + DeserializeOwned>(n: usize, out: Vec<T>, comm: &dyn Comm) -> Vec<T> {
    let bytes = encode(&out);
    let got = comm.all_to_all(&vec![bytes; comm.size()]);
    let mut slots: Vec<Option<T>> = (0..n).map(|_| None).collect();
    for (r, b) in got.iter().enumerate() {
        let results: Vec<T> = decode(b);
        let spheres = (0..n).filter(|&k| evaluator(k, comm.size()) == r);
        for (k, x) in spheres.zip(results) {
            slots[k] = Some(x);
        }
    }
    slots
        .into_iter()
        .map(|x| x.expect("every sphere is evaluated by one rank"))
        .collect()
}

fn encode<T: Serialize>(x: &T) -> Vec<u8> {
    postcard::to_allocvec(x).expect("serialising measurements cannot fail")
}

fn decode<T: DeserializeOwned>(b: &[u8]) -> T {
    postcard::from_bytes(b).expect("measurements from a rank of this build")
}
