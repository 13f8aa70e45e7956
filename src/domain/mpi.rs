//! [`Comm`] over MPI (rsmpi), built with `--features mpi`. Only the main thread of each
//! rank calls MPI (rayon's workers never do), so MPI runs at `MPI_THREAD_FUNNELED`.

use std::cell::RefCell;

use mpi::collective::SystemOperation;
use mpi::datatype::{Partition, PartitionMut};
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::{Count, Threading};

use std::rc::Rc;

use mpi::topology::Color;

use super::comm::Comm;

/// Whether this process was started by `mpirun`/`mpiexec` (OpenMPI, MPICH, PMIx or Slurm's
/// PMI): then the command line runs its work through MPI.
pub fn launched_by_mpirun() -> bool {
    [
        "OMPI_COMM_WORLD_SIZE",
        "PMI_SIZE",
        "PMIX_RANK",
        "MPI_LOCALNRANKS",
    ]
    .iter()
    .any(|v| std::env::var_os(v).is_some())
}

/// Ranks started on this node, from the launcher's environment (1 if it does not say).
pub fn local_ranks() -> usize {
    [
        "OMPI_COMM_WORLD_LOCAL_SIZE",
        "MPI_LOCALNRANKS",
        "SLURM_NTASKS_PER_NODE",
    ]
    .iter()
    .find_map(|v| std::env::var(v).ok()?.parse().ok())
    .unwrap_or(1)
}

/// `MPI_COMM_WORLD`, or a communicator split from it ([`Comm::split`]). MPI is finalised
/// when the world's is dropped; it can be initialised only once per process.
pub struct MpiComm {
    world: SimpleCommunicator,
    /// The world's only; a split communicator must be dropped before it.
    _universe: Option<Universe>,
    ints: RefCell<Vec<i64>>,
    floats: RefCell<Vec<f64>>,
    counts: RefCell<[Vec<Count>; 4]>,
}

impl MpiComm {
    /// Initialises MPI; fails if it was initialised before or the library refuses.
    pub fn init() -> Result<MpiComm, String> {
        let (universe, level) = mpi::initialize_with_threading(Threading::Funneled)
            .ok_or("MPI was already initialised in this process")?;
        if level < Threading::Funneled {
            return Err(format!(
                "the MPI library offers thread level {level:?}; sanding needs Funneled"
            ));
        }
        Ok(MpiComm {
            world: universe.world(),
            _universe: Some(universe),
            ints: RefCell::default(),
            floats: RefCell::default(),
            counts: RefCell::default(),
        })
    }

    /// Seconds since an arbitrary origin, the same clock on every rank (`MPI_Wtime`).
    pub fn wtime(&self) -> f64 {
        mpi::time()
    }
}

/// Displacements of back-to-back blocks of `counts`.
fn displacements(counts: &[Count], out: &mut Vec<Count>) {
    out.clear();
    let mut at = 0;
    for &c in counts {
        out.push(at);
        at += c;
    }
}

impl Comm for MpiComm {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }
    fn size(&self) -> usize {
        self.world.size() as usize
    }
    fn sum_i64(&self, v: &mut [i64]) {
        let mut send = self.ints.borrow_mut();
        send.clear();
        send.extend_from_slice(v);
        self.world
            .all_reduce_into(&send[..], v, SystemOperation::sum());
    }
    fn max_f64(&self, v: &mut [f64]) {
        let mut send = self.floats.borrow_mut();
        send.clear();
        send.extend_from_slice(v);
        self.world
            .all_reduce_into(&send[..], v, SystemOperation::max());
    }
    fn all_to_all(&self, send: &[Vec<u8>]) -> Vec<Vec<u8>> {
        let n = self.size();
        assert_eq!(send.len(), n, "one message per rank");
        let send_counts: Vec<Count> = send.iter().map(|m| m.len() as Count).collect();
        let mut recv_counts = vec![0 as Count; n];
        self.world
            .all_to_all_into(&send_counts[..], &mut recv_counts[..]);
        let (mut sd, mut rd) = (Vec::new(), Vec::new());
        displacements(&send_counts, &mut sd);
        displacements(&recv_counts, &mut rd);
        // One byte more than sent or received: an empty `Vec<u8>`'s address is 1, which
        // OpenMPI takes for MPI_IN_PLACE.
        let mut flat: Vec<u8> = send.concat();
        flat.push(0);
        let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
        let mut recv = vec![0u8; total + 1];
        {
            let s = Partition::new(&flat[..], &send_counts[..], &sd[..]);
            let mut r = PartitionMut::new(&mut recv[..], &recv_counts[..], &rd[..]);
            self.world.all_to_all_varcount_into(&s, &mut r);
        }
        rd.iter()
            .zip(&recv_counts)
            .map(|(&d, &c)| recv[d as usize..(d + c) as usize].to_vec())
            .collect()
    }
    fn exchange_f64(
        &self,
        send: &[f64],
        send_counts: &[usize],
        recv: &mut [f64],
        recv_counts: &[usize],
    ) {
        let mut c = self.counts.borrow_mut();
        let [sc, sd, rc, rd] = &mut *c;
        sc.clear();
        sc.extend(send_counts.iter().map(|&x| x as Count));
        rc.clear();
        rc.extend(recv_counts.iter().map(|&x| x as Count));
        displacements(sc, sd);
        displacements(rc, rd);
        let s = Partition::new(send, &sc[..], &sd[..]);
        let mut r = PartitionMut::new(recv, &rc[..], &rd[..]);
        self.world.all_to_all_varcount_into(&s, &mut r);
    }
    fn broadcast(&self, root: usize, bytes: &mut Vec<u8>) {
        let p = self.world.process_at_rank(root as i32);
        let mut len = bytes.len() as u64;
        p.broadcast_into(&mut len);
        bytes.resize(len as usize, 0);
        if len > 0 {
            p.broadcast_into(&mut bytes[..]);
        }
        bytes.truncate(len as usize);
    }
    fn send_u64(&self, to: usize, v: u64) {
        self.world.process_at_rank(to as i32).send(&v);
    }
    fn recv_u64(&self) -> (usize, u64) {
        // Probed at intervals: a blocking receive would spin a core for the whole wait
        // (the batch server waits for hours).
        while self.world.any_process().immediate_probe().is_none() {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let (v, status) = self.world.any_process().receive::<u64>();
        (status.source_rank() as usize, v)
    }
    fn split(&self, color: usize) -> Rc<dyn Comm> {
        let sub = self
            .world
            .split_by_color(Color::with_value(color as i32))
            .expect("every rank gives a colour");
        Rc::new(MpiComm {
            world: sub,
            _universe: None,
            ints: RefCell::default(),
            floats: RefCell::default(),
            counts: RefCell::default(),
        })
    }
}
