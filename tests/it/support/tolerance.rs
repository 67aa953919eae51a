//! Every tolerance the integration tests compare numbers with, named once,
//! with where it comes from.

/// `tests/data/weights.json` (independent scipy/mpmath vectors) is compared
/// within this, absolute (reference §9).
pub const VECTOR_TOL: f64 = 1e-9;

/// Half a unit in the 8th decimal: the paper's figures of reference §9 are
/// quoted to 8 digits.
pub const EIGHT_DIGITS: f64 = 0.5e-8;

/// Relative accuracy of the moment integrals of Φ_k (Simpson with 400 000
/// steps on a smooth integrand: far below this).
pub const MOMENT_TOL: f64 = 1e-10;

/// Agreement between the fast weights and the slow quadrature oracle.
pub const ORACLE_TOL: f64 = 1e-10;

/// Agreement of timelines and values with the independent vectors and the
/// dense matrix oracles: `|a − b| ≤ EVALUATION_TOL · max(1, scale)`.
pub const EVALUATION_TOL: f64 = 1e-10;

/// Values compared with the demo vectors: reference §8, `1e-6·M + 1e-9`,
/// with M ≤ 2 on the demo gridworld.
pub const DEMO_VALUE_TOL: f64 = 1e-6 * 2.0 + 1e-9;

/// Largest error of a Laplace-only value, as a fraction of the reward mass,
/// for exact samples at k ≤ 10 on the default grid (measured: below 1e-5).
pub const LAPLACE_VALUE_TOL: f64 = 1e-4;

/// Largest error of one point of a Laplace-only Post-k timeline (k ≤ 10), as
/// a fraction of the largest value of the exact Post-k timeline.
pub const LAPLACE_TIMELINE_TOL: f64 = 1e-3;

/// The fidelity targets of Laplace-only libraries, k ≤ 10, exact samples:
/// the largest value error as a fraction of M, and the decision agreement.
pub const TARGET_VALUE_ERROR: f64 = 5e-3;
/// See [`TARGET_VALUE_ERROR`].
pub const TARGET_AGREEMENT: f64 = 0.95;

/// Slack of the tie rule of reference §4: values within
/// `TIE_RELATIVE · (1 + |largest|)` of the largest are tied.
pub const TIE_RELATIVE: f64 = 1e-9;

/// tract's outputs against onnxruntime's (the vectors of
/// `tests/data/models/oracle/`, computed by onnxruntime): relative to
/// max(|x|, 1). Two f32 runtimes summing in different orders differ by a
/// few units in the last place (about 1e-7) per layer.
pub const ONNX_RELATIVE: f64 = 1e-5;
