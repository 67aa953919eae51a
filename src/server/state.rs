//! What every request shares: settings, the registry of libraries, the
//! weight cache, the episodes and the counters.

use super::cache::WeightCache;
use super::episodes::Episodes;
use super::metrics::{DecisionCounters, Metrics, ReloadTrigger, SharedCounters};
use crate::library::{Library, LibraryError};
use arc_swap::ArcSwap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Settings of the service.
#[derive(Debug, Clone)]
pub struct Config {
    /// The library directory, re-read on reload.
    pub policies_dir: PathBuf,
    /// The admin token; `None` disables the admin routes (404).
    pub admin_token: Option<String>,
    /// Most live episodes; more are refused with 503.
    pub max_episodes: usize,
    /// An episode not stepped for this long is dropped.
    pub episode_idle_timeout: Duration,
    /// Most weight vectors cached.
    pub weight_cache_entries: usize,
    /// Longest a request may take before it is answered with 503.
    pub request_timeout: Duration,
    /// Largest body, in bytes, of every route but the batch one.
    pub body_limit: usize,
    /// Largest body, in bytes, of `decide/batch`.
    pub batch_body_limit: usize,
    /// Most requests answered at once on the `/v1` and `/admin` routes; past
    /// it a request is refused at once with 503 and `Retry-After`. At least 1.
    pub max_concurrent_requests: usize,
}

/// Requests in flight past which the service answers 503 (`--max-concurrent-requests`).
pub const DEFAULT_MAX_CONCURRENT_REQUESTS: usize = 1024;

impl Default for Config {
    fn default() -> Self {
        Config {
            policies_dir: PathBuf::from("./policies"),
            admin_token: None,
            max_episodes: 100_000,
            episode_idle_timeout: Duration::from_secs(600),
            weight_cache_entries: 4096,
            request_timeout: Duration::from_secs(10),
            body_limit: 1 << 20,
            batch_body_limit: 16 << 20,
            max_concurrent_requests: DEFAULT_MAX_CONCURRENT_REQUESTS,
        }
    }
}

impl Config {
    /// The body limit of the route serving `path`.
    pub fn body_limit_for(&self, path: &str) -> usize {
        if path.ends_with("/decide/batch") {
            self.batch_body_limit
        } else {
            self.body_limit
        }
    }
}

/// One library in service. Immutable; requests and episodes hold it by `Arc`.
#[derive(Debug)]
pub struct LoadedLibrary {
    /// The id in URLs (the file stem).
    pub id: String,
    /// Unique per load: the weight cache's key.
    pub uid: u64,
    /// The library.
    pub lib: Library,
    /// Decisions made on it.
    pub decisions: SharedCounters,
}

/// The set of libraries in service, swapped whole on reload.
#[derive(Debug, Default)]
pub struct Registry {
    libraries: Vec<Arc<LoadedLibrary>>,
}

impl Registry {
    /// The library with this id.
    pub fn get(&self, id: &str) -> Option<&Arc<LoadedLibrary>> {
        self.libraries.iter().find(|l| l.id == id)
    }

    /// The libraries, sorted by id.
    pub fn libraries(&self) -> &[Arc<LoadedLibrary>] {
        &self.libraries
    }
}

static NEXT_UID: AtomicU64 = AtomicU64::new(1);

