//! Evaluation of many measurement spheres over plain particle and contact slices (docs/physics.md §5).

use glam::{DMat3, DVec2, DVec3};
use rayon::prelude::*;

use super::geometry::{ball_volume, sphere_intersection_volume};
use super::index::BallIndex;
use super::tensor::{best_fit_velocity_gradient, outer, symmetric_part};

/// Ball state as the DEM engine holds it, one entry per ball (same length for all four).
#[derive(Clone, Copy, Debug)]
pub struct ParticleView<'a> {
    pub pos: &'a [DVec3],
    pub vel: &'a [DVec3],
    pub radius: &'a [f64],
    /// Stable ball ids: every sum over a sphere's balls runs in id order, so a measurement
    /// does not depend on the balls' memory order (docs/physics.md §1.6).
    pub id: &'a [u64],
}

impl<'a> ParticleView<'a> {
    /// The view of the engine's balls.
    /// The first `n` balls of `p` (a rank's own balls, before its ghosts).
    pub fn first(p: &'a crate::dem::Particles, n: usize) -> Self {
        Self {
            pos: &p.pos()[..n],
            vel: &p.vel()[..n],
            radius: &p.radius()[..n],
            id: &p.id()[..n],
        }
    }

    pub fn of(p: &'a crate::dem::Particles) -> Self {
        Self {
            pos: &p.pos,
            vel: &p.vel,
            radius: &p.radius,
            id: &p.id,
        }
    }
}

/// Contacts as the DEM engine reports them ([`crate::dem::Simulation::contact_samples`]):
/// pass only active contacts (bonded, or overlap U ≥ 0, docs/physics.md §5), since every sample counts
/// in the coordination number.
pub use crate::dem::{ContactSample, WallContactSample};

/// A measurement sphere (docs/physics.md §5).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeasureSphere {
    pub centre: DVec3,
    pub radius: f64,
}

/// The flow domain {r_inner ≤ r ≤ r_outer, z_min ≤ z ≤ z_max} about a vertical axis through
/// `axis` (x, y), for the `clip_to_flow_domain` porosity option (docs/physics.md §5 "Near-wall bias").
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlowDomain {
    pub axis: DVec2,
    pub r_inner: f64,
    pub r_outer: f64,
    pub z_min: f64,
    pub z_max: f64,
}

impl FlowDomain {
    fn contains(&self, p: DVec3) -> bool {
        let r2 = (DVec2::new(p.x, p.y) - self.axis).length_squared();
        r2 >= self.r_inner * self.r_inner
            && r2 <= self.r_outer * self.r_outer
            && p.z >= self.z_min
            && p.z <= self.z_max
    }

    fn contains_sphere(&self, s: &MeasureSphere) -> bool {
        let rho = (DVec2::new(s.centre.x, s.centre.y) - self.axis).length();
        rho - s.radius >= self.r_inner
            && rho + s.radius <= self.r_outer
            && s.centre.z - s.radius >= self.z_min
            && s.centre.z + s.radius <= self.z_max
    }
}

/// Options of the full evaluation.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MeasureOptions {
    /// Subtract the lens volume of ball–ball contacts whose point lies inside the sphere
    /// (PFC 5+ form, default). `false` gives the PFC 4 form (docs/physics.md §5,
    /// `porosity_overlap_correction`).
    pub overlap_correction: bool,
    /// \[CHOICE, default `None`\] Measure porosity only on sphere ∩ flow domain, by quadrature
    /// over about 10⁴ fixed sample points per sphere (docs/physics.md §5). Spheres wholly inside the
    /// domain keep the exact formula.
    pub clip_to_flow_domain: Option<FlowDomain>,
    /// Cell edge of the ball index; `None` picks max(2 r_max, smallest R_m / 2).
    pub cell_size: Option<f64>,
}

impl Default for MeasureOptions {
    fn default() -> Self {
        Self {
            overlap_correction: true,
            clip_to_flow_domain: None,
            cell_size: None,
        }
    }
}

/// Result of the cheap path: what the flow coupling needs every ~10 DEM steps (docs/physics.md §6.6).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CountAndStrainRate {
    /// N_ms: balls whose centroid is inside the sphere.
    pub count: u32,
    /// Best-fit velocity gradient L; `None` when invalid (docs/physics.md §5).
    pub velocity_gradient: Option<DMat3>,
}

impl CountAndStrainRate {
    /// ε̇_v = tr(L), dilation positive.
    pub fn volumetric_strain_rate(&self) -> Option<f64> {
        self.velocity_gradient
            .map(super::tensor::volumetric_strain_rate)
    }
}

