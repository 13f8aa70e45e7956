//! The linear contact and parallel-bond kernels, vectorised across pairs and bonds.
//!
//! A pair at a time leaves the vector units idle (about 110 flops per listed pair, 250 per
//! bond). Here pairs and bonds are processed in blocks of [`LANES`]: a branch-free loop over
//! the lanes does the arithmetic, which LLVM turns into 4- or 8-wide vector code, and a
//! scatter loop writes the new history and the per-pair outputs. The contact lanes read the
//! balls' arrays directly (LLVM gathers them); the bond lanes first copy each bond's own
//! record into lane arrays (structure of arrays), without which the AVX2 build stays scalar.
//!
//! The laws are not written here: each lane calls the one branch-free source of each
//! (`contact::geometry`, `contact::linear_law`,
//! `bond::parallel_bond`), inlined, without fused multiply-adds; branches become
//! selects of values computed either way. IEEE-754 `+ − × ÷ sqrt` are correctly rounded in
//! vector form too, so every lane is bitwise equal to a pair computed alone, and results do
//! not depend on the instruction set the CPU offers (checked by unit tests below and by the
//! golden file). The vector instruction set is picked at run time (AVX-512, AVX2, else the
//! baseline SSE2 build).

use glam::DVec3;

use super::bond::{parallel_bond, Bond, BondState};
use super::contact::{cross, geometry, linear_law, series, t3, Geometry, T3};
use super::neighbours::{Pair, PairOut};
use super::particles::Particles;

/// Pairs per block.
pub const LANES: usize = 8;

type V = [f64; LANES];

/// Outputs of one block.
#[derive(Default)]
struct Out {
    fs: [V; 3],
    f: [V; 3],
    ta: [V; 3],
    tb: [V; 3],
    touch: [u64; LANES],
}

/// Stores `v` in lane `l` of `dst`, or zero when `keep` is false.
#[inline(always)]
fn put(dst: &mut [V; 3], l: usize, v: T3, keep: bool) {
    let z = |x: f64| if keep { x } else { 0.0 };
    dst[0][l] = z(v.0);
    dst[1][l] = z(v.1);
    dst[2][l] = z(v.2);
}

/// The number of balls, after checking that every array [`lane_geometry`] reads has that
/// length (so an index below it is in bounds for all of them).
#[inline(always)]
fn geometry_len(p: &Particles) -> usize {
    let n = p.len();
    assert!(p.pos.len() == n && p.vel.len() == n && p.omega.len() == n && p.radius.len() == n);
    n
}

/// # Safety
/// `a` and `b` are below [`geometry_len`]`(p)`.
#[inline(always)]
unsafe fn lane_geometry(p: &Particles, a: usize, b: usize) -> Geometry {
    let (pa, pb) = (&*p.pos.as_ptr().add(a), &*p.pos.as_ptr().add(b));
    let (ra, rb) = (*p.radius.as_ptr().add(a), *p.radius.as_ptr().add(b));
    let (va, vb) = (&*p.vel.as_ptr().add(a), &*p.vel.as_ptr().add(b));
    let (wa, wb) = (&*p.omega.as_ptr().add(a), &*p.omega.as_ptr().add(b));
    geometry(
        (pa.x, pa.y, pa.z),
        (pb.x, pb.y, pb.z),
        ra,
        rb,
        (va.x, va.y, va.z),
        (vb.x, vb.y, vb.z),
        (wa.x, wa.y, wa.z),
        (wb.x, wb.y, wb.z),
    )
}

