//! How close a Laplace-only library gets to the exact one (reference §8):
//! what `fechner fidelity` runs.
//!
//! The exact library of an MDP and its Laplace-only twin (the same γ grid
//! and samples, no timelines) answer the same specs; for each Post order k
//! we report the largest value error as a fraction of the reward mass
//! `M = max over states and policies of Σ_{τ≤H} |g(τ)|`, and the decision
//! agreement: the fraction of (state, spec) pairs, over states where some
//! policy acts, whose chosen policy is the same, or whose two choices differ
//! in exact value by less than [`AGREEMENT_TOLERANCE`]` · M`. The twin's
//! samples may carry seeded relative noise (`V·(1 + ε·ξ)`, ξ standard
//! normal); the twin then states ε as its precision. Orders above the
//! twin's `max_k` are measured too (the service would refuse them), and
//! marked.

use super::build::{build, BuildOptions};
use crate::library::{Library, Numbers, Parts};
use crate::maths::discount::{Discount, Order, PostK};
use crate::maths::inversion::online_post_weights;
use crate::maths::rng::SplitMix64;
use crate::maths::weights::weights;
use crate::maths::{argmax_with_ties, InputError};
use serde_json::Value;
use std::fmt::Write as _;

/// Two choices whose exact values differ by less than this times M agree.
pub const AGREEMENT_TOLERANCE: f64 = 1e-6;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct FidelityOptions {
    /// Number of discount factors (the build's `--gammas`).
    pub gammas: usize,
    /// Timeline horizon H (the build's `--horizon`).
    pub horizon: usize,
    /// The orders k.
    pub ks: Vec<u32>,
    /// Relative noise levels ε multiplied into the samples (0: none).
    pub noise: Vec<f64>,
    /// Seed of the noise.
    pub seed: u64,
    /// Horizon specs `T` measured.
    pub horizons: Vec<u32>,
    /// Hyperbolic rates measured (power 1).
    pub rates: Vec<f64>,
    /// Whether to add the online Post baseline rows (noise-free only).
    pub online_post: bool,
}

impl Default for FidelityOptions {
    fn default() -> Self {
        FidelityOptions {
            gammas: super::build::DEFAULT_GAMMAS,
            horizon: super::build::DEFAULT_HORIZON,
            ks: vec![3, 5, 10, 20, 30],
            noise: vec![0.0, 1e-4, 1e-3],
            seed: 0,
            horizons: (1..=60).collect(),
            rates: vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0],
            online_post: true,
        }
    }
}

/// One measured row.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The order.
    pub k: u32,
    /// The relative noise of the samples.
    pub noise: f64,
    /// `"fit"` (the service's method) or `"online Post"`.
    pub method: &'static str,
    /// Largest |value error| / M over states, policies and specs.
    pub value_error: f64,
    /// Fraction of (state, spec) pairs whose decisions agree.
    pub agreement: f64,
    /// The twin's max_k (at this noise).
    pub max_k: u32,
}

/// The measurement of one MDP.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The MDP's name.
    pub name: String,
    /// States, policies, discount factors, H.
    pub shape: (usize, usize, usize, usize),
    /// The reward mass M.
    pub mass: f64,
    /// Number of specs measured per k.
    pub specs: usize,
    /// The rows, by k, then noise, then method.
    pub rows: Vec<Row>,
}

