//! The simulation state and its one `step()` (after PFC's cycle, docs/physics.md §1.5).

use std::collections::HashSet;
use std::time::Instant;

use glam::DVec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::bond::{Bond, BreakEvent, BreakMode, BROKE_SHEAR, BROKE_TENSION, GONE, INTACT};
use super::contact::{linear_force, pair_geometry, series, LinearParams};
use super::kernel::{bond_blocks, linear_blocks, LANES};
use super::neighbours::{build_pairs, spatial_order, Incidence, NeighbourScratch, Pair, PairOut};
use super::params::{positive, BallMaterial, BondMaterial, DemParams};
use super::particles::Particles;
use super::wall::{wall_area, Wall};
use super::DemError;

/// Seconds spent in each stage of `step()`, accumulated since the last reset.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    pub neighbours: f64,
    pub contacts: f64,
    pub bonds: f64,
    pub walls: f64,
    /// Stages 5–7 of the split path ([`Simulation::split_stages`]).
    pub gather: f64,
    pub body_forces: f64,
    pub motion: f64,
    /// Stages 5–7 fused into one per-ball pass (the default path): the gather of pair,
    /// bond and wall forces, body forces and gravity, damping and leap-frog motion, then
    /// the walls move.
    pub gather_motion: f64,
}

impl StageTimes {
    pub fn total(&self) -> f64 {
        self.named().iter().map(|x| x.1).sum()
    }
    /// (name, seconds) pairs, in stage order; `gather`, `body_forces` and `motion` are
    /// zero on the fused path, `gather+body+motion` on the split one.
    pub fn named(&self) -> [(&'static str, f64); 8] {
        [
            ("neighbours", self.neighbours),
            ("contacts", self.contacts),
            ("bonds", self.bonds),
            ("walls", self.walls),
            ("gather", self.gather),
            ("body_forces", self.body_forces),
            ("motion", self.motion),
            ("gather+body+motion", self.gather_motion),
        ]
    }
}

/// What a rebuild of the lists does with the per-pair and per-bond outputs (`pair_out`,
/// `bond_out`), whose entries then belong to other pairs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Outputs {
    /// Set to zero, so that measurements outside a step never read another pair's force.
    Zero,
    /// Left as they are: inside `step()` the contact and bond stages overwrite every one
    /// next, and zeroing them is an 11 MB write for 150,000 pairs, a tenth of a rebuild.
    Overwritten,
}

/// Ratio of unbalanced to contact force (docs/physics.md §4.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EquilibriumRatio {
    /// Mean unbalanced force / mean contact force; the paper's criterion is < 0.01.
    pub mean: f64,
    /// Maximum unbalanced force / mean contact force, as PFC also offers.
    pub max: f64,
}

/// One ball–ball contact or bond as seen by measurement: total (linear + bond) force.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ContactSample {
    pub a: u32,
    pub b: u32,
    pub point: DVec3,
    /// Force on ball b; ball a gets the opposite.
    pub force_on_b: DVec3,
}

/// One ball–wall contact as seen by measurement.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WallContactSample {
    pub ball: u32,
    pub point: DVec3,
    pub force_on_ball: DVec3,
}

/// Buffers rebuilt from the state; never saved.
#[derive(Clone, Debug, Default)]
pub(crate) struct Scratch {
    pub(crate) pair_out: Vec<PairOut>,
    pub(crate) bond_out: Vec<PairOut>,
    pub(crate) pair_inc: Incidence,
    pub(crate) bond_inc: Incidence,
    pub(crate) nbr: NeighbourScratch,
    pub(crate) new_pairs: Vec<Pair>,
    pub(crate) areas: Vec<f64>,
    pub(crate) bond_inc_dirty: bool,
    pub(crate) contacts: usize,
}

/// The whole DEM state: balls, pairs with contact history, bonds, walls, time and RNG.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Simulation {
    pub particles: Particles,
    pub walls: Vec<Wall>,
    pub bonds: Vec<Bond>,
    pub params: DemParams,
    /// Time step (s), kept constant until changed by the caller.
    pub dt: f64,
    /// Simulated time (s).
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// Every bond that ended, in order. The caller may drain it.
    pub breaks: Vec<BreakEvent>,
    /// Bonds broken so far in tension, shear and by removal.
    pub broken: [u64; 3],
    pub(crate) pairs: Vec<Pair>,
    pub(crate) pos_at_rebuild: Vec<DVec3>,
    pub(crate) needs_rebuild: bool,
    pub(crate) next_id: u64,
    pub(crate) rng: Pcg64,
    #[serde(skip)]
    pub(crate) scratch: Scratch,
    /// Stage timers (not saved).
    #[serde(skip)]
    pub times: StageTimes,
    /// Run stages 5–7 (gather, body forces, motion) as three passes, each with its own
    /// timer, instead of the fused single pass. Both paths give bit-identical states
    /// (`tests/dem_invariants.rs`); the fused one is faster (one sweep over the balls'
    /// arrays instead of three), the split one says where that time goes. Not saved.
    #[serde(skip)]
    pub split_stages: bool,
}

impl Simulation {
    /// An empty simulation. `seed` drives every random choice the engine makes (bonding).
    pub fn new(params: DemParams, seed: u64) -> Result<Self, DemError> {
        params.validate()?;
        Ok(Self {
            particles: Particles::default(),
            walls: Vec::new(),
            bonds: Vec::new(),
            params,
            dt: 0.0,
            time: 0.0,
            step: 0,
            breaks: Vec::new(),
            broken: [0; 3],
            pairs: Vec::new(),
            pos_at_rebuild: Vec::new(),
            needs_rebuild: true,
            next_id: 0,
            rng: Pcg64::seed_from_u64(seed),
            scratch: Scratch::default(),
            times: StageTimes::default(),
            split_stages: false,
        })
    }

    /// Adds a ball at rest and returns its id.
    pub fn add_ball(
        &mut self,
        pos: DVec3,
        radius: f64,
        mat: &BallMaterial,
    ) -> Result<u64, DemError> {
        positive("ball.radius", radius)?;
        if !pos.is_finite() {
            return Err(DemError::Invalid {
                field: "ball.position".into(),
                message: format!("must be finite, got {pos}"),
            });
        }
        mat.validate()?;
        let (kn, ks) = mat.stiffness.ball(radius);
        let id = self.next_id;
        self.next_id += 1;
        self.particles
            .push(id, pos, radius, mat.density, kn, ks, mat.friction);
        self.pos_at_rebuild.push(pos);
        self.needs_rebuild = true;
        Ok(id)
    }