/// The branch-free lane loop (no viscous dashpots: the caller uses the scalar path then).
/// Inputs are read straight from the particle arrays (the compiler emits vector gathers;
/// copying them into lane arrays first stalls on store forwarding).
///
/// # Safety
/// Every `ia[l]`, `ib[l]` is below `p.len()`, `kk` has [`LANES`] entries and `qs` points
/// to at least `max(kk) + 1` pairs.
#[inline(always)]
unsafe fn lanes(
    p: &Particles,
    ia: &[usize; LANES],
    ib: &[usize; LANES],
    qs: *const Pair,
    kk: &[usize],
    o: &mut Out,
    dt: f64,
) {
    let knp = p.kn.as_ptr();
    let ksp = p.ks.as_ptr();
    let fric = p.friction.as_ptr();
    for l in 0..LANES {
        let (a, b) = (ia[l], ib[l]);
        let g = lane_geometry(p, a, b);
        let touch = !(g.dist2 >= g.rsum * g.rsum || g.dist2 == 0.0);
        let kn = series(*knp.add(a), *knp.add(b));
        let ks = series(*ksp.add(a), *ksp.add(b));
        let mu = (*fric.add(a)).min(*fric.add(b));
        let q = &*qs.add(kk[l]);
        let st = linear_law(kn, ks, mu, g.n, g.overlap, g.vs, t3(q.fs), dt);
        let (sx, sy, sz) = st.fs;
        let (fx, fy, fz) = st.f;
        // ta = ca × (−f), tb = cb × f
        put(&mut o.fs, l, (sx, sy, sz), touch);
        put(&mut o.f, l, (fx, fy, fz), touch);
        put(&mut o.ta, l, cross(g.ca, (-fx, -fy, -fz)), touch);
        put(&mut o.tb, l, cross(g.cb, (fx, fy, fz)), touch);
        o.touch[l] = touch as u64;
    }
}

#[inline(always)]
fn get(v: &[V; 3], l: usize) -> DVec3 {
    DVec3::new(v[0][l], v[1][l], v[2][l])
}

/// Processes `pairs` (any length) in blocks of [`LANES`]; the last block is padded with
/// copies of its first pair, whose results are dropped.
///
/// (Compacting the touching pairs first was tried and was slower: three in four listed
/// pairs touch in a dense packing, and the screening pass costs more than it saves.)
#[inline(always)]
fn blocks(p: &Particles, pairs: &mut [Pair], out: &mut [PairOut], dt: f64) -> usize {
    let n = geometry_len(p);
    assert!(
        p.kn.len() == n && p.ks.len() == n && p.friction.len() == n && pairs.len() == out.len()
    );
    const ID: [usize; LANES] = {
        let mut a = [0; LANES];
        let mut l = 0;
        while l < LANES {
            a[l] = l;
            l += 1;
        }
        a
    };
    let mut ia = [0usize; LANES];
    let mut ib = [0usize; LANES];
    let mut kk = ID;
    let mut res = Out::default();
    let mut touching = 0usize;
    for (qs, os) in pairs.chunks_mut(LANES).zip(out.chunks_mut(LANES)) {
        let m = qs.len();
        for l in 0..LANES {
            let q = &qs[if l < m { l } else { 0 }];
            let (a, b) = (q.a as usize, q.b as usize);
            assert!(a < n && b < n);
            ia[l] = a;
            ib[l] = b;
            if m < LANES {
                kk[l] = if l < m { l } else { 0 };
            }
        }
        // SAFETY: ball indices checked just above; `kk` indexes `qs`.
        unsafe { lanes(p, &ia, &ib, qs.as_ptr(), &kk, &mut res, dt) };
        for (l, (q, o)) in qs.iter_mut().zip(os.iter_mut()).enumerate() {
            q.fs = get(&res.fs, l);
            *o = PairOut {
                f: get(&res.f, l),
                ta: get(&res.ta, l),
                tb: get(&res.tb, l),
            };
            touching += res.touch[l] as usize;
        }
    }
    touching
}

