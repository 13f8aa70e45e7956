//! Transient compressible Darcy flow on the cylindrical grid (paper Eq. 1–4, docs/physics.md §6.1, §6.3).
//!
//! ```text
//! ∇·((k/μ)∇P) = ∂φ/∂t + φ C_f ∂P/∂t
//! ```
//!
//! **Discretisation** (docs/physics.md §6.3, (choice)): vertex-centred finite volume. Each node owns the
//! eighth of every adjacent block nearest to it (radial split at the arithmetic mid-radius).
//! Every block contributes a two-point flux on each of its 12 edges, with its own k_b:
//!
//! * radial edge: `T_r = (k_b/μ) (Δθ/2)(Δz/2) / ln(r_{i+1}/r_i)` — the log form, exact for
//!   steady radial flow, so Eq. 19 is reproduced to round-off;
//! * tangential edge: `T_θ = (k_b/μ) ln(r_hi/r_lo) (Δz/2) / Δθ`;
//! * vertical edge: `T_z = (k_b/μ) (Δθ/2) (r_hi² − r_lo²)/2 / Δz`.
//!
//! Time stepping is backward Euler with lumped storage `V_n φ_n C_f` and the lagged porosity
//! rate as a source. Dirichlet `P = Pi` on the nodes i = 0 and `P = P0` on i = nr; top and
//! bottom are no-flow (no flux term); θ is periodic through the node numbering.
//!
//! **Linear solver**: `faer` 0.24, sparse supernodal/simplicial Cholesky (LLᵀ) with AMD
//! ordering. The symbolic factorisation, the factor storage and the scratch memory are built
//! once in [`DarcySolver::new`]; each step only refills the matrix values and refactorises
//! numerically, so a solve in a loop does not allocate. faer was chosen because it is the
//! maintained pure-Rust sparse direct solver (no C/Fortran toolchain, no unsafe of ours).
//! Adding it (with its `pulp`/`gemm` dependency tree) to an already built crate took 87 s of
//! release build on the 2-core machine (measured), inside the 2-minute budget, so the
//! `sprs-ldl`/`nalgebra` fall-backs were not needed. A step on the paper's 9 × 18 × 2 grid
//! (432 unknowns) takes ~0.2 ms, which is negligible next to 10 000 DEM steps.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use serde::{Deserialize, Serialize};

use super::grid::Grid;
use super::shape::PressureField;
use super::{check_len, FlowError};

/// Which porosity-rate source `∂φ/∂t` enters the flow equation (docs/physics.md §6.3, [AMBIG/CHOICE]).
///
/// The caller passes per-block rates in [`BlockRates`]; the mode decides which one is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PorosityRateSource {
    /// Uses [`BlockRates::porosity_rate`]: the total measured rate, e.g.
    /// `(φ^m − φ^{m−1})/Δt_f`, including porosity created by removed grains. Can produce a
    /// spurious suction spike when a block sands (docs/physics.md §6.3); a sensitivity case.
    Full,
    /// Uses `(1 − φ_b) ε̇_v` from [`BlockRates::strain_rate`] (the measurement sphere's
    /// volumetric strain rate, dilation positive). This is the exact porosity rate of a
    /// skeleton of incompressible grains and excludes grain removal. The default.
    #[default]
    DeformationOnly,
    /// No porosity source; only fluid compressibility stores fluid.
    Off,
}

/// Per-block rates from the DEM for one flow step, both in 1/s and indexed by
/// [`Grid::block_index`]. A slice the selected [`PorosityRateSource`] does not use may be empty.
#[derive(Debug, Clone, Copy, Default)]
pub struct BlockRates<'a> {
    /// Total porosity rate ∂φ/∂t per block (used by [`PorosityRateSource::Full`]).
    pub porosity_rate: &'a [f64],
    /// Volumetric strain rate ε̇_v per block, dilation positive
    /// (used by [`PorosityRateSource::DeformationOnly`]).
    pub strain_rate: &'a [f64],
}

impl BlockRates<'static> {
    /// No rates (for [`PorosityRateSource::Off`] or a steady solve).
    pub const NONE: Self = Self {
        porosity_rate: &[],
        strain_rate: &[],
    };
}

