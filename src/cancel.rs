//! Cancellation as a value: a token handed to every long loop, so that a stop request (a
//! signal caught by the command line, a Python interrupt, a test) ends a run at a point where
//! it can be continued, and the library never exits the process.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A shared stop flag. Clones share it; [`Cancel::default`] is a fresh one, so two runs with
/// two tokens never stop each other.
#[derive(Clone, Debug, Default)]
pub struct Cancel {
    inner: Arc<Flags>,
}

#[derive(Debug, Default)]
struct Flags {
    requested: AtomicBool,
    checkpointable: AtomicBool,
}

impl Cancel {
    /// A fresh token, not requested.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the run to stop at its next checkpointable point. Returns whether this was the
    /// first request.
    pub fn request(&self) -> bool {
        !self.inner.requested.swap(true, Ordering::SeqCst)
    }

    /// Whether a stop has been asked for.
    pub fn is_requested(&self) -> bool {
        self.inner.requested.load(Ordering::SeqCst)
    }

    /// Clears a request (a new run on the same token starts afresh).
    pub fn reset(&self) {
        self.inner.requested.store(false, Ordering::SeqCst);
    }

    /// Set by the run while it is at a stage that can stop with a checkpoint (the flow
    /// iterations); before that (specimen preparation) a stop loses the work so far, which a
    /// signal handler may prefer to answer by quitting at once.
    pub fn set_checkpointable(&self, yes: bool) {
        self.inner.checkpointable.store(yes, Ordering::SeqCst);
    }

    /// See [`Cancel::set_checkpointable`].
    pub fn is_checkpointable(&self) -> bool {
        self.inner.checkpointable.load(Ordering::SeqCst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clones_share_and_fresh_tokens_do_not() {
        let a = Cancel::new();
        let b = a.clone();
        let c = Cancel::new();
        assert!(a.request());
        assert!(!b.request(), "the second request is not the first");
        assert!(b.is_requested() && !c.is_requested());
        a.reset();
        assert!(!b.is_requested());
        b.set_checkpointable(true);
        assert!(a.is_checkpointable() && !c.is_checkpointable());
    }
}
