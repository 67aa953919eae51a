//! The libraries in service: each loaded once into a [`LoadedLibrary`], the
//! whole set a [`Registry`] that is swapped whole on reload, and
//! [`load_set`], which reads a library directory.

use super::cancel::Cancel;
use super::metrics::DecisionCounters;
use crate::library::{Library, LibraryError, Reading};
use crate::model::ModelLibrary;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// One library in service. Immutable; requests and episodes hold it by `Arc`.
#[derive(Debug)]
pub struct LoadedLibrary {
    id: String,
    uid: u64,
    lib: Library,
    decisions: Arc<DecisionCounters>,
    version: u64,
}

static NEXT_UID: AtomicU64 = AtomicU64::new(1);

/// A new uid: libraries, model libraries and inline grids draw from one
/// counter, so that their weights never share a key in the weight cache.
pub(crate) fn next_uid() -> u64 {
    NEXT_UID.fetch_add(1, Ordering::Relaxed)
}

impl LoadedLibrary {
    /// `lib` in service under `id`, counting its decisions in `decisions`.
    pub fn new(id: String, lib: Library, decisions: Arc<DecisionCounters>) -> LoadedLibrary {
        LoadedLibrary {
            id,
            uid: next_uid(),
            lib,
            decisions,
            version: 0,
        }
    }

    /// Version `version` of this library (learnt while serving): the same
    /// id and decision counters, a new uid.
    pub fn next_version(&self, lib: Library, version: u64) -> LoadedLibrary {
        LoadedLibrary {
            id: self.id.clone(),
            uid: next_uid(),
            lib,
            decisions: Arc::clone(&self.decisions),
            version,
        }
    }

    /// The version in service: 0 for a library as loaded from its file, then
    /// 1, 2, … as learning publishes estimates.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// The id in URLs (the file stem).
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Unique per load: the weight cache's key, so a reload never sees
    /// stale weights.
    pub fn uid(&self) -> u64 {
        self.uid
    }

    /// The library.
    pub fn lib(&self) -> &Library {
        &self.lib
    }

    /// Decisions made on it.
    pub fn decisions(&self) -> &Arc<DecisionCounters> {
        &self.decisions
    }
}

/// One model library in service (reference §5.7): immutable, held by `Arc`
/// as a [`LoadedLibrary`] is.
#[derive(Debug)]
pub struct LoadedModel {
    id: String,
    uid: u64,
    model: ModelLibrary,
    decisions: Arc<DecisionCounters>,
}

impl LoadedModel {
    /// `model` in service under `id`, counting its decisions in `decisions`.
    pub fn new(id: String, model: ModelLibrary, decisions: Arc<DecisionCounters>) -> LoadedModel {
        LoadedModel {
            id,
            uid: next_uid(),
            model,
            decisions,
        }
    }

    /// The id in URLs (the manifest's file stem).
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Unique per load: the weight cache's key.
    pub fn uid(&self) -> u64 {
        self.uid
    }

    /// The version in service, as every decision carries it: always 0, a
    /// model library is its network as loaded (nothing learns it while it
    /// serves).
    pub fn version(&self) -> u64 {
        0
    }

    /// The model library.
    pub fn model(&self) -> &ModelLibrary {
        &self.model
    }

    /// Decisions made on it, by chosen row.
    pub fn decisions(&self) -> &Arc<DecisionCounters> {
        &self.decisions
    }
}

/// What a library directory holds: tabular libraries and model libraries,
/// each with its id.
#[derive(Debug, Default)]
pub struct LibrarySet {
    /// Library files (`fechner.library/v1`, JSON or safetensors).
    pub tables: Vec<(String, Library)>,
    /// Model library manifests (`fechner.model/v1`) with their networks.
    pub models: Vec<(String, ModelLibrary)>,
}

impl LibrarySet {
    /// Every id, sorted.
    pub fn ids(&self) -> Vec<String> {
        let mut ids: Vec<String> = self
            .tables
            .iter()
            .map(|(id, _)| id.clone())
            .chain(self.models.iter().map(|(id, _)| id.clone()))
            .collect();
        ids.sort();
        ids
    }
}

/// The set of libraries in service, sorted by id.
#[derive(Debug, Default)]
pub struct Registry {
    libraries: Vec<Arc<LoadedLibrary>>,
    models: Vec<Arc<LoadedModel>>,
}

impl Registry {
    /// `libraries` (id, library) in service, keeping the decision counters of
    /// `previous` where a library keeps its id and policy names.
    pub fn replacing(previous: &Registry, libraries: Vec<(String, Library)>) -> Registry {
        Registry::replacing_set(
            previous,
            LibrarySet {
                tables: libraries,
                models: Vec::new(),
            },
        )
    }