#[derive(Debug)]
struct Shared {
    config: Config,
    registry: ArcSwap<Registry>,
    ready: AtomicBool,
    cache: WeightCache,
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
        let old = self.0.registry.load_full();
        let mut loaded: Vec<Arc<LoadedLibrary>> = libraries
            .into_iter()
            .map(|(id, lib)| {
                let names: Vec<String> = lib.policies.iter().map(|p| p.name.clone()).collect();
                let decisions = match old.get(&id) {
                    Some(prev) if prev.decisions.fits(&names) => Arc::clone(&prev.decisions),
                    _ => Arc::new(DecisionCounters::new(names)),
                };
                Arc::new(LoadedLibrary {
                    id,
                    uid: NEXT_UID.fetch_add(1, Ordering::Relaxed),
                    lib,
                    decisions,
                })
            })
            .collect();
        loaded.sort_by(|a, b| a.id.cmp(&b.id));
        self.0
            .registry
            .store(Arc::new(Registry { libraries: loaded }));
        self.0.ready.store(true, Ordering::Release);
        let mut live: Vec<u64> = self
            .0
            .registry
            .load()
            .libraries
            .iter()
            .map(|l| l.uid)
            .collect();
        live.extend(self.0.episodes.library_uids());
        self.0.cache.retain_libraries(&live);
    }

    /// The libraries in service now; a request loads this once and finishes on it.
    pub fn registry(&self) -> Arc<Registry> {
        self.0.registry.load_full()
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

    /// Re-reads the library directory and swaps the set in only if every
    /// file validates; returns the ids now in service.
    ///
    /// # Errors
    /// The first file that failed, and why; the old set stays.
    pub async fn reload(&self) -> Result<Vec<String>, LibraryError> {
        let _guard = self.0.reload.lock().await;
        let dir = self.0.config.policies_dir.clone();
        let libs = tokio::task::spawn_blocking(move || load_libraries(&dir))
            .await
            .map_err(|e| LibraryError {
                source: self.0.config.policies_dir.display().to_string(),
                problem: format!("loading failed: {e}"),
            })??;
        let ids = libs.iter().map(|(id, _)| id.clone()).collect();
        self.install(libs);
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

/// File names ending so are MDP sources, not libraries: `serve` skips them.
pub const MDP_SOURCE_SUFFIX: &str = ".mdp.json";

/// Id of the built-in library served where the directory does not exist.
pub const REFERENCE_ID: &str = "fig5";

/// Every library file (`*.json`, `*.safetensors`) of `dir`, id = file stem,
/// sorted by id; the built-in reference library where `dir` does not exist.
/// Files named `*.mdp.json` are the MDP sources libraries are built from
/// (`policies/fig5.mdp.json` beside `policies/fig5.json`) and are skipped.
///
/// # Errors
/// A file that fails to load, two files with one stem, or no library file.
pub fn load_libraries(dir: &Path) -> Result<Vec<(String, Library)>, LibraryError> {
    let fail = |source: &Path, problem: String| LibraryError {
        source: source.display().to_string(),
        problem,
    };
    if !dir.exists() {
        return Ok(vec![(REFERENCE_ID.to_string(), Library::reference())]);
    }
    let entries =
        std::fs::read_dir(dir).map_err(|e| fail(dir, format!("cannot read the directory: {e}")))?;
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    for entry in entries {
        let path = entry
            .map_err(|e| fail(dir, format!("cannot read the directory: {e}")))?
            .path();
        let is_library = path.extension().and_then(|e| e.to_str()).is_some_and(|e| {
            e.eq_ignore_ascii_case("json") || e.eq_ignore_ascii_case("safetensors")
        });
        let is_mdp_source = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.to_ascii_lowercase().ends_with(MDP_SOURCE_SUFFIX));
        if !is_library || is_mdp_source || !path.is_file() {
            continue;
        }
        let Some(stem) = path
            .file_stem()
            .and_then(|s| s.to_str())
            .map(str::to_string)
        else {
            return Err(fail(&path, "the file name is not valid UTF-8".into()));
        };
        files.push((stem, path));
    }
    files.sort();
    for pair in files.windows(2) {
        if pair[0].0 == pair[1].0 {
            return Err(fail(
                &pair[1].1,
                format!(
                    "two library files have the id {:?} (also {})",
                    pair[0].0,
                    pair[0].1.display()
                ),
            ));
        }
    }
    if files.is_empty() {
        return Err(fail(
            dir,
            "no library files (*.json, *.safetensors) in the directory".into(),
        ));
    }
    files
        .into_iter()
        .map(|(id, path)| Library::load(&path).map(|lib| (id, lib)))
        .collect()
}
