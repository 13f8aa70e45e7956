//! The stepping benchmark behind `sanding bench`: steady stepping of a
//! dense packing, without and with parallel bonds, timed per stage.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::time::Instant;

use glam::DVec3;
use serde::Serialize;

use crate::dem::{
    box_walls, BallMaterial, BondMaterial, DemError, DemParams, Simulation, Stiffness,
};
use crate::specimen::packing::{grow_in_box, GrowParams};

/// Contact model of the benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchModel {
    /// Table 2 micro-properties (PFC4 stiffness from E_c = 7 GPa, μ = 1.5), time step from
    /// the critical step.
    Table2,
    /// the benchmark LIGGGHTS input (`bench/`)'s model: kn = 1e6 N/m, kt = 0.5e6 N/m, μ = 0.5, walls
    /// kn = 1e6 N/m, Δt = 1e-7 s. Use it on the benchmark packing (`bench/`), whose overlaps are large.
    Liggghts,
}

impl BenchModel {
    pub fn material(&self) -> BallMaterial {
        match self {
            BenchModel::Table2 => BallMaterial::default(),
            BenchModel::Liggghts => BallMaterial {
                density: 2650.0,
                stiffness: Stiffness::Direct { kn: 1e6, ks: 0.5e6 },
                friction: 0.5,
            },
        }
    }
}

/// One benchmark case's figures (the keys of `sanding bench --json`).
#[derive(Clone, Debug, Serialize)]
pub struct BenchResult {
    pub case: String,
    pub threads: usize,
    pub particles: usize,
    pub contacts_start: usize,
    pub contacts: usize,
    /// Listed neighbour pairs (within the skin) at the end.
    pub pairs: usize,
    pub bonds_start: usize,
    pub bonds: usize,
    pub steps: u64,
    pub dt: f64,
    pub seconds_per_step: f64,
    pub particle_steps_per_s: f64,
    pub stage_seconds: std::collections::BTreeMap<String, f64>,
    pub rebuilds: u64,
    /// CPU time (user + system, all threads) per step, from `/proc/self/stat` (Linux);
    /// unlike `seconds_per_step` it hardly changes when other jobs share the cores.
    pub cpu_seconds_per_step: Option<f64>,
    pub state_hash: String,
}

/// CPU time of this process so far (s), from `/proc/self/stat`; `None` off Linux.
pub fn process_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    // USER_HZ is 100 on every Linux configuration in use.
    Some((utime + stime) / 100.0)
}

/// Reads whitespace-separated `x y z radius` lines in metres (`#` starts a comment);
/// a `.gz` file is decompressed.
pub fn read_packing(path: &Path) -> Result<Vec<(DVec3, f64)>, DemError> {
    let file = std::fs::File::open(path)
        .map_err(|e| DemError::Format(format!("cannot open packing {}: {e}", path.display())))?;
    let reader: Box<dyn Read> = if path.extension().is_some_and(|e| e == "gz") {
        Box::new(flate2::read::GzDecoder::new(file))
    } else {
        Box::new(file)
    };
    let mut out = Vec::new();
    for (k, line) in BufReader::new(reader).lines().enumerate() {
        let line = line.map_err(|e| DemError::Format(format!("{}: {e}", path.display())))?;
        let body = line.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let v: Vec<f64> = body
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| {
                DemError::Format(format!("{} line {}: {e}: {line:?}", path.display(), k + 1))
            })?;
        if v.len() != 4 {
            return Err(DemError::Format(format!(
                "{} line {}: expected 4 numbers `x y z radius`, got {}",
                path.display(),
                k + 1,
                v.len()
            )));
        }
        out.push((DVec3::new(v[0], v[1], v[2]), v[3]));
    }
    Ok(out)
}

/// A packing scaled by [`tile_packing`].
#[derive(Debug, Clone, PartialEq)]
pub struct Tiled {
    /// Centre and radius of each ball.
    pub balls: Vec<(DVec3, f64)>,
    /// For each ball, the index of the input ball it copies.
    pub source: Vec<usize>,
    /// The new wall box `(lo, hi)`; `lo` is the old one's.
    pub bounds: (DVec3, DVec3),
}

