//! MDP file to policy library: what `fechner build` runs.
