//! Shards of what every request writes (counters, log buffers, a network's
//! idle run states), so that the runtime's worker threads do not share a
//! cache line, or a lock, for every request.
//!
//! A thread takes a slot the first time it asks, round robin, and keeps it:
//! with no more threads than [`SHARDS`] writing, no two share one. Past
//! that, threads share slots, which costs contention and nothing else.
//! Readers (the `/metrics` scrape, the log's writer) go over every shard.

use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Shards of each sharded thing.
pub const SHARDS: usize = 8;

/// The calling thread's shard, below [`SHARDS`].
pub fn slot() -> usize {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    thread_local! {
        static SLOT: Cell<usize> = const { Cell::new(usize::MAX) };
    }
    SLOT.with(|s| {
        let mut slot = s.get();
        if slot >= SHARDS {
            slot = NEXT.fetch_add(1, Ordering::Relaxed) % SHARDS;
            s.set(slot);
        }
        slot
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A thread keeps its slot, one of the shards.
    #[test]
    fn threads_keep_their_slot() {
        let mine = slot();
        assert!(mine < SHARDS);
        assert_eq!(slot(), mine);
        let theirs = std::thread::spawn(|| (slot(), slot())).join();
        assert!(matches!(theirs, Ok((a, b)) if a == b && a < SHARDS));
    }
}
