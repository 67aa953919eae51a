//! What every request shares: the settings, the registry of libraries in
//! service, the weight cache, the episodes and the counters; and the lookup
//! of a library by id.

use super::cache::WeightCache;
use super::cancel::Cancel;
use super::config::Config;
use super::episode_table::Episodes;
use super::error::ApiError;
use super::grids::GridCache;
use super::metrics::{Metrics, ReloadTrigger};
use super::permits::Permits;
use super::registry::{load_set_until, LibrarySet, LoadedLibrary, LoadedModel, Registry};
use crate::learning::runtime::Published;
use crate::learning::Learning;
use crate::library::{Library, LibraryError};
use arc_swap::ArcSwap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock, Weak};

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
    permits: Permits,
    learning: OnceLock<Arc<Learning>>,
    /// Held by whoever swaps the registry (install, a new version), so that
    /// no swap is lost to another; readers never take it.
    swapping: std::sync::Mutex<()>,
}

/// A handle on the state that does not keep it alive (learning's
/// publishers hold one).
#[derive(Debug, Clone)]
pub struct WeakAppState(Weak<Shared>);

impl WeakAppState {
    /// The state, while the service lives.
    pub fn upgrade(&self) -> Option<AppState> {
        self.0.upgrade().map(AppState)
    }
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
        AppState(Arc::new(Shared {
            permits: Permits::new(config.max_concurrent_requests),
            cache: WeightCache::new(config.weight_cache_entries),
            grids: GridCache::default(),
            episodes: Episodes::new(config.max_episodes, config.episode_idle_timeout),
            config,
            registry: ArcSwap::from_pointee(Registry::default()),
            ready: AtomicBool::new(false),
            metrics: Metrics::default(),
            reload: tokio::sync::Mutex::new(()),
            learning: OnceLock::new(),
            swapping: std::sync::Mutex::new(()),
        }))
    }

    /// A handle that does not keep the state alive.
    pub fn downgrade(&self) -> WeakAppState {
        WeakAppState(Arc::downgrade(&self.0))
    }

    /// Learning while serving, once started (`--learn`).
    pub fn learning(&self) -> Option<&Arc<Learning>> {
        self.0.learning.get()
    }

    /// Attaches learning (once; a second call is ignored).
    pub fn set_learning(&self, learning: Arc<Learning>) {
        let _ = self.0.learning.set(learning);
    }

    /// Puts a version learnt while serving in service, in place of the
    /// library of the same id: requests in flight and episodes keep the
    /// version they hold. `false` (nothing changed) when the id is not in
    /// service or already serves this version or a later one.
    pub fn install_version(&self, published: Published) -> bool {
        let _swap = self.0.swapping.lock();
        let current = self.0.registry.load_full();
        let Some(old) = current.get(&published.id) else {
            return false;
        };
        if published.version <= old.version() {
            return false;
        }
        let next = Arc::new(old.next_version(published.library, published.version));
        let registry = current.with_replaced(next);
        let mut live: Vec<u64> = registry.libraries().iter().map(|l| l.uid()).collect();
        self.0.registry.store(Arc::new(registry));
        live.extend(self.0.episodes.library_uids());
        self.0.cache.retain_libraries(&live);
        true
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
        let _swap = self.0.swapping.lock();
        let previous = self.0.registry.load_full();
        let mut registry = Registry::replacing_set(&previous, set);
        if let Some(learning) = self.learning() {
            // A learning library keeps its learner and current version.
            let ids: Vec<String> = learning.learners().map(|l| l.id().to_string()).collect();
            registry = registry.keeping(&previous, &ids);
        }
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
    pub fn permits(&self) -> &Permits {
        &self.0.permits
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
        // Dropped with this future (a timed-out or abandoned admin request):
        // the load stops between files and nothing is installed.
        let (cancel, _stops_when_dropped) = Cancel::new();
        let reading = self.0.config.reading;
        let libs = tokio::task::spawn_blocking(move || load_set_until(&dir, reading, &cancel))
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
