//! The communication a [`super::Domain`] needs, behind one trait: a handful of collectives.
//! [`Alone`] is one process (every call is local), [`ThreadComm`] runs several ranks as
//! threads of one process (tests of the decomposition without MPI), and `MpiComm`
//! (`--features mpi`, `super::mpi`) goes to MPI through rsmpi.
//!
//! Every call is collective: all ranks make it, in the same order.

use std::collections::VecDeque;
use std::rc::Rc;
use std::sync::{Arc, Barrier, Condvar, Mutex};

use glam::DVec3;

use crate::exact::ExactSum;

/// The collectives of a domain decomposition.
pub trait Comm {
    /// This process's rank, `0..size()`.
    fn rank(&self) -> usize;
    /// Number of ranks.
    fn size(&self) -> usize;
    /// Element-wise sum over the ranks, in place (integers: exact in any order).
    fn sum_i64(&self, v: &mut [i64]);
    /// Element-wise maximum over the ranks, in place (order-free).
    fn max_f64(&self, v: &mut [f64]);
    /// Sends `send[r]` to rank `r`, for every rank; returns what each rank sent here, by
    /// rank.
    fn all_to_all(&self, send: &[Vec<u8>]) -> Vec<Vec<u8>>;
    /// The per-step exchange: `send` holds the values for ranks 0, 1, … back to back
    /// (`send_counts[r]` for rank `r`); `recv` receives those of each rank back to back
    /// (`recv_counts[s]` from rank `s`). Allocates nothing once its buffers have grown.
    fn exchange_f64(
        &self,
        send: &[f64],
        send_counts: &[usize],
        recv: &mut [f64],
        recv_counts: &[usize],
    );
    /// Rank `root`'s `bytes` on every rank.
    fn broadcast(&self, root: usize, bytes: &mut Vec<u8>);
    /// Sends `v` to rank `to`, point to point (not collective): a batch's handout.
    fn send_u64(&self, to: usize, v: u64);
    /// Waits for a value sent here by [`Comm::send_u64`] from any rank; returns the sender
    /// and the value.
    fn recv_u64(&self) -> (usize, u64);
    /// The communicator of the ranks that give the same `color`, ranked in the order of
    /// their ranks here (`MPI_Comm_split`): a batch's group of ranks for one run.
    fn split(&self, color: usize) -> Rc<dyn Comm>;
}

/// The sum over the ranks of each rank's exact accumulator, exactly (its words added as
/// integers, `ExactSum::to_words`).
pub fn sum_exact(comm: &dyn Comm, x: &ExactSum) -> ExactSum {
    let mut w = x.to_words();
    comm.sum_i64(&mut w);
    ExactSum::from_words(&w)
}

/// The smallest and largest corner over the ranks of each rank's box `(lo, hi)`.
pub fn global_box(comm: &dyn Comm, (lo, hi): (DVec3, DVec3)) -> (DVec3, DVec3) {
    let mut ext = [-lo.x, -lo.y, -lo.z, hi.x, hi.y, hi.z];
    comm.max_f64(&mut ext);
    (
        DVec3::new(-ext[0], -ext[1], -ext[2]),
        DVec3::new(ext[3], ext[4], ext[5]),
    )
}

/// One process holding every ball: each collective is the identity.
#[derive(Clone, Copy, Debug, Default)]
pub struct Alone;

impl Comm for Alone {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn sum_i64(&self, _: &mut [i64]) {}
    fn max_f64(&self, _: &mut [f64]) {}
    fn all_to_all(&self, send: &[Vec<u8>]) -> Vec<Vec<u8>> {
        send.to_vec()
    }
    fn exchange_f64(&self, send: &[f64], _: &[usize], recv: &mut [f64], _: &[usize]) {
        recv.copy_from_slice(send);
    }
    fn broadcast(&self, _: usize, _: &mut Vec<u8>) {}
    fn send_u64(&self, _: usize, _: u64) {
        panic!("one process has no other rank to send to");
    }
    fn recv_u64(&self) -> (usize, u64) {
        panic!("one process has no other rank to receive from");
    }
    fn split(&self, _: usize) -> Rc<dyn Comm> {
        Rc::new(Alone)
    }
}

/// Ranks as threads of one process, for tests: each thread holds one `ThreadComm` of a
/// group made by [`ThreadComm::group`]. Collectives meet at a barrier and exchange
/// through shared mailboxes; sums and maxima are taken in rank order.
pub struct ThreadComm {
    rank: usize,
    shared: Arc<Shared>,
}

struct Shared {
    size: usize,
    barrier: Barrier,
    /// `mail[from * size + to]`.
    mail: Mutex<Vec<Vec<u8>>>,
    /// Point-to-point values waiting for each rank: (sender, value).
    post: Mutex<Vec<VecDeque<(usize, u64)>>>,
    posted: Condvar,
    /// A group being split off, left by its lowest rank (`split`) for the others to take.
    split_off: Mutex<Vec<Option<Arc<Shared>>>>,
}

impl Shared {
    fn new(size: usize) -> Shared {
        Shared {
            size,
            barrier: Barrier::new(size),
            mail: Mutex::new(vec![Vec::new(); size * size]),
            post: Mutex::new(vec![VecDeque::new(); size]),
            posted: Condvar::new(),
            split_off: Mutex::new(vec![None; size]),
        }
    }
}

