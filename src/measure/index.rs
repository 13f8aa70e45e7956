//! Uniform cell binning of ball centroids, used to find the balls near a measurement sphere.
//!
//! Built by a counting sort, so the balls of each cell are stored in ascending index order and
//! the structure is a pure function of the positions and the cell size.

use glam::DVec3;

/// Cell index of ball centroids (compressed rows: `start[c]..start[c+1]` into `items`).
#[derive(Clone, Debug)]
pub struct BallIndex {
    origin: DVec3,
    cell: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
    r_max: f64,
}

impl BallIndex {
    /// Bin `pos` into cubic cells of edge `cell` (enlarged if the box would need more than
    /// about 4 cells per ball). `radius` only supplies the largest radius, which the porosity
    /// query needs to widen its search.
    ///
    /// Non-finite positions are a caller error; they are clamped into the edge cells.
    pub fn build(pos: &[DVec3], radius: &[f64], cell: f64) -> Self {
        assert_eq!(pos.len(), radius.len(), "pos and radius lengths differ");
        let r_max = radius.iter().copied().fold(0.0, f64::max);
        if pos.is_empty() {
            return Self {
                origin: DVec3::ZERO,
                cell: 1.0,
                dims: [1, 1, 1],
                start: vec![0, 0],
                items: Vec::new(),
                r_max,
            };
        }
        let (mut lo, mut hi) = (pos[0], pos[0]);
        for p in pos {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let ext = (hi - lo).max(DVec3::splat(1e-300));
        let mut cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            (ext.x * ext.y * ext.z / pos.len() as f64)
                .cbrt()
                .max(1e-300)
        };
        let cap = 4 * pos.len() + 64;
        let dims = loop {
            let d = [
                (ext.x / cell) as usize + 1,
                (ext.y / cell) as usize + 1,
                (ext.z / cell) as usize + 1,
            ];
            if d[0].saturating_mul(d[1]).saturating_mul(d[2]) <= cap {
                break d;
            }
            cell *= 1.5;
        };
        let ncell = dims[0] * dims[1] * dims[2];
        let mut idx = Self {
            origin: lo,
            cell,
            dims,
            start: vec![0; ncell + 1],
            items: vec![0; pos.len()],
            r_max,
        };
        let cells: Vec<usize> = pos.iter().map(|p| idx.cell_of(*p)).collect();
        for &c in &cells {
            idx.start[c + 1] += 1;
        }
        for c in 0..ncell {
            idx.start[c + 1] += idx.start[c];
        }
        let mut fill = idx.start.clone();
        for (i, &c) in cells.iter().enumerate() {
            idx.items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        idx
    }

    /// Largest ball radius seen at build time.
    pub fn r_max(&self) -> f64 {
        self.r_max
    }

    /// Number of balls indexed.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True if no ball is indexed.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    fn axis_cell(&self, v: f64, o: f64, n: usize) -> usize {
        let k = ((v - o) / self.cell).floor();
        if k.is_nan() || k < 0.0 {
            0
        } else {
            (k as usize).min(n - 1)
        }
    }

    fn cell_of(&self, p: DVec3) -> usize {
        let i = self.axis_cell(p.x, self.origin.x, self.dims[0]);
        let j = self.axis_cell(p.y, self.origin.y, self.dims[1]);
        let k = self.axis_cell(p.z, self.origin.z, self.dims[2]);
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    /// Append to `out` every ball whose cell touches the axis-aligned box around `centre` of
    /// half-width `reach` (a superset of the balls with centroid within `reach`). Order: cell
    /// by cell, ascending index inside a cell; callers sort if they need a global order.
    pub fn candidates(&self, centre: DVec3, reach: f64, out: &mut Vec<u32>) {
        if self.items.is_empty() {
            return;
        }
        let lo = centre - DVec3::splat(reach);
        let hi = centre + DVec3::splat(reach);
        let i0 = self.axis_cell(lo.x, self.origin.x, self.dims[0]);
        let i1 = self.axis_cell(hi.x, self.origin.x, self.dims[0]);
        let j0 = self.axis_cell(lo.y, self.origin.y, self.dims[1]);
        let j1 = self.axis_cell(hi.y, self.origin.y, self.dims[1]);
        let k0 = self.axis_cell(lo.z, self.origin.z, self.dims[2]);
        let k1 = self.axis_cell(hi.z, self.origin.z, self.dims[2]);
        for k in k0..=k1 {
            for j in j0..=j1 {
                let row = (k * self.dims[1] + j) * self.dims[0];
                let a = self.start[row + i0] as usize;
                let b = self.start[row + i1 + 1] as usize;
                out.extend_from_slice(&self.items[a..b]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;
    use rand_pcg::Pcg64;

    #[test]
    fn candidates_superset_of_brute_force() {
        let mut rng = Pcg64::new(7, 11);
        let pos: Vec<DVec3> = (0..2000)
            .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 10.0)
            .collect();
        let rad = vec![0.1; pos.len()];
        let idx = BallIndex::build(&pos, &rad, 0.7);
        for _ in 0..50 {
            let c = DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 12.0 - 1.0;
            let reach = rng.gen_range(0.1..3.0);
            let mut got = Vec::new();
            idx.candidates(c, reach, &mut got);
            let mut sorted = got.clone();
            sorted.sort_unstable();
            sorted.dedup();
            assert_eq!(sorted.len(), got.len(), "duplicates");
            for (i, p) in pos.iter().enumerate() {
                if (*p - c).length() <= reach {
                    assert!(sorted.binary_search(&(i as u32)).is_ok());
                }
            }
        }
    }
}