/// Result of the full path for one sphere (docs/physics.md §5).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SphereMeasurement {
    /// N_ms: balls whose centroid is inside the sphere (the set P).
    pub count: u32,
    /// Mean number of active contacts per ball of P, ball–ball and ball–wall contacts both
    /// counted (PFC counts every contact of the ball). `None` if P is empty.
    pub coordination: Option<f64>,
    /// Same, ball–ball contacts only.
    pub coordination_ball_ball: Option<f64>,
    /// n = 1 − V_mat / V_sphere (or the clipped quadrature value). NaN if a clipped sphere
    /// has no sample point in the flow domain.
    pub porosity: f64,
    /// Σ V_∩(ball, sphere) over all balls cut by the sphere (before the lens term).
    pub cut_volume: f64,
    /// Σ V_lens over ball–ball contacts whose point is inside (0 without overlap correction).
    pub lens_volume: f64,
    /// Average stress, tension positive, symmetric part (PFC 4 form):
    /// σ = (1 − n)/Σ_P V_p · Σ_P Σ_c (x_c − x_p) ⊗ F^(c on p). `None` if P is empty.
    pub stress: Option<DMat3>,
    /// Best-fit velocity gradient L; `None` when invalid.
    pub velocity_gradient: Option<DMat3>,
}

/// Per-ball contact lists (compressed rows), in the partners' id order, so every sum over a
/// ball's contacts has a fixed order whatever the order of the balls and contacts.
pub(super) struct ContactTable {
    start: Vec<u32>,
    /// `(contact index << 1) | side`, side 0: the ball is `a`, 1: it is `b`.
    entries: Vec<u32>,
    wall_start: Vec<u32>,
    wall_entries: Vec<u32>,
}

