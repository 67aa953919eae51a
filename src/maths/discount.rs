//! Discount specs (contract §3): parsed from JSON into a validated type.
//!
//! A [`Discount`] that exists is valid; [`Discount::shifted`] moves it along
//! an episode (Algorithm 1) and never fails. [`Order`] is the Post order `k`.

use super::InputError;
use serde_json::Value;

/// Largest Post order `k` accepted.
pub const MAX_K: u32 = 1000;
/// Most terms in one mixture.
pub const MAX_MIXTURE_TERMS: usize = 16;
/// Deepest nesting of mixtures inside mixtures.
pub const MAX_MIXTURE_DEPTH: usize = 4;
/// Most points in one piecewise-linear spec.
pub const MAX_PIECEWISE_POINTS: usize = 256;

/// The Post order of the inversion: an integer `k` in `1..=MAX_K`, or the
/// undistorted limit `"exact"` (U ≡ 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Order {
    /// Post-k with this k.
    Post(u32),
    /// `k = "exact"`: values on the undistorted timeline.
    Exact,
}

/// A discount function `f(τ*) ≥ 0` of contract §3, valid by construction.
///
/// Time-anchored parts (`steps`, window bounds, piecewise points, deadlines)
/// are stored as `f64` because shifting may take them below zero; the parser
/// only accepts in-range values.
#[derive(Debug, Clone, PartialEq)]
pub enum Discount {
    /// `f = γ^τ*`.
    Exponential {
        /// 0 < γ < 1.
        gamma: f64,
        /// Optional deadline D: f is zero after D.
        deadline: Option<f64>,
    },
    /// `f = (1 + rate·τ*)^(−power)`.
    Hyperbolic {
        /// rate > 0.
        rate: f64,
        /// power > 0.
        power: f64,
        /// Optional deadline D.
        deadline: Option<f64>,
    },
    /// `f = 1` on `[0, steps]`.
    Horizon {
        /// T ≥ 0 (an integer as parsed; max(T − t, 0) after shifting).
        steps: f64,
        /// Optional deadline D.
        deadline: Option<f64>,
    },
    /// `f = 1` on `(from, to]`; `to = None` is ∞. After shifting `to` may be ≤ 0
    /// (zero weight everywhere).
    Window {
        /// Lower bound a ≥ 0 (exclusive).
        from: f64,
        /// Upper bound b (inclusive); `None` = ∞.
        to: Option<f64>,
        /// Optional deadline D.
        deadline: Option<f64>,
    },
    /// Linear between `points` (τ* strictly increasing, f ≥ 0); the first
    /// value is held before the first point and the last after the last.
    Piecewise {
        /// `(τ*, f)` pairs.
        points: Vec<(f64, f64)>,
        /// Optional deadline D.
        deadline: Option<f64>,
    },
    /// `Σ weight · f_term`.
    Mixture {
        /// `(weight ≥ 0, discount)` pairs, 1 to `MAX_MIXTURE_TERMS`.
        terms: Vec<(f64, Discount)>,
    },
}