/// A packing scaled for the cost-against-size curve: along each axis a whole
/// factor `n` ≥ 1 puts `n` copies of the packing side by side, a factor in (0, 1) keeps the
/// balls wholly inside the first fraction of the box. `bounds` is the packing's wall box;
/// copies are spaced by the extent of the balls themselves (which may reach past the walls
/// they were pressed against), so that balls meet at the seams as they meet the walls, and the
/// new wall box spans the copies. Returns the balls and the new wall box. Every copy has the
/// local structure of the original, so the cost per ball should not depend on the factor,
/// unlike generated packings, which settle differently at different sizes.
pub fn tile_packing(
    balls: &[(DVec3, f64)],
    bounds: (DVec3, DVec3),
    factors: [f64; 3],
) -> Result<Tiled, String> {
    let (lo, hi) = bounds;
    let (blo, bhi) = bounding_box(balls);
    let period = (bhi - blo).max(hi - lo);
    let mut copies = [1usize; 3];
    let mut new_hi = hi;
    for k in 0..3 {
        let f = factors[k];
        if (1.0..=100.0).contains(&f) && f.fract() == 0.0 {
            copies[k] = f as usize;
            new_hi[k] = hi[k] + (f - 1.0) * period[k];
        } else if f > 0.0 && f < 1.0 {
            new_hi[k] = lo[k] + f * (hi[k] - lo[k]);
        } else {
            return Err(format!(
                "tile factor {} (axis {}) must be a whole number of copies from 1 to 100 or a \
                 fraction in (0, 1) to crop",
                f,
                ["x", "y", "z"][k]
            ));
        }
    }
    let kept: Vec<usize> = (0..balls.len())
        .filter(|&k| {
            let (x, r) = balls[k];
            (0..3).all(|a| factors[a] >= 1.0 || x[a] + r <= new_hi[a])
        })
        .collect();
    if kept.is_empty() {
        return Err("tile factors crop away every ball".to_string());
    }
    let n = kept.len() * copies.iter().product::<usize>();
    let mut t = Tiled {
        balls: Vec::with_capacity(n),
        source: Vec::with_capacity(n),
        bounds: (lo, new_hi),
    };
    for i in 0..copies[0] {
        for j in 0..copies[1] {
            for l in 0..copies[2] {
                let shift = DVec3::new(i as f64, j as f64, l as f64) * period;
                for &k in &kept {
                    t.balls.push((balls[k].0 + shift, balls[k].1));
                    t.source.push(k);
                }
            }
        }
    }
    Ok(t)
}

/// The box the balls of a packing fill (sphere extents).
pub fn bounding_box(balls: &[(DVec3, f64)]) -> (DVec3, DVec3) {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for &(x, r) in balls {
        lo = lo.min(x - r);
        hi = hi.max(x + r);
    }
    (lo, hi)
}

/// Builds the benchmark specimen: the given packing (with walls at `bounds`, or at its
/// bounding box), or a generated one of `particles` balls.
pub fn prepare(
    packing: Option<&[(DVec3, f64)]>,
    bounds: Option<(DVec3, DVec3)>,
    particles: usize,
    model: BenchModel,
    seed: u64,
) -> Result<Simulation, DemError> {
    let mat = model.material();
    let params = DemParams::default();
    let mut sim = match packing {
        Some(balls) => {
            let mut sim = Simulation::new(params, seed)?;
            for &(x, r) in balls {
                sim.add_ball(x, r, &mat)?;
            }
            let (lo, hi) = bounds.unwrap_or_else(|| bounding_box(balls));
            let kw = match model {
                BenchModel::Liggghts => 1e6,
                BenchModel::Table2 => mat.stiffness.ball(0.85e-3).0,
            };
            for w in box_walls(lo, hi, kw)? {
                sim.add_wall(w);
            }
            sim.reorder_spatially();
            sim
        }
        None => grow_in_box(&GrowParams::bench(particles, seed), &mat, params)?,
    };
    match model {
        BenchModel::Liggghts => sim.set_timestep(1e-7)?,
        BenchModel::Table2 => {
            sim.update_timestep();
        }
    }
    Ok(sim)
}

