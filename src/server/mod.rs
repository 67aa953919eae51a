//! The HTTP/JSON decision service (reference §7).
//!
//! [`app`] builds the router over an [`AppState`]; [`run`] serves it on an
//! already bound listener until a shutdown future resolves;
//! [`serve_command`] is `fechner serve`: settings, logging, loading,
//! binding, signals.
//!
//! # Layout
//!
//! Handlers live in `routes` (one module per resource: health and documents,
//! the web page, libraries, decide, episodes, rollout, admin, metrics) and
//! take only the shared pieces below, never one another:
//!
//! - `config`: [`Config`] and [`ServeArgs`], every default written once.
//! - `state`: [`AppState`], what requests share, and the library lookup.
//! - `registry`: the libraries in service, loading a directory, swapping.
//! - `decision`: the decision path (state, order and subset resolved; cached
//!   weights; the decision over the source's rows; its JSON).
//! - `batch`: the batch path.
//! - `cache`: the weight cache. `episode_table`: live episodes.
//! - `grids`: the γ grids of heads sent inline, factorised once each.
//! - `heads`: answers from heads sent inline (weights, decide, batch).
//! - `numbers`: arrays of numbers read straight from a request's text.
//! - `observations`: the decision path of model libraries (observations in
//!   place of states).
//! - `metrics`: the counters and their text. `layers`: request ids, spans,
//!   metrics, timeout and concurrency around every handler.
//! - `app`: the router of every route and its layers, and [`run`].
//! - `error`: the one error type, [`ApiError`]. `extract`: extractors that
//!   answer in it. `ids`: unguessable ids. `startup`: `fechner serve`.

mod app;
mod batch;
mod cache;
mod config;
mod decision;
mod episode_table;
mod error;
mod extract;
mod grids;
mod heads;
mod ids;
mod layers;
mod metrics;
mod numbers;
mod observations;
mod registry;
mod routes;
mod startup;
mod state;

pub use app::{app, run};
pub use batch::MAX_BATCH_ITEMS;
pub use config::{Config, LogFormat, ServeArgs, DEFAULT_MAX_CONCURRENT_REQUESTS};
pub use error::ApiError;
pub use layers::REQUEST_LOG_TARGET;
pub use registry::{
    load_directory, load_set, LibrarySet, LoadedLibrary, LoadedModel, Registry, MDP_SOURCE_SUFFIX,
    REFERENCE_ID,
};
pub use routes::decide::DecideRequest;
pub use startup::serve_command;
pub use state::AppState;
