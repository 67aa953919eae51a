//! The γ grids of heads sent inline (`POST /v1/weights`, `POST /v1/decide`):
//! each grid's factorisation computed once per `(grid, precision, H)` and
//! kept in a bounded cache, under a uid that keys its weights in the weight
//! cache as a library's uid keys a library's.

use super::registry::next_uid;
use crate::maths::heads::Grid;
use crate::maths::InputError;
use dashmap::DashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Grids kept at once. A grid of 64 factors over H = 1024 holds about
/// 0.3 MB; one of 512 factors over the largest inline H about 16 MB.
pub const GRID_CACHE_ENTRIES: usize = 32;

/// One grid in the cache.
#[derive(Debug)]
pub struct LoadedGrid {
    uid: u64,
    grid: Grid,
}

impl LoadedGrid {
    /// Unique per factorisation: the weight cache's key.
    pub fn uid(&self) -> u64 {
        self.uid
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }
}

/// What a grid is cached by: its factors and precision bit for bit, and H.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct GridKey {
    gammas: Vec<u64>,
    precision: u64,
    horizon: usize,
}

/// The bounded cache of grids. When full, about half of the entries,
/// chosen pseudo-randomly, are dropped (as the weight cache does).
#[derive(Debug)]
pub struct GridCache {
    map: DashMap<GridKey, Arc<LoadedGrid>>,
    capacity: usize,
    evictions: AtomicU64,
}

impl Default for GridCache {
    fn default() -> Self {
        GridCache::new(GRID_CACHE_ENTRIES)
    }
}

impl GridCache {
    /// At most `capacity` grids (0 keeps none).
    pub fn new(capacity: usize) -> Self {
        GridCache {
            map: DashMap::new(),
            capacity,
            evictions: AtomicU64::new(0),
        }
    }

    /// The grid of `(gammas, precision, horizon)`, factorised on a miss.
    ///
    /// # Errors
    /// A grid, precision or horizon the inversion refuses.
    pub fn get_or_build(
        &self,
        gammas: &[f64],
        precision: f64,
        horizon: usize,
    ) -> Result<Arc<LoadedGrid>, InputError> {
        let key = GridKey {
            gammas: gammas.iter().map(|g| (g + 0.0).to_bits()).collect(),
            precision: (precision + 0.0).to_bits(),
            horizon,
        };
        if let Some(g) = self.map.get(&key) {
            return Ok(Arc::clone(g.value()));
        }
        let loaded = Arc::new(LoadedGrid {
            uid: next_uid(),
            grid: Grid::new(gammas, horizon, precision)?,
        });
        if self.capacity > 0 {
            if self.map.len() >= self.capacity {
                let mut rng = crate::maths::rng::SplitMix64::new(
                    self.evictions.fetch_add(1, Ordering::Relaxed),
                );
                self.map.retain(|_, _| rng.next_u64() & 1 == 0);
            }
            self.map.insert(key, Arc::clone(&loaded));
        }
        Ok(loaded)
    }

    /// The uids of the grids held (their weights stay cached on reload).
    pub fn uids(&self) -> Vec<u64> {
        self.map.iter().map(|g| g.uid).collect()
    }

    /// Grids held.
    pub fn len(&self) -> usize {
        self.map.len()
    }

    /// Whether no grid is held.
    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }
}