    /// Sets every ball's radius (by index), with mass, inertia and stiffness to match
    /// `mat` (radius expansion, docs/physics.md §4.1). Density scaling is undone.
    pub fn set_radii(&mut self, radii: &[f64], mat: &BallMaterial) -> Result<(), DemError> {
        mat.validate()?;
        if radii.len() != self.particles.len() {
            return Err(DemError::Invalid {
                field: "radii".into(),
                message: format!("{} values for {} balls", radii.len(), self.particles.len()),
            });
        }
        let p = &mut self.particles;
        for (i, &r) in radii.iter().enumerate() {
            positive("ball.radius", r)?;
            let m = mat.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
            let (kn, ks) = mat.stiffness.ball(r);
            p.radius[i] = r;
            p.mass[i] = m;
            p.true_mass[i] = m;
            p.inertia[i] = 0.4 * m * r * r;
            p.kn[i] = kn;
            p.ks[i] = ks;
        }
        self.needs_rebuild = true;
        Ok(())
    }

    /// Adds a wall and returns its index.
    pub fn add_wall(&mut self, wall: Wall) -> usize {
        self.walls.push(wall);
        self.needs_rebuild = true;
        self.walls.len() - 1
    }

    /// The engine's random number generator (seeded, portable, saved with the state).
    pub fn rng(&mut self) -> &mut Pcg64 {
        &mut self.rng
    }

    /// Sets the time step; refuses one above the critical time step (docs/physics.md §3).
    pub fn set_timestep(&mut self, dt: f64) -> Result<(), DemError> {
        positive("dt", dt)?;
        self.ensure_lists(Outputs::Zero);
        let critical = self.critical_timestep();
        if dt > critical {
            return Err(DemError::TimestepTooLarge { dt, critical });
        }
        self.dt = dt;
        Ok(())
    }

    /// Sets the time step without the stability check (tests of instability use it).
    pub fn set_timestep_unchecked(&mut self, dt: f64) {
        self.dt = dt;
    }

    /// Recomputes the time step as `safety × critical` (docs/physics.md §3) and returns it.
    pub fn update_timestep(&mut self) -> f64 {
        self.ensure_lists(Outputs::Zero);
        self.dt = self.params.timestep_safety * self.critical_timestep();
        self.dt
    }

    /// Number of ball–ball pairs in contact (U ≥ 0) in the last step.
    pub fn contact_count(&self) -> usize {
        self.scratch.contacts
    }

    /// Number of intact bonds.
    pub fn intact_bond_count(&self) -> usize {
        self.bonds.iter().filter(|b| b.is_intact()).count()
    }

    /// Rebuilds the neighbour list now, keeping contact history. Results do not change:
    /// tests use it to show that history survives rebuilds.
    pub fn force_rebuild(&mut self) {
        self.rebuild(Outputs::Zero);
    }

    /// Number of neighbour-list rebuilds so far (not saved).
    pub fn rebuilds(&self) -> u64 {
        self.scratch.nbr.rebuilds
    }

    /// Listed pairs (the Verlet list with contact history).
    pub fn pairs(&self) -> &[Pair] {
        &self.pairs
    }

    /// Index of the ball with the given id, if it exists (linear search).
    pub fn index_of(&self, id: u64) -> Option<usize> {
        self.particles.id.iter().position(|&i| i == id)
    }

    /// Makes sure the neighbour list and incidences match the current balls.
    pub(crate) fn ensure_lists(&mut self, outputs: Outputs) {
        if self.needs_rebuild || self.pairs_incidence_stale() {
            self.rebuild(outputs);
        }
        if self.scratch.bond_inc_dirty
            || self.scratch.bond_inc.start.len() != self.particles.len() + 1
        {
            self.rebuild_bond_incidence(outputs);
        }
    }

    fn pairs_incidence_stale(&self) -> bool {
        self.scratch.pair_inc.start.len() != self.particles.len() + 1
            || self.scratch.pair_out.len() != self.pairs.len()
    }

    /// Stage 1: rebuild the Verlet list (keeping shear history) and the wall candidates.
    pub(crate) fn rebuild(&mut self, outputs: Outputs) {
        let skin = self.params.skin;
        build_pairs(
            &self.particles,
            skin,
            &self.pairs,
            &mut self.scratch.nbr,
            &mut self.scratch.new_pairs,
        );
        std::mem::swap(&mut self.pairs, &mut self.scratch.new_pairs);
        self.rebuild_pair_incidence(outputs);
        if self.bonds.iter().any(|b| b.state == GONE) {
            self.bonds.retain(|b| b.state != GONE);
            self.scratch.bond_inc_dirty = true;
        }
        if self.scratch.bond_inc_dirty {
            self.rebuild_bond_incidence(outputs);
        }
        let parts = &self.particles;
        self.walls.par_iter_mut().for_each(|w| {
            w.candidates.clear();
            for i in 0..parts.len() {
                if w.gap(parts.pos[i], parts.radius[i]).0 < skin {
                    w.candidates.push(i as u32);
                }
            }
            w.cand_force.clear();
            w.cand_force.resize(w.candidates.len(), 0.0);
            w.moved = 0.0;
        });
        self.pos_at_rebuild.clear();
        self.pos_at_rebuild.extend_from_slice(&self.particles.pos);
        self.needs_rebuild = false;
    }

    pub(crate) fn rebuild_pair_incidence(&mut self, outputs: Outputs) {
        let n = self.particles.len();
        let pairs = &self.pairs;
        self.scratch
            .pair_inc
            .build(n, pairs.iter().map(|p| (p.a, p.b)), &self.particles.id);
        if outputs == Outputs::Zero {
            self.scratch.pair_out.clear();
        }
        self.scratch
            .pair_out
            .resize(pairs.len(), PairOut::default());
    }

