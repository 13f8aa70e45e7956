//! Helpers shared by the integration tests.

use std::process::Command;

/// Whether `python3` with meshio and numpy can be run, for the checks that read our VTK
/// files with a reader we did not write. In CI (`CI` set) they must be there, so a missing
/// one fails the test. Elsewhere the check is skipped with a notice written straight to
/// the terminal: the test harness hides `eprintln!` of passing tests, not writes to the
/// stderr handle.
pub fn python_readers(check: &str) -> bool {
    let why = match Command::new("python3")
        .args(["-c", "import meshio, numpy"])
        .output()
    {
        Ok(out) if out.status.success() => return true,
        // The import error is the last line of the traceback.
        Ok(out) => String::from_utf8_lossy(&out.stderr)
            .lines()
            .rfind(|l| !l.trim().is_empty())
            .unwrap_or_default()
            .to_string(),
        Err(e) => format!("could not run python3 ({e})"),
    };
    let msg = format!(
        "{check} needs python3 with meshio and numpy \
         (python3 -m pip install meshio numpy): {why}"
    );
    if std::env::var_os("CI").is_some() {
        panic!("{msg}");
    }
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "\nNOTICE: skipped: {msg}");
    false
}
