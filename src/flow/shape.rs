//! Trilinear pressure interpolation in (r, θ, z) (paper Eq. 5–7, docs/physics.md §6.4).
//!
//! The paper's printed N7 and N8 carry (1 − ζ) and duplicate N3 and N4, which breaks the
//! partition of unity at z = z2 (docs/physics.md §11 item 1). The corrected set is used here:
//! N7 = ξηζ, N8 = (1 − ξ)ηζ.

use glam::DVec3;

use super::grid::{Grid, Location};
use super::{check_len, FlowError};

/// The eight shape functions N1…N8 of paper Eq. 7 (corrected) at local coordinates
/// ξ, η, ζ ∈ [0, 1], in the node order of [`Grid::block_nodes`].
#[inline]
pub fn shape_functions(xi: f64, eta: f64, zeta: f64) -> [f64; 8] {
    let (a, b, c) = (1.0 - xi, 1.0 - eta, 1.0 - zeta);
    [
        a * b * c,
        xi * b * c,
        xi * eta * c,
        a * eta * c,
        a * b * zeta,
        xi * b * zeta,
        xi * eta * zeta,
        a * eta * zeta,
    ]
}

/// Nodal pore pressures on a [`Grid`] plus the two boundary pressures that hold beyond it.
#[derive(Debug, Clone, PartialEq)]
pub struct PressureField {
    /// Pressure at every node (Pa), indexed by [`Grid::node_index`].
    pub nodal: Vec<f64>,
    /// Borehole pressure Pi (Pa): the value for r < Ri and at the i = 0 nodes.
    pub p_inner: f64,
    /// Outer pressure P0 (Pa): the value for r > R0 and at the i = nr nodes.
    pub p_outer: f64,
}

impl PressureField {
    /// A uniform field `p` everywhere with the given boundary values on the boundary nodes.
    pub fn uniform(grid: &Grid, p: f64, p_inner: f64, p_outer: f64) -> Self {
        let mut nodal = vec![p; grid.n_nodes()];
        for (n, v) in nodal.iter_mut().enumerate() {
            let i = grid.node_ijk(n)[0];
            if i == 0 {
                *v = p_inner;
            } else if i == grid.nr() {
                *v = p_outer;
            }
        }
        Self {
            nodal,
            p_inner,
            p_outer,
        }
    }

    /// A field whose nodal values are `f(node position)`; boundary values as given.
    /// Used to test interpolation against analytic fields.
    pub fn from_fn(grid: &Grid, p_inner: f64, p_outer: f64, f: impl Fn(DVec3) -> f64) -> Self {
        Self {
            nodal: (0..grid.n_nodes())
                .map(|n| f(grid.node_position(n)))
                .collect(),
            p_inner,
            p_outer,
        }
    }

    /// Checks that the field matches the grid.
    pub fn check(&self, grid: &Grid) -> Result<(), FlowError> {
        check_len("nodal pressures", self.nodal.len(), grid.n_nodes())
    }

    /// Interpolated pressure at a Cartesian point (docs/physics.md §6.4): Pi for r < Ri, P0 for
    /// r > R0, else Σ N_a P_a over the containing block, with θ wrapped and z clamped.
    ///
    /// # Panics
    /// If `nodal` is shorter than the grid's node count (see [`PressureField::check`]).
    #[inline]
    pub fn pressure_at(&self, grid: &Grid, p: DVec3) -> f64 {
        match grid.locate(p) {
            Location::Hole => self.p_inner,
            Location::Outside => self.p_outer,
            Location::Block(loc) => {
                let n = shape_functions(loc.xi, loc.eta, loc.zeta);
                let nodes = grid.block_nodes(loc.block);
                n.iter().zip(nodes).map(|(w, a)| w * self.nodal[a]).sum()
            }
        }
    }
}
