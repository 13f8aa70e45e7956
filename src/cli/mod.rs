//! Command-line front ends. They parse, call the library and print; no physics here.
pub mod analytical;
pub mod batch;
pub mod bench;
pub mod lab;
pub mod reproduce;
pub mod run;

use std::rc::Rc;

use sanding::domain::comm::{Alone, Comm};

/// Whether an error is a run stopped on request with its state saved (exit status 130).
pub fn is_stop(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        matches!(
            c.downcast_ref::<sanding::scenario::run::RunError>(),
            Some(sanding::scenario::run::RunError::Interrupted { .. })
        )
    })
}

/// Runs `f` on this process's MPI rank when mpirun (or mpiexec, srun) started it, in a
/// build with `--features mpi` (docs/mpi.md), each rank with `threads` workers or its share
/// of the node's cores; otherwise in one process with `threads` workers (default: all
/// cores). Rank 0 returns `f`'s result; the other ranks exit here, quietly, with the status
/// rank 0 will have (0, 130 for a stop, 1 for an error).
pub(crate) fn on_ranks<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce(Rc<dyn Comm>) -> anyhow::Result<T> + Send,
) -> anyhow::Result<T> {
    #[cfg(feature = "mpi")]
    if sanding::domain::mpi::launched_by_mpirun() {
        return on_mpi_ranks(threads, f);
    }
    run::pool(threads)?.install(|| f(Rc::new(Alone)))
}

/// [`on_ranks`] for a process that mpirun started (`launched_by_mpirun`).
#[cfg(feature = "mpi")]
pub(crate) fn on_mpi_ranks<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce(Rc<dyn Comm>) -> anyhow::Result<T> + Send,
) -> anyhow::Result<T> {
    if threads == Some(0) {
        anyhow::bail!("--threads must be at least 1");
    }
    let n = threads.unwrap_or(
        (std::thread::available_parallelism().map_or(1, |n| n.get())
            / sanding::domain::mpi::local_ranks())
        .max(1),
    );
    let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build()?;
    // MPI is initialised and called on the one worker that runs this closure
    // (MPI_THREAD_FUNNELED), and finalised there when the communicator goes.
    let (rank, result) = pool.install(|| match sanding::domain::mpi::MpiComm::init() {
        Ok(c) => {
            let comm: Rc<dyn Comm> = Rc::new(c);
            if comm.rank() != 0 {
                // Every rank takes part in the specimen's stages; rank 0 reports them.
                std::env::set_var("SANDING_QUIET", "1");
            }
            (comm.rank(), f(comm))
        }
        Err(e) => (0, Err(anyhow::Error::msg(e))),
    });
    if rank != 0 {
        std::process::exit(match &result {
            Ok(_) => 0,
            Err(e) if is_stop(e) => crate::STOPPED_EXIT,
            Err(_) => 1,
        });
    }
    result
}

/// The stop token of this process's run: the first Ctrl-C, SIGTERM or SIGHUP (what batch
/// schedulers, `timeout` and a closed terminal send) asks the run to checkpoint at the end of
/// the current flow iteration; a signal while the run cannot checkpoint (specimen
/// preparation), or a second one, quits at once with exit status 130, leaving only files
/// that were completely written.
pub fn stop_token() -> sanding::cancel::Cancel {
    let token = sanding::cancel::Cancel::new();
    let handler = token.clone();
    let _ = ctrlc::set_handler(move || {
        if handler.is_checkpointable() && handler.request() {
            eprintln!(
                "\nstop requested: checkpointing at the end of this flow iteration (again to quit now)"
            );
        } else {
            eprintln!("\ninterrupted");
            std::process::exit(crate::STOPPED_EXIT);
        }
    });
    token
}

/// The most seeds one command takes (an ensemble of more is a batch of batches).
pub const MAX_SEEDS: u64 = 10_000;

/// `--seeds N | --seed-list K,K,...`, shared by `run`, `reproduce` and `lab calibrate`
/// (each command's help says what it does with them).
#[derive(Debug, clap::Args)]
pub struct SeedArgs {
    /// Seeds 1 to N: one run (or reproduction) per seed, or, for `lab calibrate`, an
    /// objective averaged over their packings.
    #[arg(long, value_name = "N", conflicts_with = "seed_list")]
    seeds: Option<u64>,
    /// These seeds, comma separated, in place of 1 to N.
    #[arg(long, value_name = "K,K,...")]
    seed_list: Option<String>,
}

impl SeedArgs {
    /// The seeds given, `None` when neither option is.
    pub fn get(&self) -> anyhow::Result<Option<Vec<u64>>> {
        use anyhow::Context;
        if let Some(n) = self.seeds {
            anyhow::ensure!(
                (1..=MAX_SEEDS).contains(&n),
                "--seeds must be in [1, {MAX_SEEDS}] (got {n})"
            );
            return Ok(Some((1..=n).collect()));
        }
        self.seed_list
            .as_deref()
            .map(|l| {
                l.split(',')
                    .map(|t| t.trim().parse::<u64>())
                    .collect::<Result<Vec<_>, _>>()
                    .with_context(|| {
                        format!("--seed-list: expected comma-separated seeds, got {l:?}")
                    })
                    .and_then(|s| {
                        anyhow::ensure!(
                            s.len() as u64 <= MAX_SEEDS,
                            "--seed-list holds {} seeds, more than {MAX_SEEDS}",
                            s.len()
                        );
                        Ok(s)
                    })
            })
            .transpose()
    }
}
