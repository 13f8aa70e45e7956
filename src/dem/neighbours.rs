//! Neighbour search: a cell list over the balls' bounding box and a half Verlet list with a
//! skin (spec DESIGN step 1). The list holds each pair once, oriented so that `a` has the
//! lower id, sorted by (lower index, higher index). Shear-force history is carried over a
//! rebuild by merging the old and new lists on that key.

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::particles::Particles;

/// A listed pair and its contact history.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pair {
    /// Index of the ball with the lower id.
    pub a: u32,
    /// Index of the ball with the higher id.
    pub b: u32,
    /// Shear force of the linear contact on B (N), in the contact plane. Zero when apart.
    pub fs: DVec3,
}

impl Pair {
    /// Sort key: (lower index, higher index).
    #[inline]
    pub fn key(&self) -> (u32, u32) {
        if self.a < self.b {
            (self.a, self.b)
        } else {
            (self.b, self.a)
        }
    }
}

/// Per-pair result of a force kernel: force on B and the moments on A and B.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairOut {
    pub f: DVec3,
    pub ta: DVec3,
    pub tb: DVec3,
}

/// Per-ball lists of the pairs (or bonds) a ball takes part in, sorted by the partner's id,
/// so that per-ball force sums have a fixed order whatever the thread count or memory layout.
/// Entry `e` means item `e >> 1`, with this ball as B when `e & 1 == 1`.
#[derive(Clone, Debug, Default)]
pub struct Incidence {
    pub start: Vec<u32>,
    pub entries: Vec<u32>,
}

impl Incidence {
    /// Builds the incidence of `n` balls over items given as (a, b) index pairs.
    pub fn build(
        &mut self,
        n: usize,
        items: impl Iterator<Item = (u32, u32)> + Clone,
        ids: &[u64],
    ) {
        self.start.clear();
        self.start.resize(n + 1, 0);
        for (a, b) in items.clone() {
            self.start[a as usize + 1] += 1;
            self.start[b as usize + 1] += 1;
        }
        for i in 0..n {
            self.start[i + 1] += self.start[i];
        }
        self.entries.clear();
        self.entries.resize(self.start[n] as usize, 0);
        let mut fill: Vec<u32> = self.start[..n].to_vec();
        let mut partner: Vec<u32> = vec![0; self.entries.len()];
        for (k, (a, b)) in items.enumerate() {
            let k = k as u32;
            let fa = &mut fill[a as usize];
            self.entries[*fa as usize] = k << 1;
            partner[*fa as usize] = b;
            *fa += 1;
            let fb = &mut fill[b as usize];
            self.entries[*fb as usize] = (k << 1) | 1;
            partner[*fb as usize] = a;
            *fb += 1;
        }
        // Sort each ball's entries by the partner's id (ties cannot occur for pairs; for
        // bonds between the same two balls the item index breaks them).
        let start = &self.start;
        let mut rest: &mut [u32] = &mut self.entries;
        let mut rest_p: &mut [u32] = &mut partner;
        let mut segs = Vec::with_capacity(n);
        for i in 0..n {
            let len = (start[i + 1] - start[i]) as usize;
            let (s, r) = rest.split_at_mut(len);
            let (p, rp) = rest_p.split_at_mut(len);
            rest = r;
            rest_p = rp;
            segs.push((s, p));
        }
        segs.into_par_iter().with_min_len(256).for_each(|(s, p)| {
            if s.len() > 1 {
                let mut tmp: Vec<(u64, u32)> = s
                    .iter()
                    .zip(p.iter())
                    .map(|(&e, &q)| (ids[q as usize], e))
                    .collect();
                tmp.sort_unstable();
                for (d, (_, e)) in s.iter_mut().zip(tmp) {
                    *d = e;
                }
            }
        });
    }
}

/// Reusable buffers of the neighbour search.
#[derive(Clone, Debug, Default)]
pub struct NeighbourScratch {
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    cell_of: Vec<u32>,
    nbr_start: Vec<u32>,
    nbr: Vec<u32>,
    /// Number of rebuilds so far.
    pub rebuilds: u64,
}

