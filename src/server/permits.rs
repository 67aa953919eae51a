//! The concurrency limit: requests in flight on the limited routes, against
//! their most, kept in one atomic (a permit is returned when dropped).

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

    /// A permit, or `None` when `max` are out.
    pub fn try_acquire(&self) -> Option<Permit<'_>> {
        let before = self.in_flight.fetch_add(1, Ordering::Acquire);
        if before >= self.max {
            self.in_flight.fetch_sub(1, Ordering::Release);
            return None;
        }
        Some(Permit(self))
    }

    /// Permits out now.
    pub fn in_flight(&self) -> usize {
        self.in_flight.load(Ordering::Relaxed)
    }
}

/// One request in flight; returned on drop.
#[derive(Debug)]
pub struct Permit<'a>(&'a Permits);

impl Drop for Permit<'_> {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Past the most, a permit is refused until one is returned.
    #[test]
    fn permits_refuse_past_the_most() {
        let p = Permits::new(2);
        let one = p.try_acquire();
        let two = p.try_acquire();
        assert!(one.is_some() && two.is_some());
        assert!(p.try_acquire().is_none());
        drop(one);
        assert_eq!(p.in_flight(), 1);
        assert!(p.try_acquire().is_some());
        drop(two);
        assert_eq!(p.in_flight(), 0);
    }
}