    pub(crate) fn rebuild_bond_incidence(&mut self, outputs: Outputs) {
        let n = self.particles.len();
        let bonds = &self.bonds;
        self.scratch
            .bond_inc
            .build(n, bonds.iter().map(|b| (b.a, b.b)), &self.particles.id);
        if outputs == Outputs::Zero {
            self.scratch.bond_out.clear();
        }
        self.scratch
            .bond_out
            .resize(bonds.len(), PairOut::default());
        self.scratch.bond_inc_dirty = false;
    }

    /// Advances the state by one time step.
    ///
    /// Stages (PFC's cycle, docs/physics.md §1.5): 1 neighbours, 2 contacts, 3 bonds,
    /// 4 walls, 5 gather,
    /// 6 body forces, 7 damping + motion, then the walls move. Fails, leaving the state
    /// as it was at the failure, when a ball's speed becomes non-finite or exceeds
    /// `params.max_speed`.
    pub fn step(&mut self) -> Result<(), DemError> {
        if self.dt.is_nan() || self.dt <= 0.0 {
            return Err(DemError::Invalid {
                field: "dt".into(),
                message: "set a time step before stepping (set_timestep or update_timestep)".into(),
            });
        }
        let mut clock = Instant::now();
        let mut lap = |slot: &mut f64| {
            let now = Instant::now();
            *slot += (now - clock).as_secs_f64();
            clock = now;
        };

        // 1. neighbours
        self.ensure_lists(Outputs::Overwritten);
        lap(&mut self.times.neighbours);

        // 2. contacts
        self.scratch.contacts = contact_stage(
            &self.particles,
            &mut self.pairs,
            &mut self.scratch.pair_out,
            &self.params,
            self.dt,
        );
        lap(&mut self.times.contacts);

        // 3. bonds
        let newly_broken = bond_stage(
            &self.particles,
            &mut self.bonds,
            &mut self.scratch.bond_out,
            self.dt,
        );
        if newly_broken > 0 {
            self.log_breaks();
        }
        lap(&mut self.times.bonds);

        // 4. walls: ball–wall forces and measured stress
        self.scratch.areas.clear();
        for w in 0..self.walls.len() {
            let a = wall_area(&self.walls, w);
            self.scratch.areas.push(a);
        }
        wall_stage(&self.particles, &mut self.walls, &self.scratch.areas);
        lap(&mut self.times.walls);

        let report = if self.split_stages {
            // 5. gather per ball in partner-id order, then wall forces in wall order
            gather_stage(
                &mut self.particles,
                &self.scratch.pair_inc,
                &self.scratch.pair_out,
                &self.scratch.bond_inc,
                &self.scratch.bond_out,
            );
            for w in &self.walls {
                for (&i, &f) in w.candidates.iter().zip(&w.cand_force) {
                    if f != 0.0 {
                        let dir = w.gap(self.particles.pos[i as usize], 0.0).1;
                        self.particles.force[i as usize] += dir * f;
                    }
                }
            }
            lap(&mut self.times.gather);
            // 6. body forces (seepage from outside) and gravity
            let g = self.params.gravity;
            let p = &mut self.particles;
            p.force
                .par_iter_mut()
                .zip(p.body_force.par_iter())
                .zip(p.true_mass.par_iter())
                .with_min_len(4096)
                .for_each(|((f, &b), &m)| *f += b + g * m);
            lap(&mut self.times.body_forces);
            // 7. local damping and leap-frog motion
            motion_stage(
                &mut self.particles,
                &self.pos_at_rebuild,
                self.params.local_damping,
                self.dt,
                self.params.max_speed,
            )
        } else {
            // 5–7. one pass per block of balls: the same sums in the same order (gather in
            // partner-id order, wall forces in wall order, body forces and gravity), then
            // local damping and leap-frog motion
            gather_motion_stage(
                &mut self.particles,
                GatherInputs {
                    pair_inc: &self.scratch.pair_inc,
                    pair_out: &self.scratch.pair_out,
                    bond_inc: &self.scratch.bond_inc,
                    bond_out: &self.scratch.bond_out,
                    walls: &self.walls,
                    pos0: &self.pos_at_rebuild,
                },
                self.params.gravity,
                self.params.local_damping,
                self.dt,
                self.params.max_speed,
            )
        };
        if let Some(i) = report.bad {
            return Err(DemError::Unstable {
                step: self.step,
                time: self.time,
                id: self.particles.id[i],
                position: self.particles.pos[i].to_array(),
                speed: self.particles.vel[i].length(),
            });
        }
        let half = 0.5 * self.params.skin;
        if report.max_disp2 > half * half {
            self.needs_rebuild = true;
        }
        self.move_walls();
        if self.walls.iter().any(|w| w.moved > half) {
            self.needs_rebuild = true;
        }
        lap(if self.split_stages {
            &mut self.times.motion
        } else {
            &mut self.times.gather_motion
        });

        self.time += self.dt;
        self.step += 1;
        Ok(())
    }

    /// Runs `n` steps.
    pub fn run(&mut self, n: u64) -> Result<(), DemError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Servo control (docs/physics.md §4.2) or set speed, then move each wall.
    fn move_walls(&mut self) {
        let dt = self.dt;
        for (w, &area) in self.walls.iter_mut().zip(&self.scratch.areas) {
            let v = match w.servo {
                Some(s) => {
                    let v = if w.contacts == 0 || w.mean_stiffness <= 0.0 {
                        s.max_speed
                    } else {
                        let gain =
                            s.relaxation * area / (w.mean_stiffness * w.contacts as f64 * dt);
                        gain * (s.target - w.stress)
                    };
                    v.clamp(-s.max_speed, s.max_speed)
                }
                None => w.velocity,
            };
            if v != 0.0 {
                w.advance(v * dt);
            }
        }
    }

    fn log_breaks(&mut self) {
        let parts = &self.particles;
        for bd in self.bonds.iter_mut() {
            let mode = match bd.state {
                BROKE_TENSION => BreakMode::Tension,
                BROKE_SHEAR => BreakMode::Shear,
                _ => continue,
            };
            let (a, b) = (bd.a as usize, bd.b as usize);
            self.breaks.push(BreakEvent {
                time: self.time,
                step: self.step,
                point: contact_point(parts, a, b),
                id_a: parts.id[a],
                id_b: parts.id[b],
                mode,
            });
            self.broken[if mode == BreakMode::Tension { 0 } else { 1 }] += 1;
            bd.state = GONE;
        }
    }

