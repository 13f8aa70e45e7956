//! Closed-form steady radial inflow (paper Eq. 19) and its two-zone series form, used to
//! check the solver (docs/physics.md §6.3, §8.2) and the sanded-ring estimate.

use std::f64::consts::PI;

/// Steady radial inflow into the borehole, paper Eq. 19:
/// `q = 2π k h (P0 − Pi) / (μ ln(R0/Ri))` (m³/s, positive into the hole).
pub fn radial_inflow(k: f64, h: f64, mu: f64, r_inner: f64, r_outer: f64, dp: f64) -> f64 {
    2.0 * PI * k * h * dp / (mu * (r_outer / r_inner).ln())
}

/// Steady inflow through a ring of permeability `k[0]` from `radii[0]` (Ri) to `radii[1]`
/// (Rs) in series with `k[1]` from Rs to `radii[2]` (R0): the radial resistances
/// `μ ln(r2/r1)/(2π k h)` add (two-zone form of Eq. 19). m³/s, positive into the hole.
pub fn two_zone_inflow(k: [f64; 2], radii: [f64; 3], h: f64, mu: f64, dp: f64) -> f64 {
    let [ri, rs, r0] = radii;
    let resistance = mu / (2.0 * PI * h) * ((rs / ri).ln() / k[0] + (r0 / rs).ln() / k[1]);
    dp / resistance
}
