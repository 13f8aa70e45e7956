//! Contact geometry (shared by the linear contact and the parallel bond) and the linear
//! contact law with Coulomb friction (docs/physics.md §1.2).
//!
//! As in YADE, the geometry of a pair is computed apart from the law that turns it into
//! force. Sign conventions (docs/physics.md §0, conventions): the normal `n` points from ball A to ball B,
//! overlap `U > 0` means interpenetration, and the normal force is positive in compression.

use glam::DVec3;

/// Geometry and relative motion of a ball pair at one instant.
#[derive(Clone, Copy, Debug)]
pub struct PairGeometry {
    /// Unit normal from A to B.
    pub n: DVec3,
    /// Overlap `RA + RB − d` (m); positive when the balls interpenetrate.
    pub overlap: f64,
    /// Contact point `xA + (RA − U/2) n`.
    pub point: DVec3,
    /// Normal relative velocity `V·n` of B with respect to A (negative when approaching).
    pub vn: f64,
    /// Shear relative velocity of B with respect to A at the contact point.
    pub vs: DVec3,
    /// Relative angular velocity `ωB − ωA`.
    pub dw: DVec3,
}

/// Computes the pair geometry; `d` is the centre distance, already known to be > 0.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn pair_geometry(
    xa: DVec3,
    xb: DVec3,
    d: DVec3,
    dist: f64,
    ra: f64,
    rb: f64,
    va: DVec3,
    vb: DVec3,
    wa: DVec3,
    wb: DVec3,
) -> PairGeometry {
    let n = d / dist;
    let overlap = ra + rb - dist;
    let point = xa + n * (ra - 0.5 * overlap);
    let v = (vb + wb.cross(point - xb)) - (va + wa.cross(point - xa));
    let vn = v.dot(n);
    PairGeometry {
        n,
        overlap,
        point,
        vn,
        vs: v - n * vn,
        dw: wb - wa,
    }
}

/// Rotates a vector that lay in the previous contact plane into the plane normal to `n`,
/// keeping its magnitude (docs/physics.md §1.2 step 1; also used for bond shear force and bending moment).
#[inline(always)]
pub fn rotate_into_plane(v: DVec3, n: DVec3) -> DVec3 {
    let p = v - n * v.dot(n);
    let lp2 = p.length_squared();
    if lp2 > 0.0 {
        p * (v.length_squared() / lp2).sqrt()
    } else {
        p
    }
}

/// Series combination of two springs; zero when either is zero (a fully softened ball).
#[inline(always)]
pub fn series(a: f64, b: f64) -> f64 {
    let s = a + b;
    if s > 0.0 {
        a * b / s
    } else {
        0.0
    }
}

/// Stiffness and friction of one linear contact.
#[derive(Clone, Copy, Debug)]
pub struct LinearParams {
    /// Normal contact stiffness Kn (N/m).
    pub kn: f64,
    /// Shear contact stiffness Ks (N/m).
    pub ks: f64,
    /// Friction coefficient μ = min(μA, μB).
    pub mu: f64,
    /// Normal dashpot coefficient `2 βn sqrt(m* Kn)` (N·s/m); 0 when off.
    pub cn: f64,
    /// Shear dashpot coefficient `2 βs sqrt(m* Ks)`; 0 when off.
    pub cs: f64,
}

/// Linear contact law for a touching pair (`g.overlap ≥ 0`): updates the stored shear force
/// `fs` and returns the total force on ball B (docs/physics.md §1.2).
///
/// The normal force is absolute, `Kn U`; the shear force is incremental, rotated into the
/// current contact plane and capped at `μ Fn`. Dashpot forces (docs/physics.md §1.4) are added after
/// the slip test and never enter the shear history, so they cannot make the linear part tensile.
#[inline(always)]
pub fn linear_force(fs: &mut DVec3, g: &PairGeometry, p: &LinearParams, dt: f64) -> DVec3 {
    let fn_elastic = p.kn * g.overlap;
    let mut s = rotate_into_plane(*fs, g.n) - g.vs * (p.ks * dt);
    let fmax = p.mu * fn_elastic;
    let s2 = s.length_squared();
    let sliding = s2 > fmax * fmax;
    if sliding {
        s *= fmax / s2.sqrt();
    }
    *fs = s;
    let mut fnormal = fn_elastic;
    let mut shear = s;
    if p.cn > 0.0 {
        fnormal = (fnormal - p.cn * g.vn).max(0.0);
    }
    if p.cs > 0.0 && !sliding {
        shear -= g.vs * p.cs;
    }
    g.n * fnormal + shear
}