/// Measures the Laplace-only twin of `doc`'s exact library.
///
/// # Errors
/// Those of the build (an invalid MDP or options), or a grid the
/// inversion refuses.
pub fn fidelity(doc: &Value, name: &str, opts: &FidelityOptions) -> Result<Report, InputError> {
    let build_opts = BuildOptions {
        gammas: opts.gammas,
        horizon: opts.horizon,
        ..BuildOptions::default()
    };
    let exact = build(doc, name, &build_opts, &|_, _| {})?;
    let (n, p, m, h) = (
        exact.n_states(),
        exact.policies().len(),
        exact.gammas().len(),
        exact.horizon(),
    );
    let mass = reward_mass(&exact);
    let specs: Vec<Discount> = opts
        .horizons
        .iter()
        .map(|&t| Discount::Horizon {
            steps: f64::from(t),
            deadline: None,
        })
        .chain(opts.rates.iter().map(|&rate| Discount::Hyperbolic {
            rate,
            power: 1.0,
            deadline: None,
        }))
        .collect();

    let twins = opts
        .noise
        .iter()
        .map(|&eps| twin(&exact, eps, opts.seed))
        .collect::<Result<Vec<_>, _>>()?;
    let f_exact: Vec<Vec<f64>> = specs.iter().map(|d| weights(d, Order::Exact, h)).collect();

    let mut rows = Vec::new();
    for &k in &opts.ks {
        let (w_exact, exact_values) = exact_weights_and_values(&exact, specs.as_slice(), k);
        for (&eps, lib) in opts.noise.iter().zip(&twins) {
            let Some(inv) = lib.inverter() else {
                continue;
            };
            let coefficients: Vec<Vec<f64>> = w_exact.iter().map(|w| inv.fit(k, w)).collect();
            let (value_error, agreement) = compare(&exact, lib, &exact_values, &coefficients, mass);
            rows.push(Row {
                k,
                noise: eps,
                method: "fit",
                value_error,
                agreement,
                max_k: lib.max_k(),
            });
            if opts.online_post && eps == 0.0 {
                let post: Option<Vec<Vec<f64>>> = f_exact
                    .iter()
                    .map(|f| online_post_weights(lib.gammas(), k, f))
                    .collect();
                if let Some(post) = post {
                    let (value_error, agreement) = compare(&exact, lib, &exact_values, &post, mass);
                    rows.push(Row {
                        k,
                        noise: eps,
                        method: "online Post",
                        value_error,
                        agreement,
                        max_k: lib.max_k(),
                    });
                }
            }
        }
    }
    Ok(Report {
        name: exact.name().to_string(),
        shape: (n, p, m, h),
        mass,
        specs: specs.len(),
        rows,
    })
}

/// The Laplace-only twin of an exact library, its samples multiplied by
/// `1 + ε·ξ` (ξ standard normal, seeded) and stating precision ε.
///
/// # Errors
/// A grid the inversion refuses.
pub fn twin(exact: &Library, epsilon: f64, seed: u64) -> Result<Library, InputError> {
    let mut rng = SplitMix64::new(seed ^ epsilon.to_bits());
    let values: Vec<f64> = exact
        .values()
        .as_row()
        .to_vec()
        .into_iter()
        .map(|v| {
            if epsilon > 0.0 {
                v * (1.0 + epsilon * rng.normal())
            } else {
                v
            }
        })
        .collect();
    Library::from_parts(Parts {
        name: exact.name().to_string(),
        description: exact.description().to_string(),
        states: exact.states().to_vec(),
        actions: exact.actions().to_vec(),
        policies: exact.policies().to_vec(),
        gammas: exact.gammas().to_vec(),
        values: Numbers::F64(values),
        timelines: None,
        model: exact.model().map(|m| m.document().clone()),
        default_k: Order::Post(PostK::saturating(1)),
        horizon: exact.horizon(),
        precision: (epsilon > 0.0).then_some(epsilon),
    })
    .and_then(|lib| {
        let k = PostK::saturating(TWIN_DEFAULT_K.min(lib.max_k()));
        lib.with_default_k(Order::Post(k))
    })
}

/// Default k of a twin (lowered to its max_k where that is smaller).
pub const TWIN_DEFAULT_K: u32 = 10;

/// The default specs of [`FidelityOptions`]: horizons 1..60 and hyperbolic rates.
pub fn default_specs() -> Vec<Discount> {
    let o = FidelityOptions::default();
    o.horizons
        .iter()
        .map(|&t| Discount::Horizon {
            steps: f64::from(t),
            deadline: None,
        })
        .chain(o.rates.iter().map(|&rate| Discount::Hyperbolic {
            rate,
            power: 1.0,
            deadline: None,
        }))
        .collect()
}

/// M: the largest `Σ_τ |g(τ)|` over the exact library's states and policies.
fn reward_mass(exact: &Library) -> f64 {
    let (n, p) = (exact.n_states(), exact.policies().len());
    (0..p)
        .flat_map(|pi| (0..n).map(move |s| (s, pi)))
        .filter_map(|(s, pi)| exact.exact_timeline(s, pi))
        .map(|g| g.to_vec().iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0f64, f64::max)
}

