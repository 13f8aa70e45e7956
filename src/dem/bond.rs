//! The parallel bond of Potyondy & Cundall (2004), docs/physics.md §2: a cemented disc of radius
//! `R̄ = λ̄ min(RA, RB)` that carries force and moment in parallel with the linear contact,
//! updated incrementally and broken in tension or shear at its periphery.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::contact::{rotate_into_plane, PairGeometry};

/// How a bond ended (docs/physics.md §2.3; `Removal` when one of its balls was deleted).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BreakMode {
    Tension,
    Shear,
    Removal,
}

impl BreakMode {
    pub fn as_str(&self) -> &'static str {
        match self {
            BreakMode::Tension => "tension",
            BreakMode::Shear => "shear",
            BreakMode::Removal => "removal",
        }
    }
}

/// Bonds broken so far, by how they ended.
///
/// Saved as the array `[tension, shear, removal]`, so state files keep their bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "[u64; 3]", into = "[u64; 3]")]
pub struct BrokenCounts {
    pub tension: u64,
    pub shear: u64,
    pub removal: u64,
}

impl BrokenCounts {
    /// Counts one bond that ended in `mode`.
    pub(crate) fn count(&mut self, mode: BreakMode) {
        match mode {
            BreakMode::Tension => self.tension += 1,
            BreakMode::Shear => self.shear += 1,
            BreakMode::Removal => self.removal += 1,
        }
    }
    /// Bonds broken in tension or shear (not by removal).
    pub fn by_load(&self) -> u64 {
        self.tension + self.shear
    }
}

impl From<[u64; 3]> for BrokenCounts {
    fn from([tension, shear, removal]: [u64; 3]) -> Self {
        BrokenCounts {
            tension,
            shear,
            removal,
        }
    }
}

impl From<BrokenCounts> for [u64; 3] {
    fn from(c: BrokenCounts) -> Self {
        [c.tension, c.shear, c.removal]
    }
}

/// Bond state value: intact.
pub const INTACT: u8 = 0;
/// Bond state value: broke in tension this step.
pub const BROKE_TENSION: u8 = 1;
/// Bond state value: broke in shear this step.
pub const BROKE_SHEAR: u8 = 2;
/// Bond state value: broken and already logged.
pub const GONE: u8 = 3;

/// One parallel bond between balls `a` and `b` (array indices; `a` has the lower id).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bond {
    pub a: u32,
    pub b: u32,
    /// Bond radius R̄ (m).
    pub radius: f64,
    /// Normal stiffness per unit area k̄n = Ē_c/(RA+RB) (Pa/m).
    pub kn: f64,
    /// Shear stiffness per unit area k̄s (Pa/m).
    pub ks: f64,
    /// Tensile strength σ̄_c (Pa).
    pub sigma_c: f64,
    /// Shear strength τ̄_c (Pa).
    pub tau_c: f64,
    /// Normal force F̄n (N), compression positive.
    pub fn_: f64,
    /// Shear force F̄s (N), in the contact plane.
    pub fs: DVec3,
    /// Twisting moment M̄t (N·m), parallel to n.
    pub mt: DVec3,
    /// Bending moment M̄b (N·m), in the contact plane.
    pub mb: DVec3,
    /// [`INTACT`], [`BROKE_TENSION`], [`BROKE_SHEAR`] or [`GONE`].
    pub state: u8,
}

impl Bond {
    /// Area `A = π R̄²`.
    pub fn area(&self) -> f64 {
        std::f64::consts::PI * self.radius * self.radius
    }
    /// Second moment of area `I = π R̄⁴/4`.
    pub fn inertia(&self) -> f64 {
        0.25 * std::f64::consts::PI * self.radius.powi(4)
    }
    /// Polar moment `J = π R̄⁴/2`.
    pub fn polar(&self) -> f64 {
        0.5 * std::f64::consts::PI * self.radius.powi(4)
    }

    pub fn is_intact(&self) -> bool {
        self.state == INTACT
    }

    /// Maximum tensile and shear stress at the periphery (docs/physics.md §2.3).
    pub fn peak_stresses(&self) -> (f64, f64) {
        let (a, i, j) = (self.area(), self.inertia(), self.polar());
        let sigma = -self.fn_ / a + self.mb.length() * self.radius / i;
        let tau = self.fs.length() / a + self.mt.length() * self.radius / j;
        (sigma, tau)
    }

    /// Incremental update over one step (docs/physics.md §2.2), then the strength check (docs/physics.md §2.3).
    /// Returns the force on B and the bond moment on B; both are zero once the bond breaks,
    /// in which case `state` becomes [`BROKE_TENSION`] or [`BROKE_SHEAR`].
    ///
    /// The time step runs the vectorised copy of this law, `kernel::bond_blocks`, which a
    /// unit test holds bit for bit to this one: a change here must be made there too.
    #[inline(always)]
    pub fn update(&mut self, g: &PairGeometry, dt: f64) -> (DVec3, DVec3) {
        let pi = std::f64::consts::PI;
        let r2 = self.radius * self.radius;
        let area = pi * r2;
        let inertia = 0.25 * pi * r2 * r2;
        let polar = 2.0 * inertia;
        let dtheta = g.dw * dt;
        let twist = g.n.dot(dtheta);
        let bend = dtheta - g.n * twist;

        self.fn_ -= self.kn * area * g.vn * dt;
        self.fs = rotate_into_plane(self.fs, g.n) - g.vs * (self.ks * area * dt);
        self.mt = g.n * (g.n.dot(self.mt) - self.ks * polar * twist);
        self.mb = rotate_into_plane(self.mb, g.n) - bend * (self.kn * inertia);

        let sigma = -self.fn_ / area + self.mb.length() * self.radius / inertia;
        let tau = self.fs.length() / area + self.mt.length() * self.radius / polar;
        if sigma >= self.sigma_c {
            self.state = BROKE_TENSION;
        } else if tau >= self.tau_c {
            self.state = BROKE_SHEAR;
        }
        if self.state != INTACT {
            return (DVec3::ZERO, DVec3::ZERO);
        }
        (g.n * self.fn_ + self.fs, self.mt + self.mb)
    }
}

/// One bond that ended: the break log (docs/physics.md §2.3, issue "The break log").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BreakEvent {
    /// Simulated time (s).
    pub time: f64,
    /// Step number at which it broke.
    pub step: u64,
    /// Contact point at breakage (m).
    pub point: DVec3,
    /// Ids of the two balls (lower first).
    pub id_a: u64,
    pub id_b: u64,
    pub mode: BreakMode,
}
