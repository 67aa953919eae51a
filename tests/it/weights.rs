//! Post-k weights against independent values: the stored vectors, the
//! paper's figures (reference §9), a slow quadrature oracle, and properties.

use crate::support::post;
use crate::support::tolerance::{EIGHT_DIGITS, MOMENT_TOL, ORACLE_TOL, VECTOR_TOL};
use fechner::maths::discount::{Discount, Order};
use fechner::maths::weights::{impulse_response, post_timeline, weights};
use serde_json::{json, Value};

fn spec(v: Value) -> Discount {
    match Discount::from_json(&v, "discount") {
        Ok(d) => d,
        Err(e) => panic!("bad spec {v}: {e}"),
    }
}

fn load_vectors() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/weights.json");
    let text = std::fs::read_to_string(path).expect("weights.json readable");
    serde_json::from_str(&text).expect("weights.json parses")
}

#[test]
fn stored_vectors_within_tolerance() {
    let data = load_vectors();
    let cases = data["cases"].as_array().expect("cases");
    let mut worst: std::collections::BTreeMap<String, f64> = Default::default();
    for case in cases {
        let d = spec(case["discount"].clone());
        let k = Order::from_json(&case["k"], "k").expect("k");
        let taus: Vec<usize> = case["tau"]
            .as_array()
            .expect("tau")
            .iter()
            .map(|t| t.as_u64().expect("tau int") as usize)
            .collect();
        let h = *taus.iter().max().expect("taus");
        let w = weights(&d, k, h);
        for (t, want) in taus.iter().zip(case["F"].as_array().expect("F")) {
            let want = want.as_f64().expect("F number");
            let got = w[t - 1];
            let err = (got - want).abs();
            let kind = case["discount"]["kind"].as_str().unwrap_or("?").to_string();
            let e = worst.entry(kind).or_insert(0.0);
            *e = e.max(err);
            assert!(
                err <= VECTOR_TOL,
                "{} k={} τ={t}: {got} vs {want} (err {err:e})",
                case["discount"],
                case["k"]
            );
        }
    }
    for (kind, e) in &worst {
        println!("max abs error {kind}: {e:e}");
    }
}

// ---------------------------------------------------------------------------
// Reference §9 reference figures.

#[test]
fn lemma_one_figures() {
    // Reference §9 (paper Lemma 1), T = 40.
    let d = spec(json!({"kind": "horizon", "steps": 40}));
    let w30 = weights(&d, post(30), 100);
    assert!(
        (w30[24] - 0.989_949_19).abs() <= EIGHT_DIGITS,
        "{}",
        w30[24]
    );
    assert!(
        (w30[39] - 0.475_716_99).abs() <= EIGHT_DIGITS,
        "{}",
        w30[39]
    );
    // F(100) = 1.1612e-9 is quoted to 5 significant digits.
    assert!((w30[99] - 1.1612e-9).abs() <= 0.5e-13, "{}", w30[99]);
    let w3 = weights(&d, post(3), 100);
    for (tau, want) in [
        (1, 0.999_933_53),
        (5, 0.993_347_79),
        (25, 0.710_464_81),
        (100, 0.020_256_72),
    ] {
        assert!(
            (w3[tau - 1] - want).abs() <= EIGHT_DIGITS,
            "τ = {tau}: {}",
            w3[tau - 1]
        );
    }
}

#[test]
fn hyperbolic_impulse_figures() {
    // Reference §9: hyperbolic rate 0.2, power 1, reward at τ = 25.
    let d = spec(json!({"kind": "hyperbolic", "rate": 0.2, "power": 1}));
    for (k, want) in [(10, 0.164_407_82), (30, 0.165_901_42), (80, 0.166_378_22)] {
        let w = weights(&d, post(k), 25);
        assert!((w[24] - want).abs() <= EIGHT_DIGITS, "k = {k}: {}", w[24]);
    }
    let w = weights(&d, Order::Exact, 25);
    assert!((w[24] - 1.0 / 6.0).abs() <= 1e-15);
}

// ---------------------------------------------------------------------------
// The impulse response Φ_k (paper S3, S4).

/// Composite Simpson of `h(x)` over `[a, b]` with `n` (even) intervals.
fn simpson(h: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
    let n = n + n % 2;
    let step = (b - a) / n as f64;
    let mut s = h(a) + h(b);
    for i in 1..n {
        let x = a + step * i as f64;
        s += if i % 2 == 1 { 4.0 } else { 2.0 } * h(x);
    }
    s * step / 3.0
}

/// `∫_0^∞ x^j φ(x) dx` in `y = ln x` around `centre`, over `[ln centre − 12,
/// ln centre + 50]` (the heaviest tail, k = 1 over τ*, falls like e^{−y}).
fn log_moment(phi: impl Fn(f64) -> f64, j: i32, centre: f64) -> f64 {
    let c = centre.ln();
    simpson(
        |y| {
            let x = y.exp();
            x.powi(j + 1) * phi(x)
        },
        c - 12.0,
        c + 50.0,
        400_000,
    )
}

#[test]
fn impulse_integrates_to_one_and_peaks_at_k_over_k_plus_one() {
    let tau = 25.0;
    for k in [1u32, 3, 30, 1000] {
        let mass = log_moment(|ts| impulse_response(k, tau, ts), 0, tau);
        assert!((mass - 1.0).abs() < MOMENT_TOL, "k = {k}: ∫Φ = {mass}");
        // Golden-section search for the peak over τ*.
        let (mut a, mut b) = (tau / 4.0, tau * 2.0);
        let r = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..200 {
            let x1 = b - r * (b - a);
            let x2 = a + r * (b - a);
            if impulse_response(k, tau, x1) < impulse_response(k, tau, x2) {
                a = x1;
            } else {
                b = x2;
            }
        }
        let peak = 0.5 * (a + b);
        let want = tau * f64::from(k) / (f64::from(k) + 1.0);
        // A smooth maximum is located to ~√ε relative.
        assert!(
            (peak - want).abs() < 1e-6 * want,
            "k = {k}: peak {peak} vs {want}"
        );
    }
}

