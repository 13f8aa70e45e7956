//! Whole runs split between ranks: `run_on` and `resume_on` on 2 and 3 ranks prepare the
//! same specimen and write every output byte for byte as one process does, and a run stopped on 3 ranks resumes on 2 as
//! the uninterrupted run. The ranks run as threads ([`ThreadComm`]), so no MPI is needed;
//! `.ci/mpi-check` runs the same comparison under mpirun.

use std::path::{Path, PathBuf};
use std::rc::Rc;

use sanding::domain::comm::Comm;

#[path = "support/thread_ranks.rs"]
mod thread_ranks;
use sanding::scenario::run::{resume_on, run_on, RunOptions};
use sanding::scenario::Scenario;

fn tiny() -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny.toml");
    Scenario::from_toml(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sanding-ranks-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn options(cache: &Path, stop_after: Option<u64>) -> RunOptions {
    RunOptions {
        quiet: true,
        specimen_cache: Some(cache.to_path_buf()),
        stop_after_iterations: stop_after,
        ..RunOptions::default()
    }
}

/// Runs `f` on `ranks` thread-ranks; every rank's result must be Ok, or every rank's Err.
fn on_ranks(
    ranks: usize,
    f: impl Fn(Rc<dyn Comm>) -> Result<(), String> + Send + Sync + Clone + 'static,
) -> Result<(), String> {
    let results = thread_ranks::each_rank(ranks, f);
    assert!(
        results.iter().all(|r| r.is_ok()) || results.iter().all(|r| r.is_err()),
        "ranks disagree: {results:?}"
    );
    results.into_iter().next().unwrap()
}

/// How a test run is stopped: after this many flow iterations, or by a stop request made
/// on one rank before it starts.
#[derive(Clone, Copy)]
enum Stop {
    Never,
    After(u64),
    RequestedOn(usize),
}

fn run(ranks: usize, out: &Path, cache: &Path, stop: Stop) -> Result<(), String> {
    let (out, cache) = (out.to_path_buf(), cache.to_path_buf());
    on_ranks(ranks, move |comm| {
        let after = match stop {
            Stop::After(n) => Some(n),
            _ => None,
        };
        let opts = options(&cache, after);
        if matches!(stop, Stop::RequestedOn(r) if r == comm.rank()) {
            opts.cancel.request();
        }
        run_on(&tiny(), &out, &opts, &comm)
            .map(|_| ())
            .map_err(|e| e.to_string())
    })
}

fn resume(ranks: usize, dir: &Path, cache: &Path) {
    let (dir, cache) = (dir.to_path_buf(), cache.to_path_buf());
    on_ranks(ranks, move |comm| {
        resume_on(&dir, &options(&cache, None), &comm)
            .map(|_| ())
            .map_err(|e| e.to_string())
    })
    .unwrap();
}

/// Every file of a run folder that must not depend on the ranks, with its bytes: the
/// tables, the VTK series, the figures and summary.json without its wall times.
fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.strip_prefix(dir).unwrap().display().to_string();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            if name.ends_with(".bin") || name == ".lock" || name == "specimen.log" {
                continue;
            }
            let mut bytes = std::fs::read(&p).unwrap();
            if name == "summary.json" {
                let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                let m = v.as_object_mut().unwrap();
                for k in [
                    "wall_time_s",
                    "flow_wall_time_s",
                    "flow_cpu_time_s",
                    "flow_stage_seconds",
                ] {
                    assert!(m.remove(k).is_some(), "summary.json lacks {k}");
                }
                bytes = serde_json::to_vec(&v).unwrap();
            }
            out.push((name, bytes));
        }
    }
    out.sort();
    out
}

/// specimen.log without its seconds (stage, steps and what the stage reports).
fn stages(dir: &Path) -> Vec<String> {
    let log = std::fs::read_to_string(dir.join("specimen.log")).unwrap();
    assert!(log.lines().count() >= 4, "{log}");
    log.lines()
        .map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            assert_eq!(c.len(), 4, "{l}");
            format!("{}\t{}\t{}", c[0], c[1], c[3])
        })
        .collect()
}

/// The one specimen the cache folder holds.
fn cached_specimen(cache: &Path) -> sanding::specimen::Specimen {
    let specs: Vec<PathBuf> = std::fs::read_dir(cache)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "spec"))
        .collect();
    assert_eq!(specs.len(), 1, "{specs:?}");
    sanding::specimen::Specimen::load(&specs[0]).unwrap()
}