/// Volumetric flow rates of one solve (m³/s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlowRates {
    /// Flow into the borehole through r = Ri (positive into the hole).
    pub inner: f64,
    /// Flow entering the domain through r = R0 (positive inward).
    pub outer: f64,
    /// Rate of fluid stored in the domain (compressibility + porosity source); equals
    /// `outer − inner` up to round-off (discrete mass balance).
    pub storage: f64,
}

/// One two-point flux link between nodes `a` and `b` inside block `block`.
#[derive(Debug, Clone, Copy)]
struct Edge {
    a: usize,
    b: usize,
    block: usize,
    /// Transmissibility divided by k_b/μ (m).
    geom: f64,
    /// Index of the (max, min) off-diagonal entry in the lower CSC values, if both unknown.
    pos: usize,
}

/// Part of a node's control volume lying in one block.
#[derive(Debug, Clone, Copy)]
struct VolumePart {
    node: usize,
    block: usize,
    volume: f64,
}

const NONE: usize = usize::MAX;

/// Implicit Darcy solver for one grid geometry (docs/physics.md §6.3). Holds the sparsity pattern,
/// the symbolic Cholesky factorisation and all work arrays, so repeated steps do not allocate.
pub struct DarcySolver {
    nr: usize,
    n_nodes: usize,
    n_blocks: usize,
    ring: Vec<usize>,
    unknown: Vec<usize>,
    edges: Vec<Edge>,
    parts: Vec<VolumePart>,
    diag_pos: Vec<usize>,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    symbolic: Option<SymbolicCholesky<usize>>,
    l_values: Vec<f64>,
    mem: MemBuffer,
    rhs: Vec<f64>,
    storage_coef: Vec<f64>,
    source: Vec<f64>,
    block_source: Vec<f64>,
    net_flux: Vec<f64>,
}

impl std::fmt::Debug for DarcySolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DarcySolver")
            .field("n_nodes", &self.n_nodes)
            .field("n_unknowns", &self.n_unknowns())
            .field("n_edges", &self.edges.len())
            .finish_non_exhaustive()
    }
}