/// For each spec, its Post-k weights on the exact library and the exact
/// values they give, `[spec][state · p + policy]`.
fn exact_weights_and_values(
    exact: &Library,
    specs: &[Discount],
    k: u32,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let (n, p, h) = (exact.n_states(), exact.policies().len(), exact.horizon());
    let w: Vec<Vec<f64>> = specs
        .iter()
        .map(|d| weights(d, Order::Post(PostK::saturating(k)), h))
        .collect();
    let values = w
        .iter()
        .map(|w| {
            (0..n)
                .flat_map(|s| (0..p).map(move |pi| (s, pi)))
                .map(|(s, pi)| exact.value(s, pi, w))
                .collect()
        })
        .collect();
    (w, values)
}

/// (largest value error / M, decision agreement) of any Laplace-only `lib`
/// (e.g. a learnt one) against an `exact` library of the same MDP and γ
/// grid, at order k over `specs`, whatever the library's max_k.
pub fn compare_libraries(exact: &Library, lib: &Library, k: u32, specs: &[Discount]) -> (f64, f64) {
    let mass = reward_mass(exact);
    let Some(inv) = lib.inverter() else {
        return (f64::INFINITY, 0.0);
    };
    let (w, ev) = exact_weights_and_values(exact, specs, k);
    let c: Vec<Vec<f64>> = w.iter().map(|w| inv.fit(k, w)).collect();
    compare(exact, lib, &ev, &c, mass)
}

/// (largest value error / M, decision agreement) of the Laplace-only `lib`
/// with per-spec coefficient vectors against the exact values
/// (`exact_values[spec][s · p + policy]`).
fn compare(
    exact: &Library,
    lib: &Library,
    exact_values: &[Vec<f64>],
    coefficients: &[Vec<f64>],
    mass: f64,
) -> (f64, f64) {
    let (n, p) = (exact.n_states(), exact.policies().len());
    let scale = if mass > 0.0 { mass } else { 1.0 };
    let mut worst = 0.0f64;
    let (mut pairs, mut agree) = (0usize, 0usize);
    for (ev, c) in exact_values.iter().zip(coefficients) {
        for s in 0..n {
            let acting: Vec<usize> = (0..p)
                .filter(|&pi| exact.policies()[pi].actions[s].acts())
                .collect();
            let approx: Vec<f64> = (0..p).map(|pi| lib.value(s, pi, c)).collect();
            for pi in 0..p {
                worst = worst.max((approx[pi] - ev[s * p + pi]).abs() / scale);
            }
            if acting.is_empty() {
                continue;
            }
            let a = argmax_with_ties(acting.iter().map(|&pi| (pi, ev[s * p + pi])));
            let b = argmax_with_ties(acting.iter().map(|&pi| (pi, approx[pi])));
            pairs += 1;
            let same = match (a, b) {
                (Some(a), Some(b)) => {
                    a == b || (ev[s * p + a] - ev[s * p + b]).abs() < AGREEMENT_TOLERANCE * scale
                }
                _ => a == b,
            };
            if same {
                agree += 1;
            }
        }
    }
    let agreement = if pairs == 0 {
        1.0
    } else {
        agree as f64 / pairs as f64
    };
    (worst, agreement)
}

/// The report as markdown: a heading line and one table.
pub fn markdown(r: &Report) -> String {
    let (n, p, m, h) = r.shape;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "**{}**: {n} states, {p} policies, {m} discount factors, H = {h}, M = {:.4}; {} specs per k (horizons and hyperbolic rates).\n",
        r.name, r.mass, r.specs
    );
    out.push_str("| k | noise | method | max value error / M | decision agreement | max_k |\n");
    out.push_str("|---:|---:|---|---:|---:|---:|\n");
    for row in &r.rows {
        let noise = if row.noise == 0.0 {
            "0".to_string()
        } else {
            format!("{:.0e}", row.noise)
        };
        let refused = if row.k > row.max_k {
            " (k > max_k)"
        } else {
            ""
        };
        let _ = writeln!(
            out,
            "| {} | {noise} | {} | {:.2e} | {:.1}% | {}{refused} |",
            row.k,
            row.method,
            row.value_error,
            100.0 * row.agreement,
            row.max_k
        );
    }
    out
}
