//! Embeds the commit the binary is built from as `SANDING_BUILD` (`sanding --version`, the
//! `build` key of a run's summary.json and of the lab's JSON), so that every committed result
//! names the build that made it: the short hash, with `-modified` when its sources (src/,
//! build.rs, Cargo.toml, Cargo.lock) differ from it, or `unknown` outside a git checkout.
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    // What the binary is made of: a change elsewhere (docs, tests) does not mark it modified.
    const INPUTS: [&str; 4] = ["src", "build.rs", "Cargo.toml", "Cargo.lock"];
    for p in [".git/HEAD", ".git/index", ".git/refs"]
        .iter()
        .chain(&INPUTS)
    {
        println!("cargo:rerun-if-changed={p}");
    }
    let mut status = vec!["status", "--porcelain", "--untracked-files=no", "--"];
    status.extend(INPUTS);
    let build = match git(&["rev-parse", "--short=7", "HEAD"]) {
        Some(c) => match git(&status) {
            Some(s) if !s.is_empty() => format!("{c}-modified"),
            _ => c,
        },
        None => "unknown".into(),
    };
    println!("cargo:rustc-env=SANDING_BUILD={build}");
}