    /// Installs a parallel bond between balls `ia` and `ib` (indices) with radius multiplier
    /// `multiplier` (docs/physics.md §2.1), stress-free (P&C's zero reference state).
    pub fn install_bond(
        &mut self,
        ia: usize,
        ib: usize,
        multiplier: f64,
        mat: &BondMaterial,
    ) -> Result<(), DemError> {
        mat.validate()?;
        positive("bond.radius_multiplier", multiplier)?;
        let n = self.particles.len();
        if ia >= n || ib >= n || ia == ib {
            return Err(DemError::Invalid {
                field: "bond.balls".into(),
                message: format!("indices {ia}, {ib} must be distinct and below {n}"),
            });
        }
        let p = &self.particles;
        let (a, b) = if p.id[ia] < p.id[ib] {
            (ia, ib)
        } else {
            (ib, ia)
        };
        let (ra, rb) = (p.radius[a], p.radius[b]);
        let kn = mat.modulus / (ra + rb);
        self.bonds.push(Bond {
            a: a as u32,
            b: b as u32,
            radius: multiplier * ra.min(rb),
            kn,
            ks: mat.stiffness_ratio * kn,
            sigma_c: mat.tensile_strength,
            tau_c: mat.shear_strength,
            fn_: 0.0,
            fs: DVec3::ZERO,
            mt: DVec3::ZERO,
            mb: DVec3::ZERO,
            state: INTACT,
        });
        self.scratch.bond_inc_dirty = true;
        Ok(())
    }

    /// Bonds exactly `round(fraction × N)` of the N ball–ball contacts with a gap of at most
    /// `gap_tolerance` (m) that are not bonded yet, chosen uniformly at random with the
    /// engine's seeded RNG; each bond's radius multiplier is drawn from U(λ_min, λ_max)
    /// (docs/physics.md §2.4–§2.5). Returns the number of bonds installed.
    pub fn bond_random_contacts(
        &mut self,
        fraction: f64,
        multiplier: (f64, f64),
        gap_tolerance: f64,
        mat: &BondMaterial,
    ) -> Result<usize, DemError> {
        if !(0.0..=1.0).contains(&fraction) {
            return Err(DemError::invalid("bond_fraction", fraction, "[0, 1]"));
        }
        let (lmin, lmax) = multiplier;
        if !(lmin > 0.0 && lmin <= lmax && lmax.is_finite()) {
            return Err(DemError::Invalid {
                field: "bond.radius_multiplier".into(),
                message: format!("range [{lmin}, {lmax}] must satisfy 0 < min <= max"),
            });
        }
        mat.validate()?;
        self.ensure_lists(Outputs::Zero);
        let bonded: HashSet<(u32, u32)> = self
            .bonds
            .iter()
            .filter(|b| b.is_intact())
            .map(|b| (b.a, b.b))
            .collect();
        let p = &self.particles;
        let mut cands: Vec<(u32, u32)> = self
            .pairs
            .iter()
            .filter(|q| {
                let (a, b) = (q.a as usize, q.b as usize);
                (p.pos[b] - p.pos[a]).length() - p.radius[a] - p.radius[b] <= gap_tolerance
                    && !bonded.contains(&(q.a, q.b))
            })
            .map(|q| (q.a, q.b))
            .collect();
        let k = (fraction * cands.len() as f64).round() as usize;
        // Partial Fisher–Yates: the first k entries become a uniform random subset.
        for i in 0..k {
            let j = self.rng.gen_range(i..cands.len());
            cands.swap(i, j);
        }
        let mut chosen: Vec<(u32, u32, f64)> = cands[..k]
            .iter()
            .map(|&(a, b)| {
                let lambda = if lmax > lmin {
                    self.rng.gen_range(lmin..lmax)
                } else {
                    lmin
                };
                (a, b, lambda)
            })
            .collect();
        // Install in ball-index order, so the bond pass walks memory in order (a random
        // order made it 2× slower). Each bond and its multiplier are as drawn.
        chosen.sort_unstable_by_key(|&(a, b, _)| (a.min(b), a.max(b)));
        for (a, b, lambda) in chosen {
            self.install_bond(a as usize, b as usize, lambda, mat)?;
        }
        Ok(k)
    }

    /// Deletes the balls with `remove[i] == true`. Their intact bonds are logged as
    /// `removal`; the contact and bond history of the other balls is untouched.
    /// Returns the physical mass removed (kg).
    pub fn delete_balls(&mut self, remove: &[bool]) -> Result<f64, DemError> {
        let n = self.particles.len();
        if remove.len() != n {
            return Err(DemError::Invalid {
                field: "delete mask".into(),
                message: format!("has {} entries for {n} balls", remove.len()),
            });
        }
        let mut new_index = vec![u32::MAX; n];
        let mut k = 0u32;
        let mut mass = 0.0;
        for i in 0..n {
            if remove[i] {
                mass += self.particles.true_mass[i];
            } else {
                new_index[i] = k;
                k += 1;
            }
        }
        if k as usize == n {
            return Ok(0.0);
        }
        let parts = &self.particles;
        for bd in &self.bonds {
            if bd.is_intact() && (remove[bd.a as usize] || remove[bd.b as usize]) {
                self.breaks.push(BreakEvent {
                    time: self.time,
                    step: self.step,
                    point: contact_point(parts, bd.a as usize, bd.b as usize),
                    id_a: parts.id[bd.a as usize],
                    id_b: parts.id[bd.b as usize],
                    mode: BreakMode::Removal,
                });
                self.broken[2] += 1;
            }
        }
        self.bonds
            .retain(|b| b.is_intact() && !remove[b.a as usize] && !remove[b.b as usize]);
        for b in &mut self.bonds {
            b.a = new_index[b.a as usize];
            b.b = new_index[b.b as usize];
        }
        // The index map is monotone, so the pair list stays sorted by key.
        self.pairs
            .retain(|q| !remove[q.a as usize] && !remove[q.b as usize]);
        for q in &mut self.pairs {
            q.a = new_index[q.a as usize];
            q.b = new_index[q.b as usize];
        }
        let keep: Vec<bool> = remove.iter().map(|&r| !r).collect();
        self.particles.retain(&keep);
        self.scratch.bond_inc_dirty = true;
        self.rebuild(Outputs::Zero);
        Ok(mass)
    }

