//! The parallel bond of Potyondy & Cundall (2004), docs/physics.md §2: a cemented disc of radius
//! `R̄ = λ̄ min(RA, RB)` that carries force and moment in parallel with the linear contact,
//! updated incrementally and broken in tension or shear at its periphery.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::contact::{rotate, t3, T3};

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

/// Where a bond is in its life. Stored and saved as one byte (0 to 3), so that the vector
/// kernel can select on it and the state files keep their layout.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "u8", try_from = "u8")]
#[repr(u8)]
pub enum BondState {
    /// Carrying force and moment.
    #[default]
    Intact = 0,
    /// Broke in tension this step, not yet logged.
    BrokeTension = 1,
    /// Broke in shear this step, not yet logged.
    BrokeShear = 2,
    /// Broken and logged; removed at the next neighbour rebuild.
    Gone = 3,
}

impl From<BondState> for u8 {
    fn from(s: BondState) -> u8 {
        s as u8
    }
}

impl TryFrom<u8> for BondState {
    type Error = String;
    fn try_from(v: u8) -> Result<Self, String> {
        match v {
            0 => Ok(Self::Intact),
            1 => Ok(Self::BrokeTension),
            2 => Ok(Self::BrokeShear),
            3 => Ok(Self::Gone),
            _ => Err(format!("bond state {v} is not 0 to 3")),
        }
    }
}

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
    pub state: BondState,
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
        self.state == BondState::Intact
    }
}

/// One step of a bond's law: its new stored force and moments, its state, and what it
/// exerts on ball B.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BondStep {
    pub fn_: f64,
    pub fs: T3,
    pub mt: T3,
    pub mb: T3,
    /// Intact, or broken in tension or in shear this step.
    pub state: BondState,
    /// Force on B, `F̄n n + F̄s` (the caller drops it once the bond broke).
    pub f: T3,
    /// Bond moment on B, `M̄t + M̄b`.
    pub m: T3,
}

/// The parallel-bond law over one step (Potyondy & Cundall 2004): the incremental update of
/// the force and moments (docs/physics.md §2.2), then the peak stresses at the periphery and
/// the strength check, tension first (§2.3). `n`, `vn`, `vs`, `dw` are the pair's
/// [`super::contact::Geometry`]. Branch-free, so that the vector kernel
/// ([`super::kernel::bond_blocks`]) runs it lane by lane; the one source of the law.
#[inline(always)]
pub(crate) fn parallel_bond(q: &Bond, n: T3, vn: f64, vs: T3, dw: T3, dt: f64) -> BondStep {
    let pi = std::f64::consts::PI;
    let (nx, ny, nz) = n;
    let r = q.radius;
    let r2 = r * r;
    let area = pi * r2;
    let inertia = 0.25 * pi * r2 * r2;
    let polar = 2.0 * inertia;
    let (tx, ty, tz) = (dw.0 * dt, dw.1 * dt, dw.2 * dt);
    let twist = nx * tx + ny * ty + nz * tz;
    let (bx, by, bz) = (tx - nx * twist, ty - ny * twist, tz - nz * twist);
    let fn_ = q.fn_ - q.kn * area * vn * dt;
    let (fx0, fy0, fz0) = rotate(t3(q.fs), n);
    let ksa = q.ks * area * dt;
    let (fsx, fsy, fsz) = (fx0 - vs.0 * ksa, fy0 - vs.1 * ksa, fz0 - vs.2 * ksa);
    let mtn = (nx * q.mt.x + ny * q.mt.y + nz * q.mt.z) - q.ks * polar * twist;
    let (mtx, mty, mtz) = (nx * mtn, ny * mtn, nz * mtn);
    let (mx0, my0, mz0) = rotate(t3(q.mb), n);
    let kni = q.kn * inertia;
    let (mbx, mby, mbz) = (mx0 - bx * kni, my0 - by * kni, mz0 - bz * kni);
    let mb_len = (mbx * mbx + mby * mby + mbz * mbz).sqrt();
    let fs_len = (fsx * fsx + fsy * fsy + fsz * fsz).sqrt();
    let mt_len = (mtx * mtx + mty * mty + mtz * mtz).sqrt();
    let sigma = -fn_ / area + mb_len * r / inertia;
    let tau = fs_len / area + mt_len * r / polar;
    let state = if sigma >= q.sigma_c {
        BondState::BrokeTension
    } else if tau >= q.tau_c {
        BondState::BrokeShear
    } else {
        BondState::Intact
    };
    BondStep {
        fn_,
        fs: (fsx, fsy, fsz),
        mt: (mtx, mty, mtz),
        mb: (mbx, mby, mbz),
        state,
        f: (nx * fn_ + fsx, ny * fn_ + fsy, nz * fn_ + fsz),
        m: (mtx + mbx, mty + mby, mtz + mbz),
    }
}

/// One bond that ended: an entry of the break log (docs/physics.md §2.3).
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

/// Puts the events of one step in ball-id order, so that the log does not depend on the
/// order the bonds are stored in (in place, no allocation).
pub(crate) fn sort_by_ids(events: &mut [BreakEvent]) {
    events.sort_unstable_by_key(|e| (e.id_a, e.id_b));
}
