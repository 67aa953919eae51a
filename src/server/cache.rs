//! The weight cache: `F_k(τ)` depends only on (library, spec, k), so it is
//! computed once and shared by every request that asks for it.

use crate::maths::discount::{Discount, Order};
use crate::maths::InputError;
use dashmap::DashMap;
use std::hash::{Hash, Hasher};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// What the weights were computed for. Equality is structural on the parsed
/// spec, so two spellings of one spec (field order, `1` vs `1.0`) share an entry.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightKey {
    /// The loaded library instance (a new one per load, so reloads never
    /// see stale weights).
    pub library: u64,
    /// The order.
    pub k: Order,
    /// The spec.
    pub discount: Discount,
}

// Parsed specs hold no NaN, so `PartialEq` is an equivalence.
impl Eq for WeightKey {}

fn hash_f64<H: Hasher>(x: f64, h: &mut H) {
    // + 0.0 folds −0.0 into 0.0, keeping Hash consistent with ==.
    (x + 0.0).to_bits().hash(h);
}

fn hash_opt<H: Hasher>(x: Option<f64>, h: &mut H) {
    match x {
        None => 0u8.hash(h),
        Some(x) => {
            1u8.hash(h);
            hash_f64(x, h);
        }
    }
}

fn hash_discount<H: Hasher>(d: &Discount, h: &mut H) {
    std::mem::discriminant(d).hash(h);
    match d {
        Discount::Exponential { gamma, deadline } => {
            hash_f64(*gamma, h);
            hash_opt(*deadline, h);
        }
        Discount::Hyperbolic {
            rate,
            power,
            deadline,
        } => {
            hash_f64(*rate, h);
            hash_f64(*power, h);
            hash_opt(*deadline, h);
        }
        Discount::Horizon { steps, deadline } => {
            hash_f64(*steps, h);
            hash_opt(*deadline, h);
        }
        Discount::Window { from, to, deadline } => {
            hash_f64(*from, h);
            hash_opt(*to, h);
            hash_opt(*deadline, h);
        }
        Discount::Piecewise { points, deadline } => {
            points.len().hash(h);
            for &(x, y) in points {
                hash_f64(x, h);
                hash_f64(y, h);
            }
            hash_opt(*deadline, h);
        }
        Discount::Mixture { terms } => {
            terms.len().hash(h);
            for (w, t) in terms {
                hash_f64(*w, h);
                hash_discount(t, h);
            }
        }
    }
}

impl Hash for WeightKey {
    fn hash<H: Hasher>(&self, h: &mut H) {
        self.library.hash(h);
        self.k.hash(h);
        hash_discount(&self.discount, h);
    }
}

/// The weights of one key, and the error bound of the values they give
/// (reference §2.8; `None` for exact timelines). Reads as its weights.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    weights: Vec<f64>,
    error_bound: Option<f64>,
}

impl Weights {
    /// `weights`, whose values are off by at most `error_bound · Σ|g|`.
    pub fn new(weights: Vec<f64>, error_bound: Option<f64>) -> Weights {
        Weights {
            weights,
            error_bound,
        }
    }

    /// The error bound, as a fraction of the reward mass Σ|g|.
    pub fn error_bound(&self) -> Option<f64> {
        self.error_bound
    }
}

impl std::ops::Deref for Weights {
    type Target = [f64];

    fn deref(&self) -> &[f64] {
        &self.weights
    }
}

impl From<Vec<f64>> for Weights {
    fn from(weights: Vec<f64>) -> Weights {
        Weights::new(weights, None)
    }
}

/// The hasher of the caches: fast, and keyed per process (specs are the
/// clients' to choose, so their hashes must not be predictable).
type Hashing = foldhash::quality::RandomState;

/// A request's `(discount, k)` as it sent them, on one library: the text
/// index of the cache, which answers a repeated spec without parsing it.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TextKey {
    /// The loaded library instance.
    pub library: u64,
    /// The discount's JSON text, then a NUL, then k's text (empty when not sent).
    pub text: Box<str>,
}

impl TextKey {
    /// The key of `discount` and `k` as sent, on library instance `library`.
    pub fn new(library: u64, discount: &str, k: Option<&str>) -> TextKey {
        let k = k.unwrap_or("");
        let mut text = String::with_capacity(discount.len() + 1 + k.len());
        text.push_str(discount);
        text.push('\0');
        text.push_str(k);
        TextKey {
            library,
            text: text.into_boxed_str(),
        }
    }
}

/// A bounded map from [`WeightKey`] to weights, and from the text of a spec
/// as sent ([`TextKey`]) to its order and weights. When full, about half of
/// the entries, chosen pseudo-randomly, are dropped: cheap, and fair to no
/// one spec in particular.
#[derive(Debug)]
pub struct WeightCache {
    map: DashMap<WeightKey, Arc<Weights>, Hashing>,
    texts: DashMap<TextKey, (Order, Arc<Weights>), Hashing>,
    capacity: usize,
    hits: AtomicU64,
    misses: AtomicU64,
    evictions: AtomicU64,
}

impl WeightCache {
    /// A cache of at most `capacity` entries (0 disables caching).
    pub fn new(capacity: usize) -> Self {
        WeightCache {
            map: DashMap::with_hasher(Hashing::default()),
            texts: DashMap::with_hasher(Hashing::default()),
            capacity,
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            evictions: AtomicU64::new(0),
        }
    }