#[test]
fn impulse_coefficients_of_variation() {
    // Over τ (fixed τ* = 25): the Gamma(k + 1, rate k/τ*) density, CV 1/√(k+1).
    let ts = 25.0;
    for k in [1u32, 3, 30, 1000] {
        let phi = |t: f64| impulse_response(k, t, ts);
        let m0 = log_moment(phi, 0, ts);
        let m1 = log_moment(phi, 1, ts);
        let m2 = log_moment(phi, 2, ts);
        let mean = m1 / m0;
        let cv = (m2 / m0 - mean * mean).sqrt() / mean;
        let want = 1.0 / (f64::from(k) + 1.0).sqrt();
        assert!((m0 - 1.0).abs() < MOMENT_TOL, "k = {k}: mass over τ {m0}");
        assert!(
            (cv - want).abs() < 1e-8 * want,
            "k = {k}: CV over τ {cv} vs {want}"
        );
    }
    // Over τ* (fixed τ = 25): CV 1/√(k − 2) for k ≥ 3.
    let tau = 25.0;
    for k in [3u32, 5, 30, 1000] {
        let phi = |s: f64| impulse_response(k, tau, s);
        let m0 = log_moment(phi, 0, tau);
        let m1 = log_moment(phi, 1, tau);
        let m2 = log_moment(phi, 2, tau);
        let mean = m1 / m0;
        let cv = (m2 / m0 - mean * mean).sqrt() / mean;
        let want = 1.0 / (f64::from(k) - 2.0).sqrt();
        assert!(
            (cv - want).abs() < 1e-8 * want,
            "k = {k}: CV over τ* {cv} vs {want}"
        );
    }
}

#[test]
fn impulse_matches_the_direct_formula() {
    // Independent route for small k, where k^{k+1}/k! is representable:
    // (1/τ)·k^{k+1}/k!·(τ/τ*)^{k+1}·e^{−kτ/τ*} in plain floating point.
    /// Relative agreement of the log-space and direct forms.
    const DIRECT_REL: f64 = 1e-12;
    for k in 1u32..=12 {
        let kf = f64::from(k);
        let fact: f64 = (1..=k).map(f64::from).product();
        for &tau in &[1.0_f64, 3.0, 25.0, 80.0] {
            for &ts in &[0.5_f64, 2.0, 10.0, 24.0, 100.0] {
                let u = tau / ts;
                let direct =
                    kf.powi(k as i32 + 1) / fact * u.powi(k as i32 + 1) * (-kf * u).exp() / tau;
                let got = impulse_response(k, tau, ts);
                assert!(
                    (got - direct).abs() <= DIRECT_REL * direct,
                    "k={k} τ={tau} τ*={ts}: {got} vs {direct}"
                );
            }
        }
    }
    assert_eq!(impulse_response(30, 5.0, 0.0), 0.0);
    assert_eq!(impulse_response(30, 5.0, -1.0), 0.0);
    assert!(impulse_response(1000, 1e5, 1e-3).is_finite());
    assert!(impulse_response(1000, 1.0, 1e9).is_finite());
}

#[test]
fn post_timeline_of_an_impulse_is_the_impulse_response() {
    let h = 60;
    for k in [1u32, 4, 30, 1000] {
        for j in [1usize, 7, 25, 60] {
            let mut g = vec![0.0; h];
            g[j - 1] = 1.0;
            for ts in [0.3, 5.0, 24.0, 61.0, 500.0] {
                let got = post_timeline(k, &g, ts);
                assert_eq!(
                    got,
                    impulse_response(k, j as f64, ts),
                    "k={k} j={j} τ*={ts}"
                );
            }
        }
        // Linearity over a general timeline.
        let g: Vec<f64> = (1..=h).map(|t| ((t as f64) * 0.37).sin()).collect();
        for ts in [2.0, 20.0] {
            let want: f64 = g
                .iter()
                .enumerate()
                .map(|(i, gi)| gi * impulse_response(k, (i + 1) as f64, ts))
                .sum();
            assert!((post_timeline(k, &g, ts) - want).abs() < 1e-14);
        }
    }
    assert_eq!(post_timeline(30, &[1.0, 2.0], 0.0), 0.0);
    assert_eq!(post_timeline(30, &[], 3.0), 0.0);
}

// ---------------------------------------------------------------------------
// Structural properties.

#[test]
fn horizon_weights_do_not_decrease_with_the_horizon() {
    for k in [post(1), post(2), post(30), post(1000), Order::Exact] {
        let mut prev = vec![0.0; 300];
        for t in 0..=120u32 {
            let w = weights(&spec(json!({"kind": "horizon", "steps": t})), k, 300);
            for (tau, (a, b)) in prev.iter().zip(&w).enumerate() {
                assert!(*b >= a - 1e-15, "k={k} T={t} τ={}: {b} < {a}", tau + 1);
            }
            prev = w;
        }
    }
}

/// `g(u) = f(τ/u)` and its first two derivatives in u, for the two smooth
/// shapes.
fn g_derivatives(d: &Discount, tau: f64, u: f64) -> (f64, f64, f64) {
    match d {
        Discount::Exponential { gamma, .. } => {
            let a = -gamma.ln() * tau;
            let g = (-a / u).exp();
            (
                g,
                g * a / (u * u),
                g * (a * a / u.powi(4) - 2.0 * a / u.powi(3)),
            )
        }
        Discount::Hyperbolic { rate, power: p, .. } => {
            let c = rate * tau;
            let h = 1.0 + c / u;
            let h1 = -c / (u * u);
            let h2 = 2.0 * c / u.powi(3);
            let g = h.powf(-p);
            let g1 = -p * h.powf(-p - 1.0) * h1;
            let g2 = p * (p + 1.0) * h.powf(-p - 2.0) * h1 * h1 - p * h.powf(-p - 1.0) * h2;
            (g, g1, g2)
        }
        _ => unreachable!("smooth shapes only"),
    }
}

