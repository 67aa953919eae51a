//! Making libraries and studying them, before anything is served.
//!
//! - [`build`]: an MDP file to a library, with exact timelines and Laplace
//!   samples (`fechner build`).
//! - [`learn`]: TD(0) over a whole γ grid at once, to a Laplace-only library
//!   (`fechner learn`).
//! - [`fidelity`]: a Laplace-only library measured against the exact one of
//!   the same MDP (`fechner fidelity`).

pub mod build;
pub mod fidelity;
pub mod learn;
pub mod online;
