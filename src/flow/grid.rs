//! Cylindrical flow grid (docs/physics.md §6.2).
//!
//! Blocks `(i, j, k)` span `[r_i, r_{i+1}] × [θ_j, θ_{j+1}] × [z_k, z_{k+1}]` with
//! `i < nr`, `j < nθ`, `k < nz`. Nodes `(i, j, k)` sit at `(r_i, θ_j, z_k)` with `i ≤ nr`,
//! `j < nθ` (θ is periodic, so node `j = nθ` is node `0`) and `k ≤ nz`. Radial index runs
//! fastest in both linear orders, then θ, then z.
//!
//! θ is measured from the +x axis around the vertical axis through `(xc, yc)`,
//! counter-clockwise seen from +z, wrapped into `[0, 2π)`.

use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

use super::darcy::PorosityRateSource;
use super::FlowError;
use crate::units::{CENTIPOISE, DARCY, MM, MPA};

/// Radial node spacing (docs/physics.md §6.2, (choice)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RadialSpacing {
    /// `r_i = Ri (R0/Ri)^{i/nr}`: equal pressure drop per ring in steady radial flow.
    #[default]
    Geometric,
    /// `r_i = Ri + i (R0 − Ri)/nr`.
    Uniform,
}

/// Parameters of the flow model: grid geometry, initial block properties, fluid and
/// boundary pressures. SI units. [`Default`] is the paper's sanding box (docs/physics.md §0, §8.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlowParams {
    /// Radial block count nr (≥ 1). Paper: 9.
    pub nr: usize,
    /// Tangential block count nθ (≥ 3). Paper: 18 (20° blocks).
    pub ntheta: usize,
    /// Vertical block count nz (≥ 1). Paper: 2.
    pub nz: usize,
    /// Borehole radius Ri (m), the inner Dirichlet boundary. Paper: 8 mm.
    pub r_inner: f64,
    /// Outer flow radius R0 (m), the outer Dirichlet boundary (> Ri). Box: 60 mm [CHOICE §6.2].
    pub r_outer: f64,
    /// Borehole axis position (xc, yc) (m).
    pub center: [f64; 2],
    /// Bottom of the grid z0 (m).
    pub z0: f64,
    /// Grid height h (m, > 0). Paper: 15 mm.
    pub height: f64,
    /// Radial spacing law.
    pub spacing: RadialSpacing,
    /// Initial (uniform) block permeability k0 (m², > 0). Box: 0.5 D [DERIVED §8.2].
    pub permeability: f64,
    /// Initial (uniform) block porosity φ0, in (0, 1). Default 0.36.
    pub porosity: f64,
    /// Fluid viscosity μ (Pa·s, > 0). 1 cP.
    pub viscosity: f64,
    /// Fluid compressibility C_f (1/Pa, > 0). 4.5e-10 1/Pa [CHOICE §0].
    pub compressibility: f64,
    /// Borehole pressure Pi (Pa). Paper: 0.
    pub p_inner: f64,
    /// Outer boundary pressure P0 (Pa), the case variable. Default 0.5 MPa (paper §4.2).
    pub p_outer: f64,
    /// Which ∂φ/∂t source enters the flow equation (docs/physics.md §6.3). Default `deformation_only`.
    pub porosity_rate_source: PorosityRateSource,
}

impl Default for FlowParams {
    fn default() -> Self {
        Self {
            nr: 9,
            ntheta: 18,
            nz: 2,
            r_inner: 8.0 * MM,
            r_outer: 60.0 * MM,
            center: [0.0, 0.0],
            z0: 0.0,
            height: 15.0 * MM,
            spacing: RadialSpacing::Geometric,
            permeability: 0.5 * DARCY,
            porosity: 0.36,
            viscosity: CENTIPOISE,
            compressibility: 4.5e-10,
            p_inner: 0.0,
            p_outer: 0.5 * MPA,
            porosity_rate_source: PorosityRateSource::DeformationOnly,
        }
    }
}

/// Largest node count accepted; guards against a typo allocating gigabytes.
const MAX_NODES: usize = 10_000_000;

fn invalid(field: &'static str, value: impl std::fmt::Display, allowed: &'static str) -> FlowError {
    FlowError::InvalidParameter {
        field,
        value: value.to_string(),
        allowed,
    }
}

