//! LIGGGHTS on the benchmark input, for the side-by-side figure of `sanding bench
//! --liggghts`: finding the binaries and the input, scaling the data file as the packing is
//! scaled, running `mpirun` in a temporary folder and reading the timing from its log.

use std::io::Read;
use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::Serialize;

use super::packing::tile_packing;
use super::BenchError;

/// The LIGGGHTS input script and data file in an input folder.
const INPUT: &str = "liggghts-bench.in";
const DATA: &str = "bench_liggghts.data.gz";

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
pub fn find_in_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// How to get LIGGGHTS when it is missing.
pub const LIGGGHTS_HINT: &str = "LIGGGHTS is not installed (no `liggghts` and `mpirun` on PATH); \
install it with `apt-get install -y liggghts` (Debian/Ubuntu, LIGGGHTS-PUBLIC 3.8) to get the \
side-by-side figure";

/// The folder holding the LIGGGHTS input: `explicit` if given, else the packing file's
/// folder if it holds the input, else the repository's `bench/` (`./bench` when run from a
/// clone, else the one in the source tree this library was built from).
pub fn input_dir(explicit: Option<&Path>, packing: Option<&Path>) -> PathBuf {
    if let Some(d) = explicit {
        return d.to_path_buf();
    }
    let holds_input = |d: &Path| d.join(INPUT).is_file();
    if let Some(d) = packing.and_then(|p| p.parent()).filter(|d| holds_input(d)) {
        return d.to_path_buf();
    }
    let here = PathBuf::from("bench");
    if holds_input(&here) {
        return here;
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("bench")
}

/// The LIGGGHTS data file and input of the benchmark scaled as [`tile_packing`]
/// scales the packing (`sanding bench --tile ... --liggghts`): the atoms (`id type diameter
/// density x y z`) copied or cropped the same way, the box and every wall plane that stood at
/// the old upper bound moved to the new one. `data_path` names the data file in errors.
fn tile_liggghts(
    data: &str,
    input: &str,
    f: [f64; 3],
    data_path: &Path,
) -> Result<(String, String), BenchError> {
    let bad = |k: usize, m: String| BenchError::LiggghtsInput {
        path: data_path.to_path_buf(),
        message: format!("line {}: {m}", k + 1),
    };
    let mut lines = data.lines().enumerate();
    let (mut lo, mut hi) = (DVec3::ZERO, DVec3::ZERO);
    let mut found = 0;
    let mut atoms_at = 0;
    for (k, l) in lines.by_ref() {
        let t: Vec<&str> = l.split_whitespace().collect();
        for (a, key) in ["xlo", "ylo", "zlo"].iter().enumerate() {
            if t.len() >= 4 && t[2] == *key {
                let num = |s: &str| s.parse::<f64>().map_err(|_| bad(k, format!("{l:?}")));
                lo[a] = num(t[0])?;
                hi[a] = num(t[1])?;
                found += 1;
            }
        }
        if l.trim() == "Atoms" {
            atoms_at = k;
            break;
        }
    }
    if found != 3 {
        return Err(bad(
            atoms_at,
            "no xlo/ylo/zlo box lines before `Atoms`".into(),
        ));
    }
    let mut atoms = Vec::new();
    let mut extra = Vec::new();
    for (k, l) in lines.filter(|(_, l)| !l.trim().is_empty()) {
        let t: Vec<f64> = l
            .split_whitespace()
            .map(|x| x.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad(k, format!("{l:?}")))?;
        if t.len() < 7 {
            return Err(bad(
                k,
                format!("expected `id type diameter density x y z`, got {l:?}"),
            ));
        }
        atoms.push((DVec3::new(t[4], t[5], t[6]), 0.5 * t[2]));
        extra.push((t[1], t[3]));
    }
    let t = tile_packing(&atoms, (lo, hi), f)?;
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

/// What the log of a run says: the timed run's `Loop time` (s), and from its last thermo
/// line the atoms and the contacts (`step atoms ke v_ncont v_z`).
#[derive(Debug, PartialEq)]
struct LogFigures {
    loop_seconds: f64,
    atoms: Option<usize>,
    contacts: Option<f64>,
}

fn parse_log(log: &str) -> Option<LogFigures> {
    let loop_seconds = log
        .lines()
        .rfind(|l| l.starts_with("Loop time of"))
        .and_then(|l| l.split_whitespace().nth(3))
        .and_then(|t| t.parse::<f64>().ok())?;
    let (mut atoms, mut contacts) = (None, None);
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
    Some(LogFigures {
        loop_seconds,
        atoms,
        contacts,
    })
}

/// A folder of this process under the system's temporary folder, removed when dropped.
struct WorkDir(PathBuf);

impl WorkDir {
    fn new() -> Result<Self, BenchError> {
        let p = std::env::temp_dir().join(format!("sanding-liggghts-{}", std::process::id()));
        std::fs::create_dir_all(&p).map_err(BenchError::io(&p))?;
        Ok(WorkDir(p))
    }
}

impl Drop for WorkDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs LIGGGHTS on the benchmark input (`dir` holds `liggghts-bench.in` and
/// `bench_liggghts.data.gz`, as the repository's `bench/` does) with `ranks` MPI ranks, `warmup`
/// untimed and `steps` timed steps, the data file scaled by `tile` as [`tile_packing`] scales
/// the packing, in a temporary folder that is removed afterwards.
/// `Ok(None)` when LIGGGHTS is not installed.
pub fn run_liggghts(
    dir: &Path,
    ranks: usize,
    warmup: u64,
    steps: u64,
    tile: Option<[f64; 3]>,
) -> Result<Option<LiggghtsResult>, BenchError> {
    let (Some(liggghts), Some(mpirun)) = (find_in_path("liggghts"), find_in_path("mpirun")) else {
        return Ok(None);
    };
    let input = dir.join(INPUT);
    let data = dir.join(DATA);
    for f in [&input, &data] {
        if !f.is_file() {
            return Err(BenchError::LiggghtsInput {
                path: f.clone(),
                message: "not found (pass --liggghts-input DIR)".into(),
            });
        }
    }
    let mut text = String::new();
    std::fs::File::open(&data)
        .map(flate2::read::GzDecoder::new)
        .and_then(|mut gz| gz.read_to_string(&mut text))
        .map_err(BenchError::io(&data))?;
    let mut script = std::fs::read_to_string(&input).map_err(BenchError::io(&input))?;
    if let Some(f) = tile {
        (text, script) = tile_liggghts(&text, &script, f, &data)?;
    }
    let work = WorkDir::new()?;
    for (name, body) in [("bench_liggghts.data", &text), (INPUT, &script)] {
        let p = work.0.join(name);
        std::fs::write(&p, body).map_err(BenchError::io(&p))?;
    }
    let out = std::process::Command::new(&mpirun)
        .current_dir(&work.0)
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .args(["--allow-run-as-root", "--oversubscribe", "-np"])
        .arg(ranks.to_string())
        .arg(liggghts)
        .args(["-in", INPUT, "-var", "NSTEP"])
        .arg(steps.to_string())
        .args(["-var", "NWARM"])
        .arg(warmup.to_string())
        .args(["-log", "log.lammps"])
        .output()
        .map_err(BenchError::io(&mpirun))?;
    let log = std::fs::read_to_string(work.0.join("log.lammps")).unwrap_or_default();
    let Some(fig) = parse_log(&log) else {
        return Err(BenchError::LiggghtsRun {
            status: out.status.to_string(),
            output: String::from_utf8_lossy(&out.stderr)
                .lines()
                .chain(String::from_utf8_lossy(&out.stdout).lines())
                .filter(|l| !l.trim().is_empty())
                .take(5)
                .collect::<Vec<_>>()
                .join(" | "),
        });
    };
    let particles = fig.atoms.unwrap_or(50_000);
    Ok(Some(LiggghtsResult {
        code: "liggghts".into(),
        ranks,
        particles,
        steps,
        warmup,
        loop_seconds: fig.loop_seconds,
        seconds_per_step: fig.loop_seconds / steps.max(1) as f64,
        particle_steps_per_s: particles as f64 * steps as f64 / fig.loop_seconds,
        contacts: fig.contacts,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let (d, inp) = tile_liggghts(data, input, f, Path::new("d")).unwrap();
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

    /// A malformed atom line is refused naming the data file and the line.
    #[test]
    fn tile_liggghts_names_the_bad_line() {
        let data = "t\n\n0 1 xlo xhi\n0 1 ylo yhi\n0 1 zlo zhi\n\nAtoms\n\n1 1 1.0 2650.0 0.4\n";
        let e = tile_liggghts(data, "", [2.0, 1.0, 1.0], Path::new("in/d.data"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("in/d.data") && e.contains("line 9"), "{e}");
    }

    /// The timing comes from the last `Loop time`, atoms and contacts from the timed run's
    /// last thermo line; a log without a `Loop time` gives nothing.
    #[test]
    fn parse_log_reads_the_timed_run() {
        let log = "Step Atoms KinEng ncont z\n0 50000 0 114000 4.5\n\
                   Loop time of 0.5 on 2 procs for 10 steps with 50000 atoms\n\
                   print \"TIMED_RUN_START\"\nTIMED_RUN_START\n\
                   Step Atoms KinEng ncont z\n10 50000 0 114300 4.6\n20 49999 0 114310 4.6\n\
                   Loop time of 2.25 on 2 procs for 20 steps with 49999 atoms\n";
        assert_eq!(
            parse_log(log),
            Some(LogFigures {
                loop_seconds: 2.25,
                atoms: Some(49999),
                contacts: Some(114310.0),
            })
        );
        assert_eq!(parse_log("ERROR: no input\n"), None);
    }
}
