//! The table of live episodes (reference §7, paper Alg. 1): bounded in
//! number, each dropped when idle, each on the library it started on.

use super::registry::{LoadedLibrary, LoadedModel};
use crate::maths::discount::{Discount, Order};
use dashmap::DashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What an episode runs on: a tabular library or a model library.
#[derive(Debug, Clone)]
pub enum Held {
    /// A tabular library (steps send states).
    Table(Arc<LoadedLibrary>),
    /// A model library (steps send observations).
    Model(Arc<LoadedModel>),
}

impl Held {
    fn uid(&self) -> u64 {
        match self {
            Held::Table(l) => l.uid(),
            Held::Model(m) => m.uid(),
        }
    }
}

/// One live episode: the library it started on, its spec and order, and
/// how far it has come.
#[derive(Debug)]
struct Episode {
    library: Held,
    discount: Discount,
    k: Order,
    t: u64,
    last_used: Instant,
}

/// The live episodes, bounded in number and dropped when idle.
#[derive(Debug)]
pub struct Episodes {
    map: DashMap<String, Episode>,
    live: AtomicUsize,
    capacity: usize,
    idle_timeout: Duration,
}

impl Episodes {
    /// At most `capacity` live episodes, each dropped after `idle_timeout` unused.
    pub fn new(capacity: usize, idle_timeout: Duration) -> Self {
        Episodes {
            map: DashMap::new(),
            live: AtomicUsize::new(0),
            capacity,
            idle_timeout,
        }
    }

    /// Live episodes.
    pub fn live(&self) -> usize {
        self.live.load(Ordering::Relaxed)
    }

    /// Starts an episode on `library` with `discount` and `k` at t = 0,
    /// under the id `id`; `false` (nothing stored) when the table is full.
    pub fn start(
        &self,
        id: String,
        library: Arc<LoadedLibrary>,
        discount: Discount,
        k: Order,
    ) -> bool {
        self.start_on(id, Held::Table(library), discount, k)
    }

    /// [`Episodes::start`] on a tabular or a model library.
    pub fn start_on(&self, id: String, library: Held, discount: Discount, k: Order) -> bool {
        if !self.reserve() {
            return false;
        }
        self.map.insert(
            id,
            Episode {
                library,
                discount,
                k,
                t: 0,
                last_used: Instant::now(),
            },
        );
        true
    }

    fn reserve(&self) -> bool {
        self.live
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < self.capacity).then_some(n + 1)
            })
            .is_ok()
    }

    /// Ends an episode; `false` if there was none with this id.
    pub fn remove(&self, id: &str) -> bool {
        let removed = self.map.remove(id).is_some();
        if removed {
            self.live.fetch_sub(1, Ordering::AcqRel);
        }
        removed
    }

    /// Drops every episode idle for longer than the timeout; returns how many.
    pub fn sweep(&self) -> usize {
        let now = Instant::now();
        let mut dropped = 0;
        self.map.retain(|_, e| {
            let keep = now.duration_since(e.last_used) <= self.idle_timeout;
            dropped += usize::from(!keep);
            keep
        });
        self.live.fetch_sub(dropped, Ordering::AcqRel);
        dropped
    }

    /// How often the sweeper runs.
    pub fn sweep_interval(&self) -> Duration {
        (self.idle_timeout / 4).clamp(Duration::from_millis(50), Duration::from_secs(30))
    }

    /// The library instances episodes hold.
    pub fn library_uids(&self) -> Vec<u64> {
        let mut uids: Vec<u64> = self.map.iter().map(|e| e.library.uid()).collect();
        uids.sort_unstable();
        uids.dedup();
        uids
    }

    /// The tabular library a live episode runs on (an idle one is dropped
    /// here); `None` for an episode on a model library too.
    pub fn library_of(&self, id: &str) -> Option<Arc<LoadedLibrary>> {
        match self.held_by(id)? {
            Held::Table(l) => Some(l),
            Held::Model(_) => None,
        }
    }

    /// What a live episode runs on (an idle one is dropped here).
    pub fn held_by(&self, id: &str) -> Option<Held> {
        let e = self.map.get(id)?;
        if e.last_used.elapsed() > self.idle_timeout {
            drop(e);
            self.remove(id);
            return None;
        }
        Some(e.library.clone())
    }

    /// Moves the episode one step on: its new `t` and spec.
    pub fn advance(&self, id: &str) -> Option<(u64, Discount, Order)> {
        let mut e = self.map.get_mut(id)?;
        e.t = e.t.saturating_add(1);
        e.last_used = Instant::now();
        Some((e.t, e.discount.shifted(e.t), e.k))
    }
}
