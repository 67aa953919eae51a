//! The JSON encoding of `fechner.library/v1`: raw serde types, checked into
//! a [`Library`](super::Library) by [`super::Library::from_json_slice`].

use super::flat::Flat3;
use serde::Deserialize;
use serde_json::Value;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLibrary {
    pub format: String,
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    pub states: Vec<String>,
    pub actions: Vec<String>,
    pub policies: Vec<RawPolicy>,
    pub gammas: Vec<f64>,
    pub values: Flat3,
    #[serde(default)]
    pub timelines: Option<RawTimelines>,
    #[serde(default)]
    pub model: Option<Value>,
    #[serde(default)]
    pub defaults: Option<RawDefaults>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPolicy {
    pub name: String,
    pub actions: Vec<Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTimelines {
    pub horizon: usize,
    pub g: Flat3,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDefaults {
    #[serde(default)]
    pub k: Option<Value>,
    #[serde(default)]
    pub horizon: Option<usize>,
    #[serde(default)]
    pub precision: Option<f64>,
}
