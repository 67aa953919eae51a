//! The libraries in service: each loaded once into a [`LoadedLibrary`], the
//! whole set a [`Registry`] that is swapped whole on reload, and
//! [`load_directory`], which reads a library directory.

use super::cancel::Cancel;
use super::metrics::DecisionCounters;
use crate::library::{Library, LibraryError};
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

impl LoadedLibrary {
    /// `lib` in service under `id`, counting its decisions in `decisions`.
    pub fn new(id: String, lib: Library, decisions: Arc<DecisionCounters>) -> LoadedLibrary {
        LoadedLibrary {
            id,
            uid: NEXT_UID.fetch_add(1, Ordering::Relaxed),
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
            uid: NEXT_UID.fetch_add(1, Ordering::Relaxed),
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

/// The set of libraries in service, sorted by id.
#[derive(Debug, Default)]
pub struct Registry {
    libraries: Vec<Arc<LoadedLibrary>>,
}

impl Registry {
    /// `libraries` (id, library) in service, keeping the decision counters of
    /// `previous` where a library keeps its id and policy names.
    pub fn replacing(previous: &Registry, libraries: Vec<(String, Library)>) -> Registry {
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
        Registry { libraries: loaded }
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
/// (`policies/fig5.mdp.json` beside `policies/fig5.json`) and are skipped.
///
/// # Errors
/// A file that fails to load, two files with one stem, or no library file.
pub fn load_directory(dir: &Path) -> Result<Vec<(String, Library)>, LibraryError> {
    load_directory_until(dir, &Cancel::never())
}

/// [`load_directory`], giving up between files once `cancel` says so.
///
/// # Errors
/// As [`load_directory`], and an abandoned load.
pub fn load_directory_until(
    dir: &Path,
    cancel: &Cancel,
) -> Result<Vec<(String, Library)>, LibraryError> {
    let fail =
        |source: &Path, problem: String| LibraryError::new(source.display().to_string(), problem);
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
        .map(|(id, path)| {
            if cancel.is_cancelled() {
                return Err(fail(
                    dir,
                    "the reload was abandoned: its request went away".into(),
                ));
            }
            Library::load(&path).map(|lib| (id, lib))
        })
        .collect()
}