struct CellGrid {
    lo: DVec3,
    inv_h: f64,
    dims: [usize; 3],
}

impl CellGrid {
    #[inline]
    fn coords(&self, x: DVec3) -> [usize; 3] {
        let c = (x - self.lo) * self.inv_h;
        [
            (c.x.max(0.0) as usize).min(self.dims[0] - 1),
            (c.y.max(0.0) as usize).min(self.dims[1] - 1),
            (c.z.max(0.0) as usize).min(self.dims[2] - 1),
        ]
    }
    #[inline]
    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }
}

/// Visits every ball `j > i` (by index) whose centre lies within `ri + rj + skin` of ball `i`.
#[inline]
fn for_neighbours(
    i: usize,
    parts: &Particles,
    grid: &CellGrid,
    cell_start: &[u32],
    cell_items: &[u32],
    skin: f64,
    mut f: impl FnMut(u32),
) {
    let xi = parts.pos[i];
    let ri = parts.radius[i];
    let c = grid.coords(xi);
    let lo = |k: usize| c[k].saturating_sub(1);
    let hi = |k: usize| (c[k] + 1).min(grid.dims[k] - 1);
    for cz in lo(2)..=hi(2) {
        for cy in lo(1)..=hi(1) {
            for cx in lo(0)..=hi(0) {
                let cell = grid.index([cx, cy, cz]);
                for &j in &cell_items[cell_start[cell] as usize..cell_start[cell + 1] as usize] {
                    if j as usize <= i {
                        continue;
                    }
                    let cut = ri + parts.radius[j as usize] + skin;
                    if (parts.pos[j as usize] - xi).length_squared() < cut * cut {
                        f(j);
                    }
                }
            }
        }
    }
}