/// Runs one case on a copy of `base`: `warmup` untimed steps, then `steps` timed ones, on
/// the fused or (`split_stages`) the split path of stages 5–7.
pub fn run_case(
    base: &Simulation,
    bonded: bool,
    warmup: u64,
    steps: u64,
    split_stages: bool,
) -> Result<BenchResult, DemError> {
    let mut sim = base.clone();
    sim.split_stages = split_stages;
    if bonded {
        sim.bond_random_contacts(0.3, (1e-3, 1.0), 1e-9, &BondMaterial::default())?;
        let crit = sim.critical_timestep() * sim.params.timestep_safety;
        if crit < sim.dt() {
            sim.set_timestep(crit)?;
        }
    }
    sim.run(warmup)?;
    let contacts_start = sim.contact_count();
    let bonds_start = sim.intact_bond_count();
    sim.times = Default::default();
    let rebuilds0 = sim.rebuilds();
    let cpu0 = process_cpu_seconds();
    let t0 = Instant::now();
    sim.run(steps)?;
    let wall = t0.elapsed().as_secs_f64();
    let cpu = process_cpu_seconds()
        .zip(cpu0)
        .map(|(b, a)| (b - a) / steps.max(1) as f64);
    let n = sim.particles.len();
    Ok(BenchResult {
        case: if bonded { "bonded" } else { "linear" }.into(),
        threads: rayon::current_num_threads(),
        particles: n,
        contacts_start,
        contacts: sim.contact_count(),
        pairs: sim.pairs().len(),
        bonds_start,
        bonds: sim.intact_bond_count(),
        steps,
        dt: sim.dt(),
        seconds_per_step: wall / steps.max(1) as f64,
        particle_steps_per_s: n as f64 * steps as f64 / wall,
        stage_seconds: sim
            .times
            .named()
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect(),
        rebuilds: sim.rebuilds() - rebuilds0,
        cpu_seconds_per_step: cpu,
        state_hash: format!("{:016x}", sim.state_hash()),
    })
}

/// What a LIGGGHTS run of the benchmark input measured.
#[derive(Clone, Debug, Serialize)]
pub struct LiggghtsResult {
    pub code: String,
    pub ranks: usize,
    pub particles: usize,
    pub steps: u64,
    pub warmup: u64,
    /// `Loop time` of the timed run (s).
    pub loop_seconds: f64,
    pub seconds_per_step: f64,
    pub particle_steps_per_s: f64,
    /// Ball–ball contacts at the end (the input's `v_ncont`), if printed.
    pub contacts: Option<f64>,
}

/// Finds an executable on `PATH`.
pub fn find_in_path(name: &str) -> Option<std::path::PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// How to get LIGGGHTS when it is missing.
pub const LIGGGHTS_HINT: &str = "LIGGGHTS is not installed (no `liggghts` and `mpirun` on PATH); \
install it with `apt-get install -y liggghts` (Debian/Ubuntu, LIGGGHTS-PUBLIC 3.8) to get the \
side-by-side figure";