impl FlowParams {
    /// Checks every field; the error names the first offending field and its allowed range.
    pub fn validate(&self) -> Result<(), FlowError> {
        if self.nr < 1 {
            return Err(invalid("nr", self.nr, ">= 1"));
        }
        if self.ntheta < 3 {
            return Err(invalid("ntheta", self.ntheta, ">= 3"));
        }
        if self.nz < 1 {
            return Err(invalid("nz", self.nz, ">= 1"));
        }
        let nodes = (self.nr + 1)
            .checked_mul(self.ntheta)
            .and_then(|n| n.checked_mul(self.nz + 1));
        if nodes.is_none_or(|n| n > MAX_NODES) {
            return Err(invalid(
                "nr*ntheta*nz",
                format!("{}x{}x{}", self.nr, self.ntheta, self.nz),
                "at most 1e7 nodes in total",
            ));
        }
        if !(self.r_inner.is_finite() && self.r_inner > 0.0) {
            return Err(invalid("r_inner", self.r_inner, "finite and > 0"));
        }
        if !(self.r_outer.is_finite() && self.r_outer > self.r_inner) {
            return Err(invalid("r_outer", self.r_outer, "finite and > r_inner"));
        }
        if !(self.center[0].is_finite() && self.center[1].is_finite()) {
            return Err(invalid("center", format!("{:?}", self.center), "finite"));
        }
        if !self.z0.is_finite() {
            return Err(invalid("z0", self.z0, "finite"));
        }
        if !(self.height.is_finite() && self.height > 0.0) {
            return Err(invalid("height", self.height, "finite and > 0"));
        }
        if !(self.permeability.is_finite() && self.permeability > 0.0) {
            return Err(invalid(
                "permeability",
                self.permeability,
                "finite and > 0 (m²)",
            ));
        }
        if !(self.porosity > 0.0 && self.porosity < 1.0) {
            return Err(invalid("porosity", self.porosity, "in (0, 1)"));
        }
        if !(self.viscosity.is_finite() && self.viscosity > 0.0) {
            return Err(invalid(
                "viscosity",
                self.viscosity,
                "finite and > 0 (Pa·s)",
            ));
        }
        if !(self.compressibility.is_finite() && self.compressibility > 0.0) {
            return Err(invalid(
                "compressibility",
                self.compressibility,
                "finite and > 0 (1/Pa)",
            ));
        }
        if !self.p_inner.is_finite() {
            return Err(invalid("p_inner", self.p_inner, "finite (Pa)"));
        }
        if !self.p_outer.is_finite() {
            return Err(invalid("p_outer", self.p_outer, "finite (Pa)"));
        }
        Ok(())
    }
}

/// Cylindrical-coordinate bounds of one block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockExtent {
    /// `[r_i, r_{i+1}]` (m).
    pub r: [f64; 2],
    /// `[θ_j, θ_{j+1}]` (rad), with `θ_{nθ} = 2π`.
    pub theta: [f64; 2],
    /// `[z_k, z_{k+1}]` (m).
    pub z: [f64; 2],
}

/// A point located inside a block, with its local coordinates ξ, η, ζ ∈ [0, 1] (docs/physics.md §6.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockLocation {
    /// Block indices (i, j, k).
    pub ijk: [usize; 3],
    /// Linear block index.
    pub block: usize,
    /// ξ = (r − r1)/(r2 − r1).
    pub xi: f64,
    /// η = (θ − θ1)/(θ2 − θ1).
    pub eta: f64,
    /// ζ = (z − z1)/(z2 − z1), after clamping z into the grid.
    pub zeta: f64,
}

/// Where a point lies relative to the grid (z is always clamped into `[z0, z0 + h]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Location {
    /// r < Ri: inside the borehole, pressure Pi.
    Hole,
    /// Ri ≤ r ≤ R0: inside a block.
    Block(BlockLocation),
    /// r > R0: beyond the outer flow boundary (e.g. the box corners), pressure P0.
    Outside,
}

/// The cylindrical grid with its block properties (docs/physics.md §6.2).
#[derive(Debug, Clone)]
pub struct Grid {
    params: FlowParams,
    radii: Vec<f64>,
    z_nodes: Vec<f64>,
    dtheta: f64,
    /// Block permeability k_b (m²), indexed by [`Grid::block_index`].
    pub permeability: Vec<f64>,
    /// Block porosity φ_b, indexed by [`Grid::block_index`]. Enters the storage term.
    pub porosity: Vec<f64>,
}