#[test]
fn large_k_approaches_exact_within_a_taylor_bound() {
    // With g(u) = f(τ/u), E[U] = 1 and Var U = 1/k:
    // F_k(τ) − f(τ) = E[R(U)], R(u) = g(u) − g(1) − g'(1)(u − 1).
    // On |U − 1| ≤ δ, |R| ≤ ½·M₂·(U − 1)² with M₂ = max |g''| there, giving
    // M₂/(2k). Outside, |R| ≤ 1 + |g'(1)||U − 1|, whose expectation is at most
    // P + |g'(1)|·√(P/k) (Cauchy–Schwarz), with the Chernoff bounds
    // P ≤ e^{−k(δ − ln(1+δ))} + e^{−k(−δ − ln(1−δ))}.
    let k = 1000u32;
    let kf = f64::from(k);
    let delta: f64 = 0.2;
    let p_tail = (-kf * (delta - delta.ln_1p())).exp() + (-kf * (-delta - (-delta).ln_1p())).exp();
    for d in [
        spec(json!({"kind": "hyperbolic", "rate": 0.2, "power": 1.0})),
        spec(json!({"kind": "hyperbolic", "rate": 1.0, "power": 2.5})),
        spec(json!({"kind": "exponential", "gamma": 0.5})),
        spec(json!({"kind": "exponential", "gamma": 0.95})),
    ] {
        let post = weights(&d, post(k), 250);
        let exact = weights(&d, Order::Exact, 250);
        for tau in 1..=250usize {
            let t = tau as f64;
            let m2 = (0..=400)
                .map(|i| 1.0 - delta + 2.0 * delta * f64::from(i) / 400.0)
                .map(|u| g_derivatives(&d, t, u).2.abs())
                .fold(0.0, f64::max);
            let g1 = g_derivatives(&d, t, 1.0).1.abs();
            // 1.01: the sampled maximum of |g''| may miss the true one slightly.
            let bound = 1.01 * m2 / (2.0 * kf) + p_tail + g1 * (p_tail / kf).sqrt();
            let err = (post[tau - 1] - exact[tau - 1]).abs();
            assert!(err <= bound, "{d:?} τ={tau}: |F − f| = {err:e} > {bound:e}");
        }
    }
}

// ---------------------------------------------------------------------------
// A slow, direct oracle: F_k(τ) = ∫ f(τ e^{−v}) p_V(v) dv by composite
// Simpson on a fine grid in v = ln u, split at every kink of f, with f
// evaluated from the definitions of reference §3 and
// p_V(v) = k^k/(k−1)!·e^{kv − k e^v} (ln (k−1)! by summing logs).

/// `f(τ*)` straight from the definitions.
fn f_direct(d: &Discount, x: f64) -> f64 {
    let cut = |dl: &Option<f64>| dl.map_or(1.0, |dl| if x <= dl { 1.0 } else { 0.0 });
    match d {
        Discount::Exponential { gamma, deadline } => gamma.powf(x) * cut(deadline),
        Discount::Hyperbolic {
            rate,
            power,
            deadline,
        } => (1.0 + rate * x).powf(-power) * cut(deadline),
        Discount::Horizon { steps, deadline } => {
            if x <= *steps {
                cut(deadline)
            } else {
                0.0
            }
        }
        Discount::Window { from, to, deadline } => {
            let inside = x > *from && to.is_none_or(|b| x <= b);
            if inside {
                cut(deadline)
            } else {
                0.0
            }
        }
        Discount::Piecewise { points, deadline } => {
            let v = if x <= points[0].0 {
                points[0].1
            } else if x >= points[points.len() - 1].0 {
                points[points.len() - 1].1
            } else {
                let mut v = 0.0;
                for w in points.windows(2) {
                    if x > w[0].0 && x <= w[1].0 {
                        v = w[0].1 + (w[1].1 - w[0].1) * (x - w[0].0) / (w[1].0 - w[0].0);
                    }
                }
                v
            };
            v * cut(deadline)
        }
        Discount::Mixture { terms } => terms.iter().map(|(w, t)| w * f_direct(t, x)).sum(),
    }
}

/// τ* values where f may jump or bend.
fn kinks(d: &Discount, out: &mut Vec<f64>) {
    let dl = |dl: &Option<f64>, out: &mut Vec<f64>| out.extend(dl.iter().copied());
    match d {
        Discount::Exponential { deadline, .. } | Discount::Hyperbolic { deadline, .. } => {
            dl(deadline, out)
        }
        Discount::Horizon { steps, deadline } => {
            out.push(*steps);
            dl(deadline, out);
        }
        Discount::Window { from, to, deadline } => {
            out.push(*from);
            out.extend(to.iter().copied());
            dl(deadline, out);
        }
        Discount::Piecewise { points, deadline } => {
            out.extend(points.iter().map(|p| p.0));
            dl(deadline, out);
        }
        Discount::Mixture { terms } => terms.iter().for_each(|(_, t)| kinks(t, out)),
    }
}

