//! The concurrency limit: requests in flight on the limited routes, against
//! their most, kept in one atomic. A permit is a count, not a guard: the
//! pipeline's per-request state returns it when the request is answered or
//! dropped (see `layers`).

use std::sync::atomic::{AtomicUsize, Ordering};

/// Requests in flight on the limited routes, against their most.
#[derive(Debug)]
pub struct Permits {
    in_flight: AtomicUsize,
    max: usize,
}

impl Permits {
    /// At most `max` (at least 1) at once.
    pub fn new(max: usize) -> Permits {
        Permits {
            in_flight: AtomicUsize::new(0),
            max: max.max(1),
        }
    }

    /// Takes a permit (the caller returns it with [`Permits::give_back`]);
    /// `false` when `max` are out.
    pub fn take(&self) -> bool {
        let before = self.in_flight.fetch_add(1, Ordering::Acquire);
        if before >= self.max {
            self.in_flight.fetch_sub(1, Ordering::Release);
            return false;
        }
        true
    }

    /// Returns a permit of [`Permits::take`].
    pub fn give_back(&self) {
        self.in_flight.fetch_sub(1, Ordering::Release);
    }

    /// Permits out now.
    pub fn in_flight(&self) -> usize {
        self.in_flight.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Past the most, a permit is refused until one is returned.
    #[test]
    fn permits_refuse_past_the_most() {
        let p = Permits::new(2);
        assert!(p.take() && p.take());
        assert!(!p.take());
        p.give_back();
        assert_eq!(p.in_flight(), 1);
        assert!(p.take());
        p.give_back();
        p.give_back();
        assert_eq!(p.in_flight(), 0);
    }
}