impl Grid {
    /// Builds the grid after validating `params`; blocks start at the uniform k0, φ0.
    pub fn new(params: &FlowParams) -> Result<Self, FlowError> {
        params.validate()?;
        let (ri, r0, nr) = (params.r_inner, params.r_outer, params.nr);
        let radii: Vec<f64> = (0..=nr)
            .map(|i| {
                let s = i as f64 / nr as f64;
                match params.spacing {
                    RadialSpacing::Geometric => ri * (r0 / ri).powf(s),
                    RadialSpacing::Uniform => ri + (r0 - ri) * s,
                }
            })
            .collect();
        let mut radii = radii;
        // Pin the end points so that boundary tests compare exactly against Ri and R0.
        radii[0] = ri;
        radii[nr] = r0;
        let z_nodes = (0..=params.nz)
            .map(|k| params.z0 + params.height * k as f64 / params.nz as f64)
            .collect();
        let nb = params.nr * params.ntheta * params.nz;
        Ok(Self {
            params: params.clone(),
            radii,
            z_nodes,
            dtheta: TAU / params.ntheta as f64,
            permeability: vec![params.permeability; nb],
            porosity: vec![params.porosity; nb],
        })
    }

    /// The parameters the grid was built from.
    pub fn params(&self) -> &FlowParams {
        &self.params
    }
    /// Radial block count nr.
    pub fn nr(&self) -> usize {
        self.params.nr
    }
    /// Tangential block count nθ.
    pub fn ntheta(&self) -> usize {
        self.params.ntheta
    }
    /// Vertical block count nz.
    pub fn nz(&self) -> usize {
        self.params.nz
    }
    /// Node radii r_0 = Ri … r_nr = R0.
    pub fn radii(&self) -> &[f64] {
        &self.radii
    }
    /// Node heights z_0 = z0 … z_nz = z0 + h.
    pub fn z_nodes(&self) -> &[f64] {
        &self.z_nodes
    }
    /// Angular block size Δθ = 2π/nθ.
    pub fn dtheta(&self) -> f64 {
        self.dtheta
    }
    /// Number of blocks nr·nθ·nz.
    pub fn n_blocks(&self) -> usize {
        self.params.nr * self.params.ntheta * self.params.nz
    }
    /// Number of nodes (nr+1)·nθ·(nz+1).
    pub fn n_nodes(&self) -> usize {
        (self.params.nr + 1) * self.params.ntheta * (self.params.nz + 1)
    }

    /// Linear block index of block (i, j, k); `j` is taken modulo nθ.
    pub fn block_index(&self, i: usize, j: usize, k: usize) -> usize {
        debug_assert!(i < self.nr() && k < self.nz());
        (k * self.ntheta() + j % self.ntheta()) * self.nr() + i
    }
    /// Block indices (i, j, k) of a linear block index.
    pub fn block_ijk(&self, b: usize) -> [usize; 3] {
        let nr = self.nr();
        let nt = self.ntheta();
        [b % nr, (b / nr) % nt, b / (nr * nt)]
    }
    /// Linear node index of node (i, j, k); `j` is taken modulo nθ (periodic θ).
    pub fn node_index(&self, i: usize, j: usize, k: usize) -> usize {
        debug_assert!(i <= self.nr() && k <= self.nz());
        (k * self.ntheta() + j % self.ntheta()) * (self.nr() + 1) + i
    }
    /// Node indices (i, j, k) of a linear node index.
    pub fn node_ijk(&self, n: usize) -> [usize; 3] {
        let nr1 = self.nr() + 1;
        let nt = self.ntheta();
        [n % nr1, (n / nr1) % nt, n / (nr1 * nt)]
    }
    /// Cartesian position of a node.
    pub fn node_position(&self, n: usize) -> DVec3 {
        let [i, j, k] = self.node_ijk(n);
        self.cartesian(self.radii[i], j as f64 * self.dtheta, self.z_nodes[k])
    }

    /// Cylindrical bounds of block `b`.
    pub fn block_extent(&self, b: usize) -> BlockExtent {
        let [i, j, k] = self.block_ijk(b);
        BlockExtent {
            r: [self.radii[i], self.radii[i + 1]],
            theta: [j as f64 * self.dtheta, (j + 1) as f64 * self.dtheta],
            z: [self.z_nodes[k], self.z_nodes[k + 1]],
        }
    }
    /// Cartesian centre of block `b`: the mid-point of its (r, θ, z) ranges (choice).
    /// This is where a block's measurement sphere goes (paper §2.3).
    pub fn block_centre(&self, b: usize) -> DVec3 {
        let e = self.block_extent(b);
        self.cartesian(
            0.5 * (e.r[0] + e.r[1]),
            0.5 * (e.theta[0] + e.theta[1]),
            0.5 * (e.z[0] + e.z[1]),
        )
    }
    /// Volume of block `b`, Δθ (r2² − r1²)/2 Δz (m³).
    pub fn block_volume(&self, b: usize) -> f64 {
        let e = self.block_extent(b);
        self.dtheta * 0.5 * (e.r[1] * e.r[1] - e.r[0] * e.r[0]) * (e.z[1] - e.z[0])
    }

