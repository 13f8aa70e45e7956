//! `sanding batch`: a manifest's runs, run two at once or one at a time as array tasks,
//! give the same files; a second call runs nothing again; bad manifests are refused before
//! anything runs.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sanding"));
    c.env("SANDING_QUIET", "1");
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sanding-batch-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn succeed(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn read(dir: &Path, f: &str) -> String {
    std::fs::read_to_string(dir.join(f))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join(f).display()))
}

/// A manifest over the test suite's tiny scenario.
fn manifest(dir: &Path, body: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let tiny = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny.toml");
    let p = dir.join("m.toml");
    std::fs::write(
        &p,
        format!("[base]\nfile = {:?}\n{body}", tiny.display().to_string()),
    )
    .unwrap();
    p
}

#[test]
fn jobs_and_array_tasks_give_the_same_runs_and_a_rerun_runs_nothing() {
    let dir = tmp("m");
    let m = manifest(
        &dir,
        "seeds = [3, 4]\n[[runs]]\n\"flow.k_sanded_darcy\" = 50.0\n",
    );
    let listing = succeed(bin().arg("batch").arg(&m).arg("--list"));
    assert_eq!(listing.lines().count(), 2, "{listing}");
    let (a, b) = (dir.join("a"), dir.join("b"));
    succeed(bin().arg("batch").arg(&m).arg("--out").arg(&a).args([
        "--jobs",
        "2",
        "--threads",
        "2",
    ]));
    for k in ["1", "0"] {
        succeed(
            bin()
                .arg("batch")
                .arg(&m)
                .arg("--out")
                .arg(&b)
                .args(["--only", k]),
        );
    }
    assert!(
        !b.join("batch.csv").exists(),
        "array tasks leave batch.csv to --status"
    );
    succeed(
        bin()
            .arg("batch")
            .arg(&m)
            .arg("--out")
            .arg(&b)
            .arg("--status"),
    );
    for run in ["run-000", "run-001"] {
        for f in ["series.csv", "breaks.csv", "produced.csv", "blocks.csv"] {
            assert!(
                read(&a.join(run), f) == read(&b.join(run), f),
                "{run}/{f}: two at once differs from one task at a time"
            );
        }
    }
    let csv = read(&a, "batch.csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert!(
        lines[0].starts_with(
            "index,folder,flow.k_sanded_darcy,seed,status,wall_time_s,produced_mass_g"
        ),
        "{csv}"
    );
    assert!(lines[1].starts_with("0,run-000,50.0,3,finished,"), "{csv}");
    assert!(lines[2].starts_with("1,run-001,50.0,4,finished,"), "{csv}");
    // The status table of the array equals the batch's but for the wall times.
    let strip = |t: &str| -> Vec<String> {
        t.lines()
            .map(|l| {
                let mut c: Vec<&str> = l.split(',').collect();
                c.remove(5);
                c.join(",")
            })
            .collect()
    };
    assert_eq!(strip(&csv), strip(&read(&b, "batch.csv")));
    // Again: nothing runs, nothing changes.
    let before = std::fs::metadata(a.join("run-000/summary.json"))
        .unwrap()
        .modified()
        .unwrap();
    let again = succeed(bin().arg("batch").arg(&m).arg("--out").arg(&a));
    assert!(again.contains("2 of 2 runs finished"), "{again}");
    let after = std::fs::metadata(a.join("run-000/summary.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_manifests_are_refused_before_anything_runs() {
    let dir = tmp("bad");
    for (body, needle) in [
        ("[[runs]]\n\"flow.no_such_key\" = 1.0\n", "flow.no_such_key"),
        (
            "[[runs]]\n\"flow.k_sanded_darcy\" = \"high\"\n",
            "k_sanded_darcy",
        ),
        (
            "[[runs]]\n\"material.bond_fraction\" = 1.5\n",
            "material.bond_fraction: must be in [0, 1]",
        ),
        ("preset = \"demo\"\n", "exactly one of preset or file"),
        (
            "[product]\n\"flow.k_sanded_darcy\" = []\n",
            "at least one value",
        ),
        ("[nonsense]\n", "nonsense"),
        (
            "[[runs]]\n\"run.seed\" = 7\n",
            "row 0: \"run.seed\": seeds are set by",
        ),
        ("seeds = [1, 2, 1]\n", "base.seeds: seed 1 appears twice"),
    ] {
        let m = manifest(&dir, body);
        let out_dir = dir.join("out");
        let out = bin()
            .arg("batch")
            .arg(&m)
            .arg("--out")
            .arg(&out_dir)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{body}");
        assert!(e.contains(needle), "{body}: {e}");
        assert!(e.contains("m.toml"), "the error names the manifest: {e}");
        assert!(!out_dir.exists(), "{body}: nothing written");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
