//! Neighbour search: a cell list over the balls' bounding box and a half Verlet list with a
//! skin (stage 1 of the step, `dem::step`). The list holds each pair once, oriented so that `a` has the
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
#[repr(C)]
pub struct PairOut {
    pub f: DVec3,
    pub ta: DVec3,
    pub tb: DVec3,
}

impl PairOut {
    /// The moment on A (`side == 0`) or on B (`side == 1`), picked without a branch.
    #[inline(always)]
    pub fn moment(&self, side: usize) -> DVec3 {
        assert!(side < 2);
        // SAFETY: `repr(C)` lays `ta` and `tb` out back to back, and side < 2.
        unsafe { *(&self.ta as *const DVec3).add(side) }
    }
}

/// Per-ball lists of the pairs (or bonds) a ball takes part in, sorted by the partner's id,
/// so that per-ball force sums have a fixed order whatever the thread count or memory layout.
/// Entry `e` means item `e >> 1`, with this ball as B when `e & 1 == 1`.
#[derive(Clone, Debug, Default)]
pub struct Incidence {
    pub start: Vec<u32>,
    pub entries: Vec<u32>,
    /// Reused buffers: fill cursors and the partner id of each entry (sort keys).
    fill: Vec<u32>,
    key: Vec<u64>,
}

impl Incidence {
    /// Builds the incidence of `n` balls over items given as (a, b) index pairs. Reuses its
    /// buffers, so a rebuild allocates nothing once they have grown; the per-ball sort is an
    /// insertion sort on (partner id, entry), in parallel over balls.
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
        let total = self.start[n] as usize;
        self.entries.clear();
        self.entries.resize(total, 0);
        self.key.clear();
        self.key.resize(total, 0);
        self.fill.clear();
        self.fill.extend_from_slice(&self.start[..n]);
        for (k, (a, b)) in items.enumerate() {
            let k = k as u32;
            let fa = &mut self.fill[a as usize];
            self.entries[*fa as usize] = k << 1;
            self.key[*fa as usize] = ids[b as usize];
            *fa += 1;
            let fb = &mut self.fill[b as usize];
            self.entries[*fb as usize] = (k << 1) | 1;
            self.key[*fb as usize] = ids[a as usize];
            *fb += 1;
        }
        // Sort each ball's entries by the partner's id (ties cannot occur for pairs; for
        // bonds between the same two balls the item index breaks them).
        par_rows(
            &self.start,
            0,
            n,
            &mut self.entries,
            &mut self.key,
            &|_, e, k| {
                for x in 1..e.len() {
                    let (ex, kx) = (e[x], k[x]);
                    let mut y = x;
                    while y > 0 && (k[y - 1], e[y - 1]) > (kx, ex) {
                        e[y] = e[y - 1];
                        k[y] = k[y - 1];
                        y -= 1;
                    }
                    e[y] = ex;
                    k[y] = kx;
                }
            },
        );
    }
}

/// Calls `f(i, row_a, row_b)` for every ball `i` in `i0..i1`, where the rows are ball `i`'s
/// segments `start[i]..start[i+1]` (relative to `start[i0]`) of `a` and `b`, in parallel by
/// recursive halving (no allocation).
pub(crate) fn par_rows<A: Send, B: Send>(
    start: &[u32],
    i0: usize,
    i1: usize,
    a: &mut [A],
    b: &mut [B],
    f: &(impl Fn(usize, &mut [A], &mut [B]) + Sync),
) {
    const GRAIN: usize = 1024;
    if i1 - i0 <= GRAIN {
        let base = start[i0] as usize;
        for i in i0..i1 {
            let (s, e) = (start[i] as usize - base, start[i + 1] as usize - base);
            f(i, &mut a[s..e], &mut b[s..e]);
        }
        return;
    }
    let mid = (i0 + i1) / 2;
    let cut = (start[mid] - start[i0]) as usize;
    let (al, ar) = a.split_at_mut(cut);
    let (bl, br) = b.split_at_mut(cut);
    rayon::join(
        || par_rows(start, i0, mid, al, bl, f),
        || par_rows(start, mid, i1, ar, br, f),
    );
}

/// Balls per block of the neighbour search.
const BLOCK: usize = 1024;

