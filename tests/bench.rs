//! `sanding bench` refuses a packing it cannot benchmark before any stepping, with a
//! non-zero exit and a message naming the file (and the line when one is at fault).

use std::path::PathBuf;
use std::process::Command;

/// A packing file `name` holding `text`, in a folder of this test run.
fn packing_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sanding-bench-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `sanding bench --packing FILE --steps 1` and returns its stderr, checked to name
/// the file after a non-zero exit.
fn refused(p: &PathBuf) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_sanding"))
        .args(["bench", "--packing"])
        .arg(p)
        .args(["--steps", "1", "--warmup", "0", "--threads", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "exit {}: {err}", out.status);
    assert!(err.contains(&p.display().to_string()), "{err}");
    assert!(String::from_utf8_lossy(&out.stdout).trim().is_empty());
    err
}

#[test]
fn bench_refuses_an_empty_packing() {
    let p = packing_file("empty.txt", "");
    let err = refused(&p);
    assert!(err.contains("no balls"), "{err}");
}

#[test]
fn bench_refuses_a_bad_radius_naming_the_line() {
    let p = packing_file("bad-radius.txt", "# x y z r\n0 0 0 1e-3\n1e-2 0 0 -1e-3\n");
    let err = refused(&p);
    assert!(err.contains("line 3") && err.contains("radius"), "{err}");
}