    /// Scales the stiffness of the marked balls by `factor` (drilling, docs/physics.md §4.4): their
    /// `kn`, `ks`, the stored shear force of their contacts in proportion to the new shear
    /// stiffness, and for each intact bond touching them its stiffness, stored force and
    /// moment, and strengths, so that the bond unloads without breaking spuriously.
    pub fn soften_balls(&mut self, mark: &[bool], factor: f64) -> Result<(), DemError> {
        if !(factor > 0.0 && factor <= 1.0) {
            return Err(DemError::invalid("softening factor", factor, "(0, 1]"));
        }
        if mark.len() != self.particles.len() {
            return Err(DemError::Invalid {
                field: "soften mask".into(),
                message: format!(
                    "has {} entries for {} balls",
                    mark.len(),
                    self.particles.len()
                ),
            });
        }
        let p = &mut self.particles;
        for q in &mut self.pairs {
            let (a, b) = (q.a as usize, q.b as usize);
            if mark[a] || mark[b] {
                let old = series(p.ks[a], p.ks[b]);
                let sa = if mark[a] { factor } else { 1.0 };
                let sb = if mark[b] { factor } else { 1.0 };
                let new = series(p.ks[a] * sa, p.ks[b] * sb);
                if old > 0.0 {
                    q.fs *= new / old;
                }
            }
        }
        for ((kn, ks), _) in
            p.kn.iter_mut()
                .zip(p.ks.iter_mut())
                .zip(mark)
                .filter(|(_, &m)| m)
        {
            *kn *= factor;
            *ks *= factor;
        }
        for b in &mut self.bonds {
            if b.is_intact() && (mark[b.a as usize] || mark[b.b as usize]) {
                b.kn *= factor;
                b.ks *= factor;
                b.fn_ *= factor;
                b.fs *= factor;
                b.mt *= factor;
                b.mb *= factor;
                b.sigma_c *= factor;
                b.tau_c *= factor;
            }
        }
        Ok(())
    }

    /// Number of active contacts (touching pairs, intact bonds of non-touching pairs and
    /// wall contacts) of each ball, from the current positions.
    pub fn contact_numbers(&self) -> Vec<u32> {
        let p = &self.particles;
        let mut c = vec![0u32; p.len()];
        let mut touching = HashSet::new();
        for q in &self.pairs {
            let (a, b) = (q.a as usize, q.b as usize);
            if (p.pos[b] - p.pos[a]).length() < p.radius[a] + p.radius[b] {
                c[a] += 1;
                c[b] += 1;
                touching.insert((q.a, q.b));
            }
        }
        for bd in self.bonds.iter().filter(|b| b.is_intact()) {
            if !touching.contains(&(bd.a, bd.b)) {
                c[bd.a as usize] += 1;
                c[bd.b as usize] += 1;
            }
        }
        for w in &self.walls {
            for &i in &w.candidates {
                if w.gap(p.pos[i as usize], p.radius[i as usize]).0 < 0.0 {
                    c[i as usize] += 1;
                }
            }
        }
        c
    }

    /// Reorders the balls in memory along a space-filling curve for cache locality.
    /// Ids, history and results are unchanged: sums follow ids, not indices.
    pub fn reorder_spatially(&mut self) {
        let order = spatial_order(&self.particles);
        let mut new_index = vec![0u32; order.len()];
        for (k, &o) in order.iter().enumerate() {
            new_index[o as usize] = k as u32;
        }
        self.particles.permute(&order);
        for q in &mut self.pairs {
            q.a = new_index[q.a as usize];
            q.b = new_index[q.b as usize];
        }
        self.pairs.sort_unstable_by_key(|q| q.key());
        for b in &mut self.bonds {
            b.a = new_index[b.a as usize];
            b.b = new_index[b.b as usize];
        }
        self.scratch.bond_inc_dirty = true;
        self.rebuild(Outputs::Zero);
    }

    /// Mean and maximum unbalanced force over the mean contact force (docs/physics.md §4.3), from the
    /// last step's forces.
    pub fn equilibrium_ratio(&self) -> EquilibriumRatio {
        let p = &self.particles;
        let n = p.len().max(1) as f64;
        let (mut sum_u, mut max_u) = (0.0, 0.0f64);
        for f in &p.force {
            let l = f.length();
            sum_u += l;
            max_u = max_u.max(l);
        }
        let (mut sum_c, mut nc) = (0.0, 0usize);
        for o in self.scratch.pair_out.iter().chain(&self.scratch.bond_out) {
            let l = o.f.length();
            if l > 0.0 {
                sum_c += l;
                nc += 1;
            }
        }
        for w in &self.walls {
            for &f in &w.cand_force {
                if f > 0.0 {
                    sum_c += f;
                    nc += 1;
                }
            }
        }
        if nc == 0 || sum_c == 0.0 {
            return EquilibriumRatio {
                mean: if sum_u == 0.0 { 0.0 } else { f64::INFINITY },
                max: if max_u == 0.0 { 0.0 } else { f64::INFINITY },
            };
        }
        let mean_c = sum_c / nc as f64;
        EquilibriumRatio {
            mean: sum_u / n / mean_c,
            max: max_u / mean_c,
        }
    }

    /// Ball–ball contacts and bonds with their total force from the last step: one sample
    /// per touching or bonded pair (linear and bond forces of the same pair added).
    pub fn contact_samples(&self) -> Vec<ContactSample> {
        let p = &self.particles;
        let mut bond_of = std::collections::HashMap::new();
        for (k, b) in self.bonds.iter().enumerate() {
            if b.is_intact() {
                bond_of.insert((b.a, b.b), k);
            }
        }
        let mut out = Vec::new();
        let mut used = vec![false; self.bonds.len()];
        for (q, o) in self.pairs.iter().zip(&self.scratch.pair_out) {
            let bk = bond_of.get(&(q.a, q.b)).copied();
            let touching = o.f != DVec3::ZERO
                || (p.pos[q.b as usize] - p.pos[q.a as usize]).length()
                    < p.radius[q.a as usize] + p.radius[q.b as usize];
            if !touching && bk.is_none() {
                continue;
            }
            let mut f = o.f;
            if let Some(k) = bk {
                f += self.scratch.bond_out.get(k).map_or(DVec3::ZERO, |b| b.f);
                used[k] = true;
            }
            out.push(ContactSample {
                a: q.a,
                b: q.b,
                point: contact_point(p, q.a as usize, q.b as usize),
                force_on_b: f,
            });
        }
        for (k, b) in self.bonds.iter().enumerate() {
            if b.is_intact() && !used[k] {
                out.push(ContactSample {
                    a: b.a,
                    b: b.b,
                    point: contact_point(p, b.a as usize, b.b as usize),
                    force_on_b: self.scratch.bond_out.get(k).map_or(DVec3::ZERO, |o| o.f),
                });
            }
        }
        out
    }