fn oracle(d: &Discount, k: u32, tau: f64) -> f64 {
    let kf = f64::from(k);
    let ln_fact: f64 = (1..k).map(|i| f64::from(i).ln()).sum();
    let ln_norm = kf * kf.ln() - ln_fact;
    let density = |v: f64| (ln_norm + kf * v - kf * v.exp()).exp();
    // Where the density exceeds e^{−60} of its peak, with margin.
    let lo = -(60.0 / kf + 12.0 / kf.sqrt());
    let hi = (1.0 + 50.0 / kf + 12.0 / kf.sqrt()).ln();
    let mut cuts = vec![lo, hi];
    let mut ks = Vec::new();
    kinks(d, &mut ks);
    for x in ks {
        if x > 0.0 {
            let v = (tau / x).ln();
            if v > lo && v < hi {
                cuts.push(v);
            }
        }
    }
    cuts.sort_by(f64::total_cmp);
    let step = 0.002 * (1.0 / kf.sqrt()).min(1.0);
    let mut total = 0.0;
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b <= a {
            continue;
        }
        let n = ((b - a) / step).ceil() as usize + 2;
        // Evaluate f just inside each piece so a jump at a cut is on the
        // correct side: f(τe^{−v}) is continuous on the open piece.
        let eps = (b - a) * 1e-12;
        total += simpson(
            |v| density(v) * f_direct(d, tau * (-v.clamp(a + eps, b - eps)).exp()),
            a,
            b,
            n,
        );
    }
    total
}

#[test]
fn fast_weights_agree_with_the_slow_oracle() {
    let piece_shifted =
        spec(json!({"kind": "piecewise", "points": [[0, 0.5], [7, 1.0], [12, 0.0]]})).shifted(3);
    let specs = vec![
        spec(json!({"kind": "exponential", "gamma": 0.9, "deadline": 15})),
        spec(json!({"kind": "exponential", "gamma": 0.99})),
        spec(json!({"kind": "hyperbolic", "rate": 0.5, "power": 2.0, "deadline": 40})),
        spec(json!({"kind": "hyperbolic", "rate": 0.05, "power": 0.5})),
        spec(json!({"kind": "horizon", "steps": 25, "deadline": 10.5})),
        spec(json!({"kind": "window", "from": 5, "to": 30, "deadline": 20})),
        spec(json!({"kind": "window", "from": 8, "deadline": 60})),
        spec(json!({"kind": "piecewise", "points": [[2, 0], [6, 1], [20, 0.3]], "deadline": 12})),
        piece_shifted,
        spec(json!({"kind": "mixture", "terms": [
            {"weight": 0.5, "discount": {"kind": "hyperbolic", "rate": 0.3, "deadline": 50}},
            {"weight": 1.5, "discount": {"kind": "window", "from": 3, "to": 9}},
            {"weight": 0.25, "discount": {"kind": "mixture", "terms": [
                {"weight": 2.0, "discount": {"kind": "piecewise", "points": [[1, 2], [4, 0]]}},
                {"weight": 1.0, "discount": {"kind": "exponential", "gamma": 0.7}}]}}]})),
    ];
    let mut worst = 0.0_f64;
    for d in &specs {
        for k in [1u32, 2, 5, 30, 300, 1000] {
            let w = weights(d, post(k), 120);
            for tau in [1usize, 7, 30, 120] {
                let want = oracle(d, k, tau as f64);
                let err = (w[tau - 1] - want).abs();
                worst = worst.max(err);
                assert!(
                    err <= ORACLE_TOL,
                    "{d:?} k={k} τ={tau}: {} vs oracle {want} ({err:e})",
                    w[tau - 1]
                );
            }
        }
    }
    println!("largest difference from the oracle: {worst:e}");
}

#[test]
fn steep_narrow_pieces_keep_their_accuracy() {
    // f rises from 0 to 1 over (10⁴, 10⁴ + 10⁻³]: β·lo = 10¹⁰, where the
    // closed form would cancel. Independent check: F = P[T* > hi] +
    // E[(T* − lo)/Δ; lo < T* ≤ hi], and the second term is mass/2 up to
    // O(Δ·slope) relative (slope of ln Φ ≤ (k+1)/lo + kτ/lo² ≈ 0.2 here),
    // i.e. within 1e-4·mass; P[T* > b] comes from open windows.
    let lo = 1e4;
    let hi = lo + 1e-3;
    let d = spec(json!({"kind": "piecewise", "points": [[lo, 0], [hi, 1]]}));
    let above_lo = spec(json!({"kind": "window", "from": lo}));
    let above_hi = spec(json!({"kind": "window", "from": hi}));
    for k in [1u32, 2, 30, 1000] {
        let h = 12_000;
        let w = weights(&d, post(k), h);
        let s_lo = weights(&above_lo, post(k), h);
        let s_hi = weights(&above_hi, post(k), h);
        for tau in [1usize, 100, 5_000, 9_990, 10_000, 10_010, 12_000] {
            let mass = s_lo[tau - 1] - s_hi[tau - 1];
            let want = s_hi[tau - 1] + 0.5 * mass;
            let err = (w[tau - 1] - want).abs();
            assert!(
                err <= 1e-4 * mass + 1e-13,
                "k={k} τ={tau}: {} vs {want}",
                w[tau - 1]
            );
        }
    }
}

// ---------------------------------------------------------------------------
// Shifting, natural ends.