    /// Cartesian point of cylindrical coordinates (r, θ, z) about the grid axis.
    pub fn cartesian(&self, r: f64, theta: f64, z: f64) -> DVec3 {
        let [xc, yc] = self.params.center;
        DVec3::new(xc + r * theta.cos(), yc + r * theta.sin(), z)
    }
    /// Cylindrical coordinates (r, θ ∈ [0, 2π), z) of a Cartesian point (z not clamped).
    pub fn cylindrical(&self, p: DVec3) -> (f64, f64, f64) {
        let dx = p.x - self.params.center[0];
        let dy = p.y - self.params.center[1];
        let r = dx.hypot(dy);
        let mut theta = dy.atan2(dx);
        if theta < 0.0 {
            theta += TAU;
        }
        // atan2 of a tiny negative dy gives −0 + 2π = 2π exactly; fold it back to 0.
        if theta >= TAU {
            theta -= TAU;
        }
        (r, theta, p.z)
    }

    /// Locates a point: borehole, outside R0, or block plus local coordinates. z is clamped
    /// into `[z0, z0 + h]`; θ wraps periodically (docs/physics.md §6.4).
    pub fn locate(&self, p: DVec3) -> Location {
        let (r, theta, z) = self.cylindrical(p);
        let (ri, r0) = (self.params.r_inner, self.params.r_outer);
        if r < ri {
            return Location::Hole;
        }
        if r > r0 || r.is_nan() {
            return Location::Outside;
        }
        let nr = self.nr();
        // Last node with r_i <= r, kept within the block range so r = R0 lands in ring nr−1.
        let i = (self.radii.partition_point(|&ri| ri <= r).max(1) - 1).min(nr - 1);
        let xi = ((r - self.radii[i]) / (self.radii[i + 1] - self.radii[i])).clamp(0.0, 1.0);
        let t = theta / self.dtheta;
        let j = (t.floor() as usize).min(self.ntheta() - 1);
        let eta = (t - j as f64).clamp(0.0, 1.0);
        let zc = z.clamp(self.z_nodes[0], self.z_nodes[self.nz()]);
        let nz = self.nz();
        let k = (self.z_nodes.partition_point(|&zk| zk <= zc).max(1) - 1).min(nz - 1);
        let zeta =
            ((zc - self.z_nodes[k]) / (self.z_nodes[k + 1] - self.z_nodes[k])).clamp(0.0, 1.0);
        Location::Block(BlockLocation {
            ijk: [i, j, k],
            block: self.block_index(i, j, k),
            xi,
            eta,
            zeta,
        })
    }

    /// The block containing a point (z clamped), or `None` if r < Ri or r > R0.
    pub fn block_containing(&self, p: DVec3) -> Option<usize> {
        match self.locate(p) {
            Location::Block(b) => Some(b.block),
            _ => None,
        }
    }

    /// The block containing a point after clamping its radius into [Ri, R0] and z into the
    /// grid, i.e. the nearest ring block at the same θ. Used for per-ball block properties
    /// of balls whose centre lies just outside the flow domain.
    pub fn nearest_block(&self, p: DVec3) -> usize {
        let (r, theta, z) = self.cylindrical(p);
        let r = if r.is_nan() {
            self.params.r_inner
        } else {
            r.clamp(self.params.r_inner, self.params.r_outer)
        };
        match self.locate(self.cartesian(r, theta, z)) {
            Location::Block(b) => b.block,
            // Unreachable up to round-off of the polar round trip: fall back to ring 0 / nr−1.
            _ => {
                let t = ((theta / self.dtheta).floor() as usize).min(self.ntheta() - 1);
                let zc = z.clamp(self.z_nodes[0], self.z_nodes[self.nz()]);
                let k =
                    (self.z_nodes.partition_point(|&zk| zk <= zc).max(1) - 1).min(self.nz() - 1);
                let i = if r <= self.params.r_inner {
                    0
                } else {
                    self.nr() - 1
                };
                self.block_index(i, t, k)
            }
        }
    }

