//! A per-ball movement watch kept by the motion pass: each watched ball has an origin and a
//! squared distance, and each step's motion flags the balls whose centre now lies farther
//! than that from their origin. The flow coupling re-evaluates a ball's seepage force only
//! once it has moved more than a fraction of its radius (docs/physics.md §6.5); the motion
//! pass already holds every new position, so the test costs it a few loads, where a
//! separate check would sweep every ball's arrays again at every step.
//!
//! Indices are memory slots: deleting or re-sorting balls carries each ball's origin,
//! distance and flag along, adding a ball disarms the watch, and its owner arms it again.

use std::sync::atomic::{AtomicBool, Ordering};

use glam::DVec3;

/// Origins, squared distances and the flags of the last step.
#[derive(Debug, Default)]
pub(crate) struct MoveWatch {
    origin: Vec<DVec3>,
    limit2: Vec<f64>,
    /// Set by the motion pass, each ball by the one thread that moves it.
    moved: Vec<AtomicBool>,
    /// Balls flagged by the last step.
    pub(crate) count: u64,
    pub(crate) armed: bool,
    /// Spare arrays a re-sort fills and swaps in, so that it allocates nothing once warm.
    spare_origin: Vec<DVec3>,
    spare_limit2: Vec<f64>,
    spare_moved: Vec<AtomicBool>,
}

impl Clone for MoveWatch {
    /// A clone is disarmed: it is a cache, armed again by its owner.
    fn clone(&self) -> Self {
        Self::default()
    }
}

/// What the motion pass reads and writes of an armed watch.
#[derive(Clone, Copy)]
pub(crate) struct WatchView<'a> {
    origin: &'a [DVec3],
    limit2: &'a [f64],
    moved: &'a [AtomicBool],
}

/// The watch's test, for callers that check a ball themselves: whether `x` lies farther
/// than `√limit2` from `origin`, or the distance is not a number (an unset origin).
#[inline(always)]
pub fn moved_beyond(x: DVec3, origin: DVec3, limit2: f64) -> bool {
    let d2 = (x - origin).length_squared();
    d2.is_nan() || d2 > limit2
}

impl WatchView<'_> {
    /// Flags ball `i` at its new position `x` by [`moved_beyond`].
    #[inline(always)]
    pub(crate) fn test(&self, i: usize, x: DVec3) -> bool {
        let beyond = moved_beyond(x, self.origin[i], self.limit2[i]);
        self.moved[i].store(beyond, Ordering::Relaxed);
        beyond
    }
}

impl MoveWatch {
    /// Arms the watch over `n` balls with these origins and squared distances.
    pub(crate) fn arm(
        &mut self,
        n: usize,
        origin: impl Iterator<Item = DVec3>,
        limit2: impl Iterator<Item = f64>,
    ) {
        self.origin.clear();
        self.origin.extend(origin);
        self.limit2.clear();
        self.limit2.extend(limit2);
        assert!(
            self.origin.len() == n && self.limit2.len() == n,
            "a watch needs one origin and one distance per ball"
        );
        self.moved.resize_with(n, AtomicBool::default);
        for m in &self.moved {
            m.store(false, Ordering::Relaxed);
        }
        self.count = 0;
        self.armed = true;
    }

    pub(crate) fn disarm(&mut self) {
        self.armed = false;
    }

    pub(crate) fn view(&self) -> Option<WatchView<'_>> {
        self.armed.then_some(WatchView {
            origin: &self.origin,
            limit2: &self.limit2,
            moved: &self.moved,
        })
    }

    /// Appends to `out` the balls flagged by the last step, in index order.
    pub(crate) fn flagged_into(&self, out: &mut Vec<u32>) {
        if self.count > 0 {
            out.extend(
                (0..self.moved.len() as u32)
                    .filter(|&i| self.moved[i as usize].load(Ordering::Relaxed)),
            );
        }
    }

    /// Keeps the balls whose `keep` entry is set, in order (a deletion).
    pub(crate) fn retain(&mut self, keep: &[bool]) {
        if !self.armed {
            return;
        }
        let mut k = keep.iter();
        self.origin.retain(|_| *k.next().unwrap());
        let mut k = keep.iter();
        self.limit2.retain(|_| *k.next().unwrap());
        let mut k = keep.iter();
        self.moved.retain(|_| *k.next().unwrap());
    }

    /// Puts ball `order[k]`'s entry in slot `k` (a re-sort).
    pub(crate) fn permute(&mut self, order: &[u32]) {
        if !self.armed {
            return;
        }
        self.spare_origin.clear();
        self.spare_origin
            .extend(order.iter().map(|&o| self.origin[o as usize]));
        std::mem::swap(&mut self.origin, &mut self.spare_origin);
        self.spare_limit2.clear();
        self.spare_limit2
            .extend(order.iter().map(|&o| self.limit2[o as usize]));
        std::mem::swap(&mut self.limit2, &mut self.spare_limit2);
        self.spare_moved
            .resize_with(order.len(), AtomicBool::default);
        self.spare_moved.truncate(order.len());
        for (m, &o) in self.spare_moved.iter().zip(order) {
            m.store(
                self.moved[o as usize].load(Ordering::Relaxed),
                Ordering::Relaxed,
            );
        }
        std::mem::swap(&mut self.moved, &mut self.spare_moved);
    }

    /// Ball `i`'s origin, squared distance and flag, when armed (a ball moving to another
    /// rank takes them along).
    pub(crate) fn entry(&self, i: usize) -> Option<(DVec3, f64, bool)> {
        self.armed.then(|| {
            (
                self.origin[i],
                self.limit2[i],
                self.moved[i].load(Ordering::Relaxed),
            )
        })
    }

    /// Arms the watch from per-ball entries (a rebuilt rank's balls).
    pub(crate) fn arm_entries(&mut self, entries: impl Iterator<Item = (DVec3, f64, bool)>) {
        self.origin.clear();
        self.limit2.clear();
        self.moved.clear();
        let mut count = 0;
        for (o, l, m) in entries {
            self.origin.push(o);
            self.limit2.push(l);
            self.moved.push(AtomicBool::new(m));
            count += m as u64;
        }
        self.count = count;
        self.armed = true;
    }

    /// Ball `i` watched again from `origin`.
    pub(crate) fn rewatch(&mut self, i: usize, origin: DVec3) {
        self.origin[i] = origin;
        *self.moved[i].get_mut() = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A re-sort carries each ball's origin, distance and flag to its new slot, and so does
    /// a second one into the arrays the first left spare.
    #[test]
    fn permute_carries_every_entry_along() {
        let mut w = MoveWatch::default();
        let origins = [DVec3::X, DVec3::Y, DVec3::Z];
        w.arm(3, origins.into_iter(), [1.0, 2.0, 3.0].into_iter());
        w.view().unwrap().test(1, DVec3::new(0.0, 9.0, 0.0)); // ball 1 moved beyond √2
        let at = |w: &MoveWatch| -> Vec<_> { (0..3).map(|i| w.entry(i).unwrap()).collect() };
        let before = at(&w);
        w.permute(&[2, 0, 1]);
        assert_eq!(at(&w), [before[2], before[0], before[1]]);
        assert!(at(&w)[2].2, "the moved ball's flag went with it");
        w.permute(&[1, 2, 0]);
        assert_eq!(at(&w), before);
    }
}