#[test]
fn shifting_rules() {
    let h = spec(json!({"kind": "horizon", "steps": 40, "deadline": 30}));
    assert_eq!(
        h.shifted(10),
        Discount::Horizon {
            steps: 30.0,
            deadline: Some(20.0)
        }
    );
    assert_eq!(
        h.shifted(50),
        Discount::Horizon {
            steps: 0.0,
            deadline: Some(0.0)
        }
    );
    let w = spec(json!({"kind": "window", "from": 10, "to": 50}));
    assert_eq!(
        w.shifted(20),
        Discount::Window {
            from: 0.0,
            to: Some(30.0),
            deadline: None
        }
    );
    let gone = w.shifted(60);
    assert_eq!(
        gone,
        Discount::Window {
            from: 0.0,
            to: Some(-10.0),
            deadline: None
        }
    );
    for k in [post(1), post(30), Order::Exact] {
        assert!(weights(&gone, k, 50).iter().all(|&x| x == 0.0));
        assert!(weights(&w.shifted(50), k, 50).iter().all(|&x| x == 0.0));
    }
    let open = spec(json!({"kind": "window", "from": 20}));
    assert_eq!(
        open.shifted(5),
        Discount::Window {
            from: 15.0,
            to: None,
            deadline: None
        }
    );
    let p = spec(json!({"kind": "piecewise", "points": [[0, 1], [10, 1], [20, 0]]}));
    assert_eq!(
        p.shifted(15),
        Discount::Piecewise {
            points: vec![(-15.0, 1.0), (-5.0, 1.0), (5.0, 0.0)],
            deadline: None
        }
    );
    let e = spec(json!({"kind": "exponential", "gamma": 0.9, "deadline": 30}));
    assert_eq!(
        e.shifted(12),
        Discount::Exponential {
            gamma: 0.9,
            deadline: Some(18.0)
        }
    );
    let e0 = e.shifted(31);
    assert_eq!(
        e0,
        Discount::Exponential {
            gamma: 0.9,
            deadline: Some(0.0)
        }
    );
    assert!(weights(&e0, post(5), 20).iter().all(|&x| x == 0.0));
    let y = spec(json!({"kind": "hyperbolic", "rate": 0.2}));
    assert_eq!(y.shifted(7), y);
    let m = spec(json!({"kind": "mixture", "terms": [
        {"weight": 0.5, "discount": {"kind": "horizon", "steps": 12}},
        {"weight": 0.5, "discount": {"kind": "hyperbolic", "rate": 0.2, "deadline": 9}}]}));
    assert_eq!(
        m.shifted(4),
        Discount::Mixture {
            terms: vec![
                (
                    0.5,
                    Discount::Horizon {
                        steps: 8.0,
                        deadline: None
                    }
                ),
                (
                    0.5,
                    Discount::Hyperbolic {
                        rate: 0.2,
                        power: 1.0,
                        deadline: Some(5.0)
                    }
                ),
            ]
        }
    );

    // On the undistorted timeline a shift of the time-anchored kinds is
    // exactly f_t(τ) = f(τ + t); the exponential and hyperbolic shapes stay
    // and only their deadline moves.
    for t in [0u64, 3, 29, 30, 40] {
        let s = weights(&e.shifted(t), Order::Exact, 50);
        let ys = weights(&y.shifted(t), Order::Exact, 50);
        for tau in 1..=50usize {
            let within = if tau as u64 + t <= 30 { 1.0 } else { 0.0 };
            assert!((s[tau - 1] - 0.9f64.powi(tau as i32) * within).abs() < 1e-15);
            assert!((ys[tau - 1] - 1.0 / (1.0 + 0.2 * tau as f64)).abs() < 1e-15);
        }
    }
    let anchored = spec(json!({"kind": "mixture", "terms": [
        {"weight": 0.5, "discount": {"kind": "horizon", "steps": 12, "deadline": 8}},
        {"weight": 0.5, "discount": {"kind": "piecewise", "points": [[3, 0], [9, 2]], "deadline": 20}}]}));
    let _ = m;
    for d in [h, w, open, p, anchored] {
        let full = weights(&d, Order::Exact, 200);
        for t in [0u64, 1, 5, 17, 45] {
            let s = weights(&d.shifted(t), Order::Exact, 100);
            for tau in 1..=100usize {
                assert!(
                    (s[tau - 1] - full[tau - 1 + t as usize]).abs() < 1e-15,
                    "{d:?} t={t} τ={tau}"
                );
            }
        }
    }
}

#[test]
fn natural_ends() {
    let end = |v: Value| spec(v).natural_end();
    assert_eq!(end(json!({"kind": "horizon", "steps": 40})), Some(40.0));
    assert_eq!(
        end(json!({"kind": "horizon", "steps": 40, "deadline": 25})),
        Some(25.0)
    );
    assert_eq!(
        end(json!({"kind": "window", "from": 3, "to": 50})),
        Some(50.0)
    );
    assert_eq!(end(json!({"kind": "window", "from": 3})), None);
    assert_eq!(
        end(json!({"kind": "window", "from": 3, "deadline": 9})),
        Some(9.0)
    );
    assert_eq!(end(json!({"kind": "exponential", "gamma": 0.9})), None);
    assert_eq!(
        end(json!({"kind": "hyperbolic", "rate": 0.9, "deadline": 30})),
        Some(30.0)
    );
    assert_eq!(
        end(json!({"kind": "piecewise", "points": [[0, 1], [5, 0]]})),
        None
    );
    let mix = |a: Value, b: Value| json!({"kind": "mixture", "terms": [{"weight": 1, "discount": a}, {"weight": 1, "discount": b}]});
    assert_eq!(
        end(mix(
            json!({"kind": "horizon", "steps": 10}),
            json!({"kind": "window", "from": 0, "to": 30})
        )),
        Some(30.0)
    );
    assert_eq!(
        end(mix(
            json!({"kind": "horizon", "steps": 10}),
            json!({"kind": "exponential", "gamma": 0.5})
        )),
        None
    );
}

// ---------------------------------------------------------------------------
// Parsing.

