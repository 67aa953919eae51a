//! Work that stops with its request. A handler that starts costly work
//! (a batch, a rollout, weights by quadrature, a reload) makes a [`Cancel`]
//! and keeps its [`CancelOnDrop`]: when the request's future is dropped —
//! its timeout fired, or its client went away — the guard drops and the
//! work, which asks [`Cancel::is_cancelled`] between items, stops.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Whether the request that wants some work still wants it.
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

/// Cancels its [`Cancel`] when dropped (with the request's future).
#[derive(Debug)]
pub struct CancelOnDrop(Arc<AtomicBool>);

impl Cancel {
    /// A fresh token and the guard that cancels it.
    pub fn new() -> (Cancel, CancelOnDrop) {
        let flag = Arc::new(AtomicBool::new(false));
        (Cancel(Arc::clone(&flag)), CancelOnDrop(flag))
    }

    /// A token nothing cancels (work started by the server itself).
    pub fn never() -> Cancel {
        Cancel::default()
    }

    /// Whether the work should stop.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The token is cancelled once the guard is dropped, not before.
    #[test]
    fn dropping_the_guard_cancels() {
        let (c, guard) = Cancel::new();
        assert!(!c.is_cancelled());
        drop(guard);
        assert!(c.is_cancelled());
        assert!(!Cancel::never().is_cancelled());
    }
}