/// The LIGGGHTS data file and input of the benchmark scaled as [`tile_packing`]
/// scales the packing (`sanding bench --tile ... --liggghts`): the atoms (`id type diameter
/// density x y z`) copied or cropped the same way, the box and every wall plane that stood at
/// the old upper bound moved to the new one.
fn tile_liggghts(data: &str, input: &str, f: [f64; 3]) -> Result<(String, String), DemError> {
    let bad = |m: &str| DemError::Format(format!("LIGGGHTS data file: {m}"));
    let mut lines = data.lines();
    let (mut lo, mut hi) = (DVec3::ZERO, DVec3::ZERO);
    let mut found = 0;
    for l in lines.by_ref() {
        let t: Vec<&str> = l.split_whitespace().collect();
        for (k, key) in ["xlo", "ylo", "zlo"].iter().enumerate() {
            if t.len() >= 4 && t[2] == *key {
                lo[k] = t[0].parse().map_err(|_| bad(l))?;
                hi[k] = t[1].parse().map_err(|_| bad(l))?;
                found += 1;
            }
        }
        if l.trim() == "Atoms" {
            break;
        }
    }
    if found != 3 {
        return Err(bad("no xlo/ylo/zlo box lines before `Atoms`"));
    }
    let mut atoms = Vec::new();
    let mut extra = Vec::new();
    for l in lines.filter(|l| !l.trim().is_empty()) {
        let t: Vec<f64> = l
            .split_whitespace()
            .map(|x| x.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad(l))?;
        if t.len() < 7 {
            return Err(bad(l));
        }
        atoms.push((DVec3::new(t[4], t[5], t[6]), 0.5 * t[2]));
        extra.push((t[1], t[3]));
    }
    let t = tile_packing(&atoms, (lo, hi), f).map_err(DemError::Format)?;
    let new_hi = t.bounds.1;
    let mut out =
        format!(
        "DEM benchmark dense packing, tiled {} x {} x {} (SI units)\n\n{} atoms\n2 atom types\n\n\
         {:e} {:e} xlo xhi\n{:e} {:e} ylo yhi\n{:e} {:e} zlo zhi\n\nAtoms\n\n",
        f[0], f[1], f[2], t.balls.len(), lo.x, new_hi.x, lo.y, new_hi.y, lo.z, new_hi.z
    );
    for (i, (&(x, r), &k)) in t.balls.iter().zip(&t.source).enumerate() {
        let (ty, rho) = extra[k];
        out.push_str(&format!(
            "{} {} {:e} {} {:e} {:e} {:e}\n",
            i + 1,
            ty,
            2.0 * r,
            rho,
            x.x,
            x.y,
            x.z
        ));
    }
    let script = input
        .lines()
        .map(|l| {
            let t: Vec<&str> = l.split_whitespace().collect();
            for (k, key) in ["xplane", "yplane", "zplane"].iter().enumerate() {
                if let Some(p) = t.iter().position(|w| w == key) {
                    if let Some(v) = t.get(p + 1).and_then(|v| v.parse::<f64>().ok()) {
                        if (v - hi[k]).abs() <= 1e-12 && new_hi[k] != hi[k] {
                            let mut t: Vec<String> = t.iter().map(|s| s.to_string()).collect();
                            t[p + 1] = format!("{:e}", new_hi[k]);
                            return t.join(" ");
                        }
                    }
                }
            }
            l.to_string()
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n";
    Ok((out, script))
}

/// Runs LIGGGHTS on the benchmark input (`dir` holds `liggghts-bench.in` and
/// `bench_liggghts.data.gz`, as the repository's `bench/` does) with `ranks` MPI ranks, `warmup`
/// untimed and `steps` timed steps, in a temporary folder that is removed afterwards.
/// `Ok(None)` when LIGGGHTS is not installed.
pub fn run_liggghts(
    dir: &Path,
    ranks: usize,
    warmup: u64,
    steps: u64,
    tile: Option<[f64; 3]>,
) -> Result<Option<LiggghtsResult>, DemError> {
    let (Some(liggghts), Some(mpirun)) = (find_in_path("liggghts"), find_in_path("mpirun")) else {
        return Ok(None);
    };
    let input = dir.join("liggghts-bench.in");
    let data = dir.join("bench_liggghts.data.gz");
    for f in [&input, &data] {
        if !f.is_file() {
            return Err(DemError::Format(format!(
                "LIGGGHTS input {} not found (pass --liggghts-input DIR)",
                f.display()
            )));
        }
    }
    let work = std::env::temp_dir().join(format!("sanding-liggghts-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    let result = (|| -> Result<LiggghtsResult, DemError> {
        let mut gz = flate2::read::GzDecoder::new(std::fs::File::open(&data)?);
        let mut text = String::new();
        gz.read_to_string(&mut text)?;
        let mut script = std::fs::read_to_string(&input)?;
        if let Some(f) = tile {
            (text, script) = tile_liggghts(&text, &script, f)?;
        }
        std::fs::write(work.join("bench_liggghts.data"), text)?;
        std::fs::write(work.join("liggghts-bench.in"), script)?;
        let out = std::process::Command::new(mpirun)
            .current_dir(&work)
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
            .args(["--allow-run-as-root", "--oversubscribe", "-np"])
            .arg(ranks.to_string())
            .arg(liggghts)
            .args(["-in", "liggghts-bench.in", "-var", "NSTEP"])
            .arg(steps.to_string())
            .args(["-var", "NWARM"])
            .arg(warmup.to_string())
            .args(["-log", "log.lammps"])
            .output()?;
        let log = std::fs::read_to_string(work.join("log.lammps")).unwrap_or_default();
        let loop_seconds = log
            .lines()
            .rfind(|l| l.starts_with("Loop time of"))
            .and_then(|l| l.split_whitespace().nth(3))
            .and_then(|t| t.parse::<f64>().ok())
            .ok_or_else(|| {
                DemError::Format(format!(
                    "LIGGGHTS run failed (exit {}): {}",
                    out.status,
                    String::from_utf8_lossy(&out.stderr)
                        .lines()
                        .chain(String::from_utf8_lossy(&out.stdout).lines())
                        .filter(|l| !l.trim().is_empty())
                        .take(5)
                        .collect::<Vec<_>>()
                        .join(" | ")
                ))
            })?;
        let mut contacts = None;
        let mut atoms = None;
        let mut timed = false;
        for l in log.lines() {
            if l.contains("TIMED_RUN_START") {
                timed = true;
            }
            let f: Vec<&str> = l.split_whitespace().collect();
            if timed && f.len() >= 5 && f[0].parse::<u64>().is_ok() {
                contacts = f[3].parse::<f64>().ok();
                atoms = f[1].parse::<usize>().ok();
            }
        }
        let particles = atoms.unwrap_or(50_000);
        Ok(LiggghtsResult {
            code: "liggghts".into(),
            ranks,
            particles,
            steps,
            warmup,
            loop_seconds,
            seconds_per_step: loop_seconds / steps.max(1) as f64,
            particle_steps_per_s: particles as f64 * steps as f64 / loop_seconds,
            contacts,
        })
    })();
    let _ = std::fs::remove_dir_all(&work);
    result.map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Copies keep every ball and shift by the balls' own extent; a fraction keeps only the
    /// balls wholly inside the cropped box; other factors are refused with the axis named.
    #[test]
    fn tile_packing_copies_and_crops() {
        // Two balls pressed 0.1 past the walls of the unit box.
        let balls = [
            (DVec3::new(0.4, 0.5, 0.5), 0.5),
            (DVec3::new(0.8, 0.5, 0.5), 0.3),
        ];
        let b = (DVec3::ZERO, DVec3::ONE);
        let Tiled {
            balls: t,
            source,
            bounds: (lo, hi),
        } = tile_packing(&balls, b, [3.0, 1.0, 2.0]).unwrap();
        assert_eq!(source, [0, 1].repeat(6));
        assert_eq!(t.len(), 12);
        // extent along x: −0.1 … 1.1, period 1.2; along z: 0 … 1, period 1.
        assert_eq!(lo, DVec3::ZERO);
        assert!((hi - DVec3::new(1.0 + 2.0 * 1.2, 1.0, 2.0)).length() < 1e-12);
        assert!(t
            .iter()
            .any(|&(x, _)| (x - DVec3::new(0.8 + 2.4, 0.5, 1.5)).length() < 1e-12));
        let c = tile_packing(&balls, b, [0.9, 1.0, 1.0]).unwrap();
        let (c, hi) = (c.balls, c.bounds.1);
        assert_eq!(c, vec![balls[0]]);
        assert!((hi.x - 0.9).abs() < 1e-12);
        for bad in [
            [2.5, 1.0, 1.0],
            [1.0, 0.0, 1.0],
            [1.0, 1.0, f64::NAN],
            [101.0, 1.0, 1.0],
        ] {
            let e = tile_packing(&balls, b, bad).unwrap_err();
            assert!(e.contains("whole number of copies"), "{e}");
        }
        let e = tile_packing(&balls, b, [0.1, 1.0, 1.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("every ball"), "{e}");
    }

    /// The LIGGGHTS data file is tiled as the packing is (same balls, same box), and the wall
    /// planes at the old upper bound move to the new one.
    #[test]
    fn tile_liggghts_matches_tile_packing() {
        let data = "title\n\n2 atoms\n2 atom types\n\n0 1 xlo xhi\n0 1 ylo yhi\n0 1 zlo zhi\n\n\
                    Atoms\n\n1 1 1.0 2650.0 0.4 0.5 0.5\n2 1 0.6 2650.0 0.8 0.5 0.5\n";
        let input = "fix a all wall/gran primitive type 2 xplane 0.0\n\
                     fix b all wall/gran primitive type 2 xplane 1\n\
                     fix c all wall/gran primitive type 2 yplane 1\nrun 10";
        let balls = [
            (DVec3::new(0.4, 0.5, 0.5), 0.5),
            (DVec3::new(0.8, 0.5, 0.5), 0.3),
        ];
        let f = [3.0, 0.9, 1.0];
        let tiled = tile_packing(&balls, (DVec3::ZERO, DVec3::ONE), f).unwrap();
        let (t, hi) = (tiled.balls, tiled.bounds.1);
        let (d, inp) = tile_liggghts(data, input, f).unwrap();
        assert!(d.contains(&format!("{} atoms", t.len())));
        let atoms: Vec<Vec<f64>> = d
            .split("Atoms")
            .nth(1)
            .unwrap()
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
            .collect();
        assert_eq!(atoms.len(), t.len());
        for (a, (x, r)) in atoms.iter().zip(&t) {
            assert_eq!((a[2], a[3]), (2.0 * r, 2650.0));
            assert_eq!(DVec3::new(a[4], a[5], a[6]), *x);
        }
        let planes: Vec<&str> = inp.lines().collect();
        assert!(planes[0].ends_with("xplane 0.0"));
        assert!(planes[1].ends_with(&format!("xplane {:e}", hi.x)));
        assert!(planes[2].ends_with(&format!("yplane {:e}", hi.y)));
        assert_eq!(planes[3], "run 10");
    }
}
