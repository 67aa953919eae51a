//! The HTTP/JSON decision service (reference §7).
//!
//! [`app()`] builds the service (the router inside the pipeline) over an
//! [`AppState`]; [`run`] serves it on an already bound listener until a
//! shutdown future resolves;
//! [`serve_command`] is `fechner serve`: settings, logging, loading,
//! binding, signals.
//!
//! # Layout
//!
//! Handlers live in `routes` (one module per resource: health and documents,
//! the web page, libraries, decide, episodes, rollout, transitions, admin,
//! metrics) and
//! take only the shared pieces below, never one another:
//!
//! - `config`: [`Config`] and [`ServeArgs`], every default written once.
//! - `state`: [`AppState`], what requests share, the library lookup, and the
//!   swap of a new version learnt while serving ([`crate::learning`]).
//! - `registry`: the libraries in service, loading a directory, swapping.
//! - `decision`: the decision path (state, order and subset resolved; cached
//!   weights; the decision over the source's rows; its JSON).
//! - `batch`: the batch path.
//! - `cache`: the weight cache. `cancel`: work that stops with its request.
//!   `episode_table`: live episodes.
//! - `grids`: the γ grids of heads sent inline, factorised once each.
//! - `heads`: answers from heads sent inline (weights, decide, batch).
//! - `numbers`: arrays of numbers read straight from a request's text.
//! - `observations`: the decision path of model libraries (observations in
//!   place of states).
//! - `metrics`: the counters and their text; `route_stats`: requests and
//!   latency by route and status, lock-free. `layers`: the one pipeline
//!   around the whole router, [`App`] (request ids, body limits,
//!   concurrency, timeout, counters, the log line); `request_log`: the
//!   buffered per-request line;
//!   `permits`: the concurrency limit; `shard`: per-thread shards of the
//!   counters and log buffers.
//! - `app`: the router of every route inside the pipeline, and [`run`].
//! - `bearer`: bearer tokens, compared in constant time.
//! - `error`: the one error type, [`ApiError`]. `extract`: extractors that
//!   answer in it; `shape`: serde's shape errors in the service's words. `ids`: unguessable ids. `startup`: `fechner serve`.

mod app;
mod batch;
mod bearer;
mod cache;
mod cancel;
mod config;
mod decision;
mod episode_table;
mod error;
mod extract;
mod grids;
mod heads;
mod ids;
mod layers;
mod learning_metrics;
mod metrics;
mod numbers;
mod observations;
mod permits;
mod registry;
mod request_log;
mod route;
mod route_stats;
mod routes;
mod shape;
mod startup;
mod state;

pub use app::{app, run};
pub use batch::MAX_BATCH_ITEMS;
pub use config::{Config, LearnConfig, LogFormat, ServeArgs};
pub use decision::DecideRequest;
pub use error::ApiError;
pub use layers::App;
pub use registry::{load_set, LibrarySet, REFERENCE_ID};
pub use request_log::REQUEST_LOG_TARGET;
pub use startup::serve_command;
pub use state::{AppState, WeakAppState};