    /// Ball–wall contacts with their force from the last step.
    pub fn wall_contact_samples(&self) -> Vec<WallContactSample> {
        let p = &self.particles;
        let mut out = Vec::new();
        for w in &self.walls {
            for (&i, &f) in w.candidates.iter().zip(&w.cand_force) {
                if f > 0.0 {
                    let (gap, dir) = w.gap(p.pos[i as usize], p.radius[i as usize]);
                    out.push(WallContactSample {
                        ball: i,
                        point: p.pos[i as usize] - dir * (p.radius[i as usize] + 0.5 * gap),
                        force_on_ball: dir * f,
                    });
                }
            }
        }
        out
    }

    /// Number of intact bonds of each ball.
    pub fn bond_counts(&self) -> Vec<u32> {
        let mut c = vec![0u32; self.particles.len()];
        for b in self.bonds.iter().filter(|b| b.is_intact()) {
            c[b.a as usize] += 1;
            c[b.b as usize] += 1;
        }
        c
    }

    /// A 64-bit FNV-1a hash of the physical state: balls (id, position, velocity, spin) in
    /// id order, the shear history of touching pairs and the intact bonds in (id, id) order,
    /// wall positions and time. It ignores bookkeeping (list order, rebuild timing), so equal
    /// physics gives equal hashes; it does not depend on the thread count.
    pub fn state_hash(&self) -> u64 {
        let mut h = Fnv::default();
        let p = &self.particles;
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_unstable_by_key(|&i| p.id[i]);
        for &i in &order {
            h.u64(p.id[i]);
            h.v(p.pos[i]);
            h.v(p.vel[i]);
            h.v(p.omega[i]);
        }
        let mut hist: Vec<(u64, u64, DVec3)> = self
            .pairs
            .iter()
            .filter(|q| q.fs != DVec3::ZERO)
            .map(|q| (p.id[q.a as usize], p.id[q.b as usize], q.fs))
            .collect();
        hist.sort_unstable_by_key(|&(a, b, _)| (a, b));
        for (a, b, fs) in hist {
            h.u64(a);
            h.u64(b);
            h.v(fs);
        }
        let mut bonds: Vec<&Bond> = self.bonds.iter().filter(|b| b.is_intact()).collect();
        bonds.sort_unstable_by_key(|b| (p.id[b.a as usize], p.id[b.b as usize]));
        for b in bonds {
            h.u64(p.id[b.a as usize]);
            h.u64(p.id[b.b as usize]);
            h.f(b.fn_);
            h.v(b.fs);
            h.v(b.mt);
            h.v(b.mb);
        }
        for w in &self.walls {
            match w.shape {
                super::wall::WallShape::Plane { point, .. } => h.v(point),
                super::wall::WallShape::Cylinder { radius, .. } => h.f(radius),
            }
        }
        h.f(self.time);
        h.0
    }
}

#[derive(Clone, Copy)]
struct Fnv(u64);
impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf29ce484222325)
    }
}
impl Fnv {
    fn u64(&mut self, x: u64) {
        for byte in x.to_le_bytes() {
            self.0 ^= byte as u64;
            self.0 = self.0.wrapping_mul(0x100000001b3);
        }
    }
    fn f(&mut self, x: f64) {
        self.u64(x.to_bits())
    }
    fn v(&mut self, x: DVec3) {
        self.f(x.x);
        self.f(x.y);
        self.f(x.z);
    }
}

/// Contact point of balls a and b as in docs/physics.md §1.2 (also for separated bonded balls).
pub(crate) fn contact_point(p: &Particles, a: usize, b: usize) -> DVec3 {
    let d = p.pos[b] - p.pos[a];
    let dist = d.length();
    if dist == 0.0 {
        return p.pos[a];
    }
    let n = d / dist;
    let u = p.radius[a] + p.radius[b] - dist;
    p.pos[a] + n * (p.radius[a] - 0.5 * u)
}

/// Stage 2: linear contact forces per pair, in parallel. Returns the number of touching pairs.
///
/// Without viscous dashpots (the common case) whole blocks of pairs go through the
/// vectorised kernel ([`super::kernel`]), which is bitwise equal to [`contact_pair`].
fn contact_stage(
    p: &Particles,
    pairs: &mut [Pair],
    out: &mut [PairOut],
    params: &DemParams,
    dt: f64,
) -> usize {
    const CHUNK: usize = 64 * LANES;
    let (bn, bs) = (params.viscous_normal, params.viscous_shear);
    let viscous = bn > 0.0 || bs > 0.0;
    pairs
        .par_chunks_mut(CHUNK)
        .zip(out.par_chunks_mut(CHUNK))
        .map(|(qs, os)| {
            if !viscous {
                return linear_blocks(p, qs, os, dt);
            }
            let mut touching = 0;
            for (q, o) in qs.iter_mut().zip(os.iter_mut()) {
                touching += contact_pair(p, q, o, bn, bs, dt);
            }
            touching
        })
        .sum()
}