impl ThreadComm {
    /// A group of `size` ranks; give element `r` to the thread of rank `r`.
    pub fn group(size: usize) -> Vec<ThreadComm> {
        assert!(size > 0, "a group needs at least one rank");
        let shared = Arc::new(Shared::new(size));
        (0..size)
            .map(|rank| ThreadComm {
                rank,
                shared: shared.clone(),
            })
            .collect()
    }

    /// Element-wise fold of every rank's `v`, in rank order, into `v`.
    fn reduce<T: Copy>(
        &self,
        v: &mut [T],
        to: fn(T) -> [u8; 8],
        from: fn([u8; 8]) -> T,
        fold: fn(T, T) -> T,
    ) {
        let bytes: Vec<u8> = v.iter().flat_map(|&x| to(x)).collect();
        let all = self.all_to_all(&vec![bytes; self.shared.size]);
        for (k, x) in v.iter_mut().enumerate() {
            let word = |b: &Vec<u8>| from(b[8 * k..8 * k + 8].try_into().unwrap());
            *x = all
                .iter()
                .skip(1)
                .fold(word(&all[0]), |acc, b| fold(acc, word(b)));
        }
    }
}

impl Comm for ThreadComm {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.shared.size
    }
    fn sum_i64(&self, v: &mut [i64]) {
        self.reduce(v, i64::to_le_bytes, i64::from_le_bytes, |a, b| a + b);
    }
    fn max_f64(&self, v: &mut [f64]) {
        self.reduce(v, f64::to_le_bytes, f64::from_le_bytes, f64::max);
    }
    fn all_to_all(&self, send: &[Vec<u8>]) -> Vec<Vec<u8>> {
        let (n, me) = (self.shared.size, self.rank);
        assert_eq!(send.len(), n, "one message per rank");
        {
            let mut mail = self.shared.mail.lock().unwrap();
            for (to, m) in send.iter().enumerate() {
                mail[me * n + to] = m.clone();
            }
        }
        self.shared.barrier.wait();
        let recv = {
            let mut mail = self.shared.mail.lock().unwrap();
            (0..n)
                .map(|from| std::mem::take(&mut mail[from * n + me]))
                .collect()
        };
        self.shared.barrier.wait();
        recv
    }
    fn exchange_f64(
        &self,
        send: &[f64],
        send_counts: &[usize],
        recv: &mut [f64],
        recv_counts: &[usize],
    ) {
        let mut msgs = Vec::with_capacity(send_counts.len());
        let mut at = 0;
        for &c in send_counts {
            msgs.push(
                send[at..at + c]
                    .iter()
                    .flat_map(|x| x.to_le_bytes())
                    .collect(),
            );
            at += c;
        }
        let got = self.all_to_all(&msgs);
        let mut at = 0;
        for (m, &c) in got.iter().zip(recv_counts) {
            assert_eq!(m.len(), 8 * c, "exchange: unexpected message length");
            for (k, x) in recv[at..at + c].iter_mut().enumerate() {
                *x = f64::from_le_bytes(m[8 * k..8 * k + 8].try_into().unwrap());
            }
            at += c;
        }
    }
    fn broadcast(&self, root: usize, bytes: &mut Vec<u8>) {
        let n = self.shared.size;
        let send: Vec<Vec<u8>> = if self.rank == root {
            vec![bytes.clone(); n]
        } else {
            vec![Vec::new(); n]
        };
        *bytes = std::mem::take(&mut self.all_to_all(&send)[root]);
    }
    fn send_u64(&self, to: usize, v: u64) {
        self.shared.post.lock().unwrap()[to].push_back((self.rank, v));
        self.shared.posted.notify_all();
    }
    fn recv_u64(&self) -> (usize, u64) {
        let mut post = self.shared.post.lock().unwrap();
        loop {
            if let Some(m) = post[self.rank].pop_front() {
                return m;
            }
            post = self.shared.posted.wait(post).unwrap();
        }
    }
    fn split(&self, color: usize) -> Rc<dyn Comm> {
        let n = self.shared.size;
        let colors: Vec<u64> = self
            .all_to_all(&vec![(color as u64).to_le_bytes().to_vec(); n])
            .iter()
            .map(|b| u64::from_le_bytes(b[..8].try_into().unwrap()))
            .collect();
        let members: Vec<usize> = (0..n).filter(|&r| colors[r] == color as u64).collect();
        let lowest = members[0];
        if self.rank == lowest {
            self.shared.split_off.lock().unwrap()[lowest] =
                Some(Arc::new(Shared::new(members.len())));
        }
        self.shared.barrier.wait();
        let shared = self.shared.split_off.lock().unwrap()[lowest]
            .clone()
            .expect("the group's lowest rank made it");
        // Every member has its copy before the lowest rank clears the slot.
        self.shared.barrier.wait();
        if self.rank == lowest {
            self.shared.split_off.lock().unwrap()[lowest] = None;
        }
        Rc::new(ThreadComm {
            rank: members.iter().position(|&r| r == self.rank).unwrap(),
            shared,
        })
    }
}