/// Defines `pub fn $name`, which runs `$imp` compiled for AVX-512 or AVX2 when the CPU has
/// them (checked at run time), else the baseline build. The results are the same on every
/// path (IEEE `+ − × ÷ sqrt`, no fused multiply-adds).
macro_rules! simd_dispatch {
    ($(#[$m:meta])* pub fn $name:ident($($arg:ident: $ty:ty),*) -> $ret:ty => $imp:ident) => {
        $(#[$m])*
        pub fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,avx")]
                unsafe fn avx512($($arg: $ty),*) -> $ret {
                    $imp($($arg),*)
                }
                #[target_feature(enable = "avx2,avx")]
                unsafe fn avx2($($arg: $ty),*) -> $ret {
                    $imp($($arg),*)
                }
                if std::is_x86_feature_detected!("avx512f")
                    && std::is_x86_feature_detected!("avx512dq")
                    && std::is_x86_feature_detected!("avx512vl")
                {
                    // SAFETY: the CPU supports the enabled features (checked just above).
                    return unsafe { avx512($($arg),*) };
                }
                if std::is_x86_feature_detected!("avx2") {
                    // SAFETY: as above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $imp($($arg),*)
        }
    };
}

simd_dispatch! {
    /// Linear contact forces of `pairs`, without viscous dashpots. Returns the number of
    /// touching pairs.
    pub fn linear_blocks(p: &Particles, pairs: &mut [Pair], out: &mut [PairOut], dt: f64) -> usize
        => blocks
}

/// Outputs of one block of bonds: the updated bond state and the per-bond outputs.
#[derive(Default)]
struct BondOutLanes {
    fn_: V,
    fs: [V; 3],
    mt: [V; 3],
    mb: [V; 3],
    f: [V; 3],
    ta: [V; 3],
    tb: [V; 3],
    /// 1 when the bond was intact with distinct centres, so its state is written back.
    live: [u64; LANES],
    /// New state of a live bond, as its byte (`BondState as u8`): 64-bit lanes like the
    /// rest, which made the bond stage about 10 % faster on AVX2 than byte-wide flags.
    state: [u64; LANES],
}

/// One block of bonds' own state, lane by lane (structure of arrays): the lane loop then
/// reads it with whole-vector loads, which AVX2 needs to vectorise it (gathered from the
/// bonds' 136-byte records, the loop stayed scalar there).
#[derive(Default)]
struct BondInLanes {
    radius: V,
    kn: V,
    ks: V,
    sigma_c: V,
    tau_c: V,
    fn_: V,
    fs: [V; 3],
    mt: [V; 3],
    mb: [V; 3],
    /// 1 for an intact bond.
    intact: [u64; LANES],
}

impl BondInLanes {
    /// Copies bond `q` into lane `l`.
    #[inline(always)]
    fn load(&mut self, l: usize, q: &Bond) {
        self.radius[l] = q.radius;
        self.kn[l] = q.kn;
        self.ks[l] = q.ks;
        self.sigma_c[l] = q.sigma_c;
        self.tau_c[l] = q.tau_c;
        self.fn_[l] = q.fn_;
        for (k, (fs, (mt, mb))) in self
            .fs
            .iter_mut()
            .zip(self.mt.iter_mut().zip(self.mb.iter_mut()))
            .enumerate()
        {
            fs[l] = q.fs[k];
            mt[l] = q.mt[k];
            mb[l] = q.mb[k];
        }
        self.intact[l] = (q.state == BondState::Intact) as u64;
    }

    /// Lane `l` as a bond (the ball indices are not used by the law).
    #[inline(always)]
    fn bond(&self, l: usize) -> Bond {
        Bond {
            a: 0,
            b: 0,
            radius: self.radius[l],
            kn: self.kn[l],
            ks: self.ks[l],
            sigma_c: self.sigma_c[l],
            tau_c: self.tau_c[l],
            fn_: self.fn_[l],
            fs: get(&self.fs, l),
            mt: get(&self.mt, l),
            mb: get(&self.mb, l),
            state: BondState::Intact,
        }
    }
}

/// The branch-free lane loop of the parallel bond: [`super::contact::geometry`], then
/// [`super::bond::parallel_bond`] and the moments about each centre. Lanes of bonds that are
/// not intact or whose centres coincide compute garbage that the caller drops (`live` 0).
///
/// # Safety
/// Every `ia[l]`, `ib[l]` is below `p.len()`.
#[inline(always)]
unsafe fn bond_lanes(
    p: &Particles,
    ia: &[usize; LANES],
    ib: &[usize; LANES],
    bi: &BondInLanes,
    o: &mut BondOutLanes,
    dt: f64,
) {
    for l in 0..LANES {
        let (a, b) = (ia[l], ib[l]);
        let q = bi.bond(l);
        let g = lane_geometry(p, a, b);
        let live = bi.intact[l] != 0 && g.dist != 0.0;
        let st = parallel_bond(&q, g.n, g.vn, g.vs, g.dw, dt);
        let (fn_, state) = (st.fn_, st.state as u8 as u64);
        let (fsx, fsy, fsz) = st.fs;
        let (mtx, mty, mtz) = st.mt;
        let (mbx, mby, mbz) = st.mb;
        let (fx, fy, fz) = st.f;
        let (mx, my, mz) = st.m;
        // the moments about each centre
        let ta = cross(g.ca, (-fx, -fy, -fz));
        let tb = cross(g.cb, (fx, fy, fz));
        let carry = live && state == BondState::Intact as u64;
        o.fn_[l] = fn_;
        put(&mut o.fs, l, (fsx, fsy, fsz), true);
        put(&mut o.mt, l, (mtx, mty, mtz), true);
        put(&mut o.mb, l, (mbx, mby, mbz), true);
        put(&mut o.f, l, (fx, fy, fz), carry);
        put(&mut o.ta, l, (ta.0 - mx, ta.1 - my, ta.2 - mz), carry);
        put(&mut o.tb, l, (tb.0 + mx, tb.1 + my, tb.2 + mz), carry);
        o.live[l] = live as u64;
        o.state[l] = state;
    }
}

/// Processes `bonds` in blocks of [`LANES`] (the last padded with copies of its first bond,
/// whose results are dropped). Returns how many broke.
#[inline(always)]
fn bond_blocks_impl(p: &Particles, bonds: &mut [Bond], out: &mut [PairOut], dt: f64) -> usize {
    let n = geometry_len(p);
    assert!(bonds.len() == out.len());
    let mut ia = [0usize; LANES];
    let mut ib = [0usize; LANES];
    let mut bi = BondInLanes::default();
    let mut res = BondOutLanes::default();
    let mut broke = 0usize;
    for (bs, os) in bonds.chunks_mut(LANES).zip(out.chunks_mut(LANES)) {
        let m = bs.len();
        for l in 0..LANES {
            let q = &bs[if l < m { l } else { 0 }];
            let (a, b) = (q.a as usize, q.b as usize);
            assert!(a < n && b < n);
            ia[l] = a;
            ib[l] = b;
            bi.load(l, q);
        }
        // SAFETY: ball indices checked just above.
        unsafe { bond_lanes(p, &ia, &ib, &bi, &mut res, dt) };
        for (l, (q, o)) in bs.iter_mut().zip(os.iter_mut()).enumerate() {
            *o = PairOut {
                f: get(&res.f, l),
                ta: get(&res.ta, l),
                tb: get(&res.tb, l),
            };
            if res.live[l] != 0 {
                q.fn_ = res.fn_[l];
                q.fs = get(&res.fs, l);
                q.mt = get(&res.mt, l);
                q.mb = get(&res.mb, l);
                q.state = BondState::try_from(res.state[l] as u8)
                    .expect("parallel_bond gives a state byte");
                broke += (res.state[l] != 0) as usize;
            }
        }
    }
    broke
}

simd_dispatch! {
    /// Parallel-bond forces and moments of `bonds` (docs/physics.md §2.2–2.3), vectorised across bonds
    /// and bitwise equal to the scalar `bond_pair` of `step.rs`: a bond that is not intact, or
    /// whose centres coincide, is left as it is with zero outputs; one that breaks keeps its
    /// last state with its new `state` and zero outputs. Returns how many broke.
    pub fn bond_blocks(p: &Particles, bonds: &mut [Bond], out: &mut [PairOut], dt: f64) -> usize
        => bond_blocks_impl
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::contact::{linear_force, pair_geometry, LinearParams};
    use rand::{Rng, SeedableRng};

    /// `n` balls at random in a 3 mm cube with random velocities and spins; `props` gives
    /// each ball's (kn, ks, friction).
    fn random_balls(
        rng: &mut rand_pcg::Pcg64,
        n: usize,
        props: impl Fn(&mut rand_pcg::Pcg64, usize) -> (f64, f64, f64),
    ) -> Particles {
        let mut p = Particles::default();
        for i in 0..n {
            let x = DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 3e-3;
            let r = rng.gen_range(0.4e-3..1.3e-3);
            let (kn, ks, mu) = props(rng, i);
            p.push(i as u64, x, r, 2650.0, kn, ks, mu);
            p.vel[i] = DVec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5;
            p.omega[i] = (DVec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5) * 100.0;
        }
        p
    }

    /// Every lane equals the scalar path bit for bit, on every instruction set.
    #[test]
    fn lanes_equal_scalar_bitwise() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let n = 64;
        let mut p = random_balls(&mut rng, n, |rng, i| {
            let mu = if i % 7 == 0 { 0.0 } else { rng.gen() };
            (rng.gen_range(1e5..1e7), rng.gen_range(0.0..1e6), mu)
        });
        p.pos[5] = p.pos[4]; // coincident centres
        let mut pairs = Vec::new();
        for a in 0..n as u32 {
            for b in a + 1..n as u32 {
                let fs = match (a + b) % 3 {
                    0 => DVec3::ZERO,
                    1 => DVec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5,
                    _ => (DVec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5) * 1e3,
                };
                pairs.push(Pair { a, b, fs });
            }
        }
        let dt = 1e-6;
        let mut expect = pairs.clone();
        let mut expect_out = vec![PairOut::default(); pairs.len()];
        let mut expect_touch = 0;
        for (q, o) in expect.iter_mut().zip(expect_out.iter_mut()) {
            let (a, b) = (q.a as usize, q.b as usize);
            let d = p.pos[b] - p.pos[a];
            let dist2 = d.length_squared();
            let rsum = p.radius[a] + p.radius[b];
            if dist2 >= rsum * rsum || dist2 == 0.0 {
                q.fs = DVec3::ZERO;
                continue;
            }
            expect_touch += 1;
            let g = pair_geometry(
                p.pos[a],
                p.pos[b],
                p.radius[a],
                p.radius[b],
                p.vel[a],
                p.vel[b],
                p.omega[a],
                p.omega[b],
            );
            let lp = LinearParams {
                kn: series(p.kn[a], p.kn[b]),
                ks: series(p.ks[a], p.ks[b]),
                mu: p.friction[a].min(p.friction[b]),
                cn: 0.0,
                cs: 0.0,
            };
            let f = linear_force(&mut q.fs, &g, &lp, dt);
            *o = PairOut {
                f,
                ta: (g.point - p.pos[a]).cross(-f),
                tb: (g.point - p.pos[b]).cross(f),
            };
        }
        assert!(expect_touch > 50, "too few contacts: {expect_touch}");
        let check = |got: &[Pair], got_out: &[PairOut], what: &str| {
            for k in 0..got.len() {
                let same = |x: DVec3, y: DVec3| {
                    x.to_array().map(f64::to_bits) == y.to_array().map(f64::to_bits)
                };
                assert!(same(got[k].fs, expect[k].fs), "{what}: fs of pair {k}");
                assert!(same(got_out[k].f, expect_out[k].f), "{what}: f of pair {k}");
                assert!(
                    same(got_out[k].ta, expect_out[k].ta),
                    "{what}: ta of pair {k}"
                );
                assert!(
                    same(got_out[k].tb, expect_out[k].tb),
                    "{what}: tb of pair {k}"
                );
            }
        };
        let mut got = pairs.clone();
        let mut got_out = vec![PairOut::default(); pairs.len()];
        assert_eq!(linear_blocks(&p, &mut got, &mut got_out, dt), expect_touch);
        check(&got, &got_out, "dispatched");
        let mut got = pairs.clone();
        let mut got_out = vec![PairOut::default(); pairs.len()];
        assert_eq!(blocks(&p, &mut got, &mut got_out, dt), expect_touch);
        check(&got, &got_out, "baseline");
    }

    /// Every lane of the bond kernel equals the scalar bond path bit for bit: intact bonds
    /// that hold, break in tension or in shear, bonds already broken, coincident centres and
    /// a last, partial block.
    #[test]
    fn bond_lanes_equal_scalar_bitwise() {
        use crate::dem::bond::{Bond, BondState};
        use crate::dem::step::bond_pair;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        let n = 48;
        let mut p = random_balls(&mut rng, n, |_, _| (1e6, 4e5, 0.5));
        p.pos[7] = p.pos[6]; // coincident centres
        let v3 = |rng: &mut rand_pcg::Pcg64, s: f64| {
            (DVec3::new(rng.gen(), rng.gen(), rng.gen()) - 0.5) * s
        };
        let mut bonds = Vec::new();
        for k in 0..n * 4 + 3 {
            let a = (k % n) as u32;
            let b = ((k * 7 + 1) % n) as u32;
            if a == b {
                continue;
            }
            // Strengths from far above to far below the stresses, so that some bonds hold,
            // some break in tension and some in shear.
            let strength = 10f64.powf(rng.gen_range(3.0..9.0));
            bonds.push(Bond {
                a: a.min(b),
                b: a.max(b),
                radius: rng.gen_range(0.2e-3..0.8e-3),
                kn: rng.gen_range(1e12..1e14),
                ks: rng.gen_range(1e11..1e13),
                sigma_c: strength,
                tau_c: strength * rng.gen_range(0.2..3.0),
                fn_: rng.gen_range(-1.0..1.0),
                fs: if k % 5 == 0 {
                    DVec3::ZERO
                } else {
                    v3(&mut rng, 1.0)
                },
                mt: v3(&mut rng, 1e-4),
                mb: if k % 6 == 0 {
                    DVec3::ZERO
                } else {
                    v3(&mut rng, 1e-4)
                },
                state: if k % 11 == 0 {
                    BondState::Gone
                } else {
                    BondState::Intact
                },
            });
        }
        let dt = 1e-6;
        let mut expect = bonds.clone();
        let mut expect_out = vec![PairOut::default(); bonds.len()];
        let mut expect_broke = 0;
        for (bd, o) in expect.iter_mut().zip(expect_out.iter_mut()) {
            expect_broke += bond_pair(&p, bd, o, dt);
        }
        let count = |s: BondState| expect.iter().filter(|b| b.state == s).count();
        assert!(
            count(BondState::BrokeTension) > 5
                && count(BondState::BrokeShear) > 5
                && count(BondState::Intact) > 20,
            "not every path is exercised: {} tension, {} shear, {} intact",
            count(BondState::BrokeTension),
            count(BondState::BrokeShear),
            count(BondState::Intact)
        );
        let bits = |x: DVec3| x.to_array().map(f64::to_bits);
        let check = |got: &[Bond], got_out: &[PairOut], what: &str| {
            for k in 0..got.len() {
                let (g, e) = (&got[k], &expect[k]);
                assert_eq!(g.state, e.state, "{what}: state of bond {k}");
                assert_eq!(g.fn_.to_bits(), e.fn_.to_bits(), "{what}: fn of bond {k}");
                assert_eq!(bits(g.fs), bits(e.fs), "{what}: fs of bond {k}");
                assert_eq!(bits(g.mt), bits(e.mt), "{what}: mt of bond {k}");
                assert_eq!(bits(g.mb), bits(e.mb), "{what}: mb of bond {k}");
                let (go, eo) = (&got_out[k], &expect_out[k]);
                assert_eq!(bits(go.f), bits(eo.f), "{what}: f of bond {k}");
                assert_eq!(bits(go.ta), bits(eo.ta), "{what}: ta of bond {k}");
                assert_eq!(bits(go.tb), bits(eo.tb), "{what}: tb of bond {k}");
            }
        };
        let mut got = bonds.clone();
        let mut got_out = vec![PairOut::default(); bonds.len()];
        assert_eq!(bond_blocks(&p, &mut got, &mut got_out, dt), expect_broke);
        check(&got, &got_out, "dispatched");
        let mut got = bonds.clone();
        let mut got_out = vec![PairOut::default(); bonds.len()];
        assert_eq!(
            bond_blocks_impl(&p, &mut got, &mut got_out, dt),
            expect_broke
        );
        check(&got, &got_out, "baseline");
        assert_ne!(bonds.len() % LANES, 0, "the last block should be partial");
    }
}