impl DarcySolver {
    /// Builds the control volumes, the matrix pattern and the symbolic factorisation for
    /// `grid`'s geometry. Block properties are read at each step, not here.
    pub fn new(grid: &Grid) -> Result<Self, FlowError> {
        let nr = grid.nr();
        let n_nodes = grid.n_nodes();
        let ring: Vec<usize> = (0..n_nodes).map(|n| grid.node_ijk(n)[0]).collect();
        let mut unknown = vec![NONE; n_nodes];
        let mut n_unknowns = 0;
        for (n, u) in unknown.iter_mut().enumerate() {
            if ring[n] != 0 && ring[n] != nr {
                *u = n_unknowns;
                n_unknowns += 1;
            }
        }

        // Geometry of every block's 12 edges and 8 corner volumes (docs/physics.md §6.3).
        let (r, z, dth) = (grid.radii(), grid.z_nodes(), grid.dtheta());
        let mut edges = Vec::with_capacity(12 * grid.n_blocks());
        let mut parts = Vec::with_capacity(8 * grid.n_blocks());
        for b in 0..grid.n_blocks() {
            let [i, j, k] = grid.block_ijk(b);
            let (r1, r2) = (r[i], r[i + 1]);
            let rm = 0.5 * (r1 + r2);
            let dz = z[k + 1] - z[k];
            let rr = [[r1, rm], [rm, r2]];
            let node = |di: usize, dj: usize, dk: usize| grid.node_index(i + di, j + dj, k + dk);
            let mut push = |a: usize, bn: usize, geom: f64| {
                edges.push(Edge {
                    a,
                    b: bn,
                    block: b,
                    geom,
                    pos: NONE,
                })
            };
            for d in 0..4 {
                let (x, y) = (d & 1, d >> 1);
                // Radial edge at (θ side x, z side y); log transmissibility.
                push(
                    node(0, x, y),
                    node(1, x, y),
                    (0.5 * dth) * (0.5 * dz) / (r2 / r1).ln(),
                );
                // Tangential edge at (radial side x, z side y).
                let [lo, hi] = rr[x];
                push(
                    node(x, 0, y),
                    node(x, 1, y),
                    (hi / lo).ln() * (0.5 * dz) / dth,
                );
                // Vertical edge at (radial side x, θ side y).
                push(
                    node(x, y, 0),
                    node(x, y, 1),
                    (0.5 * dth) * 0.5 * (hi * hi - lo * lo) / dz,
                );
            }
            for c in 0..8 {
                let (di, dj, dk) = (c & 1, (c >> 1) & 1, c >> 2);
                let [lo, hi] = rr[di];
                parts.push(VolumePart {
                    node: node(di, dj, dk),
                    block: b,
                    volume: (0.5 * dth) * 0.5 * (hi * hi - lo * lo) * (0.5 * dz),
                });
            }
        }

        // Lower-triangular CSC pattern over the unknowns, columns sorted.
        let mut cols: Vec<Vec<usize>> = (0..n_unknowns).map(|u| vec![u]).collect();
        for e in &edges {
            let (ua, ub) = (unknown[e.a], unknown[e.b]);
            if ua != NONE && ub != NONE {
                cols[ua.min(ub)].push(ua.max(ub));
            }
        }
        let mut col_ptr = Vec::with_capacity(n_unknowns + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for c in &mut cols {
            c.sort_unstable();
            c.dedup();
            row_idx.extend_from_slice(c);
            col_ptr.push(row_idx.len());
        }
        let find = |row: usize, col: usize| -> usize {
            let s = &row_idx[col_ptr[col]..col_ptr[col + 1]];
            col_ptr[col] + s.binary_search(&row).expect("entry in pattern")
        };
        let diag_pos: Vec<usize> = (0..n_unknowns).map(|u| find(u, u)).collect();
        for e in &mut edges {
            let (ua, ub) = (unknown[e.a], unknown[e.b]);
            if ua != NONE && ub != NONE {
                e.pos = find(ua.max(ub), ua.min(ub));
            }
        }

        let (symbolic, l_values, mem) = if n_unknowns > 0 {
            let pattern = SymbolicSparseColMatRef::new_checked(
                n_unknowns, n_unknowns, &col_ptr, None, &row_idx,
            );
            let symbolic = factorize_symbolic_cholesky(
                pattern,
                Side::Lower,
                SymmetricOrdering::Amd,
                Default::default(),
            )
            .map_err(|e| FlowError::SolveFailed(format!("symbolic factorisation: {e:?}")))?;
            let req = StackReq::any_of(&[
                symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
                symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
            ]);
            let l_values = vec![0.0; symbolic.len_val()];
            (Some(symbolic), l_values, MemBuffer::new(req))
        } else {
            (None, Vec::new(), MemBuffer::new(StackReq::EMPTY))
        };

        let nnz = row_idx.len();
        Ok(Self {
            nr,
            n_nodes,
            n_blocks: grid.n_blocks(),
            ring,
            unknown,
            edges,
            parts,
            diag_pos,
            col_ptr,
            row_idx,
            values: vec![0.0; nnz],
            symbolic,
            l_values,
            mem,
            rhs: vec![0.0; n_unknowns],
            storage_coef: vec![0.0; n_nodes],
            source: vec![0.0; n_nodes],
            block_source: vec![0.0; grid.n_blocks()],
            net_flux: vec![0.0; n_nodes],
        })
    }

    /// Number of unknowns (nodes with 0 < i < nr): 432 for the paper's 9 × 18 × 2 grid.
    pub fn n_unknowns(&self) -> usize {
        self.rhs.len()
    }

    /// Control-volume volume of every node (m³), Σ of its block parts (docs/physics.md §6.3).
    pub fn node_volumes(&self) -> Vec<f64> {
        let mut v = vec![0.0; self.n_nodes];
        for p in &self.parts {
            v[p.node] += p.volume;
        }
        v
    }

    /// One backward-Euler step of length `dt` (s) (docs/physics.md §6.3). On entry `field.nodal` holds
    /// P^m; on success it holds P^{m+1}, with `p_inner`/`p_outer` on the boundary nodes and
    /// stored in the field. On error `field` is left unchanged (the last good state).
    ///
    /// The porosity-rate source follows `grid.params().porosity_rate_source`.
    pub fn step(
        &mut self,
        grid: &Grid,
        dt: f64,
        rates: BlockRates<'_>,
        p_inner: f64,
        p_outer: f64,
        field: &mut PressureField,
    ) -> Result<FlowRates, FlowError> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(FlowError::InvalidParameter {
                field: "dt",
                value: dt.to_string(),
                allowed: "finite and > 0 (s)",
            });
        }
        self.solve(grid, dt, rates, p_inner, p_outer, field)
    }

    /// Steady solve (no storage, no porosity source): `∇·((k/μ)∇P) = 0` with the two
    /// Dirichlet pressures. Writes the result into `field`.
    pub fn steady(
        &mut self,
        grid: &Grid,
        p_inner: f64,
        p_outer: f64,
        field: &mut PressureField,
    ) -> Result<FlowRates, FlowError> {
        self.solve(
            grid,
            f64::INFINITY,
            BlockRates::NONE,
            p_inner,
            p_outer,
            field,
        )
    }

    fn check_inputs(
        &self,
        grid: &Grid,
        rates: &BlockRates<'_>,
        p_inner: f64,
        p_outer: f64,
        field: &PressureField,
    ) -> Result<(), FlowError> {
        if grid.n_nodes() != self.n_nodes
            || grid.n_blocks() != self.n_blocks
            || grid.nr() != self.nr
        {
            return Err(FlowError::SolveFailed(
                "grid does not match the one the solver was built for".into(),
            ));
        }
        grid.validate_blocks()?;
        field.check(grid)?;
        if !p_inner.is_finite() {
            return Err(FlowError::InvalidParameter {
                field: "p_inner",
                value: p_inner.to_string(),
                allowed: "finite (Pa)",
            });
        }
        if !p_outer.is_finite() {
            return Err(FlowError::InvalidParameter {
                field: "p_outer",
                value: p_outer.to_string(),
                allowed: "finite (Pa)",
            });
        }
        let (what, used): (&'static str, &[f64]) = match grid.params().porosity_rate_source {
            PorosityRateSource::Full => ("porosity_rate", rates.porosity_rate),
            PorosityRateSource::DeformationOnly => ("strain_rate", rates.strain_rate),
            PorosityRateSource::Off => ("", &[]),
        };
        if !what.is_empty() {
            check_len(what, used.len(), self.n_blocks)?;
            if let Some((b, &v)) = used.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(FlowError::InvalidBlockValue {
                    field: what,
                    block: b,
                    value: v,
                    allowed: "finite (1/s)",
                });
            }
        }
        Ok(())
    }

    fn solve(
        &mut self,
        grid: &Grid,
        dt: f64,
        rates: BlockRates<'_>,
        p_inner: f64,
        p_outer: f64,
        field: &mut PressureField,
    ) -> Result<FlowRates, FlowError> {
        let steady = dt.is_infinite();
        if !steady {
            self.check_inputs(grid, &rates, p_inner, p_outer, field)?;
        } else {
            self.check_inputs(grid, &BlockRates::NONE, p_inner, p_outer, field)
                .or_else(|e| match e {
                    // A steady solve ignores rates, so a missing rate slice is fine.
                    FlowError::LengthMismatch { what, .. }
                        if what == "porosity_rate" || what == "strain_rate" =>
                    {
                        Ok(())
                    }
                    e => Err(e),
                })?;
        }
        let mu = grid.params().viscosity;
        let cf = grid.params().compressibility;
        let mode = grid.params().porosity_rate_source;

        // Per-block source rate s_b (1/s) for the selected mode.
        for (b, s) in self.block_source.iter_mut().enumerate() {
            *s = if steady {
                0.0
            } else {
                match mode {
                    PorosityRateSource::Full => rates.porosity_rate[b],
                    PorosityRateSource::DeformationOnly => {
                        (1.0 - grid.porosity[b]) * rates.strain_rate[b]
                    }
                    PorosityRateSource::Off => 0.0,
                }
            };
        }
        // Lumped storage V_n φ_n C_f / Δt and source V_n S_φ,n per node.
        self.storage_coef.fill(0.0);
        self.source.fill(0.0);
        for p in &self.parts {
            if !steady {
                self.storage_coef[p.node] += p.volume * grid.porosity[p.block] * cf / dt;
            }
            self.source[p.node] += p.volume * self.block_source[p.block];
        }

        let bc = |ring: usize| if ring == 0 { p_inner } else { p_outer };
        self.values.fill(0.0);
        for (n, &u) in self.unknown.iter().enumerate() {
            if u != NONE {
                self.values[self.diag_pos[u]] += self.storage_coef[n];
                // Skip 0·P^m so a steady solve never reads the previous field.
                let stored = if steady {
                    0.0
                } else {
                    self.storage_coef[n] * field.nodal[n]
                };
                self.rhs[u] = stored - self.source[n];
            }
        }
        for e in &self.edges {
            let t = grid.permeability[e.block] / mu * e.geom;
            let (ua, ub) = (self.unknown[e.a], self.unknown[e.b]);
            match (ua != NONE, ub != NONE) {
                (true, true) => {
                    self.values[self.diag_pos[ua]] += t;
                    self.values[self.diag_pos[ub]] += t;
                    self.values[e.pos] -= t;
                }
                (true, false) => {
                    self.values[self.diag_pos[ua]] += t;
                    self.rhs[ua] += t * bc(self.ring[e.b]);
                }
                (false, true) => {
                    self.values[self.diag_pos[ub]] += t;
                    self.rhs[ub] += t * bc(self.ring[e.a]);
                }
                (false, false) => {}
            }
        }

        if let Some(symbolic) = &self.symbolic {
            let n = self.rhs.len();
            let pattern =
                SymbolicSparseColMatRef::new_checked(n, n, &self.col_ptr, None, &self.row_idx);
            let a = SparseColMatRef::new(pattern, &self.values);
            let llt = symbolic
                .factorize_numeric_llt::<f64>(
                    &mut self.l_values,
                    a,
                    Side::Lower,
                    LltRegularization::default(),
                    Par::Seq,
                    MemStack::new(&mut self.mem),
                    Default::default(),
                )
                .map_err(|e| FlowError::SolveFailed(format!("Cholesky factorisation: {e:?}")))?;
            llt.solve_in_place_with_conj(
                Conj::No,
                MatMut::from_column_major_slice_mut(&mut self.rhs, n, 1),
                Par::Seq,
                MemStack::new(&mut self.mem),
            );
            if let Some(u) = self.rhs.iter().position(|v| !v.is_finite()) {
                return Err(FlowError::SolveFailed(format!(
                    "non-finite pressure at unknown {u}"
                )));
            }
        }

        // Commit P^{m+1}. net_flux starts as −(storage of each CV); the edge loop below adds
        // the conductive fluxes, leaving the boundary flow at the Dirichlet nodes.
        let mut rates_out = FlowRates::default();
        let mut storage = 0.0;
        for n in 0..self.n_nodes {
            let u = self.unknown[n];
            let new = if u != NONE {
                self.rhs[u]
            } else {
                bc(self.ring[n])
            };
            let stored = if steady {
                self.source[n]
            } else {
                self.storage_coef[n] * (new - field.nodal[n]) + self.source[n]
            };
            storage += stored;
            self.net_flux[n] = -stored;
            field.nodal[n] = new;
        }
        field.p_inner = p_inner;
        field.p_outer = p_outer;
        // Σ_nb T (P_nb − P_n): for a Dirichlet node this is the flow its CV passes out
        // through the domain boundary (zero, up to round-off, for an interior node).
        for e in &self.edges {
            let t = grid.permeability[e.block] / mu * e.geom;
            let q = t * (field.nodal[e.b] - field.nodal[e.a]);
            self.net_flux[e.a] += q;
            self.net_flux[e.b] -= q;
        }
        for n in 0..self.n_nodes {
            if self.ring[n] == 0 {
                rates_out.inner += self.net_flux[n];
            } else if self.ring[n] == self.nr {
                rates_out.outer -= self.net_flux[n];
            }
        }
        rates_out.storage = storage;
        Ok(rates_out)
    }
}
