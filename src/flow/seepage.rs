//! Seepage force on each ball (paper Eq. 8–12, sign corrected; docs/physics.md §6.5).
//!
//! For a ball of centre x and radius R, with P sampled by the shape functions (§6.4) at the
//! six points x ± R e_x, x ± R e_y, x ± R e_z:
//!
//! ```text
//! F_x = (2/3) π R² (P(x − R e_x) − P(x + R e_x))      (likewise y, z)
//! ```
//!
//! i.e. −V_ball ∇P with ∇P by central differences over 2R, exact for a linear field. The
//! paper's Eq. 12 prints (P1 − P5) with P1 at +y, which points toward *higher* pressure; the
//! physical force −∮P n dA points down the gradient (docs/physics.md §11 item 5).

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use super::grid::Grid;
use super::shape::PressureField;
use super::{check_len, FlowError};

/// Scaling of the six-point force (docs/physics.md §6.5, [AMBIG/CHOICE], §11 item 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SeepageScale {
    /// The paper's −V_ball ∇P. Summed over a region it loads the skeleton with −(1 − n)∇P.
    #[default]
    Paper,
    /// Multiplies by 1/(1 − n_b), n_b the porosity of the block holding the ball centre, so
    /// the skeleton carries the full −∇P of Darcy/Terzaghi theory.
    Terzaghi,
}

/// The six-point rule from the six sampled pressures: `p_minus[d]` at x − R e_d and
/// `p_plus[d]` at x + R e_d (d = x, y, z). Returns (2/3)πR² (p_minus − p_plus) (N).
#[inline]
pub fn seepage_force_six_point(radius: f64, p_minus: [f64; 3], p_plus: [f64; 3]) -> DVec3 {
    let c = (2.0 / 3.0) * PI * radius * radius;
    DVec3::new(
        c * (p_minus[0] - p_plus[0]),
        c * (p_minus[1] - p_plus[1]),
        c * (p_minus[2] - p_plus[2]),
    )
}

/// Seepage force on one ball at `x` with radius `radius`, sampling `field` through the grid.
#[inline]
pub fn seepage_force(
    grid: &Grid,
    field: &PressureField,
    x: DVec3,
    radius: f64,
    scale: SeepageScale,
) -> DVec3 {
    let mut p_minus = [0.0; 3];
    let mut p_plus = [0.0; 3];
    for d in 0..3 {
        let e = DVec3::AXES[d] * radius;
        p_minus[d] = field.pressure_at(grid, x - e);
        p_plus[d] = field.pressure_at(grid, x + e);
    }
    let f = seepage_force_six_point(radius, p_minus, p_plus);
    match scale {
        SeepageScale::Paper => f,
        SeepageScale::Terzaghi => {
            // Centre outside [Ri, R0]: the nearest ring block's porosity [CHOICE].
            let n = grid.porosity[grid.nearest_block(x)];
            f / (1.0 - n)
        }
    }
}

/// Fills `out[i]` with the seepage force on ball i (centre `positions[i]`, radius
/// `radii[i]`). Parallel over balls with rayon; each ball is independent, so the result does
/// not depend on the thread count. Allocates nothing.
pub fn seepage_forces(
    grid: &Grid,
    field: &PressureField,
    positions: &[DVec3],
    radii: &[f64],
    scale: SeepageScale,
    out: &mut [DVec3],
) -> Result<(), FlowError> {
    field.check(grid)?;
    check_len("radii", radii.len(), positions.len())?;
    check_len("out", out.len(), positions.len())?;
    if scale == SeepageScale::Terzaghi {
        if let Some((b, &n)) = grid
            .porosity
            .iter()
            .enumerate()
            .find(|(_, &n)| !(0.0..1.0).contains(&n))
        {
            return Err(FlowError::InvalidBlockValue {
                field: "porosity",
                block: b,
                value: n,
                allowed: "in [0, 1) for terzaghi seepage scaling",
            });
        }
    }
    out.par_iter_mut()
        .zip(positions.par_iter().zip(radii.par_iter()))
        .with_min_len(256)
        .for_each(|(f, (&x, &r))| *f = seepage_force(grid, field, x, r, scale));
    Ok(())
}
