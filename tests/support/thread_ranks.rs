//! Ranks as threads of the test process, each with its own [`ThreadComm`].

use std::rc::Rc;

use sanding::domain::comm::{Comm, ThreadComm};

/// Runs `f` on `ranks` thread-ranks, each with its own `Comm`; returns every rank's result,
/// by rank.
pub fn each_rank<T: Send + 'static>(
    ranks: usize,
    f: impl Fn(Rc<dyn Comm>) -> T + Send + Sync + Clone + 'static,
) -> Vec<T> {
    let handles: Vec<_> = ThreadComm::group(ranks)
        .into_iter()
        .map(|c| {
            let f = f.clone();
            std::thread::spawn(move || f(Rc::new(c)))
        })
        .collect();
    handles
        .into_iter()
        .map(|h| h.join().expect("a rank panicked"))
        .collect()
}
