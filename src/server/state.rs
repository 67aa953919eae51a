//! What every request shares: the settings, the registry of libraries in
//! service, the weight cache, the episodes and the counters; and the lookup
//! of a library by id.

use super::cache::WeightCache;
use super::config::Config;
use super::episode_table::Episodes;
use super::error::ApiError;
use super::grids::GridCache;
use super::metrics::{Metrics, ReloadTrigger};
use super::registry::{load_set, LibrarySet, LoadedLibrary, LoadedModel, Registry};
use crate::library::{Library, LibraryError};
use arc_swap::ArcSwap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Debug)]
struct Shared {
    config: Config,
    registry: ArcSwap<Registry>,
    ready: AtomicBool,
    cache: WeightCache,
    grids: GridCache,
    episodes: Episodes,
    metrics: Metrics,
    reload: tokio::sync::Mutex<()>,
    in_flight: Arc<tokio::sync::Semaphore>,
}

/// The state of the service; cheap to clone.
#[derive(Debug, Clone)]
pub struct AppState(Arc<Shared>);

impl AppState {
    /// A ready service answering from `libraries` (id, library).
    pub fn new(libraries: Vec<(String, Library)>, config: Config) -> AppState {
        let state = AppState::loading(config);
        state.install(libraries);
        state
    }

    /// A service with no libraries yet: `/readyz` answers 503 until
    /// [`AppState::install`].
    pub fn loading(config: Config) -> AppState {
        let permits = config
            .max_concurrent_requests
            .clamp(1, tokio::sync::Semaphore::MAX_PERMITS);
        AppState(Arc::new(Shared {
            in_flight: Arc::new(tokio::sync::Semaphore::new(permits)),
            cache: WeightCache::new(config.weight_cache_entries),
            grids: GridCache::default(),
            episodes: Episodes::new(config.max_episodes, config.episode_idle_timeout),
            config,
            registry: ArcSwap::from_pointee(Registry::default()),
            ready: AtomicBool::new(false),
            metrics: Metrics::default(),
            reload: tokio::sync::Mutex::new(()),
        }))
    }

    /// Puts `libraries` in service, replacing the current set, and marks the
    /// service ready. Episodes keep the libraries they started on.
    pub fn install(&self, libraries: Vec<(String, Library)>) {
        self.install_set(LibrarySet {
            tables: libraries,
            models: Vec::new(),
        });
    }

    /// A ready service answering from a directory's whole set, model
    /// libraries included.
    pub fn from_set(set: LibrarySet, config: Config) -> AppState {
        let state = AppState::loading(config);
        state.install_set(set);
        state
    }

    /// [`AppState::install`] for a whole set, model libraries included.
    pub fn install_set(&self, set: LibrarySet) {
        let registry = Registry::replacing_set(&self.0.registry.load(), set);
        let mut live: Vec<u64> = registry.libraries().iter().map(|l| l.uid()).collect();
        live.extend(registry.models().iter().map(|l| l.uid()));
        self.0.registry.store(Arc::new(registry));
        self.0.ready.store(true, Ordering::Release);
        live.extend(self.0.episodes.library_uids());
        live.extend(self.0.grids.uids());
        self.0.cache.retain_libraries(&live);
    }

    /// The libraries in service now; a request loads this once and finishes on it.
    pub fn registry(&self) -> Arc<Registry> {
        self.0.registry.load_full()
    }

    /// The library `id` of the registry in service now.
    ///
    /// # Errors
    /// 503 before the libraries are loaded, 404 for an unknown id, 422 for a
    /// model library (a route that takes model libraries asks
    /// [`AppState::model`] first).
    pub fn library(&self, id: &str) -> Result<Arc<LoadedLibrary>, ApiError> {
        if !self.is_ready() {
            return Err(ApiError::NotReady);
        }
        let registry = self.0.registry.load();
        if let Some(lib) = registry.get(id) {
            return Ok(Arc::clone(lib));
        }
        if registry.model(id).is_some() {
            return Err(ApiError::invalid(
                "",
                format!("library {id:?} is a model library (it decides over observations with a network); this route takes tabular libraries"),
            ));
        }
        Err(ApiError::UnknownLibrary(id.to_string()))
    }

    /// The model library `id`, if `id` is one (`None` for a tabular or an
    /// unknown id).
    ///
    /// # Errors
    /// 503 before the libraries are loaded.
    pub fn model(&self, id: &str) -> Result<Option<Arc<LoadedModel>>, ApiError> {
        if !self.is_ready() {
            return Err(ApiError::NotReady);
        }
        Ok(self.0.registry.load().model(id).cloned())
    }

    /// Whether libraries have been installed.
    pub fn is_ready(&self) -> bool {
        self.0.ready.load(Ordering::Acquire)
    }

    /// The settings.
    pub fn config(&self) -> &Config {
        &self.0.config
    }

    /// The weight cache.
    pub fn cache(&self) -> &WeightCache {
        &self.0.cache
    }

    /// The γ grids of heads sent inline.
    pub fn grids(&self) -> &GridCache {
        &self.0.grids
    }

    /// The live episodes.
    pub fn episodes(&self) -> &Episodes {
        &self.0.episodes
    }

    /// Permits for requests in flight, one per request on the limited routes.
    pub fn in_flight(&self) -> &Arc<tokio::sync::Semaphore> {
        &self.0.in_flight
    }

    /// The counters.
    pub fn metrics(&self) -> &Metrics {
        &self.0.metrics
    }

    /// The Prometheus text of `GET /metrics`.
    pub fn render_metrics(&self) -> String {
        let registry = self.registry();
        let shown = super::metrics::Shown {
            libraries: registry
                .libraries()
                .iter()
                .map(|l| (l.id(), l.decisions().as_ref()))
                .chain(
                    registry
                        .models()
                        .iter()
                        .map(|l| (l.id(), l.decisions().as_ref())),
                )
                .collect(),
            cache: &self.0.cache,
            live_episodes: self.0.episodes.live(),
        };
        super::metrics::render(&self.0.metrics, &shown)
    }

    /// Re-reads the library directory and swaps the set in only if every
    /// file validates; returns the ids now in service.
    ///
    /// # Errors
    /// The first file that failed, and why; the old set stays.
    pub async fn reload(&self) -> Result<Vec<String>, LibraryError> {
        let _guard = self.0.reload.lock().await;
        let dir = self.0.config.policies_dir.clone();
        let libs = tokio::task::spawn_blocking(move || load_set(&dir))
            .await
            .map_err(|e| {
                LibraryError::new(
                    self.0.config.policies_dir.display().to_string(),
                    format!("loading failed: {e}"),
                )
            })??;
        let ids = libs.ids();
        self.install_set(libs);
        Ok(ids)
    }

    /// [`AppState::reload`], counted in the metrics and logged: the ids on
    /// success, the file and its problem on refusal.
    ///
    /// # Errors
    /// As [`AppState::reload`].
    pub async fn reload_from(&self, trigger: ReloadTrigger) -> Result<Vec<String>, LibraryError> {
        let result = self.reload().await;
        self.0.metrics.record_reload(trigger, result.is_ok());
        match &result {
            Ok(ids) => {
                tracing::info!(trigger = trigger.label(), libraries = ?ids, "libraries reloaded")
            }
            Err(e) => tracing::warn!(
                trigger = trigger.label(),
                file = %e.source,
                problem = %e.problem,
                "reload refused; the libraries in service are unchanged"
            ),
        }
        result
    }
}
