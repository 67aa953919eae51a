//! The handlers, one module per resource. Each takes the shared pieces of
//! the server (state, decision path, batch path, extractors, errors) and
//! none takes another handler module.

pub mod admin;
pub mod decide;
pub mod episodes;
pub mod heads;
pub mod health;
pub mod libraries;
pub mod metrics;
pub mod rollout;
pub mod transitions;
pub mod web;
