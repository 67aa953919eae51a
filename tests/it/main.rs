//! The integration tests: one crate (one link on a 2-core machine), one
//! module per subject, and [`support`] for what several share: a server on a
//! real socket, the real binary on a free port, raw sockets, mutators, the
//! OpenAPI schema validator and the tolerances.

mod support;

mod api_examples;
mod browser;
#[cfg(target_os = "linux")]
mod cancel;
mod cli;
mod deploy;
mod details;
mod figures;
mod fuzz;
mod heads;
mod hostile;
mod laplace;
mod learning;
mod library;
#[cfg(unix)]
mod lifecycle;
mod limits;
mod mdp;
mod models;
mod ops;
mod reference;
#[cfg(feature = "nats")]
mod replicas;
mod server;
mod weights;