    /// [`Registry::replacing`] for a whole directory's set, model libraries
    /// included (their counters kept as a library's are).
    pub fn replacing_set(previous: &Registry, set: LibrarySet) -> Registry {
        let LibrarySet {
            tables: libraries,
            models,
        } = set;
        let mut models: Vec<Arc<LoadedModel>> = models
            .into_iter()
            .map(|(id, model)| {
                let decisions = match previous.model(&id) {
                    Some(prev) if prev.decisions.fits(model.rows()) => Arc::clone(&prev.decisions),
                    _ => Arc::new(DecisionCounters::new(model.rows().to_vec())),
                };
                Arc::new(LoadedModel::new(id, model, decisions))
            })
            .collect();
        models.sort_by(|a, b| a.id.cmp(&b.id));
        let mut loaded: Vec<Arc<LoadedLibrary>> = libraries
            .into_iter()
            .map(|(id, lib)| {
                let names: Vec<String> = lib.policies().iter().map(|p| p.name.clone()).collect();
                let decisions = match previous.get(&id) {
                    Some(prev) if prev.decisions.fits(&names) => Arc::clone(&prev.decisions),
                    _ => Arc::new(DecisionCounters::new(names)),
                };
                Arc::new(LoadedLibrary::new(id, lib, decisions))
            })
            .collect();
        loaded.sort_by(|a, b| a.id.cmp(&b.id));
        Registry {
            libraries: loaded,
            models,
        }
    }

    /// The model library with this id.
    pub fn model(&self, id: &str) -> Option<&Arc<LoadedModel>> {
        self.models.iter().find(|l| l.id == id)
    }

    /// The model libraries, sorted by id.
    pub fn models(&self) -> &[Arc<LoadedModel>] {
        &self.models
    }

    /// The library with this id.
    pub fn get(&self, id: &str) -> Option<&Arc<LoadedLibrary>> {
        self.libraries.iter().find(|l| l.id == id)
    }

    /// The libraries, sorted by id.
    pub fn libraries(&self) -> &[Arc<LoadedLibrary>] {
        &self.libraries
    }

    /// This set with `lib` in place of the library of the same id.
    pub fn with_replaced(&self, lib: Arc<LoadedLibrary>) -> Registry {
        Registry {
            libraries: self
                .libraries
                .iter()
                .map(|l| {
                    if l.id == lib.id {
                        Arc::clone(&lib)
                    } else {
                        Arc::clone(l)
                    }
                })
                .collect(),
            models: self.models.clone(),
        }
    }

    /// This set with the libraries of `previous` kept for the ids in `keep`
    /// (learning libraries keep their current version across a reload).
    pub fn keeping(mut self, previous: &Registry, keep: &[String]) -> Registry {
        for l in &mut self.libraries {
            if keep.contains(&l.id) {
                if let Some(prev) = previous.get(&l.id) {
                    *l = Arc::clone(prev);
                }
            }
        }
        self
    }
}

/// File names ending so are MDP sources, not libraries: `serve` skips them.
pub const MDP_SOURCE_SUFFIX: &str = ".mdp.json";

/// Id of the built-in library served where the directory does not exist.
pub const REFERENCE_ID: &str = "fig5";

/// Every library file (`*.json`, `*.safetensors`) of `dir`, id = file stem,
/// sorted by id; the built-in reference library where `dir` does not exist.
/// Files named `*.mdp.json` are the MDP sources libraries are built from
/// (`policies/fig5.mdp.json` beside `policies/fig5.json`) and are skipped. A
/// JSON file whose `format` is `fechner.model/v1` is a model library
/// manifest, loaded with its network (`*.onnx` files are networks, not
/// libraries: only a manifest brings one in).
///
/// # Errors
/// A file that fails to load, two files with one stem, or no library file.
pub fn load_set(dir: &Path) -> Result<LibrarySet, LibraryError> {
    load_set_until(dir, Reading::default(), &Cancel::never())
}

/// [`load_set`], reading safetensors files as `reading` says, giving up
/// between files once `cancel` says so.
///
/// # Errors
/// As [`load_set`], and an abandoned load.
pub fn load_set_until(
    dir: &Path,
    reading: Reading,
    cancel: &Cancel,
) -> Result<LibrarySet, LibraryError> {
    let fail =
        |source: &Path, problem: String| LibraryError::new(source.display().to_string(), problem);
    if !dir.exists() {
        return Ok(LibrarySet {
            tables: vec![(REFERENCE_ID.to_string(), Library::reference())],
            models: Vec::new(),
        });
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
    let mut set = LibrarySet::default();
    for (id, path) in files {
        if cancel.is_cancelled() {
            return Err(fail(
                dir,
                "the reload was abandoned: its request went away".into(),
            ));
        }
        if crate::library::is_safetensors(&path) {
            set.tables.push((id, Library::load_with(&path, reading)?));
            continue;
        }
        let source = path.display().to_string();
        let bytes = std::fs::read(&path)
            .map_err(|e| LibraryError::new(&source, format!("cannot read: {e}")))?;
        if crate::model::is_manifest(&bytes) {
            set.models
                .push((id, ModelLibrary::from_slice(&bytes, &path)?));
        } else {
            set.tables
                .push((id, Library::from_json_slice(&bytes, &source)?));
        }
    }
    Ok(set)
}