#[test]
fn parser_errors_name_the_field_and_what_is_accepted() {
    let nest =
        |inner: Value| json!({"kind": "mixture", "terms": [{"weight": 1, "discount": inner}]});
    let leaf = json!({"kind": "horizon", "steps": 3});
    let depth4 = nest(nest(nest(nest(leaf.clone()))));
    let depth5 = nest(depth4.clone());
    assert!(Discount::from_json(&depth4, "discount").is_ok());
    let many_points: Vec<Value> = (0..257).map(|i| json!([i, 1])).collect();
    let many_terms: Vec<Value> = (0..17)
        .map(|_| json!({"weight": 1, "discount": leaf}))
        .collect();
    let cases: Vec<(Value, &str, &str)> = vec![
        (
            json!({"kind": "exponential", "gamma": 1.5}),
            "discount.gamma",
            "must be in (0, 1), got 1.5",
        ),
        (
            json!({"kind": "exponential", "gamma": 0}),
            "discount.gamma",
            "must be in (0, 1), got 0",
        ),
        (
            json!({"kind": "exponential"}),
            "discount.gamma",
            "is required",
        ),
        (
            json!({"kind": "exponential", "gamma": "0.9"}),
            "discount.gamma",
            "must be a number, got a string",
        ),
        (
            json!({"kind": "exponential", "gamma": 0.9, "foo": 1}),
            "discount.foo",
            "unknown field; accepted: kind, gamma, deadline",
        ),
        (
            json!({"kind": "nope"}),
            "discount.kind",
            "unknown kind \"nope\"; accepted: exponential",
        ),
        (json!({"kind": 3}), "discount.kind", "must be a string"),
        (json!({"gamma": 0.9}), "discount.kind", "is required"),
        (json!([1]), "discount", "must be an object, got an array"),
        (
            json!({"kind": "hyperbolic", "rate": 0}),
            "discount.rate",
            "must be > 0, got 0",
        ),
        (
            json!({"kind": "hyperbolic", "rate": 1, "power": -1}),
            "discount.power",
            "must be > 0, got -1",
        ),
        (
            json!({"kind": "hyperbolic", "rate": 1, "power": true}),
            "discount.power",
            "must be a number, got a boolean",
        ),
        (
            json!({"kind": "horizon", "steps": 40.5}),
            "discount.steps",
            "must be an integer ≥ 0, got 40.5",
        ),
        (
            json!({"kind": "horizon", "steps": -1}),
            "discount.steps",
            "must be an integer ≥ 0, got -1",
        ),
        (
            json!({"kind": "horizon", "steps": 4, "deadline": -1}),
            "discount.deadline",
            "must be ≥ 0, got -1",
        ),
        (
            json!({"kind": "window", "from": 10, "to": 5}),
            "discount.to",
            "must be greater than from (10)",
        ),
        (
            json!({"kind": "window", "from": 10, "to": 10}),
            "discount.to",
            "must be greater than from (10)",
        ),
        (
            json!({"kind": "window", "from": -1}),
            "discount.from",
            "must be ≥ 0, got -1",
        ),
        (
            json!({"kind": "window", "to": 5}),
            "discount.from",
            "is required",
        ),
        (
            json!({"kind": "piecewise", "points": []}),
            "discount.points",
            "must have 1 to 256 points, got 0",
        ),
        (
            json!({"kind": "piecewise", "points": many_points}),
            "discount.points",
            "must have 1 to 256 points, got 257",
        ),
        (
            json!({"kind": "piecewise", "points": {"a": 1}}),
            "discount.points",
            "must be an array",
        ),
        (
            json!({"kind": "piecewise", "points": [[0, 1], [0, 2]]}),
            "discount.points[1][0]",
            "τ* must increase strictly",
        ),
        (
            json!({"kind": "piecewise", "points": [[-1, 1]]}),
            "discount.points[0][0]",
            "must be ≥ 0, got -1",
        ),
        (
            json!({"kind": "piecewise", "points": [[0, -1]]}),
            "discount.points[0][1]",
            "must be ≥ 0, got -1",
        ),
        (
            json!({"kind": "piecewise", "points": [[0, 1, 2]]}),
            "discount.points[0]",
            "must be a [τ*, f] pair",
        ),
        (
            json!({"kind": "piecewise", "points": [[0, "x"]]}),
            "discount.points[0][1]",
            "must be a number",
        ),
        (
            json!({"kind": "mixture", "terms": [], }),
            "discount.terms",
            "must have 1 to 16 terms, got 0",
        ),
        (
            json!({"kind": "mixture", "terms": many_terms}),
            "discount.terms",
            "must have 1 to 16 terms, got 17",
        ),
        (
            json!({"kind": "mixture", "terms": [{"weight": 1, "discount": leaf}], "deadline": 3}),
            "discount.deadline",
            "a mixture takes no deadline",
        ),
        (
            json!({"kind": "mixture", "terms": [{"weight": -1, "discount": leaf}]}),
            "discount.terms[0].weight",
            "must be ≥ 0, got -1",
        ),
        (
            json!({"kind": "mixture", "terms": [{"discount": leaf}]}),
            "discount.terms[0].weight",
            "is required",
        ),
        (
            json!({"kind": "mixture", "terms": [{"weight": 1}]}),
            "discount.terms[0].discount",
            "is required",
        ),
        (
            json!({"kind": "mixture", "terms": [{"weight": 1, "discount": leaf, "x": 0}]}),
            "discount.terms[0].x",
            "unknown field; accepted: weight, discount",
        ),
        (
            json!({"kind": "mixture", "terms": [7]}),
            "discount.terms[0]",
            "must be an object, got a number",
        ),
        (
            json!({"kind": "mixture", "terms": [
                {"weight": 1, "discount": leaf},
                {"weight": 1, "discount": {"kind": "hyperbolic", "rate": -2}}]}),
            "discount.terms[1].discount.rate",
            "must be > 0, got -2",
        ),
        (
            depth5,
            "discount.terms[0].discount.terms[0].discount.terms[0].discount.terms[0].discount",
            "mixtures may nest at most 4 deep",
        ),
    ];
    for (v, path, message) in cases {
        match Discount::from_json(&v, "discount") {
            Ok(d) => panic!("{v} parsed as {d:?}"),
            Err(e) => {
                assert_eq!(e.path, path, "{v}: {e}");
                assert!(
                    e.message.contains(message),
                    "{v}: message {:?} lacks {message:?}",
                    e.message
                );
            }
        }
    }
}