/// Reusable buffers of the neighbour search.
#[derive(Clone, Debug, Default)]
pub struct NeighbourScratch {
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    cell_of: Vec<u32>,
    fill: Vec<u32>,
    nbr_start: Vec<u32>,
    /// Per block of [`BLOCK`] balls: the neighbours of its balls, row after row.
    blocks: Vec<Vec<u32>>,
    /// First pair of each ball's row in the old list.
    old_start: Vec<u32>,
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
            let row = grid.index([0, cy, cz]);
            let items =
                &cell_items[cell_start[row + lo(0)] as usize..cell_start[row + hi(0) + 1] as usize];
            for &j in items {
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

/// Rebuilds the pair list into `out`, carrying shear history from `old` (sorted by key).
/// Only pairs with at least one of the first `owned` balls are listed: the rest are ghosts
/// (`crate::domain`), whose pairs among themselves their owners compute.
///
/// One pass over the cell list per block of balls, into reused per-block buffers (the
/// old code counted and then filled, visiting every neighbourhood twice); the cells of a
/// cell row are contiguous in the cell list and scanned as one range; the merge with
/// the old list runs in parallel over balls, from row starts found by one binary search per
/// block of balls.
pub fn build_pairs(
    parts: &Particles,
    skin: f64,
    old: &[Pair],
    s: &mut NeighbourScratch,
    out: &mut Vec<Pair>,
    owned: usize,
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
    s.cell_of.resize(n, 0);
    s.cell_of
        .par_iter_mut()
        .zip(parts.pos.par_iter())
        .with_min_len(4096)
        .for_each(|(c, &x)| *c = grid.index(grid.coords(x)) as u32);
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
    s.fill.clear();
    s.fill.extend_from_slice(&s.cell_start[..ncell]);
    for (i, &c) in s.cell_of.iter().enumerate() {
        s.cell_items[s.fill[c as usize] as usize] = i as u32;
        s.fill[c as usize] += 1;
    }

    // One pass: neighbours of each block of balls into the block's buffer, rows sorted;
    // row lengths into nbr_start[i + 1].
    let nblocks = n.div_ceil(BLOCK);
    if s.blocks.len() < nblocks {
        s.blocks.resize_with(nblocks, Vec::new);
    }
    s.nbr_start.clear();
    s.nbr_start.resize(n + 1, 0);
    let (cs, ci) = (&s.cell_start, &s.cell_items);
    s.blocks[..nblocks]
        .par_iter_mut()
        .zip(s.nbr_start[1..].par_chunks_mut(BLOCK))
        .enumerate()
        .for_each(|(k, (buf, counts))| {
            buf.clear();
            for (d, c) in counts.iter_mut().enumerate() {
                let i = k * BLOCK + d;
                let from = buf.len();
                if i >= owned {
                    // Ghosts come after the owned balls, so j > i is a ghost too.
                    continue;
                }
                for_neighbours(i, parts, &grid, cs, ci, skin, |j| buf.push(j));
                buf[from..].sort_unstable();
                *c = (buf.len() - from) as u32;
            }
        });
    for i in 0..n {
        s.nbr_start[i + 1] += s.nbr_start[i];
    }

    // Where each ball's row starts in the old list (sorted by key): one binary search per
    // block of balls, then a forward scan.
    s.old_start.clear();
    s.old_start.resize(n, 0);
    s.old_start
        .par_chunks_mut(BLOCK)
        .enumerate()
        .for_each(|(c, starts)| {
            let i0 = c * BLOCK;
            let mut o = old.partition_point(|q| (q.key().0 as usize) < i0);
            for (d, st) in starts.iter_mut().enumerate() {
                while o < old.len() && (old[o].key().0 as usize) < i0 + d {
                    o += 1;
                }
                *st = o as u32;
            }
        });

    // Merge with the old list to keep shear history, in parallel over balls.
    let total = s.nbr_start[n] as usize;
    out.resize(
        total,
        Pair {
            a: 0,
            b: 0,
            fs: DVec3::ZERO,
        },
    );
    let ns = &s.nbr_start;
    let blocks = &s.blocks;
    let old_start = &s.old_start;
    let mut units = vec![(); total]; // zero-sized: no allocation
    par_rows(ns, 0, n, out, &mut units, &|i, row, _| {
        let k = i / BLOCK;
        let base = ns[k * BLOCK] as usize;
        let nb = &blocks[k][ns[i] as usize - base..ns[i + 1] as usize - base];
        let mut o = old_start[i] as usize;
        for (slot, &j) in row.iter_mut().zip(nb) {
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
            *slot = Pair { a, b, fs };
        }
    });
}

/// A spatial order of the balls (by cell of a coarse grid, then by index): applying it
/// keeps neighbours close in memory.
pub fn spatial_order(parts: &Particles) -> Vec<u32> {
    let (mut keys, mut order) = (Vec::new(), Vec::new());
    spatial_order_into(parts, &mut keys, &mut order);
    order
}

/// [`spatial_order`] into reused buffers: `keys` for the sort, the order into `order`.
pub(crate) fn spatial_order_into(
    parts: &Particles,
    keys: &mut Vec<(u64, u32)>,
    order: &mut Vec<u32>,
) {
    let n = parts.len();
    keys.clear();
    order.clear();
    if n == 0 {
        return;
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
    keys.extend((0..n).map(|i| (key(parts.pos[i]), i as u32)));
    keys.par_sort_unstable();
    order.extend(keys.iter().map(|&(_, i)| i));
}

/// The Morton key of cell `(cx, cy, cz)` (21 bits per axis).
pub(crate) fn morton_key(cx: u64, cy: u64, cz: u64) -> u64 {
    morton(cx) | (morton(cy) << 1) | (morton(cz) << 2)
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