    /// The eight node indices of block `b` in the paper's order (docs/physics.md §6.4): 1 (r1,θ1,z1),
    /// 2 (r2,θ1,z1), 3 (r2,θ2,z1), 4 (r1,θ2,z1), then 5–8 the same at z2.
    pub fn block_nodes(&self, b: usize) -> [usize; 8] {
        let [i, j, k] = self.block_ijk(b);
        let n = |di: usize, dj: usize, dk: usize| self.node_index(i + di, j + dj, k + dk);
        [
            n(0, 0, 0),
            n(1, 0, 0),
            n(1, 1, 0),
            n(0, 1, 0),
            n(0, 0, 1),
            n(1, 0, 1),
            n(1, 1, 1),
            n(0, 1, 1),
        ]
    }

    /// Checks a block property before a solve: finite, positive permeability and porosity
    /// in (0, 1].
    pub(crate) fn validate_blocks(&self) -> Result<(), FlowError> {
        super::check_len("permeability", self.permeability.len(), self.n_blocks())?;
        super::check_len("porosity", self.porosity.len(), self.n_blocks())?;
        for (b, &k) in self.permeability.iter().enumerate() {
            if !(k.is_finite() && k > 0.0) {
                return Err(FlowError::InvalidBlockValue {
                    field: "permeability",
                    block: b,
                    value: k,
                    allowed: "finite and > 0 (m²)",
                });
            }
        }
        for (b, &phi) in self.porosity.iter().enumerate() {
            if !(phi > 0.0 && phi <= 1.0) {
                return Err(FlowError::InvalidBlockValue {
                    field: "porosity",
                    block: b,
                    value: phi,
                    allowed: "in (0, 1]",
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indexing_round_trips_and_wraps_theta() {
        let g = Grid::new(&FlowParams::default()).unwrap();
        assert_eq!((g.n_blocks(), g.n_nodes()), (324, 540));
        for b in 0..g.n_blocks() {
            let [i, j, k] = g.block_ijk(b);
            assert_eq!(g.block_index(i, j, k), b);
        }
        for n in 0..g.n_nodes() {
            let [i, j, k] = g.node_ijk(n);
            assert_eq!(g.node_index(i, j, k), n);
        }
        assert_eq!(g.node_index(3, 18, 1), g.node_index(3, 0, 1));
        // Box default: first ring 8 → 10.0 mm (docs/physics.md §6.2).
        assert!((g.radii()[1] - 8e-3 * 7.5f64.powf(1.0 / 9.0)).abs() < 1e-15);
        assert!((g.radii()[1] * 1e3 - 10.0).abs() < 0.05);
    }

    #[test]
    fn locate_finds_the_block_of_its_centre_and_handles_the_edges() {
        let p = FlowParams {
            center: [0.01, -0.02],
            z0: 0.1,
            ..FlowParams::default()
        };
        let g = Grid::new(&p).unwrap();
        let total: f64 = (0..g.n_blocks()).map(|b| g.block_volume(b)).sum();
        let exact = std::f64::consts::PI * (p.r_outer.powi(2) - p.r_inner.powi(2)) * p.height;
        assert!((total - exact).abs() < 1e-12 * exact);
        for b in 0..g.n_blocks() {
            match g.locate(g.block_centre(b)) {
                Location::Block(l) => {
                    assert_eq!(l.block, b);
                    assert!((l.eta - 0.5).abs() < 1e-9 && (l.zeta - 0.5).abs() < 1e-9);
                    assert!((l.xi - 0.5).abs() < 1e-9);
                }
                other => panic!("block {b}: {other:?}"),
            }
            assert_eq!(g.block_containing(g.block_centre(b)), Some(b));
        }
        let c = DVec3::new(0.01, -0.02, 0.105);
        assert_eq!(g.locate(c + DVec3::X * 7.9e-3), Location::Hole);
        assert_eq!(g.locate(c + DVec3::X * 60.1e-3), Location::Outside);
        // r = R0 exactly is inside (ring nr − 1, ξ = 1); z is clamped.
        match g.locate(g.cartesian(p.r_outer, 0.3, 1.0)) {
            Location::Block(l) => {
                assert_eq!(l.ijk[0], 8);
                assert!((l.xi - 1.0).abs() < 1e-9 && l.zeta == 1.0 && l.ijk[2] == 1);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(g.nearest_block(c + DVec3::X * 1e-3), g.block_index(0, 0, 0));
        assert_eq!(
            g.nearest_block(c + DVec3::new(0.0, -0.07, -1.0)),
            g.block_index(8, 13, 0)
        );
    }
}