#[test]
fn accepted_forms_and_defaults() {
    assert_eq!(
        spec(json!({"kind": "horizon", "steps": 40.0})),
        Discount::Horizon {
            steps: 40.0,
            deadline: None
        }
    );
    assert_eq!(
        spec(json!({"kind": "hyperbolic", "rate": 0.2})),
        Discount::Hyperbolic {
            rate: 0.2,
            power: 1.0,
            deadline: None
        }
    );
    assert_eq!(
        spec(json!({"kind": "window", "from": 0, "to": null})),
        Discount::Window {
            from: 0.0,
            to: None,
            deadline: None
        }
    );
    assert_eq!(
        spec(json!({"kind": "horizon", "steps": 0, "deadline": 0})),
        Discount::Horizon {
            steps: 0.0,
            deadline: Some(0.0)
        }
    );
}

#[test]
fn canonical_json_round_trips() {
    let specs = vec![
        json!({"kind": "exponential", "gamma": 0.95}),
        json!({"kind": "exponential", "gamma": 0.12345678901234568, "deadline": 7.25}),
        json!({"kind": "hyperbolic", "rate": 0.2}),
        json!({"kind": "hyperbolic", "rate": 1e-7, "power": 3.5, "deadline": 0}),
        json!({"kind": "horizon", "steps": 40}),
        json!({"kind": "horizon", "steps": 0, "deadline": 1e9}),
        json!({"kind": "window", "from": 10, "to": 50}),
        json!({"kind": "window", "from": 20}),
        json!({"kind": "window", "from": 0.5, "to": null, "deadline": 3}),
        json!({"kind": "piecewise", "points": [[0, 1], [8, 1], [30, 0]]}),
        json!({"kind": "piecewise", "points": [[1e-9, 0.1]], "deadline": 5}),
        json!({"kind": "mixture", "terms": [
            {"weight": 0.6, "discount": {"kind": "horizon", "steps": 12}},
            {"weight": 0, "discount": {"kind": "mixture", "terms": [
                {"weight": 1, "discount": {"kind": "exponential", "gamma": 0.9}}]}}]}),
    ];
    for v in specs {
        let d = spec(v.clone());
        let canon = d.to_json();
        assert_eq!(spec(canon.clone()), d, "{v}");
        // Through text as well, and the canonical form is a fixed point.
        let text = serde_json::to_string(&canon).expect("serialises");
        let back: Value = serde_json::from_str(&text).expect("parses");
        assert_eq!(spec(back.clone()), d);
        assert_eq!(spec(back).to_json(), canon);
    }
    // Equal specs written differently share one canonical form.
    let a = spec(json!({"kind": "window", "from": 10, "to": 50})).to_json();
    let b = spec(json!({"to": 50.0, "from": 10.0, "kind": "window"})).to_json();
    assert_eq!(
        serde_json::to_string(&a).ok(),
        serde_json::to_string(&b).ok()
    );
    let a = spec(json!({"kind": "hyperbolic", "rate": 0.2})).to_json();
    let b = spec(json!({"kind": "hyperbolic", "rate": 0.2, "power": 1})).to_json();
    assert_eq!(a, b);
}

#[test]
fn orders() {
    assert_eq!(Order::from_json(&json!(30), "k"), Ok(post(30)));
    assert_eq!(Order::from_json(&json!(30.0), "k"), Ok(post(30)));
    assert_eq!(Order::from_json(&json!(1000), "k"), Ok(post(1000)));
    assert_eq!(Order::from_json(&json!("exact"), "k"), Ok(Order::Exact));
    for bad in [
        json!(2.5),
        json!(0),
        json!(1001),
        json!(-3),
        json!("Exact"),
        json!("30"),
        json!(null),
        json!([1]),
    ] {
        let e = Order::from_json(&bad, "request.k").expect_err("refused");
        assert_eq!(e.path, "request.k");
        assert!(
            e.message
                .contains("must be an integer from 1 to 1000 or \"exact\""),
            "{}",
            e.message
        );
    }
    assert_eq!(Order::parse("30"), Ok(post(30)));
    assert_eq!(Order::parse("exact"), Ok(Order::Exact));
    for bad in ["0", "1001", "2.5", "abc", "", "-1"] {
        assert_eq!(Order::parse(bad).expect_err("refused").path, "k");
    }
    for k in [post(1), post(30), Order::Exact] {
        assert_eq!(Order::from_json(&k.to_json(), "k"), Ok(k));
        assert_eq!(Order::parse(&k.to_string()), Ok(k));
    }
    assert_eq!(Order::Exact.to_string(), "exact");
    assert_eq!(post(7).to_string(), "7");
}

// ---------------------------------------------------------------------------
// Seeded random specs: finite, within [0, max f], no panic.

/// xorshift64*: a small deterministic generator for the property loop.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn log_uniform(&mut self, lo: f64, hi: f64) -> f64 {
        (lo.ln() + self.unit() * (hi.ln() - lo.ln())).exp()
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn random_spec(r: &mut Rng, depth: usize) -> Value {
    let kind = r.below(if depth < 2 { 6 } else { 5 });
    let mut v = match kind {
        0 => {
            let g = match r.below(4) {
                0 => 1e-12,
                1 => 1.0 - 1e-12,
                _ => r.unit().clamp(1e-9, 1.0 - 1e-9),
            };
            json!({"kind": "exponential", "gamma": g})
        }
        1 => {
            json!({"kind": "hyperbolic", "rate": r.log_uniform(1e-6, 1e3), "power": r.log_uniform(0.01, 10.0)})
        }
        2 => json!({"kind": "horizon", "steps": r.below(300)}),
        3 => {
            let from = if r.below(3) == 0 {
                0.0
            } else {
                r.log_uniform(1e-3, 200.0)
            };
            if r.below(3) == 0 {
                json!({"kind": "window", "from": from})
            } else {
                json!({"kind": "window", "from": from, "to": from + r.log_uniform(1e-3, 300.0)})
            }
        }
        4 => {
            let n = 1 + r.below(8);
            let mut x = if r.below(2) == 0 {
                0.0
            } else {
                r.unit() * 50.0
            };
            let mut pts = Vec::new();
            for _ in 0..n {
                pts.push(json!([x, r.unit() * 3.0]));
                x += r.log_uniform(1e-3, 100.0);
            }
            json!({"kind": "piecewise", "points": pts})
        }
        _ => {
            let n = 1 + r.below(4);
            let terms: Vec<Value> = (0..n)
                .map(|_| json!({"weight": r.unit() * 2.0, "discount": random_spec(r, depth + 1)}))
                .collect();
            return json!({"kind": "mixture", "terms": terms});
        }
    };
    if r.below(3) == 0 {
        v["deadline"] = json!(r.unit() * 300.0);
    }
    v
}

