//! The process's CPU clock, read beside the wall clock by the benchmarks and the runs.

/// CPU time of this process so far, all threads (s); `None` off Linux (it reads
/// `/proc/self/stat`, in ticks of 10 ms). Reported next to wall-clock time over the same
/// span, it shows whether a run got its cores on a shared machine.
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
