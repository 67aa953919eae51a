//! Requests and latency by (route, status), in a table allocated once and
//! counted with atomics: recording a request takes no lock and no allocation.
//!
//! A route is registered by its template (`/v1/libraries/{id}/decide`) once,
//! under a lock, and counted by its index. Each route has a few status
//! slots, claimed on first use; statuses past them share a locked list. The
//! counts of the slots are sharded by writing thread, and summed when read.

use crate::shard::{self, SHARDS};
use std::sync::atomic::{AtomicU16, AtomicU64, Ordering};
use std::sync::{Mutex, OnceLock};

/// Upper bounds of the latency histogram, in seconds.
pub const LATENCY_BUCKETS: [f64; 12] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.5, 1.0,
];

/// The same bounds in nanoseconds.
const BOUNDS_NANOS: [u64; 12] = [
    100_000,
    250_000,
    500_000,
    1_000_000,
    2_500_000,
    5_000_000,
    10_000_000,
    25_000_000,
    50_000_000,
    100_000_000,
    500_000_000,
    1_000_000_000,
];

/// Most routes counted by name (the service has 17, plus `unmatched`); see
/// [`RouteTable::index`] for what happens past them.
const MAX_ROUTES: usize = 64;

/// Status slots per route counted without a lock.
const STATUS_SLOTS: usize = 6;

/// A latency histogram, per bucket (not cumulative); the last bucket holds
/// what is past the largest bound.
#[derive(Debug, Clone, Default)]
pub struct Histogram {
    /// Requests per bucket of [`LATENCY_BUCKETS`], then those past it.
    pub buckets: [u64; LATENCY_BUCKETS.len() + 1],
    /// Total time, in nanoseconds.
    pub sum_nanos: u64,
}

impl Histogram {
    /// Requests counted.
    pub fn count(&self) -> u64 {
        self.buckets.iter().sum()
    }

    fn observe(&mut self, nanos: u64) {
        self.buckets[bucket(nanos)] += 1;
        self.sum_nanos += nanos;
    }
}

fn bucket(nanos: u64) -> usize {
    BOUNDS_NANOS
        .iter()
        .position(|&b| nanos <= b)
        .unwrap_or(BOUNDS_NANOS.len())
}

/// The counts of one (route, status) in one shard, on cache lines of its own.
#[derive(Debug, Default)]
#[repr(align(128))]
struct Counts {
    buckets: [AtomicU64; LATENCY_BUCKETS.len() + 1],
    sum_nanos: AtomicU64,
}

impl Counts {
    fn observe(&self, nanos: u64) {
        self.buckets[bucket(nanos)].fetch_add(1, Ordering::Relaxed);
        self.sum_nanos.fetch_add(nanos, Ordering::Relaxed);
    }

    fn add_to(&self, h: &mut Histogram) {
        h.sum_nanos += self.sum_nanos.load(Ordering::Relaxed);
        for (n, b) in h.buckets.iter_mut().zip(&self.buckets) {
            *n += b.load(Ordering::Relaxed);
        }
    }
}

#[derive(Debug, Default)]
struct RouteSlot {
    name: OnceLock<Box<str>>,
    /// The status each slot counts; 0 while free. Written once per slot,
    /// then only read.
    statuses: [AtomicU16; STATUS_SLOTS],
    /// Statuses past the slots.
    more: Mutex<Vec<(u16, Histogram)>>,
}

impl RouteSlot {
    /// The slot counting `status`, claimed if it has none; `None` when every
    /// slot counts another status.
    fn slot_of(&self, status: u16) -> Option<usize> {
        for (i, slot) in self.statuses.iter().enumerate() {
            let s = slot.load(Ordering::Acquire);
            if s == status {
                return Some(i);
            }
            if s == 0 {
                match slot.compare_exchange(0, status, Ordering::AcqRel, Ordering::Acquire) {
                    Ok(_) => return Some(i),
                    Err(s) if s == status => return Some(i),
                    Err(_) => {}
                }
            }
        }
        None
    }

    fn observe_more(&self, status: u16, nanos: u64) {
        if let Ok(mut more) = self.more.lock() {
            match more.iter_mut().find(|(s, _)| *s == status) {
                Some((_, h)) => h.observe(nanos),
                None => {
                    let mut h = Histogram::default();
                    h.observe(nanos);
                    more.push((status, h));
                }
            }
        }
    }
}

/// Requests and latency by route and status. The counts are kept in
/// [`SHARDS`] copies, one per writing thread (see [`crate::shard`]), summed
/// when read: two worker threads answering the same route do not write the
/// same cache line.
#[derive(Debug)]
pub struct RouteTable {
    routes: Box<[RouteSlot]>,
    /// `counts[shard][route * STATUS_SLOTS + slot]`.
    counts: Box<[Box<[Counts]>]>,
    register: Mutex<()>,
}