fn max_f(d: &Discount) -> f64 {
    match d {
        Discount::Piecewise { points, .. } => points.iter().map(|p| p.1).fold(0.0, f64::max),
        Discount::Mixture { terms } => terms.iter().map(|(w, t)| w * max_f(t)).sum(),
        _ => 1.0,
    }
}

#[test]
fn random_specs_give_bounded_finite_weights() {
    let mut r = Rng(0x9E37_79B9_7F4A_7C15);
    for _ in 0..400 {
        let v = random_spec(&mut r, 0);
        let mut d = spec(v.clone());
        if r.below(3) == 0 {
            d = d.shifted(r.below(400));
        }
        let k = match r.below(5) {
            0 => Order::Exact,
            1 => post(1),
            2 => post(1000),
            _ => post(1 + r.below(1000) as u32),
        };
        let top = max_f(&d);
        for (tau, w) in weights(&d, k, 150).iter().enumerate() {
            assert!(w.is_finite(), "{v} k={k} τ={}: {w}", tau + 1);
            assert!(
                *w >= 0.0 && *w <= top * (1.0 + 1e-12) + 1e-12,
                "{v} k={k} τ={}: {w} outside [0, {top}]",
                tau + 1
            );
        }
    }
}

#[test]
fn long_horizons_stay_finite() {
    // τ up to 10^5 at the extreme orders, for every kind.
    let data = load_vectors();
    let mut seen = std::collections::BTreeSet::new();
    for case in data["cases"].as_array().expect("cases") {
        let key = case["discount"].to_string();
        if !seen.insert(key) {
            continue;
        }
        let d = spec(case["discount"].clone());
        let top = max_f(&d);
        for k in [post(1), post(1000)] {
            let w = weights(&d, k, 100_000);
            assert!(
                w.iter()
                    .all(|x| x.is_finite() && *x >= 0.0 && *x <= top * (1.0 + 1e-12)),
                "{} k={k}",
                case["discount"]
            );
        }
    }
}

#[test]
fn extreme_valid_numbers_stay_finite() {
    let specs = [
        json!({"kind": "exponential", "gamma": 5e-324}),
        json!({"kind": "exponential", "gamma": 0.9999999999999999, "deadline": 1e300}),
        json!({"kind": "hyperbolic", "rate": 1e300, "power": 1e300}),
        json!({"kind": "hyperbolic", "rate": 1e-300, "power": 1e-300, "deadline": 1e-300}),
        json!({"kind": "horizon", "steps": 1e300}),
        json!({"kind": "window", "from": 1e-300, "to": 1e300}),
        json!({"kind": "window", "from": 1e300}),
        json!({"kind": "piecewise", "points": [[0, 1e300], [1e-300, 0], [1e300, 1e300]]}),
        json!({"kind": "mixture", "terms": [{"weight": 1e300, "discount": {"kind": "horizon", "steps": 5}}]}),
    ];
    for v in specs {
        let d = spec(v.clone());
        let top = max_f(&d);
        for k in [post(1), post(2), post(30), post(1000), Order::Exact] {
            for (tau, w) in weights(&d, k, 300).iter().enumerate() {
                assert!(
                    w.is_finite() && *w >= 0.0 && *w <= top * (1.0 + 1e-12),
                    "{v} k={k} τ={}: {w}",
                    tau + 1
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------

/// Timings of one weight vector, H = 1024 (run with
/// `cargo test --release --test weights -- --ignored --nocapture`).
#[test]
#[ignore]
fn timing() {
    let data = load_vectors();
    let mut seen = std::collections::BTreeSet::new();
    let mut specs: Vec<Value> = data["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .map(|c| c["discount"].clone())
        .filter(|d| seen.insert(d.to_string()))
        .collect();
    let many: Vec<Value> = (0..256)
        .map(|i| json!([f64::from(i) * 4.0, (f64::from(i) * 0.3).sin().abs()]))
        .collect();
    specs.push(json!({"kind": "piecewise", "points": many}));
    specs.push(json!({"kind": "hyperbolic", "rate": 0.2, "deadline": 300}));
    specs.push(json!({"kind": "exponential", "gamma": 0.99, "deadline": 300}));
    for v in specs {
        let d = spec(v.clone());
        let key = v.to_string();
        let mut line = if key.len() > 60 {
            format!("{}…", &key[..60])
        } else {
            key
        };
        for k in [1u32, 30, 1000] {
            // Best of 30 runs: the least disturbed by other work on the machine.
            let mut per = f64::INFINITY;
            for _ in 0..30 {
                let start = std::time::Instant::now();
                std::hint::black_box(weights(&d, post(k), 1024));
                per = per.min(start.elapsed().as_secs_f64());
            }
            line.push_str(&format!("  k={k}: {:.3} ms", per * 1e3));
        }
        println!("{line}");
    }
}
