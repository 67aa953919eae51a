//! fechner: reinforcement learning with adaptive temporal discounting.
//!
//! Every policy of a *policy library* is evaluated offline for a spectrum of
//! discount factors. Read as a Laplace transform, that spectrum gives each state
//! a log-compressed *timeline* of expected future reward, from which the value
//! under any discount function is one weighted sum. Online, a caller sends
//! `state + discount spec` and gets back the policy of largest value and its
//! action; the spec may change on every call. The formats, the maths and the
//! conventions are in `docs/reference.md`.
//!
//! # Layout
//!
//! Data flows one way, down this list: nothing reaches back up.
//!
//! - [`maths`]: the mathematics, pure (slices in, `Result` out; no I/O): special
//!   functions, discount specs, Post-k weights, MDPs and their sampler,
//!   policies, exact evaluation, inversion of Laplace samples, rows and dot
//!   products, the seeded generator.
//! - [`library`]: the `fechner.library/v1` file format (JSON and safetensors):
//!   read, validate, write; the in-memory [`library::Library`].
//! - [`decision`]: choosing among candidate rows (whatever source they come
//!   from) under a spec, and the decision JSON.
//! - [`learning`]: learning while serving: transitions checked and logged
//!   (embedded redb, or NATS JetStream), count and TD estimators, snapshots,
//!   and the versions they publish.
//! - [`model`]: model libraries (`fechner.model/v1`): a network over
//!   observations with one value head per γ, run with tract.
//! - [`offline`]: making libraries and studying them: `fechner build`,
//!   `fechner learn`, `fechner fidelity`.
//! - [`figures`]: the paper's figures recomputed and drawn as SVG (`fechner figures`).
//! - [`server`]: the HTTP/JSON decision service (`fechner serve`).
#![warn(missing_docs)]

pub mod decision;
pub mod figures;
pub mod learning;
pub mod library;
pub mod maths;
pub mod model;
pub mod offline;
pub mod server;
mod shard;