impl Default for RouteTable {
    fn default() -> Self {
        RouteTable {
            routes: (0..MAX_ROUTES).map(|_| RouteSlot::default()).collect(),
            counts: (0..SHARDS)
                .map(|_| {
                    (0..MAX_ROUTES * STATUS_SLOTS)
                        .map(|_| Counts::default())
                        .collect()
                })
                .collect(),
            register: Mutex::new(()),
        }
    }
}

impl RouteTable {
    /// The index of `route`, registered on first use. Past [`MAX_ROUTES`]
    /// names (which the service's routes never reach) the last slot holds
    /// the rest, under its own name.
    pub fn index(&self, route: &str) -> usize {
        if let Some(i) = self.find(route) {
            return i;
        }
        let _guard = self.register.lock();
        if let Some(i) = self.find(route) {
            return i;
        }
        match self.routes.iter().position(|r| r.name.get().is_none()) {
            Some(i) => {
                let _ = self.routes[i].name.set(route.into());
                i
            }
            None => self.routes.len() - 1,
        }
    }

    fn find(&self, route: &str) -> Option<usize> {
        self.routes
            .iter()
            .map_while(|r| r.name.get())
            .position(|name| **name == *route)
    }

    /// The name of route `index` (empty before it is registered).
    pub fn name(&self, index: usize) -> &str {
        self.routes
            .get(index)
            .and_then(|r| r.name.get())
            .map_or("", |n| n)
    }

    /// Counts one request of route `index` answered with `status` after `nanos`.
    pub fn record(&self, index: usize, status: u16, nanos: u64) {
        let Some(r) = self.routes.get(index) else {
            return;
        };
        match r.slot_of(status) {
            Some(slot) => {
                if let Some(c) = self
                    .counts
                    .get(shard::slot())
                    .and_then(|c| c.get(index * STATUS_SLOTS + slot))
                {
                    c.observe(nanos);
                }
            }
            None => r.observe_more(status, nanos),
        }
    }

    /// Every (route, status) counted so far, with its histogram, sorted.
    pub fn snapshot(&self) -> Vec<(String, u16, Histogram)> {
        let mut out = Vec::new();
        for (index, r) in self.routes.iter().enumerate() {
            let Some(name) = r.name.get() else { break };
            for (slot, status) in r.statuses.iter().enumerate() {
                let status = status.load(Ordering::Acquire);
                if status != 0 {
                    let mut h = Histogram::default();
                    for shard in &self.counts {
                        if let Some(c) = shard.get(index * STATUS_SLOTS + slot) {
                            c.add_to(&mut h);
                        }
                    }
                    out.push((name.to_string(), status, h));
                }
            }
            if let Ok(more) = r.more.lock() {
                out.extend(more.iter().map(|(s, h)| (name.to_string(), *s, h.clone())));
            }
        }
        out.sort_by(|a, b| (&a.0, a.1).cmp(&(&b.0, b.1)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Routes keep their index; statuses past the slots are still counted;
    /// the buckets hold each observation once.
    #[test]
    fn counts_by_route_and_status() {
        let t = RouteTable::default();
        let a = t.index("/a");
        let b = t.index("/b/{id}");
        assert_eq!(t.index("/a"), a);
        assert_ne!(a, b);
        assert_eq!(t.name(b), "/b/{id}");
        for status in 200..(200 + STATUS_SLOTS as u16 + 3) {
            t.record(a, status, 150_000);
            t.record(a, status, 2_000_000_000);
        }
        t.record(b, 200, 100_000);
        let snap = t.snapshot();
        assert_eq!(snap.len(), STATUS_SLOTS + 3 + 1);
        for (route, _, h) in snap.iter().filter(|(r, _, _)| r == "/a") {
            assert_eq!(route, "/a");
            assert_eq!(h.count(), 2);
            assert_eq!(h.buckets[1], 1, "0.15 ms is in the 0.25 ms bucket");
            assert_eq!(h.buckets[LATENCY_BUCKETS.len()], 1, "2 s is past 1 s");
            assert_eq!(h.sum_nanos, 2_000_150_000);
        }
        let (_, status, h) = &snap[snap.len() - 1];
        assert_eq!(
            (*status, h.buckets[0]),
            (200, 1),
            "0.1 ms is in the first bucket"
        );
    }

    /// Counts written from many threads (so from many shards) add up.
    #[test]
    fn shards_add_up() {
        let t = std::sync::Arc::new(RouteTable::default());
        let a = t.index("/a");
        let threads: Vec<_> = (0..2 * SHARDS)
            .map(|_| {
                let t = std::sync::Arc::clone(&t);
                std::thread::spawn(move || {
                    for _ in 0..100 {
                        t.record(a, 200, 1_000);
                    }
                })
            })
            .collect();
        for th in threads {
            assert!(th.join().is_ok());
        }
        let snap = t.snapshot();
        assert_eq!(snap.len(), 1);
        assert_eq!(snap[0].2.count(), 200 * SHARDS as u64);
        assert_eq!(snap[0].2.sum_nanos, 200_000 * SHARDS as u64);
    }
}
