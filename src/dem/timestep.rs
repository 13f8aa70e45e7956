//! Critical time step and density scaling (docs/physics.md §3).

use super::contact::series;
use super::neighbours::Incidence;
use super::sim::{contact_point, Simulation};
use super::step::Outputs;
use super::DemError;

impl Simulation {
    /// Per-ball translational and rotational stiffness (docs/physics.md §3): contacts in touch, intact
    /// bonds and touching walls. A ball with nothing touching it gets its own `kn` as floor.
    /// Each ball's terms are summed in its partners' id order, then wall by wall, so the
    /// result does not depend on memory order (docs/physics.md §1.6).
    fn ball_stiffness(&self) -> (Vec<f64>, Vec<f64>) {
        let p = &self.particles;
        let n = p.len();
        let mut kt = vec![0.0; n];
        let mut kr = vec![0.0; n];
        let (pair_inc, bond_inc) = (&self.scratch.pair_inc, &self.scratch.bond_inc);
        for i in 0..n {
            for k in row(pair_inc, i) {
                let q = &self.pairs[k];
                let (a, b) = (q.a as usize, q.b as usize);
                let dist = (p.pos[b] - p.pos[a]).length();
                if dist >= p.radius[a] + p.radius[b] {
                    continue;
                }
                let xc = contact_point(p, a, b);
                kt[i] += series(p.kn[a], p.kn[b]) + series(p.ks[a], p.ks[b]);
                kr[i] += series(p.ks[a], p.ks[b]) * (xc - p.pos[i]).length_squared();
            }
            for k in row(bond_inc, i) {
                let bd = &self.bonds[k];
                if !bd.is_intact() {
                    continue;
                }
                let (a, b) = (bd.a as usize, bd.b as usize);
                let (area, inertia, polar) = (bd.area(), bd.inertia(), bd.polar());
                let xc = contact_point(p, a, b);
                kt[i] += (bd.kn + bd.ks) * area;
                kr[i] += bd.kn * inertia
                    + bd.ks * polar
                    + bd.ks * area * (xc - p.pos[i]).length_squared();
            }
        }
        for w in &self.walls {
            for &i in &w.candidates {
                let i = i as usize;
                if w.gap(p.pos[i], p.radius[i]).0 < 0.0 {
                    kt[i] += series(p.kn[i], w.kn);
                }
            }
        }
        for (k, &kn) in kt.iter_mut().zip(&p.kn) {
            if *k == 0.0 {
                *k = kn;
            }
        }
        (kt, kr)
    }

    /// `Δt_crit = min_i min(sqrt(m_i/k_tran,i), sqrt(I_i/k_rot,i))` (docs/physics.md §3), with the
    /// inertial (possibly density-scaled) masses, over the balls this process owns (all of
    /// them outside a domain). Infinite when nothing bounds it.
    pub fn critical_timestep(&mut self) -> f64 {
        self.ensure_lists(Outputs::Zero);
        let (kt, kr) = self.ball_stiffness();
        let p = &self.particles;
        let mut dt = f64::INFINITY;
        // A ghost's rows are partial; its owner rank holds its full ones.
        for i in 0..self.owned() {
            if kt[i] > 0.0 {
                dt = dt.min((p.mass[i] / kt[i]).sqrt());
            }
            if kr[i] > 0.0 {
                dt = dt.min((p.inertia[i] / kr[i]).sqrt());
            }
        }
        dt
    }

    /// Density scaling (PFC 4 `SET dt dscale`, docs/physics.md §3): sets each ball's inertial mass and
    /// inertia so that its safe step is `dt_target`, and sets the time step to it. Only for
    /// quasi-static stages (generation, compaction, drilling), never where fluid flows.
    pub fn scale_density(&mut self, dt_target: f64) -> Result<(), DemError> {
        super::params::positive("density scaling dt", dt_target)?;
        self.ensure_lists(Outputs::Zero);
        let (kt, kr) = self.ball_stiffness();
        let f = self.params.timestep_safety;
        let s = dt_target * dt_target / (f * f);
        let p = &mut self.particles;
        for i in 0..p.len() {
            p.mass[i] = kt[i] * s;
            p.inertia[i] = (kr[i] * s).max(0.4 * p.mass[i] * p.radius[i] * p.radius[i]);
        }
        self.dt = dt_target;
        Ok(())
    }

    /// Restores physical masses and inertias after density scaling.
    pub fn unscale_density(&mut self) {
        let p = &mut self.particles;
        for i in 0..p.len() {
            p.mass[i] = p.true_mass[i];
            p.inertia[i] = 0.4 * p.true_mass[i] * p.radius[i] * p.radius[i];
        }
    }

    /// Whether density scaling is in effect.
    pub fn density_scaled(&self) -> bool {
        let p = &self.particles;
        p.mass.iter().zip(&p.true_mass).any(|(a, b)| a != b)
    }
}

/// The items of ball `i`'s incidence row, in its partners' id order.
fn row(inc: &Incidence, i: usize) -> impl Iterator<Item = usize> + '_ {
    inc.entries[inc.start[i] as usize..inc.start[i + 1] as usize]
        .iter()
        .map(|&e| (e >> 1) as usize)
}
