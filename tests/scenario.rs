//! Scenario files and the run driver: a good/bad corpus whose bad files carry
//! their expected error in a `# error:` comment, an end-to-end run of a small scenario with
//! every output checked, and interrupt + resume equal to an uninterrupted run.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use sanding::scenario::presets::PRESETS;
use sanding::scenario::Scenario;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sanding"));
    c.env("SANDING_QUIET", "1");
    c
}

fn corpus(kind: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/scenarios")
        .join(kind);
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sanding-scn-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn every_preset_and_good_file_is_valid() {
    for (name, _, text) in PRESETS {
        Scenario::from_toml(text).unwrap_or_else(|e| panic!("preset {name}: {e}"));
    }
    for p in corpus("good") {
        let out = bin().arg("check").arg(&p).output().unwrap();
        assert!(
            out.status.success(),
            "{}: {}",
            p.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn every_bad_file_fails_with_its_message_and_clobbers_nothing() {
    let files = corpus("bad");
    assert!(files.len() >= 10);
    for p in files {
        let text = std::fs::read_to_string(&p).unwrap();
        let expected = text
            .lines()
            .find_map(|l| l.strip_prefix("# error: "))
            .unwrap_or_else(|| panic!("{} has no `# error:` line", p.display()))
            .trim()
            .to_string();
        let out = bin().arg("check").arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{} passed check", p.display());
        assert!(
            err.contains(&expected),
            "{}: expected {expected:?} in:\n{err}",
            p.display()
        );
        // `run` refuses it too, and leaves an existing output folder as it was.
        let dir = tmp("bad");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("keep.txt"), "previous results").unwrap();
        let out = bin()
            .arg("run")
            .arg(&p)
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        assert!(!out.status.success());
        assert!(String::from_utf8_lossy(&out.stderr).contains(&expected));
        assert_eq!(
            std::fs::read_to_string(dir.join("keep.txt")).unwrap(),
            "previous results"
        );
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// A 10 MB one-line file with an unterminated string: the refusal quotes a bounded part
/// of it, not the whole line.
#[test]
fn a_huge_one_line_file_gives_a_short_error() {
    let dir = tmp("huge");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("huge.toml");
    let mut text = String::from("[run]\nname = \"");
    text.push_str(&"x".repeat(10 << 20));
    std::fs::write(&p, text).unwrap();
    for cmd in ["check", "run"] {
        let mut c = bin();
        c.arg(cmd).arg(&p);
        if cmd == "run" {
            c.arg("--out").arg(dir.join("out"));
        }
        let out = c.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(err.len() < 1024, "{cmd}: {} bytes of error", err.len());
        assert!(err.contains("more characters"), "{cmd}: {err}");
        assert!(!dir.join("out").exists(), "{cmd} wrote into --out");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

fn tiny() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny.toml")
}

fn read(dir: &Path, f: &str) -> String {
    std::fs::read_to_string(dir.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"))
}

/// The tables a resumed run must write exactly as an uninterrupted one.
const TABLES: [&str; 6] = [
    "series.csv",
    "blocks.csv",
    "rings.csv",
    "breaks.csv",
    "produced.csv",
    "breakout.csv",
];

/// Runs `cmd` and fails the test with its stderr unless it succeeds.
fn succeed(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// End to end on a small scenario: every output exists and parses, the CSV columns are as
/// documented, the mass balance closes in the record, and an existing run is not clobbered.
#[test]
fn run_end_to_end_writes_every_output() {
    let dir = tmp("e2e");
    succeed(bin().arg("run").arg(tiny()).arg("--out").arg(&dir));
    let series = read(&dir, "series.csv");
    let header = series.lines().next().unwrap();
    assert_eq!(
        header,
        "time_s,step,load_step,produced_mass_g,produced_count,sanding_rate_g_s,flow_rate_cm3_s,\
         bonds_broken_tension,bonds_broken_shear,sigma_x_mpa,sigma_y_mpa,sigma_z_mpa,p0_mpa,\
         mean_porosity,mean_permeability_darcy,dt_s,damping"
    );
    let rows: Vec<Vec<f64>> = series
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() >= 4);
    assert!(rows.iter().any(|r| r[2] == 1.0), "second load step reached");
    assert!(read(&dir, "blocks.csv").starts_with(
        "time_s,i,j,k,r_mm,theta_deg,z_mm,pressure_mpa,permeability_darcy,porosity,count\n"
    ));
    assert!(read(&dir, "rings.csv")
        .starts_with("time_s,r_mm,sigma_r_mpa,sigma_theta_mpa,pressure_mpa\n"));
    assert!(read(&dir, "breaks.csv").starts_with("time_s,x_mm,y_mm,z_mm,mode"));
    let produced = read(&dir, "produced.csv");
    let summary: serde_json::Value = serde_json::from_str(&read(&dir, "summary.json")).unwrap();
    for k in [
        "initial_mass_g",
        "drilled_mass_g",
        "produced_mass_g",
        "produced_mass_preflow_g",
        "remaining_mass_g",
        "bonds_broken_tension",
        "bonds_broken_shear",
        "wall_time_s",
        "failed_zone_depth_max_mm",
        "depth_ratio_h_H",
        "onset_time_s",
    ] {
        assert!(summary.get(k).is_some(), "summary.json lacks {k}");
    }
    // The build that wrote it, as `sanding --version` names it.
    assert_eq!(summary["build"].as_str(), Some(sanding::BUILD));
    let version = bin().arg("--version").output().unwrap();
    let version = String::from_utf8_lossy(&version.stdout);
    assert!(
        !sanding::BUILD.is_empty() && version.contains(&format!("({})", sanding::BUILD)),
        "{version}"
    );
    let g = |k: &str| summary[k].as_f64().unwrap();
    // Stage timers of the flow phase: every stage is timed, and the parts of the DEM steps
    // and of the iterations add up to no more than the wall time they are parts of.
    let st = summary["flow_stage_seconds"].as_object().unwrap();
    let stage = |k: &str| st[k].as_f64().unwrap_or_else(|| panic!("no stage {k}"));
    let dem_parts: f64 = st
        .iter()
        .filter(|(k, _)| k.starts_with("dem_"))
        .map(|(_, v)| v.as_f64().unwrap())
        .sum();
    assert_eq!(st.len(), 6 + 8, "{st:?}");
    assert!(dem_parts > 0.0 && dem_parts <= stage("dem") * 1.001 + 1e-3);
    let coupling: f64 = [
        "update_blocks",
        "pressure_solve",
        "seepage",
        "dem",
        "strain",
        "production",
    ]
    .iter()
    .map(|k| stage(k))
    .sum();
    assert!(coupling <= g("flow_wall_time_s") * 1.001 + 1e-3);
    // The flow phase's CPU seconds (Linux): at most its wall time on every core, plus the
    // clock's 10 ms tick per iteration.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
    let ticks = 0.01 * (g("flow_iterations") + 1.0);
    if cfg!(target_os = "linux") {
        assert!(g("flow_cpu_time_s") >= 0.0);
        assert!(g("flow_cpu_time_s") <= g("flow_wall_time_s") * cores + ticks);
    }
    assert!(g("sphere_balls_min") <= g("sphere_balls_median"));
    let total = g("remaining_mass_g")
        + g("drilled_mass_g")
        + g("produced_mass_g")
        + g("produced_mass_preflow_g");
    assert!(((total - g("initial_mass_g")) / g("initial_mass_g")).abs() < 1e-12);
    // The produced grains file adds up to the record.
    let flow_mass: f64 = produced
        .lines()
        .skip(1)
        .filter(|l| l.ends_with("false"))
        .map(|l| l.split(',').nth(3).unwrap().parse::<f64>().unwrap())
        .sum();
    let last = rows.last().unwrap();
    assert!((flow_mass - last[3]).abs() <= 1e-9 * last[3].max(1.0));
    assert!((flow_mass - g("produced_mass_g")).abs() <= 1e-9 * flow_mass.max(1.0));
    for f in [
        "vtk/balls.pvd",
        "vtk/bonds.pvd",
        "vtk/breaks.pvd",
        "vtk/grid.pvd",
        "figures/sand.png",
        "figures/cracks.svg",
        "scenario.toml",
        "checkpoint.bin",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    // The VTK files open in a reader we did not write (meshio), and hold what the run wrote
    // elsewhere: ball count (summary.json), block permeabilities (blocks.csv).
    if common::python_readers("the meshio check of the run's VTK files") {
        let script = r#"
import csv, glob, json, sys
import meshio, numpy as np
d = sys.argv[1]
s = json.load(open(d + "/summary.json"))
balls = sorted(glob.glob(d + "/vtk/balls_*.vtu"))[-1]
m = meshio.read(balls)
assert len(m.points) == s["balls"], (len(m.points), s["balls"])
for a in ["radius", "velocity", "intact_bonds", "produced", "id"]:
    assert a in m.point_data, a
assert np.all(m.point_data["radius"] >= 0.4e-3 - 1e-12)
g = meshio.read(sorted(glob.glob(d + "/vtk/grid_*.vtu"))[-1])
k = np.concatenate([np.ravel(c) for c in g.cell_data["permeability_darcy"]])
rows = list(csv.DictReader(open(d + "/blocks.csv")))
t = rows[-1]["time_s"]
last = [r for r in rows if r["time_s"] == t]
order = sorted(range(len(last)), key=lambda i: (int(last[i]["k"]), int(last[i]["j"]), int(last[i]["i"])))
ref = np.array([float(last[i]["permeability_darcy"]) for i in order])
assert len(k) == len(ref), (len(k), len(ref))
assert np.allclose(np.sort(k), np.sort(ref), rtol=1e-12), (k, ref)
print("vtk ok")
"#;
        let out = Command::new("python3")
            .arg("-c")
            .arg(script)
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "meshio check failed:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // The resolved scenario is itself a valid scenario.
    Scenario::from_toml(&read(&dir, "scenario.toml")).unwrap();
    // Running again into the same folder is refused and changes nothing.
    let before = read(&dir, "series.csv");
    let out = bin()
        .arg("run")
        .arg(tiny())
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("refusing"));
    assert_eq!(read(&dir, "series.csv"), before);
    // Re-analysing the breaks with this build's definitions changes nothing (the breakout
    // metrics re-made from breaks.csv equal those the run computed from its own state), and
    // restores metrics that an older build wrote differently.
    let scn = Scenario::from_toml(&read(&dir, "scenario.toml")).unwrap();
    let (summary, breakout) = (read(&dir, "summary.json"), read(&dir, "breakout.csv"));
    let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert!(
        v["n_breaks"].as_u64().unwrap() > 10,
        "the tiny run breaks bonds"
    );
    assert!(!sanding::scenario::reanalyse::reanalyse(&scn, &dir).unwrap());
    assert_eq!(read(&dir, "summary.json"), summary);
    assert_eq!(read(&dir, "breakout.csv"), breakout);
    // The flow's start the run records equals the first record's end less one iteration
    // (how runs of older builds get it).
    let t0 = v["flow_start_time_s"].as_f64().unwrap();
    let series = read(&dir, "series.csv");
    let first: Vec<&str> = series.lines().nth(1).unwrap().split(',').collect();
    let head: Vec<&str> = series.lines().next().unwrap().split(',').collect();
    let col = |name: &str| -> f64 {
        first[head.iter().position(|h| *h == name).unwrap()]
            .parse()
            .unwrap()
    };
    let rebuilt = col("time_s") - scn.flow.dem_steps_per_iteration as f64 * col("dt_s");
    assert!((rebuilt - t0).abs() <= 1e-12 * t0, "{rebuilt} vs {t0}");
    // The cracks before the flow (split off breaks.csv by time at the flow's start) and the
    // engine's count of those during the flow add up to all since drilling.
    let dry = sanding::run_folder::RunFolder::open(&dir)
        .and_then(|f| f.preflow_metrics())
        .unwrap();
    let in_flow =
        v["bonds_broken_tension"].as_u64().unwrap() + v["bonds_broken_shear"].as_u64().unwrap();
    println!(
        "cracks before the flow {}, during it {in_flow}",
        dry.n_breaks
    );
    assert!(dry.n_breaks > 0 && in_flow > 0, "both phases break bonds");
    assert_eq!(
        dry.n_breaks as u64 + in_flow,
        v["n_breaks"].as_u64().unwrap()
    );
    let stale = summary.replace(
        "\"failed_zone_depth_max_mm\": ",
        "\"failed_zone_depth_max_mm\": 1",
    );
    let stale_rows = breakout.replace(",0.", ",9.");
    assert_ne!(stale_rows, breakout);
    std::fs::write(dir.join("summary.json"), &stale).unwrap();
    std::fs::write(dir.join("breakout.csv"), &stale_rows).unwrap();
    assert!(sanding::scenario::reanalyse::reanalyse(&scn, &dir).unwrap());
    // Re-made from breaks.csv, whose positions are decimal text in mm: equal to 1e-9.
    let (now, was): (serde_json::Value, serde_json::Value) = (
        serde_json::from_str(&read(&dir, "summary.json")).unwrap(),
        serde_json::from_str(&summary).unwrap(),
    );
    assert_eq!(
        now.as_object().unwrap().len(),
        was.as_object().unwrap().len()
    );
    for (k, w) in was.as_object().unwrap() {
        match (now[k].as_f64(), w.as_f64()) {
            (Some(x), Some(y)) => assert!((x - y).abs() <= 1e-9 * y.abs(), "{k}: {x} vs {y}"),
            _ => assert_eq!(&now[k], w, "{k}"),
        }
    }
    let fixed = read(&dir, "breakout.csv");
    // time, load step and plastic width are kept as found; the columns between are re-made.
    let rows = |t: &str| -> Vec<Vec<String>> {
        t.lines()
            .skip(1)
            .map(|l| l.split(',').map(String::from).collect())
            .collect()
    };
    let (fixed, stale_rows, original) = (rows(&fixed), rows(&stale_rows), rows(&breakout));
    assert_eq!(fixed.len(), original.len());
    for ((f, s), o) in fixed.iter().zip(&stale_rows).zip(&original) {
        assert_eq!((&f[0], &f[1], &f[8]), (&s[0], &s[1], &s[8]));
        for (a, b) in f[2..8].iter().zip(&o[2..8]) {
            let (a, b): (f64, f64) = (a.parse().unwrap_or(-1.0), b.parse().unwrap_or(-1.0));
            assert!(
                (a - b).abs() <= 1e-9 * a.abs().max(b.abs()),
                "{f:?} against {o:?}"
            );
        }
    }
    std::fs::write(dir.join("breakout.csv"), &breakout).unwrap();
    // `sanding plot` redraws the figures from the files.
    std::fs::remove_file(dir.join("figures/sand.png")).unwrap();
    succeed(bin().arg("plot").arg(&dir));
    assert!(dir.join("figures/sand.png").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A run stopped mid-way (as by Ctrl-C) and resumed ends with the same records and final
/// state as one that never stopped, on a different thread count.
#[test]
fn interrupted_and_resumed_equals_uninterrupted() {
    let a = tmp("straight");
    let b = tmp("resumed");
    succeed(
        bin()
            .args(["run", "--threads", "2"])
            .arg(tiny())
            .arg("--out")
            .arg(&a),
    );
    let out = bin()
        .args(["run", "--threads", "1", "--stop-after", "2"])
        .arg(tiny())
        .arg("--out")
        .arg(&b)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "a stop with a checkpoint exits with 130"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("sanding resume"));
    let partial = read(&b, "series.csv");
    assert_eq!(partial.lines().count(), 3, "two iterations before the stop");
    succeed(bin().args(["resume", "--threads", "2"]).arg(&b));
    // SIGTERM (a scheduler's stop) in the flow stage: the run checkpoints at the end of the
    // iteration and exits with 130, and the resume finishes like the straight run.
    let c = tmp("sigterm");
    let child = bin()
        .args(["run", "--threads", "2"])
        .arg(tiny())
        .arg("--out")
        .arg(&c)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let first_row = std::time::Instant::now();
    while std::fs::read_to_string(c.join("series.csv")).map_or(0, |t| t.lines().count()) < 2 {
        assert!(
            first_row.elapsed().as_secs() < 300,
            "the flow never started"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    // While it runs, a second writer is refused, naming the holder.
    let second = bin().args(["resume"]).arg(&c).output().unwrap();
    let refusal = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success());
    assert!(
        refusal.contains(&format!("another sanding process (pid {})", child.id())),
        "{refusal}"
    );
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("sanding resume") && c.join("checkpoint.bin").exists());
    succeed(bin().args(["resume", "--threads", "1"]).arg(&c));
    for f in TABLES {
        assert!(read(&a, f) == read(&b, f), "{f} differs after resume");
        assert!(
            read(&a, f) == read(&c, f),
            "{f} differs after SIGTERM and resume"
        );
    }
    std::fs::remove_dir_all(&c).unwrap();
    let last = std::fs::read_dir(a.join("vtk"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with("balls_") && n.ends_with(".vtu"))
        .max()
        .unwrap();
    assert!(
        read(&a, &format!("vtk/{last}")) == read(&b, &format!("vtk/{last}")),
        "final balls differ"
    );
    std::fs::remove_dir_all(&a).unwrap();
    std::fs::remove_dir_all(&b).unwrap();
}

/// A run that starts from the specimen cache equals one that prepares its specimen: the
/// first cached run stores the drilled specimen, the second loads it (its specimen.log says
/// so), and all three end with the same records and final state.
#[test]
fn specimen_cache_run_equals_prepared_run() {
    let (a, b, c, cache) = (tmp("nocache"), tmp("store"), tmp("load"), tmp("cache"));
    let go = |dir: &Path, cached: bool| {
        let mut cmd = bin();
        cmd.args(["run", "--threads", "2"])
            .arg(tiny())
            .arg("--out")
            .arg(dir);
        if cached {
            cmd.arg("--specimen-cache").arg(&cache);
        }
        let out = cmd.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    go(&a, false);
    go(&b, true);
    let entries: Vec<_> = std::fs::read_dir(&cache).unwrap().collect();
    assert_eq!(entries.len(), 2, "one specimen and its key");
    go(&c, true);
    assert!(!read(&b, "specimen.log").contains("cache"));
    assert!(read(&c, "specimen.log").contains("loaded from"));
    for f in [
        "series.csv",
        "rings.csv",
        "breaks.csv",
        "produced.csv",
        "breakout.csv",
    ] {
        assert!(
            read(&a, f) == read(&b, f),
            "{f}: storing in the cache changed the run"
        );
        assert!(
            read(&a, f) == read(&c, f),
            "{f}: the cached specimen changed the run"
        );
    }
    // Another seed is another specimen: it must not be served from this entry.
    let scn = Scenario::from_toml(&std::fs::read_to_string(tiny()).unwrap()).unwrap();
    let mut other = scn.clone();
    other.run.seed += 1;
    assert!(sanding::scenario::cache::lookup(&cache, &scn).is_some());
    assert!(sanding::scenario::cache::lookup(&cache, &other).is_none());
    for d in [a, b, c, cache] {
        std::fs::remove_dir_all(&d).unwrap();
    }
}

/// Every file of a run folder but the checkpoints, the lock and the timings: the run's
/// results, byte for byte (`summary.json` without its wall-clock fields).
fn results(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let name = p.strip_prefix(dir).unwrap().display().to_string();
            if name.starts_with("checkpoint") || name.ends_with(".lock") || name == "specimen.log" {
                continue;
            }
            let mut bytes = std::fs::read(&p).unwrap();
            if name == "summary.json" {
                let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                let m = v.as_object_mut().unwrap();
                m.retain(|k, _| {
                    !(k.contains("seconds") || k.contains("wall_time") || k.contains("cpu_time"))
                });
                bytes = serde_json::to_vec_pretty(&v).unwrap();
            }
            files.push((name, bytes));
        }
    }
    files.sort();
    files
}

/// Results do not depend on memory layout: a run whose balls are re-sorted at every
/// neighbour-list rebuild of the flow stage writes every table, figure, VTK frame and the
/// summary byte for byte as one that never re-sorts, on 1 and 2 threads.
#[test]
fn reordering_the_balls_in_memory_changes_no_output() {
    let (a, b, cache) = (tmp("order-plain"), tmp("order-sorted"), tmp("order-cache"));
    let go = |dir: &Path, threads: &str, every: &str| {
        succeed(
            bin()
                .args(["run", "--threads", threads, "--reorder-every", every])
                .arg(tiny())
                .arg("--out")
                .arg(dir)
                .arg("--specimen-cache")
                .arg(&cache),
        );
    };
    go(&a, "2", "0");
    go(&b, "1", "1");
    let (ra, rb) = (results(&a), results(&b));
    let names: Vec<&String> = ra.iter().map(|f| &f.0).collect();
    assert_eq!(names, rb.iter().map(|f| &f.0).collect::<Vec<_>>());
    for name in ["series.csv", "breaks.csv", "produced.csv", "summary.json"] {
        assert!(names.iter().any(|n| *n == name), "{name} missing");
    }
    assert!(names.iter().any(|n| n.ends_with(".vtu")), "no VTK frames");
    assert!(
        read(&a, "produced.csv").lines().count() > 1 && read(&a, "breaks.csv").lines().count() > 1,
        "the run should produce sand and break bonds"
    );
    for ((name, x), (_, y)) in ra.iter().zip(&rb) {
        assert!(x == y, "{name} differs when the balls are re-sorted");
    }
    for d in [a, b, cache] {
        std::fs::remove_dir_all(&d).unwrap();
    }
}

/// A sweep expands into one scenario per value, each with the key set (for a schedule key,
/// in every load step).
#[test]
fn sweeps_expand_per_value() {
    let text = sanding::scenario::presets::preset("block-pressure-series").unwrap();
    let s = Scenario::from_toml(text).unwrap();
    let cases = s.expand().unwrap();
    let p0: Vec<f64> = cases.iter().map(|(_, c)| c.schedule[0].p0_mpa).collect();
    assert_eq!(p0, vec![0.1, 1.0, 5.0, 10.0, 15.0]);
    assert_eq!(cases[4].0, "p0_mpa=15.0");
    let s = Scenario::from_toml(sanding::scenario::presets::preset("sens-sphere-size").unwrap())
        .unwrap();
    let c = s.expand().unwrap();
    assert_eq!(
        c[1].1.flow.sphere_sizing,
        sanding::measure::SphereSizing::PaperLiteral
    );
    let bad = "[sweep]\nkey = \"flow.no_such_key\"\nvalues = [1]\n[[schedule]]\np0_mpa = 1.0\nmax_time_s = 0.1\n";
    let e = Scenario::from_toml(bad).unwrap_err().to_string();
    assert!(e.contains("sweep.key"), "{e}");
}

/// Damaged checkpoints: a flipped byte, a truncated file and an emptied file are each
/// refused with "checkpoint damaged: FILE" (no panic, no file of the folder changed), the
/// refusal offers the previous checkpoint, and `resume --previous` from it finishes equal
/// to an uninterrupted run. A folder killed before its first checkpoint is explained by
/// `run` and `resume`, and `run --force` starts it afresh.
#[test]
fn damaged_checkpoints_are_refused_and_the_previous_one_resumes() {
    let straight = tmp("ck-straight");
    let d = tmp("ck-damaged");
    // Checkpoint every iteration, so that two are kept by the stop after three.
    let text = std::fs::read_to_string(tiny())
        .unwrap()
        .replace("checkpoint_every = 10", "checkpoint_every = 1");
    let scn = tmp("ck-scenario.toml");
    std::fs::write(&scn, text).unwrap();

    // A folder killed during preparation: a scenario and a log, no checkpoint.
    std::fs::create_dir_all(&straight).unwrap();
    std::fs::copy(&scn, straight.join("scenario.toml")).unwrap();
    std::fs::write(
        straight.join("specimen.log"),
        "generation\t0\t0.00 s\tpartial\n",
    )
    .unwrap();
    let refused = bin()
        .arg("run")
        .arg(&scn)
        .arg("--out")
        .arg(&straight)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(
        e.contains("stopped before its first checkpoint") && e.contains("--force"),
        "{e}"
    );
    let refused = bin().arg("resume").arg(&straight).output().unwrap();
    let e = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(
        e.contains("before its first checkpoint") && e.contains("--force"),
        "{e}"
    );
    succeed(
        bin()
            .args(["run", "--force"])
            .arg(&scn)
            .arg("--out")
            .arg(&straight),
    );
    assert!(!read(&straight, "specimen.log").contains("partial"));
    // A finished run is never cleared, even with --force.
    let again = bin()
        .args(["run", "--force"])
        .arg(&scn)
        .arg("--out")
        .arg(&straight)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("finished run"));

    let stop = bin()
        .args(["run", "--stop-after", "3"])
        .arg(&scn)
        .arg("--out")
        .arg(&d)
        .output()
        .unwrap();
    assert_eq!(stop.status.code(), Some(130));
    let newest = d.join("checkpoint.bin");
    assert!(
        d.join("checkpoint.prev.bin").exists(),
        "the previous checkpoint is kept"
    );
    let good = std::fs::read(&newest).unwrap();
    let series = read(&d, "series.csv");
    let mut flipped = good.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x10;
    for (what, bytes) in [
        ("a flipped byte", flipped),
        ("a truncated file", good[..good.len() / 2].to_vec()),
        ("an empty file", Vec::new()),
    ] {
        std::fs::write(&newest, &bytes).unwrap();
        let out = bin().arg("resume").arg(&d).output().unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{what}: {e}");
        assert!(
            e.contains(&format!("checkpoint damaged: {}", newest.display())),
            "{what}: {e}"
        );
        assert!(!e.contains("panicked"), "{what}: {e}");
        assert!(
            e.contains("resume --previous"),
            "{what}: the previous one is offered: {e}"
        );
        assert_eq!(
            std::fs::read(&newest).unwrap(),
            bytes,
            "{what}: the file is left as found"
        );
        assert_eq!(read(&d, "series.csv"), series, "{what}: no output changed");
    }
    succeed(bin().args(["resume", "--previous"]).arg(&d));
    for f in TABLES {
        assert!(
            read(&straight, f) == read(&d, f),
            "{f} differs after resuming from the previous checkpoint"
        );
    }
    for p in [&straight, &d] {
        std::fs::remove_dir_all(p).unwrap();
    }
    std::fs::remove_file(&scn).unwrap();
}

/// A seed ensemble: `--seeds 2` runs each seed into its own `seed=K/` folder, each member
/// equals a plain run with that seed, and `resume` on the finished ensemble runs nothing
/// again. `[run] seeds` in a file expands the same way, below each value of a sweep.
#[test]
fn seed_ensemble_runs_each_seed_into_its_own_folder() {
    let ens = tmp("ensemble");
    let plain = tmp("seed2");
    succeed(
        bin()
            .args(["run", "--seeds", "2"])
            .arg(tiny())
            .arg("--out")
            .arg(&ens),
    );
    let seeded = std::fs::read_to_string(tiny())
        .unwrap()
        .replace("seed = 3", "seed = 2");
    let scn = tmp("seed2.toml");
    std::fs::write(&scn, seeded).unwrap();
    succeed(bin().arg("run").arg(&scn).arg("--out").arg(&plain));
    for k in [1, 2] {
        let d = ens.join(format!("seed={k}"));
        let s: serde_json::Value = serde_json::from_str(&read(&d, "summary.json")).unwrap();
        assert_eq!(s["seed"], k, "seed={k}/summary.json");
        assert!(!read(&d, "scenario.toml").contains("seeds"));
    }
    for f in TABLES {
        assert!(
            read(&ens.join("seed=2"), f) == read(&plain, f),
            "{f}: the ensemble's seed 2 differs from a plain run with seed 2"
        );
    }
    assert_ne!(
        read(&ens.join("seed=1"), "breaks.csv"),
        read(&ens.join("seed=2"), "breaks.csv")
    );
    let again = bin().arg("resume").arg(&ens).output().unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("every case"));
    // In a file, below a sweep.
    let text =
        "[run]\nseeds = [4, 5]\n[sweep]\nkey = \"flow.k_sanded_darcy\"\nvalues = [50.0, 100.0]\n\
                [[schedule]]\np0_mpa = 1.0\nmax_time_s = 0.1\n";
    let cases = Scenario::from_toml(text).unwrap().expand().unwrap();
    let names: Vec<&str> = cases.iter().map(|c| c.0.as_str()).collect();
    assert_eq!(
        names,
        [
            "k_sanded_darcy=50.0/seed=4",
            "k_sanded_darcy=50.0/seed=5",
            "k_sanded_darcy=100.0/seed=4",
            "k_sanded_darcy=100.0/seed=5"
        ]
    );
    assert_eq!(cases[1].1.run.seed, 5);
    assert!(cases.iter().all(|c| c.1.run.seeds.is_empty()));
    for p in [&ens, &plain] {
        std::fs::remove_dir_all(p).unwrap();
    }
    std::fs::remove_file(&scn).unwrap();
}

/// The named materials on the command line: listed, printed as a file the scenario reader
/// takes, and a wrong name refused before anything is written.
#[test]
fn named_materials_on_the_command_line() {
    let out = bin().args(["material", "list"]).output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("table2 "));
    let out = bin().args(["material", "show", "table2"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let m = sanding::scenario::materials::of_text(&text).unwrap();
    assert_eq!(m, sanding::scenario::MaterialSection::default());
    let dir = std::env::temp_dir().join(format!("sanding-material-{}", std::process::id()));
    let out = bin()
        .args(["run", "--preset", "demo", "--material", "granite", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--material granite") && err.contains("table2"),
        "{err}"
    );
    assert!(!dir.exists(), "a refused run wrote its folder");
}

/// `specimen.eliminate_floaters` reaches the generation with the documented defaults, and a
/// scenario without it writes the same TOML as before the key existed (so a run folder's
/// `scenario.toml` and the specimen cache's key do not change).
#[test]
fn eliminate_floaters_reaches_the_generation_and_is_written_only_when_set() {
    let plain = Scenario::from_toml(sanding::scenario::presets::preset("demo").unwrap()).unwrap();
    assert_eq!(plain.generation().floaters, None);
    assert!(!plain.to_toml().contains("eliminate_floaters"));
    let text = plain
        .to_toml()
        .replace("[specimen]\n", "[specimen]\neliminate_floaters = true\n");
    let set = Scenario::from_toml(&text).unwrap();
    assert_eq!(
        set.generation().floaters,
        Some(sanding::specimen::FloaterElimination::default())
    );
    assert!(set.to_toml().contains("eliminate_floaters = true"));
}

/// A specimen cache that cannot be a folder is refused before the preparation, and the run
/// folder is not made.
#[test]
fn a_specimen_cache_that_is_a_file_is_refused_first() {
    let dir = tmp("cache-file");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("cache"), "kept").unwrap();
    let out = bin()
        .args(["run", "--preset", "demo", "--out"])
        .arg(dir.join("run"))
        .arg("--specimen-cache")
        .arg(dir.join("cache"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--specimen-cache"),
        "{err}"
    );
    assert!(!dir.join("run").exists());
    assert_eq!(std::fs::read_to_string(dir.join("cache")).unwrap(), "kept");
    std::fs::remove_dir_all(&dir).unwrap();
}