    /// The weights of `key`, if cached (counted as a hit or a miss).
    pub fn get(&self, key: &WeightKey) -> Option<Arc<Weights>> {
        match self.map.get(key) {
            Some(w) => {
                self.hits.fetch_add(1, Ordering::Relaxed);
                Some(Arc::clone(w.value()))
            }
            None => {
                self.misses.fetch_add(1, Ordering::Relaxed);
                None
            }
        }
    }

    /// Keeps `weights` for `key` (dropping about half of the entries first
    /// when full; nothing when the capacity is 0).
    pub fn insert(&self, key: WeightKey, weights: Arc<Weights>) {
        if self.capacity > 0 {
            if self.map.len() >= self.capacity {
                self.evict();
            }
            self.map.insert(key, weights);
        }
    }

    /// The weights of `key`, computed by `compute` on a miss.
    ///
    /// # Errors
    /// Whatever `compute` returns; errors are not cached.
    pub fn get_or_compute(
        &self,
        key: WeightKey,
        compute: impl FnOnce(&Discount, Order) -> Result<Weights, InputError>,
    ) -> Result<Arc<Weights>, InputError> {
        if let Some(w) = self.get(&key) {
            return Ok(w);
        }
        let weights = Arc::new(compute(&key.discount, key.k)?);
        self.insert(key, Arc::clone(&weights));
        Ok(weights)
    }

    /// The order and weights a spec sent as this text was answered with
    /// (a hit is counted; a miss is not, as [`WeightCache::get`] follows).
    pub fn get_text(&self, key: &TextKey) -> Option<(Order, Arc<Weights>)> {
        let hit = self.texts.get(key).map(|e| (e.0, Arc::clone(&e.1)))?;
        self.hits.fetch_add(1, Ordering::Relaxed);
        Some(hit)
    }

    /// Keeps the order and weights of a spec sent as this text.
    pub fn insert_text(&self, key: TextKey, k: Order, weights: Arc<Weights>) {
        if self.capacity > 0 {
            if self.texts.len() >= self.capacity {
                self.halve(&self.texts);
            }
            self.texts.insert(key, (k, weights));
        }
    }

    /// The order and weights kept for a spec sent as this text, else
    /// those `make` gives, then kept under the text.
    ///
    /// # Errors
    /// Those of `make`.
    pub fn by_text<E>(
        &self,
        key: TextKey,
        make: impl FnOnce() -> Result<(Order, Arc<Weights>), E>,
    ) -> Result<(Order, Arc<Weights>), E> {
        if let Some(hit) = self.get_text(&key) {
            return Ok(hit);
        }
        let (k, weights) = make()?;
        self.insert_text(key, k, Arc::clone(&weights));
        Ok((k, weights))
    }

    fn evict(&self) {
        self.halve(&self.map);
    }

    /// Drops about half of `map`'s entries, drawn anew on every eviction.
    fn halve<K: Eq + std::hash::Hash, V>(&self, map: &DashMap<K, V, Hashing>) {
        let mut rng =
            crate::maths::rng::SplitMix64::new(self.evictions.fetch_add(1, Ordering::Relaxed));
        map.retain(|_, _| rng.next_u64() & 1 == 0);
    }

    /// Drops the entries of library instances no longer in `live`.
    pub fn retain_libraries(&self, live: &[u64]) {
        self.map.retain(|k, _| live.contains(&k.library));
        self.texts.retain(|k, _| live.contains(&k.library));
    }

    /// Entries held.
    pub fn len(&self) -> usize {
        self.map.len()
    }

    /// Whether the cache is empty.
    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }

    /// Lookups answered from the cache.
    pub fn hits(&self) -> u64 {
        self.hits.load(Ordering::Relaxed)
    }

    /// Lookups that computed the weights.
    pub fn misses(&self) -> u64 {
        self.misses.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(steps: f64) -> WeightKey {
        WeightKey {
            library: 1,
            k: crate::library::DEFAULT_K,
            discount: Discount::Horizon {
                steps,
                deadline: None,
            },
        }
    }

    /// A second lookup of one key is a hit and gives what was kept.
    #[test]
    fn second_lookup_hits() {
        let c = WeightCache::new(8);
        assert!(c.get(&key(3.0)).is_none());
        c.insert(key(3.0), Arc::new(vec![1.0, 2.0].into()));
        assert_eq!(
            c.get(&key(3.0)).as_deref().map(|w| &w[..]),
            Some(&[1.0, 2.0][..])
        );
        assert_eq!((c.hits(), c.misses()), (1, 1));
    }

    /// The cache never holds more than its capacity.
    #[test]
    fn stays_bounded() {
        let c = WeightCache::new(16);
        for i in 0..1000 {
            c.insert(key(f64::from(i)), Arc::new(vec![0.0].into()));
            assert!(c.len() <= 16);
        }
    }

    /// A cache of capacity 0 keeps nothing.
    #[test]
    fn capacity_zero_keeps_nothing() {
        let c = WeightCache::new(0);
        c.insert(key(1.0), Arc::new(vec![0.0].into()));
        assert!(c.is_empty());
    }
}
