//! Ball storage in structure-of-arrays form (one `Vec` per field), f64 throughout.
//!
//! Balls are addressed by their index in these arrays inside a step; the index may change
//! when balls are deleted or reordered. Every ball also has a stable `id` that never changes
//! and is never reused: contact orientation and the order of force sums follow ids, which
//! makes results independent of memory layout.

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// All balls.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Particles {
    /// Stable unique id.
    pub id: Vec<u64>,
    /// Centre position at time t (m).
    pub pos: Vec<DVec3>,
    /// Velocity at t − Δt/2 (leap-frog mid-step, m/s).
    pub vel: Vec<DVec3>,
    /// Angular velocity at t − Δt/2 (rad/s).
    pub omega: Vec<DVec3>,
    /// Resultant non-damping force of the last step (N): contacts, bonds, walls, body forces.
    pub force: Vec<DVec3>,
    /// Resultant non-damping moment of the last step (N·m).
    pub moment: Vec<DVec3>,
    /// Body force set from outside, e.g. seepage (N). Applied at the centre, no moment.
    pub body_force: Vec<DVec3>,
    /// Radius (m).
    pub radius: Vec<f64>,
    /// Inertial mass (kg); differs from `true_mass` only under density scaling.
    pub mass: Vec<f64>,
    /// Inertial moment of inertia (kg·m²), `2/5 m R²` for the inertial mass.
    pub inertia: Vec<f64>,
    /// Physical mass = density × volume (kg): used for gravity and mass accounting.
    pub true_mass: Vec<f64>,
    /// Per-ball normal spring stiffness (N/m), springs in series at a contact (docs/physics.md §1.1).
    pub kn: Vec<f64>,
    /// Per-ball shear spring stiffness (N/m).
    pub ks: Vec<f64>,
    /// Friction coefficient; a contact uses the smaller of its two balls'.
    pub friction: Vec<f64>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Appends a ball at rest. The caller has validated the values.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn push(
        &mut self,
        id: u64,
        pos: DVec3,
        radius: f64,
        density: f64,
        kn: f64,
        ks: f64,
        friction: f64,
    ) {
        let m = density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        self.id.push(id);
        self.pos.push(pos);
        self.vel.push(DVec3::ZERO);
        self.omega.push(DVec3::ZERO);
        self.force.push(DVec3::ZERO);
        self.moment.push(DVec3::ZERO);
        self.body_force.push(DVec3::ZERO);
        self.radius.push(radius);
        self.mass.push(m);
        self.inertia.push(0.4 * m * radius * radius);
        self.true_mass.push(m);
        self.kn.push(kn);
        self.ks.push(ks);
        self.friction.push(friction);
    }

    /// Keeps the balls for which `keep[i]` is true, preserving their relative order.
    pub(crate) fn retain(&mut self, keep: &[bool]) {
        fn r<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            for i in 0..v.len() {
                if keep[i] {
                    v[k] = v[i];
                    k += 1;
                }
            }
            v.truncate(k);
        }
        r(&mut self.id, keep);
        r(&mut self.pos, keep);
        r(&mut self.vel, keep);
        r(&mut self.omega, keep);
        r(&mut self.force, keep);
        r(&mut self.moment, keep);
        r(&mut self.body_force, keep);
        r(&mut self.radius, keep);
        r(&mut self.mass, keep);
        r(&mut self.inertia, keep);
        r(&mut self.true_mass, keep);
        r(&mut self.kn, keep);
        r(&mut self.ks, keep);
        r(&mut self.friction, keep);
    }

    /// Reorders the balls so that new index `k` holds old ball `order[k]`, through reused
    /// buffers (no allocation once they have grown).
    pub(crate) fn permute(&mut self, order: &[u32], buf: &mut PermuteBuffers) {
        fn p<T: Copy>(v: &mut Vec<T>, order: &[u32], tmp: &mut Vec<T>) {
            tmp.clear();
            tmp.extend(order.iter().map(|&o| v[o as usize]));
            std::mem::swap(v, tmp);
        }
        let (u, v, f) = (&mut buf.u64s, &mut buf.vecs, &mut buf.f64s);
        p(&mut self.id, order, u);
        p(&mut self.pos, order, v);
        p(&mut self.vel, order, v);
        p(&mut self.omega, order, v);
        p(&mut self.force, order, v);
        p(&mut self.moment, order, v);
        p(&mut self.body_force, order, v);
        p(&mut self.radius, order, f);
        p(&mut self.mass, order, f);
        p(&mut self.inertia, order, f);
        p(&mut self.true_mass, order, f);
        p(&mut self.kn, order, f);
        p(&mut self.ks, order, f);
        p(&mut self.friction, order, f);
    }

    /// Ball indices in ascending id order: the order outputs list balls in, whatever the
    /// memory order.
    pub fn id_order(&self) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_unstable_by_key(|&i| self.id[i]);
        order
    }

    /// Total physical mass (kg), summed exactly (independent of the balls' order).
    pub fn total_true_mass(&self) -> f64 {
        crate::exact::exact_sum(self.true_mass.iter().copied())
    }
}

/// Spare arrays for [`Particles::permute`], one per element type.
#[derive(Clone, Debug, Default)]
pub(crate) struct PermuteBuffers {
    u64s: Vec<u64>,
    vecs: Vec<DVec3>,
    f64s: Vec<f64>,
}