fn assert_same(a: &Path, b: &Path) {
    let (x, y) = (outputs(a), outputs(b));
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(
        names(&x),
        names(&y),
        "{} and {} hold other files",
        a.display(),
        b.display()
    );
    for ((name, p), (_, q)) in x.iter().zip(&y) {
        assert!(
            p == q,
            "{name} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn a_run_on_two_or_three_ranks_writes_what_one_process_writes() {
    let dir = tmp("runs");
    let cache = dir.join("cache");
    run(1, &dir.join("r1"), &cache, Stop::Never).unwrap();
    let produced = std::fs::read_to_string(dir.join("r1/produced.csv")).unwrap();
    let breaks = std::fs::read_to_string(dir.join("r1/breaks.csv")).unwrap();
    // The comparison means something: grains were produced and bonds broke.
    assert!(produced.lines().count() > 1, "no grain produced");
    assert!(breaks.lines().count() > 1, "no bond broke");
    let one = cached_specimen(&cache);
    // On 2 ranks with a cache of its own: the specimen is prepared on the ranks, every stage
    // split (.ci/mpi-check prepares on 3 MPI ranks); on 3, from the cache.
    let own = dir.join("cache2");
    run(2, &dir.join("r2"), &own, Stop::Never).unwrap();
    assert_same(&dir.join("r1"), &dir.join("r2"));
    assert_eq!(
        stages(&dir.join("r1")),
        stages(&dir.join("r2")),
        "specimen.log"
    );
    let split = cached_specimen(&own);
    assert_eq!(
        one.sim.state_hash(),
        split.sim.state_hash(),
        "the prepared specimen"
    );
    assert_eq!(one.log.len(), split.log.len());
    run(3, &dir.join("r3"), &cache, Stop::Never).unwrap();
    assert_same(&dir.join("r1"), &dir.join("r3"));
    // Stopped on 3 ranks after 2 iterations, resumed on 2: the uninterrupted run.
    let out = dir.join("stopped");
    let err = run(3, &out, &cache, Stop::After(2)).unwrap_err();
    assert!(err.contains("interrupted at flow iteration 2"), "{err}");
    resume(2, &out, &cache);
    assert_same(&dir.join("r1"), &out);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A stop request on one rank only (as SIGTERM to one process would make) stops every rank
/// at the same iteration with one checkpoint, and the run resumes as the uninterrupted one.
#[test]
fn a_stop_on_one_rank_stops_every_rank_together() {
    let dir = tmp("stop");
    let cache = dir.join("cache");
    run(1, &dir.join("whole"), &cache, Stop::Never).unwrap();
    let out = dir.join("stopped");
    let err = run(3, &out, &cache, Stop::RequestedOn(2)).unwrap_err();
    assert!(err.contains("interrupted at flow iteration 1"), "{err}");
    assert!(!out.join("summary.json").exists());
    resume(1, &out, &cache);
    assert_same(&dir.join("whole"), &out);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_error_on_rank_zero_stops_every_rank() {
    let dir = tmp("refused");
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("stray.txt"), "not a run").unwrap();
    let err = run(3, &out, &dir.join("cache"), Stop::Never).unwrap_err();
    assert!(err.contains("not empty and not a run folder"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A batch on 3 ranks (rank 0 serving runs to ranks 1 and 2, or to the group of both)
/// writes the folders and results of `--jobs 1`. (`.ci/mpi-check` runs four under mpirun.)
#[test]
fn a_batch_over_ranks_writes_what_one_job_writes() {
    use sanding::batch::{run_batch, run_batch_on, Batch, BatchOptions, Status};
    let dir = tmp("batch");
    std::fs::create_dir_all(&dir).unwrap();
    let tiny = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/tiny.toml");
    let m = dir.join("m.toml");
    std::fs::write(
        &m,
        format!(
            "[base]\nfile = {:?}\nseeds = [3]\n[[runs]]\n\"flow.k_sanded_darcy\" = 50.0\n\
             [[runs]]\n\"flow.k_sanded_darcy\" = 100.0\n",
            tiny.display().to_string()
        ),
    )
    .unwrap();
    let batch = Batch::from_file(&m).unwrap();
    assert_eq!(batch.runs.len(), 2);
    let opts = BatchOptions {
        jobs: 1,
        quiet: true,
        ..BatchOptions::default()
    };
    let one = run_batch(&batch, &dir.join("one"), &opts).unwrap();
    assert!(one.iter().all(|s| *s == Status::Finished), "{one:?}");
    // On 3 ranks: a run per rank (ranks 1 and 2), then a run per group of two (ranks 1-2).
    for (per, name) in [(1, "ranks"), (2, "groups")] {
        let (m2, out) = (m.clone(), dir.join(name));
        on_ranks(3, move |comm| {
            let batch = Batch::from_file(&m2).unwrap();
            let opts = BatchOptions {
                jobs: 1,
                quiet: true,
                ranks_per_run: per,
                ..BatchOptions::default()
            };
            let st = run_batch_on(&batch, &out, &opts, &*comm).map_err(|e| e.to_string())?;
            if comm.rank() == 0 {
                assert!(st.iter().all(|s| *s == Status::Finished), "{st:?}");
            }
            Ok(())
        })
        .unwrap();
        for r in &batch.runs {
            assert_same(
                &dir.join("one").join(&r.folder),
                &dir.join(name).join(&r.folder),
            );
        }
    }
    // Groups that do not divide the ranks besides rank 0 are refused on every rank.
    let m2 = m.clone();
    let out = dir.join("refused");
    let err = on_ranks(4, move |comm| {
        let batch = Batch::from_file(&m2).unwrap();
        let opts = BatchOptions {
            ranks_per_run: 2,
            ..BatchOptions::default()
        };
        run_batch_on(&batch, &out, &opts, &*comm)
            .map(|_| ())
            .map_err(|e| e.to_string())
    })
    .unwrap_err();
    assert!(
        err.contains("--ranks-per-run 2 must divide the 3 ranks"),
        "{err}"
    );
    // batch.csv alike but for the wall times (column `wall_time_s`).
    let table = |d: &str| {
        let t = std::fs::read_to_string(dir.join(d).join("batch.csv")).unwrap();
        let head: Vec<String> = t
            .lines()
            .next()
            .unwrap()
            .split(',')
            .map(String::from)
            .collect();
        let w = head.iter().position(|h| h == "wall_time_s").unwrap();
        t.lines()
            .map(|l| {
                let mut c: Vec<&str> = l.split(',').collect();
                c.remove(w);
                c.join(",")
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(table("one"), table("ranks"));
    assert_eq!(table("one"), table("groups"));
    std::fs::remove_dir_all(&dir).unwrap();
}