/// Rebuilds the pair list into `out`, carrying shear history from `old` (sorted by key).
pub fn build_pairs(
    parts: &Particles,
    skin: f64,
    old: &[Pair],
    s: &mut NeighbourScratch,
    out: &mut Vec<Pair>,
) {
    let n = parts.len();
    out.clear();
    s.rebuilds += 1;
    if n == 0 {
        return;
    }
    let (lo, hi) = parts
        .pos
        .par_iter()
        .with_min_len(4096)
        .fold(
            || (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(l, h), &x| (l.min(x), h.max(x)),
        )
        .reduce(
            || (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(l1, h1), (l2, h2)| (l1.min(l2), h1.max(h2)),
        );
    let rmax = parts.radius.iter().cloned().fold(0.0, f64::max);
    let mut h = 2.0 * rmax + skin;
    let ext = hi - lo;
    // Keep the number of cells bounded (a far-flung ball must not allocate a huge grid).
    let max_cells = (4 * n).max(4096) as f64;
    loop {
        let cells =
            ((ext.x / h).floor() + 1.0) * ((ext.y / h).floor() + 1.0) * ((ext.z / h).floor() + 1.0);
        if cells <= max_cells {
            break;
        }
        h *= 1.25;
    }
    let dims = [
        (ext.x / h).floor() as usize + 1,
        (ext.y / h).floor() as usize + 1,
        (ext.z / h).floor() as usize + 1,
    ];
    let grid = CellGrid {
        lo,
        inv_h: 1.0 / h,
        dims,
    };
    let ncell = dims[0] * dims[1] * dims[2];

    // Counting sort of balls into cells.
    s.cell_of.clear();
    s.cell_of
        .extend(parts.pos.iter().map(|&x| grid.index(grid.coords(x)) as u32));
    s.cell_start.clear();
    s.cell_start.resize(ncell + 1, 0);
    for &c in &s.cell_of {
        s.cell_start[c as usize + 1] += 1;
    }
    for c in 0..ncell {
        s.cell_start[c + 1] += s.cell_start[c];
    }
    s.cell_items.clear();
    s.cell_items.resize(n, 0);
    {
        let mut fill = s.cell_start.clone();
        for (i, &c) in s.cell_of.iter().enumerate() {
            s.cell_items[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
    }

    // Pass 1: count neighbours per ball. Pass 2: fill and sort them.
    let (cs, ci) = (&s.cell_start, &s.cell_items);
    s.nbr_start.clear();
    s.nbr_start.resize(n + 1, 0);
    s.nbr_start[1..]
        .par_iter_mut()
        .enumerate()
        .with_min_len(512)
        .for_each(|(i, c)| {
            let mut k = 0u32;
            for_neighbours(i, parts, &grid, cs, ci, skin, |_| k += 1);
            *c = k;
        });
    for i in 0..n {
        s.nbr_start[i + 1] += s.nbr_start[i];
    }
    s.nbr.clear();
    s.nbr.resize(s.nbr_start[n] as usize, 0);
    {
        const CHUNK: usize = 512;
        let mut chunks = Vec::with_capacity(n / CHUNK + 1);
        let mut rest: &mut [u32] = &mut s.nbr;
        let mut i0 = 0;
        while i0 < n {
            let i1 = (i0 + CHUNK).min(n);
            let len = (s.nbr_start[i1] - s.nbr_start[i0]) as usize;
            let (c, r) = rest.split_at_mut(len);
            rest = r;
            chunks.push((i0, i1, c));
            i0 = i1;
        }
        let ns = &s.nbr_start;
        chunks.into_par_iter().for_each(|(i0, i1, c)| {
            let base = ns[i0] as usize;
            for i in i0..i1 {
                let seg = &mut c[ns[i] as usize - base..ns[i + 1] as usize - base];
                let mut k = 0;
                for_neighbours(i, parts, &grid, cs, ci, skin, |j| {
                    seg[k] = j;
                    k += 1;
                });
                seg.sort_unstable();
            }
        });
    }

    // Merge with the old list to keep shear history.
    out.reserve(s.nbr.len());
    let mut o = 0;
    for i in 0..n {
        for &j in &s.nbr[s.nbr_start[i] as usize..s.nbr_start[i + 1] as usize] {
            let key = (i as u32, j);
            while o < old.len() && old[o].key() < key {
                o += 1;
            }
            let fs = if o < old.len() && old[o].key() == key {
                old[o].fs
            } else {
                DVec3::ZERO
            };
            let (a, b) = if parts.id[i] < parts.id[j as usize] {
                (i as u32, j)
            } else {
                (j, i as u32)
            };
            out.push(Pair { a, b, fs });
        }
    }
}

/// A spatial order of the balls (by cell of a coarse grid, then by index): applying it
/// keeps neighbours close in memory.
pub fn spatial_order(parts: &Particles) -> Vec<u32> {
    let n = parts.len();
    if n == 0 {
        return Vec::new();
    }
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for &x in &parts.pos {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    let rmax = parts.radius.iter().cloned().fold(0.0, f64::max);
    let h = (2.0 * rmax).max(1e-12);
    let key = |x: DVec3| -> u64 {
        let c = (x - lo) / h;
        let (cx, cy, cz) = (c.x as u64, c.y as u64, c.z as u64);
        morton(cx) | (morton(cy) << 1) | (morton(cz) << 2)
    };
    let mut order: Vec<(u64, u32)> = (0..n).map(|i| (key(parts.pos[i]), i as u32)).collect();
    order.sort_unstable();
    order.into_iter().map(|(_, i)| i).collect()
}

/// Spreads the low 21 bits of `v` to every third bit (Morton interleave).
fn morton(mut v: u64) -> u64 {
    v &= 0x1f_ffff;
    v = (v | (v << 32)) & 0x1f00000000ffff;
    v = (v | (v << 16)) & 0x1f0000ff0000ff;
    v = (v | (v << 8)) & 0x100f00f00f00f00f;
    v = (v | (v << 4)) & 0x10c30c30c30c30c3;
    v = (v | (v << 2)) & 0x1249249249249249;
    v
}