impl ContactTable {
    pub(super) fn build(
        ids: &[u64],
        contacts: &[ContactSample],
        walls: &[WallContactSample],
    ) -> Self {
        let n = ids.len();
        assert!(contacts.len() < (1 << 31), "too many contacts");
        let mut start = vec![0u32; n + 1];
        for c in contacts {
            assert!(
                (c.a as usize) < n && (c.b as usize) < n,
                "contact ball index out of range"
            );
            start[c.a as usize + 1] += 1;
            start[c.b as usize + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut entries = vec![0u32; 2 * contacts.len()];
        for (k, c) in contacts.iter().enumerate() {
            for (ball, side) in [(c.a, 0u32), (c.b, 1u32)] {
                let f = &mut fill[ball as usize];
                entries[*f as usize] = ((k as u32) << 1) | side;
                *f += 1;
            }
        }
        let partner = |e: u32| {
            let c = &contacts[(e >> 1) as usize];
            ids[if e & 1 == 0 { c.b } else { c.a } as usize]
        };
        for i in 0..n {
            entries[start[i] as usize..start[i + 1] as usize].sort_unstable_by_key(|&e| partner(e));
        }
        let mut wall_start = vec![0u32; n + 1];
        for w in walls {
            assert!(
                (w.ball as usize) < n,
                "wall contact ball index out of range"
            );
            wall_start[w.ball as usize + 1] += 1;
        }
        for i in 0..n {
            wall_start[i + 1] += wall_start[i];
        }
        let mut fill = wall_start.clone();
        let mut wall_entries = vec![0u32; walls.len()];
        for (k, w) in walls.iter().enumerate() {
            let f = &mut fill[w.ball as usize];
            wall_entries[*f as usize] = k as u32;
            *f += 1;
        }
        Self {
            start,
            entries,
            wall_start,
            wall_entries,
        }
    }

    fn of(&self, i: usize) -> &[u32] {
        &self.entries[self.start[i] as usize..self.start[i + 1] as usize]
    }

    fn walls_of(&self, i: usize) -> &[u32] {
        &self.wall_entries[self.wall_start[i] as usize..self.wall_start[i + 1] as usize]
    }
}

/// A set of measurement spheres evaluated together (docs/physics.md §5, §6.6).
///
/// Every call rebuilds the ball index (an O(N) counting sort, cheap next to the queries)
/// unless a prebuilt [`BallIndex`] is passed to a `*_with_index` method. Spheres are evaluated
/// in parallel with rayon; each sphere sums over its balls in ascending id order and over a
/// ball's contacts in its partners' id order, so results are bit-identical for any thread
/// count.
#[derive(Clone, Debug)]
pub struct MeasureSet {
    spheres: Vec<MeasureSphere>,
    options: MeasureOptions,
    /// Fixed quadrature points in the unit ball (only when clipping).
    unit_samples: Vec<DVec3>,
}

/// Target number of quadrature points per sphere for `clip_to_flow_domain` (docs/physics.md §5).
const CLIP_SAMPLES: f64 = 1e4;

fn unit_ball_samples() -> Vec<DVec3> {
    // Cell centres of a cubic grid whose cell volume is V_unit_ball / 10⁴.
    let h = (ball_volume(1.0) / CLIP_SAMPLES).cbrt();
    let m = (1.0 / h).ceil() as i32;
    let mut out = Vec::new();
    for k in -m..m {
        for j in -m..m {
            for i in -m..m {
                let p = (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * h;
                if p.length_squared() < 1.0 {
                    out.push(p);
                }
            }
        }
    }
    out
}

impl MeasureSet {
    /// Panics if a sphere radius is not positive and finite.
    pub fn new(spheres: Vec<MeasureSphere>, options: MeasureOptions) -> Self {
        for s in &spheres {
            assert!(
                s.radius.is_finite() && s.radius > 0.0,
                "measurement sphere radius must be positive, got {}",
                s.radius
            );
        }
        let unit_samples = if options.clip_to_flow_domain.is_some() {
            unit_ball_samples()
        } else {
            Vec::new()
        };
        Self {
            spheres,
            options,
            unit_samples,
        }
    }

    pub fn spheres(&self) -> &[MeasureSphere] {
        &self.spheres
    }

    pub fn options(&self) -> &MeasureOptions {
        &self.options
    }

    /// Build the ball index this set would build itself.
    pub fn build_index(&self, view: &ParticleView) -> BallIndex {
        let r_max = view.radius.iter().copied().fold(0.0, f64::max);
        let r_min_sphere = self
            .spheres
            .iter()
            .map(|s| s.radius)
            .fold(f64::INFINITY, f64::min);
        let cell = self.options.cell_size.unwrap_or_else(|| {
            let c = (2.0 * r_max).max(0.5 * r_min_sphere);
            if c.is_finite() && c > 0.0 {
                c
            } else {
                1.0
            }
        });
        BallIndex::build(view.pos, view.radius, cell)
    }

    /// Cheap path: count and best-fit velocity gradient of every sphere.
    pub fn count_and_strain_rate(&self, view: &ParticleView) -> Vec<CountAndStrainRate> {
        let index = self.build_index(view);
        self.count_and_strain_rate_with_index(view, &index)
    }

    /// Cheap path with an index built from the same positions.
    pub fn count_and_strain_rate_with_index(
        &self,
        view: &ParticleView,
        index: &BallIndex,
    ) -> Vec<CountAndStrainRate> {
        check_view(view, index);
        self.spheres
            .par_iter()
            .map_init(
                || (Vec::new(), Vec::new()),
                |(cand, inside), s| count_one(s, view, index, cand, inside),
            )
            .collect()
    }

    /// Full path: count, coordination, porosity, stress and velocity gradient of every sphere.
    pub fn evaluate(
        &self,
        view: &ParticleView,
        contacts: &[ContactSample],
        walls: &[WallContactSample],
    ) -> Vec<SphereMeasurement> {
        let index = self.build_index(view);
        self.evaluate_with_index(view, contacts, walls, &index)
    }

    /// Full path with an index built from the same positions.
    pub fn evaluate_with_index(
        &self,
        view: &ParticleView,
        contacts: &[ContactSample],
        walls: &[WallContactSample],
        index: &BallIndex,
    ) -> Vec<SphereMeasurement> {
        check_view(view, index);
        let table = ContactTable::build(view.id, contacts, walls);
        self.spheres
            .par_iter()
            .map_init(
                || (Vec::new(), Vec::new(), Vec::new()),
                |(cand, cut, inside), s| {
                    self.full_one(s, view, contacts, walls, index, &table, cand, cut, inside)
                },
            )
            .collect()
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn full_one(
        &self,
        s: &MeasureSphere,
        view: &ParticleView,
        contacts: &[ContactSample],
        walls: &[WallContactSample],
        index: &BallIndex,
        table: &ContactTable,
        cand: &mut Vec<u32>,
        cut: &mut Vec<u32>,
        inside: &mut Vec<u32>,
    ) -> SphereMeasurement {
        let (c, rm) = (s.centre, s.radius);
        let rm2 = rm * rm;
        cand.clear();
        cut.clear();
        inside.clear();
        index.candidates(c, rm + index.r_max(), cand);
        cand.sort_unstable_by_key(|&i| view.id[i as usize]);

        // Porosity terms (docs/physics.md §5): every ball cut by the sphere, then lenses of contacts whose
        // point is inside. A contact is visited from its ball a only, so it counts once.
        let mut cut_volume = 0.0;
        let mut lens_volume = 0.0;
        for &i in cand.iter() {
            let iu = i as usize;
            let (x, r) = (view.pos[iu], view.radius[iu]);
            let d2 = (x - c).length_squared();
            if d2 < rm2 {
                inside.push(i);
            }
            if d2 >= (rm + r) * (rm + r) {
                continue;
            }
            cut.push(i);
            cut_volume += sphere_intersection_volume(r, rm, d2.sqrt());
            if self.options.overlap_correction {
                for &e in table.of(iu) {
                    if e & 1 != 0 {
                        continue;
                    }
                    let k = &contacts[(e >> 1) as usize];
                    if (k.point - c).length_squared() >= rm2 {
                        continue;
                    }
                    let (ia, ib) = (k.a as usize, k.b as usize);
                    let dab = (view.pos[ib] - view.pos[ia]).length();
                    lens_volume +=
                        sphere_intersection_volume(view.radius[ia], view.radius[ib], dab);
                }
            }
        }
        let sphere_volume = ball_volume(rm);
        let porosity = match &self.options.clip_to_flow_domain {
            Some(dom) if !dom.contains_sphere(s) => self.clipped_porosity(s, dom, view, cut),
            _ => 1.0 - (cut_volume - lens_volume) / sphere_volume,
        };

        // Stress and coordination over P (docs/physics.md §5, PFC 4 form).
        let mut sum = DMat3::ZERO;
        let mut vol_p = 0.0;
        let (mut n_ball, mut n_wall) = (0usize, 0usize);
        for &p in inside.iter() {
            let pu = p as usize;
            let xp = view.pos[pu];
            vol_p += ball_volume(view.radius[pu]);
            let list = table.of(pu);
            n_ball += list.len();
            for &e in list {
                let k = &contacts[(e >> 1) as usize];
                let f = if e & 1 == 0 {
                    -k.force_on_b
                } else {
                    k.force_on_b
                };
                sum += outer(k.point - xp, f);
            }
            let wl = table.walls_of(pu);
            n_wall += wl.len();
            for &w in wl {
                let w = &walls[w as usize];
                sum += outer(w.point - xp, w.force_on_ball);
            }
        }
        let np = inside.len();
        let (coordination, coordination_ball_ball, stress) = if np == 0 {
            (None, None, None)
        } else {
            (
                Some((n_ball + n_wall) as f64 / np as f64),
                Some(n_ball as f64 / np as f64),
                Some(symmetric_part(sum) * ((1.0 - porosity) / vol_p)),
            )
        };
        SphereMeasurement {
            count: np as u32,
            coordination,
            coordination_ball_ball,
            porosity,
            cut_volume,
            lens_volume: if self.options.overlap_correction {
                lens_volume
            } else {
                0.0
            },
            stress,
            velocity_gradient: fit(view, inside),
        }
    }

    /// Porosity on sphere ∩ domain from the fixed sample points: the fraction of in-domain
    /// points not covered by any cut ball. Overlaps are handled by construction (a point in a
    /// lens counts once), so the overlap flag does not apply here.
    fn clipped_porosity(
        &self,
        s: &MeasureSphere,
        dom: &FlowDomain,
        view: &ParticleView,
        cut: &[u32],
    ) -> f64 {
        let (mut n_dom, mut n_mat) = (0u64, 0u64);
        for u in &self.unit_samples {
            let q = s.centre + *u * s.radius;
            if !dom.contains(q) {
                continue;
            }
            n_dom += 1;
            let covered = cut.iter().any(|&i| {
                let r = view.radius[i as usize];
                (view.pos[i as usize] - q).length_squared() < r * r
            });
            n_mat += covered as u64;
        }
        if n_dom == 0 {
            f64::NAN
        } else {
            1.0 - n_mat as f64 / n_dom as f64
        }
    }
}

fn check_view(view: &ParticleView, index: &BallIndex) {
    assert!(
        view.pos.len() == view.vel.len()
            && view.pos.len() == view.radius.len()
            && view.pos.len() == view.id.len(),
        "ParticleView slices differ in length"
    );
    assert_eq!(index.len(), view.pos.len(), "index built for other balls");
}

/// Count and velocity gradient of one sphere: its balls in ascending id order.
pub(super) fn count_one(
    s: &MeasureSphere,
    view: &ParticleView,
    index: &BallIndex,
    cand: &mut Vec<u32>,
    inside: &mut Vec<u32>,
) -> CountAndStrainRate {
    cand.clear();
    inside.clear();
    index.candidates(s.centre, s.radius, cand);
    cand.sort_unstable_by_key(|&i| view.id[i as usize]);
    let r2 = s.radius * s.radius;
    inside.extend(
        cand.iter()
            .copied()
            .filter(|&i| (view.pos[i as usize] - s.centre).length_squared() < r2),
    );
    CountAndStrainRate {
        count: inside.len() as u32,
        velocity_gradient: fit(view, inside),
    }
}

pub(super) fn fit(view: &ParticleView, inside: &[u32]) -> Option<DMat3> {
    best_fit_velocity_gradient(inside.len(), |k| {
        let i = inside[k] as usize;
        (view.pos[i], view.vel[i])
    })
}