/// The linear contact of one pair (scalar path). Returns 1 when the balls touch.
#[inline]
fn contact_pair(p: &Particles, q: &mut Pair, o: &mut PairOut, bn: f64, bs: f64, dt: f64) -> usize {
    let (a, b) = (q.a as usize, q.b as usize);
    let (xa, xb) = (p.pos[a], p.pos[b]);
    let (ra, rb) = (p.radius[a], p.radius[b]);
    let d = xb - xa;
    let dist2 = d.length_squared();
    let rsum = ra + rb;
    if dist2 >= rsum * rsum || dist2 == 0.0 {
        q.fs = DVec3::ZERO;
        *o = PairOut::default();
        return 0;
    }
    let dist = dist2.sqrt();
    let g = pair_geometry(
        xa, xb, d, dist, ra, rb, p.vel[a], p.vel[b], p.omega[a], p.omega[b],
    );
    let kn = series(p.kn[a], p.kn[b]);
    let ks = series(p.ks[a], p.ks[b]);
    let (cn, cs) = if bn > 0.0 || bs > 0.0 {
        let meff = p.mass[a] * p.mass[b] / (p.mass[a] + p.mass[b]);
        (2.0 * bn * (meff * kn).sqrt(), 2.0 * bs * (meff * ks).sqrt())
    } else {
        (0.0, 0.0)
    };
    let lp = LinearParams {
        kn,
        ks,
        mu: p.friction[a].min(p.friction[b]),
        cn,
        cs,
    };
    let f = linear_force(&mut q.fs, &g, &lp, dt);
    *o = PairOut {
        f,
        ta: (g.point - xa).cross(-f),
        tb: (g.point - xb).cross(f),
    };
    1
}

/// Stage 3: parallel-bond forces and moments, in parallel. Returns how many broke.
///
/// Blocks of bonds go through the vectorised kernel ([`super::kernel::bond_blocks`]), which
/// is bitwise equal to [`bond_pair`].
fn bond_stage(p: &Particles, bonds: &mut [Bond], out: &mut [PairOut], dt: f64) -> usize {
    const CHUNK: usize = 64 * LANES;
    bonds
        .par_chunks_mut(CHUNK)
        .zip(out.par_chunks_mut(CHUNK))
        .map(|(bs, os)| bond_blocks(p, bs, os, dt))
        .sum()
}

/// The parallel bond of one pair (scalar path): the reference that the vectorised kernel is
/// tested against, bit for bit. Returns 1 when the bond broke this step.
#[cfg(test)]
pub(crate) fn bond_pair(p: &Particles, bd: &mut Bond, o: &mut PairOut, dt: f64) -> usize {
    if bd.state != INTACT {
        *o = PairOut::default();
        return 0;
    }
    let (a, b) = (bd.a as usize, bd.b as usize);
    let (xa, xb) = (p.pos[a], p.pos[b]);
    let d = xb - xa;
    let dist = d.length();
    if dist == 0.0 {
        *o = PairOut::default();
        return 0;
    }
    let g = pair_geometry(
        xa,
        xb,
        d,
        dist,
        p.radius[a],
        p.radius[b],
        p.vel[a],
        p.vel[b],
        p.omega[a],
        p.omega[b],
    );
    let (f, m) = bd.update(&g, dt);
    if bd.state != INTACT {
        *o = PairOut::default();
        return 1;
    }
    *o = PairOut {
        f,
        ta: (g.point - xa).cross(-f) - m,
        tb: (g.point - xb).cross(f) + m,
    };
    0
}

/// Stage 4: ball–wall forces on each wall's candidates, and the wall's measured stress.
fn wall_stage(p: &Particles, walls: &mut [Wall], areas: &[f64]) {
    walls
        .par_iter_mut()
        .zip(areas.par_iter())
        .for_each(|(w, &area)| {
            let (mut sum, mut ksum, mut nc) = (0.0, 0.0, 0u32);
            let shape = w.shape;
            for (&i, f) in w.candidates.iter().zip(w.cand_force.iter_mut()) {
                let i = i as usize;
                let gap = shape.gap(p.pos[i], p.radius[i]).0;
                if gap < 0.0 {
                    let k = series(p.kn[i], w.kn);
                    *f = -k * gap;
                    sum += *f;
                    ksum += k;
                    nc += 1;
                } else {
                    *f = 0.0;
                }
            }
            w.normal_force = sum;
            w.contacts = nc;
            w.mean_stiffness = if nc > 0 { ksum / nc as f64 } else { 0.0 };
            w.stress = if area > 0.0 { sum / area } else { 0.0 };
        });
}

/// Stage 5: per-ball sums of pair and bond forces in partner-id order (deterministic).
fn gather_stage(
    p: &mut Particles,
    pair_inc: &Incidence,
    pair_out: &[PairOut],
    bond_inc: &Incidence,
    bond_out: &[PairOut],
) {
    p.force
        .par_iter_mut()
        .zip(p.moment.par_iter_mut())
        .enumerate()
        .with_min_len(1024)
        .for_each(|(i, (f, m))| {
            let mut fs = DVec3::ZERO;
            let mut ms = DVec3::ZERO;
            for (inc, out) in [(pair_inc, pair_out), (bond_inc, bond_out)] {
                // Branch-free (the side is unpredictable): `fs + f·(−1)` is `fs − f` exactly.
                for &e in &inc.entries[inc.start[i] as usize..inc.start[i + 1] as usize] {
                    let o = &out[(e >> 1) as usize];
                    let side = (e & 1) as usize;
                    fs += o.f * ((2 * side) as f64 - 1.0);
                    ms += o.moment(side);
                }
            }
            *f = fs;
            *m = ms;
        });
}

struct MotionReport {
    max_disp2: f64,
    bad: Option<usize>,
}

impl MotionReport {
    fn none() -> Self {
        MotionReport {
            max_disp2: 0.0,
            bad: None,
        }
    }
    /// Largest displacement and lowest unstable index of two blocks (order-free).
    fn merge(a: Self, b: Self) -> Self {
        MotionReport {
            max_disp2: a.max_disp2.max(b.max_disp2),
            bad: match (a.bad, b.bad) {
                (Some(x), Some(y)) => Some(x.min(y)),
                (x, y) => x.or(y),
            },
        }
    }
}

#[inline(always)]
fn sign(v: DVec3) -> DVec3 {
    // Branch-free (velocity signs are unpredictable); 1, −1 or 0 as before (0 for NaN).
    let s = |x: f64| ((x > 0.0) as i32 - (x < 0.0) as i32) as f64;
    DVec3::new(s(v.x), s(v.y), s(v.z))
}

