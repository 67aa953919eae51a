//! fechner: reinforcement learning with adaptive temporal discounting.
//!
//! Every policy of a *policy library* is evaluated offline for a spectrum of
//! discount factors. Read as a Laplace transform, that spectrum gives each state
//! a log-compressed *timeline* of expected future reward, from which the value
//! under any discount function is one weighted sum. Online, a caller sends
//! `state + discount spec` and gets back the policy of largest value and its
//! action; the spec may change on every call.
//!
//! # Layout
//!
//! - [`maths`]: the mathematics, pure (slices in, `Result` out; no I/O):
//!   - [`maths::special`]: log-gamma, Poisson tails, exponential integral.
//!   - [`maths::discount`]: discount specs (§3 of the contract), validated and shiftable.
//!   - [`maths::weights`]: Post-k weights `F_k(τ) = E[f(τ/U)]`, `U ~ Gamma(k, k)`.
//!   - [`maths::mdp`]: MDPs, gridworld and general form, parsed and validated.
//!   - [`maths::policy`]: policies (`goals`, `optimal:γ,…`, `explicit`).
//!   - [`maths::evaluate`]: exact timelines `g(τ)` and Laplace samples `V_γ`.
//!   - [`maths::inversion`]: values and timelines from Laplace samples alone (fit, online Post).
//! - [`library`]: the `fechner.library/v1` file format (JSON and safetensors):
//!   read, validate, write; values and decisions.
//! - [`build`]: MDP file to library (what `fechner build` runs).
//! - [`server`]: the HTTP/JSON decision service (`fechner serve`).
//! - [`learn`]: TD(0) over a whole γ grid at once, to a Laplace-only library (`fechner learn`).
//! - [`rng`]: the seeded generator of rollouts, learning and noise.
//! - [`fidelity`]: a Laplace-only library against the exact one (`fechner fidelity`).
//! - [`figures`]: the paper's figures recomputed and drawn as SVG (`fechner figures`).
#![warn(missing_docs)]

pub mod build;
pub mod fidelity;
pub mod figures;
pub mod learn;
pub mod library;
pub mod maths;
pub mod rng;
pub mod server;
