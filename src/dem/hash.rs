//! The state hash: a fingerprint of the physical state for bit-identity checks (golden file,
//! thread-count determinism, benchmark runs).

use glam::DVec3;

use super::bond::Bond;
use super::sim::Simulation;
use super::wall::WallShape;

impl Simulation {
    /// A 64-bit FNV-1a hash of the physical state: balls (id, position, velocity, spin) in
    /// id order, the shear history of touching pairs and the intact bonds in (id, id) order,
    /// wall positions and time. It ignores bookkeeping (list order, rebuild timing), so equal
    /// physics gives equal hashes; it does not depend on the thread count.
    pub fn state_hash(&self) -> u64 {
        let mut h = Fnv::default();
        let p = &self.particles;
        for i in p.id_order() {
            h.u64(p.id[i]);
            h.v(p.pos[i]);
            h.v(p.vel[i]);
            h.v(p.omega[i]);
        }
        let mut hist: Vec<(u64, u64, DVec3)> = self
            .pairs
            .iter()
            .filter(|q| q.fs != DVec3::ZERO)
            .map(|q| (p.id[q.a as usize], p.id[q.b as usize], q.fs))
            .collect();
        hist.sort_unstable_by_key(|&(a, b, _)| (a, b));
        for (a, b, fs) in hist {
            h.u64(a);
            h.u64(b);
            h.v(fs);
        }
        let mut bonds: Vec<&Bond> = self.bonds.iter().filter(|b| b.is_intact()).collect();
        bonds.sort_unstable_by_key(|b| (p.id[b.a as usize], p.id[b.b as usize]));
        for b in bonds {
            h.u64(p.id[b.a as usize]);
            h.u64(p.id[b.b as usize]);
            h.f(b.fn_);
            h.v(b.fs);
            h.v(b.mt);
            h.v(b.mb);
        }
        for w in &self.walls {
            match w.shape {
                WallShape::Plane { point, .. } => h.v(point),
                WallShape::Cylinder { radius, .. } => h.f(radius),
            }
        }
        h.f(self.time);
        h.0
    }
}

/// FNV-1a over the little-endian bytes of each value.
#[derive(Clone, Copy)]
struct Fnv(u64);
impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf29ce484222325)
    }
}
impl Fnv {
    fn u64(&mut self, x: u64) {
        for byte in x.to_le_bytes() {
            self.0 ^= byte as u64;
            self.0 = self.0.wrapping_mul(0x100000001b3);
        }
    }
    fn f(&mut self, x: f64) {
        self.u64(x.to_bits())
    }
    fn v(&mut self, x: DVec3) {
        self.f(x.x);
        self.f(x.y);
        self.f(x.z);
    }
}