/// Stage 7: local non-viscous damping (docs/physics.md §1.4) and the centred-difference update
/// (docs/physics.md §1.5). Tracks the largest displacement since the last rebuild and the first
/// unstable ball (by index, so the report does not depend on the thread count).
fn motion_stage(p: &mut Particles, pos0: &[DVec3], alpha: f64, dt: f64, vmax: f64) -> MotionReport {
    const CHUNK: usize = 4096;
    let vmax2 = vmax * vmax;
    p.pos
        .par_chunks_mut(CHUNK)
        .zip(p.vel.par_chunks_mut(CHUNK))
        .zip(p.omega.par_chunks_mut(CHUNK))
        .zip(p.force.par_chunks(CHUNK))
        .zip(p.moment.par_chunks(CHUNK))
        .zip(p.mass.par_chunks(CHUNK))
        .zip(p.inertia.par_chunks(CHUNK))
        .zip(pos0.par_chunks(CHUNK))
        .enumerate()
        .map(
            |(c, (((((((xs, vs), ws), fs), ms), mass), inertia), x0s))| {
                let mut r = MotionReport {
                    max_disp2: 0.0,
                    bad: None,
                };
                for k in 0..xs.len() {
                    let (x, v, w) = (&mut xs[k], &mut vs[k], &mut ws[k]);
                    let (f, m) = (fs[k], ms[k]);
                    let fd = f - f.abs() * sign(*v) * alpha;
                    let md = m - m.abs() * sign(*w) * alpha;
                    *v += fd * (dt / mass[k]);
                    *w += md * (dt / inertia[k]);
                    *x += *v * dt;
                    let s2 = v.length_squared();
                    if s2.is_nan() || s2 > vmax2 || !x.is_finite() || !w.is_finite() {
                        let i = c * CHUNK + k;
                        r.bad = Some(r.bad.map_or(i, |b| b.min(i)));
                    }
                    r.max_disp2 = r.max_disp2.max((*x - x0s[k]).length_squared());
                }
                r
            },
        )
        .reduce(MotionReport::none, MotionReport::merge)
}

/// The read-only inputs of [`gather_motion_stage`].
struct GatherInputs<'a> {
    pair_inc: &'a Incidence,
    pair_out: &'a [PairOut],
    bond_inc: &'a Incidence,
    bond_out: &'a [PairOut],
    walls: &'a [Wall],
    pos0: &'a [DVec3],
}

/// Stages 5–7 in one parallel pass over blocks of balls. For each ball, in this order:
/// the sum of its pair then bond entries in partner-id order (deterministic), each wall's
/// force in wall order, then `+= body + g·m` (stage 5 and 6); `force` and `moment` are
/// stored. Then local non-viscous damping (docs/physics.md §1.4) and the centred-difference update
/// (docs/physics.md §1.5). Tracks the largest displacement since the last rebuild and the first
/// unstable ball (by index, so the report does not depend on the thread count).
fn gather_motion_stage(
    p: &mut Particles,
    inp: GatherInputs,
    g: DVec3,
    alpha: f64,
    dt: f64,
    vmax: f64,
) -> MotionReport {
    const CHUNK: usize = 1024;
    let vmax2 = vmax * vmax;
    let Particles {
        pos,
        vel,
        omega,
        force,
        moment,
        body_force,
        mass,
        inertia,
        true_mass,
        ..
    } = p;
    let n = pos.len();
    let (body_force, mass, inertia, true_mass) =
        (&body_force[..], &mass[..], &inertia[..], &true_mass[..]);
    assert!(
        vel.len() == n
            && omega.len() == n
            && force.len() == n
            && moment.len() == n
            && body_force.len() == n
            && mass.len() == n
            && inertia.len() == n
            && true_mass.len() == n
            && inp.pos0.len() == n
            && inp.pair_inc.start.len() == n + 1
            && inp.bond_inc.start.len() == n + 1
    );
    let GatherInputs {
        pair_inc,
        pair_out,
        bond_inc,
        bond_out,
        walls,
        pos0,
    } = inp;
    pos.par_chunks_mut(CHUNK)
        .zip(vel.par_chunks_mut(CHUNK))
        .zip(omega.par_chunks_mut(CHUNK))
        .zip(force.par_chunks_mut(CHUNK))
        .zip(moment.par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(c, ((((xs, vs), ws), fs), ms))| {
            let i0 = c * CHUNK;
            let len = xs.len();
            // 5a. pair and bond sums. Branch-free (the side is unpredictable):
            // `fs + f·(−1)` is `fs − f` exactly.
            for k in 0..len {
                let i = i0 + k;
                let mut fsum = DVec3::ZERO;
                let mut msum = DVec3::ZERO;
                for (inc, out) in [(pair_inc, pair_out), (bond_inc, bond_out)] {
                    for &e in &inc.entries[inc.start[i] as usize..inc.start[i + 1] as usize] {
                        let o = &out[(e >> 1) as usize];
                        let side = (e & 1) as usize;
                        fsum += o.f * ((2 * side) as f64 - 1.0);
                        msum += o.moment(side);
                    }
                }
                fs[k] = fsum;
                ms[k] = msum;
            }
            // 5b. wall forces, wall after wall (candidates are ascending).
            for w in walls {
                let cand = &w.candidates;
                let lo = cand.partition_point(|&i| (i as usize) < i0);
                let hi = lo + cand[lo..].partition_point(|&i| (i as usize) < i0 + len);
                for (&i, &f) in cand[lo..hi].iter().zip(&w.cand_force[lo..hi]) {
                    if f != 0.0 {
                        let k = i as usize - i0;
                        let dir = w.gap(xs[k], 0.0).1;
                        fs[k] += dir * f;
                    }
                }
            }
            // 6 and 7. body forces and gravity, damping and motion.
            let mut r = MotionReport {
                max_disp2: 0.0,
                bad: None,
            };
            for k in 0..len {
                let i = i0 + k;
                let (x, v, w) = (&mut xs[k], &mut vs[k], &mut ws[k]);
                let f = fs[k] + (body_force[i] + g * true_mass[i]);
                fs[k] = f;
                let m = ms[k];
                let fd = f - f.abs() * sign(*v) * alpha;
                let md = m - m.abs() * sign(*w) * alpha;
                *v += fd * (dt / mass[i]);
                *w += md * (dt / inertia[i]);
                *x += *v * dt;
                let s2 = v.length_squared();
                if s2.is_nan() || s2 > vmax2 || !x.is_finite() || !w.is_finite() {
                    r.bad = Some(r.bad.map_or(i, |b| b.min(i)));
                }
                r.max_disp2 = r.max_disp2.max((*x - pos0[i]).length_squared());
            }
            r
        })
        .reduce(MotionReport::none, MotionReport::merge)
}
