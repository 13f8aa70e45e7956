//! Recursive coordinate bisection weighted by ball count (as LAMMPS's `balance rcb`): the
//! ranks are split in two halves, and so is space, along the longest side of the region,
//! at the plane that puts the halves' share of the region's balls on each side; then each
//! half again. The cuts depend only on the balls' positions (counted exactly over all
//! ranks), not on which rank holds which ball, so every rank finds the same boxes.

use glam::DVec3;

/// A region of space, `lo <= x < hi` on each axis; the outer faces are infinite, so that
/// the regions of the ranks cover all of space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    pub lo: DVec3,
    pub hi: DVec3,
}

impl Region {
    pub fn everything() -> Self {
        Region {
            lo: DVec3::splat(f64::NEG_INFINITY),
            hi: DVec3::splat(f64::INFINITY),
        }
    }
    #[inline]
    pub fn contains(&self, x: DVec3) -> bool {
        x.cmpge(self.lo).all() && x.cmplt(self.hi).all()
    }
    /// Distance from `x` to the region (0 inside).
    #[inline]
    pub fn distance(&self, x: DVec3) -> f64 {
        let d = (self.lo - x).max(x - self.hi).max(DVec3::ZERO);
        d.length()
    }
}

/// Bisection steps per cut: the plane is placed to 2^-40 of the region's extent.
const BISECTIONS: usize = 40;

/// One count asked of every rank: the balls inside `region` whose coordinate `axis` is
/// below `value`.
#[derive(Clone, Copy, Debug)]
pub struct CountQuery {
    pub region: Region,
    pub axis: usize,
    pub value: f64,
}

/// Counts `queries` over the given positions (this rank's share).
pub fn count_below(positions: &[DVec3], queries: &[CountQuery]) -> Vec<i64> {
    let mut out = vec![0i64; queries.len()];
    for &x in positions {
        for (q, c) in queries.iter().zip(out.iter_mut()) {
            if q.region.contains(x) && x[q.axis] < q.value {
                *c += 1;
            }
        }
    }
    out
}

/// The regions of `size` ranks (index = rank) over balls within `[lo, hi]`. `count`
/// answers a batch of queries with the global counts (a sum over ranks).
pub fn bisect(
    size: usize,
    lo: DVec3,
    hi: DVec3,
    count: &mut dyn FnMut(&[CountQuery]) -> Vec<i64>,
) -> Vec<Region> {
    // (first rank, rank count, region)
    let mut parts = vec![(0usize, size, Region::everything())];
    while parts.iter().any(|p| p.1 > 1) {
        let split: Vec<usize> = (0..parts.len()).filter(|&k| parts[k].1 > 1).collect();
        // The longest side of each region, clipped to the balls' extent.
        let axes: Vec<(usize, f64, f64)> = split
            .iter()
            .map(|&k| {
                let r = parts[k].2;
                let (a, b) = (r.lo.max(lo), r.hi.min(hi));
                let ext = (b - a).max(DVec3::ZERO);
                let axis = if ext.x >= ext.y && ext.x >= ext.z {
                    0
                } else if ext.y >= ext.z {
                    1
                } else {
                    2
                };
                (axis, a[axis], b[axis])
            })
            .collect();
        let totals = count(
            &split
                .iter()
                .zip(&axes)
                .map(|(&k, &(axis, _, _))| CountQuery {
                    region: parts[k].2,
                    axis,
                    value: f64::INFINITY,
                })
                .collect::<Vec<_>>(),
        );
        let mut bounds: Vec<(f64, f64)> = axes.iter().map(|&(_, a, b)| (a, b)).collect();
        for _ in 0..BISECTIONS {
            let queries: Vec<CountQuery> = split
                .iter()
                .zip(&axes)
                .zip(&bounds)
                .map(|((&k, &(axis, _, _)), &(a, b))| CountQuery {
                    region: parts[k].2,
                    axis,
                    value: 0.5 * (a + b),
                })
                .collect();
            let below = count(&queries);
            for (j, &k) in split.iter().enumerate() {
                let (n, left) = (parts[k].1 as i64, (parts[k].1 / 2) as i64);
                let mid = queries[j].value;
                // Smallest plane with at least the left half's share of the balls below.
                if below[j] * n >= totals[j] * left {
                    bounds[j].1 = mid;
                } else {
                    bounds[j].0 = mid;
                }
            }
        }
        let mut next = Vec::with_capacity(parts.len() * 2);
        let mut j = 0;
        for (k, &(first, n, region)) in parts.iter().enumerate() {
            if n == 1 {
                next.push((first, n, region));
                continue;
            }
            debug_assert_eq!(split[j], k);
            let (axis, cut) = (axes[j].0, bounds[j].1);
            let (mut left, mut right) = (region, region);
            left.hi[axis] = cut;
            right.lo[axis] = cut;
            next.push((first, n / 2, left));
            next.push((first + n / 2, n - n / 2, right));
            j += 1;
        }
        parts = next;
    }
    parts.sort_by_key(|p| p.0);
    parts.into_iter().map(|p| p.2).collect()
}

/// The rank whose region holds `x`.
pub fn owner(regions: &[Region], x: DVec3) -> usize {
    regions
        .iter()
        .position(|r| r.contains(x))
        .expect("the regions cover all of space")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<DVec3> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    v.push(DVec3::new(i as f64, 2.0 * j as f64, 0.5 * k as f64));
                }
            }
        }
        v
    }

    #[test]
    fn regions_cover_space_and_balance_the_count() {
        let pts = grid(12);
        for size in 1..=7 {
            let (lo, hi) = (DVec3::ZERO, DVec3::new(11.0, 22.0, 5.5));
            let regions = bisect(size, lo, hi, &mut |q| count_below(&pts, q));
            assert_eq!(regions.len(), size);
            let mut counts = vec![0usize; size];
            for &x in &pts {
                let inside = regions.iter().filter(|r| r.contains(x)).count();
                assert_eq!(inside, 1, "each point in exactly one region");
                counts[owner(&regions, x)] += 1;
            }
            // Grid planes hold 144 points each: a cut cannot balance better than one plane.
            let ideal = pts.len() as f64 / size as f64;
            for c in counts {
                assert!(
                    (c as f64 - ideal).abs() <= 144.0 + 1.0,
                    "{size} ranks: {c} vs {ideal}"
                );
            }
        }
    }

    #[test]
    fn distance_to_a_region() {
        let r = Region {
            lo: DVec3::ZERO,
            hi: DVec3::ONE,
        };
        assert_eq!(r.distance(DVec3::splat(0.5)), 0.0);
        assert_eq!(r.distance(DVec3::new(3.0, 0.5, 0.5)), 2.0);
        assert_eq!(r.distance(DVec3::new(-3.0, 5.0, 0.5)), 5.0);
    }
}
