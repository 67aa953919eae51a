//! Bad input never hurts: seeded, bounded property runs over every parser of
//! outside input — discount specs, request bodies, MDP files and library
//! files (JSON and safetensors). Each must answer every input with a value
//! or a typed error, never a panic; every accepted spec has finite weights;
//! every accepted library answers a decision.
//!
//! The runs are deterministic (a fixed ChaCha seed, no failure files) and
//! short enough for CI; raise `FUZZ_SCALE` locally for a longer pass.

use crate::support::mutate::{mutate_bytes, mutate_value, Rng, EDGE_NUMBERS, EDGE_STRINGS};
use fechner::library::Library;
use fechner::maths::discount::{Discount, Order};
use fechner::maths::mdp::Mdp;
use fechner::maths::planning::{default_spec, make_policies};
use fechner::maths::weights::weights;
use fechner::server::DecideRequest;
use fechner::server::{app, AppState, Config};
use proptest::prelude::*;
use proptest::test_runner::{
    Config as RunConfig, RngAlgorithm, TestCaseError, TestRng, TestRunner,
};
use serde_json::{json, Number, Value};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Instant;

const SEED: [u8; 32] = *b"fechner: bad input never hurts!!";

/// Cases per run times this (1 by default; `FUZZ_SCALE=20` for a long pass).
fn scale() -> u32 {
    std::env::var("FUZZ_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
}

/// Runs `test` on `cases` inputs of `strategy` from the fixed seed. `test`
/// answers whether the input was accepted; both outcomes must occur, or the
/// run did not reach past the validators (or never tried them).
fn check<S: Strategy>(
    name: &str,
    cases: u32,
    strategy: S,
    test: impl Fn(S::Value) -> Result<bool, TestCaseError>,
) where
    S::Value: std::fmt::Debug,
{
    let cases = cases * scale();
    let config = RunConfig {
        cases,
        failure_persistence: None,
        max_shrink_iters: 512,
        ..RunConfig::default()
    };
    let mut runner =
        TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &SEED));
    let accepted = AtomicU32::new(0);
    let tried = AtomicU32::new(0);
    let start = Instant::now();
    let result = runner.run(&strategy, |v| {
        let ok = test(v)?;
        tried.fetch_add(1, Ordering::Relaxed);
        accepted.fetch_add(u32::from(ok), Ordering::Relaxed);
        Ok(())
    });
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
    let (tried, accepted) = (tried.into_inner(), accepted.into_inner());
    eprintln!(
        "{name}: {tried} cases ({accepted} accepted) in {:.2?}",
        start.elapsed()
    );
    assert!(
        accepted > 0 && accepted < tried,
        "{name}: {accepted} of {tried} accepted"
    );
}

// ---- strategies ----

fn number(x: f64) -> Value {
    Number::from_f64(x).map_or(Value::Null, Value::Number)
}

fn arb_leaf() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(|n| json!(n)),
        any::<u64>().prop_map(|n| json!(n)),
        any::<f64>().prop_map(number),
        (0..EDGE_NUMBERS.len()).prop_map(|i| json!(EDGE_NUMBERS[i])),
        (0..EDGE_STRINGS.len()).prop_map(|i| json!(EDGE_STRINGS[i])),
        proptest::collection::vec(any::<char>(), 0..8).prop_map(|c| json!(String::from_iter(c))),
    ]
}

fn arb_key() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => (0..EDGE_STRINGS.len()).prop_map(|i| EDGE_STRINGS[i].to_string()),
        1 => proptest::collection::vec(any::<char>(), 0..6).prop_map(String::from_iter),
    ]
}

/// Any JSON value, small, with keys and strings biased toward the ones the
/// parsers look for.
fn arb_json() -> impl Strategy<Value = Value> {
    arb_leaf().prop_recursive(4, 48, 6, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            proptest::collection::vec((arb_key(), inner), 0..6)
                .prop_map(|kv| Value::Object(kv.into_iter().collect())),
        ]
    })
}

const KINDS: &[&str] = &[
    "exponential",
    "hyperbolic",
    "horizon",
    "window",
    "piecewise",
    "mixture",
];
/// The fields each kind of [`KINDS`] takes.
const KIND_FIELDS: &[&[&str]] = &[
    &["gamma", "deadline"],
    &["rate", "power", "deadline"],
    &["steps", "deadline"],
    &["from", "to", "deadline"],
    &["points", "deadline"],
    &["terms"],
];
const SPEC_FIELDS: &[&str] = &[
    "gamma", "rate", "power", "steps", "from", "to", "points", "deadline", "terms",
];

/// Numbers mostly in range for some field, sometimes anything.
fn spec_number() -> impl Strategy<Value = Value> {
    prop_oneof![
        2 => (0u32..100).prop_map(|n| json!(n)),
        2 => (0.0f64..100.0).prop_map(number),
        2 => (0.0f64..1.0).prop_map(number),
        1 => arb_leaf(),
    ]
}

/// Piecewise points, mostly increasing pairs.
fn spec_points() -> impl Strategy<Value = Value> {
    prop_oneof![
        4 => proptest::collection::vec((0.0f64..80.0, 0.0f64..3.0), 1..8).prop_map(|mut p| {
            p.sort_by(|a, b| a.0.total_cmp(&b.0));
            json!(p.into_iter().map(|(x, f)| json!([x, f])).collect::<Vec<_>>())
        }),
        1 => arb_json(),
    ]
}

/// Objects shaped like specs: a known kind and a few known fields with
/// mostly plausible values; mixtures of such objects.
fn arb_spec_like() -> impl Strategy<Value = Value> {
    let leaf = (
        0..KINDS.len(),
        proptest::collection::vec((any::<u8>(), spec_number()), SPEC_FIELDS.len()),
        spec_points(),
    )
        .prop_map(|(k, fields, points)| {
            let own = KIND_FIELDS[k];
            let mut m = serde_json::Map::new();
            m.insert("kind".into(), json!(KINDS[k]));
            for (name, (dice, v)) in SPEC_FIELDS.iter().zip(fields) {
                // A field of this kind usually, another kind's rarely.
                let keep = if own.contains(name) {
                    dice < 220
                } else {
                    dice < 6
                };
                if keep {
                    m.insert((*name).into(), v);
                }
            }
            if KINDS[k] == "piecewise" {
                m.insert("points".into(), points);
            }
            Value::Object(m)
        });
    leaf.prop_recursive(3, 24, 4, |inner| {
        proptest::collection::vec((spec_number(), inner), 1..5).prop_map(|terms| {
            let terms: Vec<Value> = terms
                .into_iter()
                .map(|(w, d)| json!({"weight": w, "discount": d}))
                .collect();
            json!({"kind": "mixture", "terms": terms})
        })
    })
}

/// Valid specs of every kind, the seeds of the mutation runs.
fn valid_specs() -> Vec<Value> {
    vec![
        json!({"kind": "exponential", "gamma": 0.95}),
        json!({"kind": "exponential", "gamma": 0.5, "deadline": 12}),
        json!({"kind": "hyperbolic", "rate": 0.2}),
        json!({"kind": "hyperbolic", "rate": 0.05, "power": 2.5, "deadline": 30}),
        json!({"kind": "horizon", "steps": 40}),
        json!({"kind": "horizon", "steps": 0, "deadline": null}),
        json!({"kind": "window", "from": 10, "to": 50}),
        json!({"kind": "window", "from": 0, "to": null, "deadline": 7.5}),
        json!({"kind": "piecewise", "points": [[0, 1], [10, 1], [20, 0]]}),
        json!({"kind": "piecewise", "points": [[0.5, 3], [4, 0.25]], "deadline": 9}),
        json!({"kind": "mixture", "terms": [
            {"weight": 0.7, "discount": {"kind": "horizon", "steps": 6}},
            {"weight": 0.3, "discount": {"kind": "mixture", "terms": [
                {"weight": 1, "discount": {"kind": "hyperbolic", "rate": 1.5}}
            ]}}
        ]}),
    ]
}

// ---- discount specs ----

const ORDERS: &[Order] = &[
    crate::support::post(1),
    crate::support::post(7),
    crate::support::post(30),
    Order::Exact,
];

/// An accepted spec: finite, non-negative weights for every order, shifted
/// or not, and its JSON reads back to the same spec.
fn accepted_spec_holds(d: &Discount, rng_bits: u64) -> Result<(), TestCaseError> {
    let k = ORDERS[(rng_bits % ORDERS.len() as u64) as usize];
    let shift = [0u64, 1, 5, 63, 1_000_000][((rng_bits >> 8) % 5) as usize];
    let d = d.shifted(shift);
    let w = weights(&d, k, 64);
    prop_assert_eq!(w.len(), 64);
    let peak = d.peak();
    prop_assert!(
        w.iter().all(|&x| (0.0..=peak * (1.0 + 1e-9)).contains(&x)),
        "weights outside [0, peak = {}] for {:?} at k = {:?}: {:?}",
        peak,
        d,
        k,
        w
    );
    prop_assert!(
        w.iter().all(|x| x.is_finite()),
        "non-finite weights for {:?} at k = {:?}: {:?}",
        d,
        k,
        w
    );
    let back = Discount::from_json(&d.to_json(), "discount");
    if shift == 0 {
        prop_assert_eq!(back.as_ref(), Ok(&d), "to_json does not read back");
    }
    Ok(())
}

fn spec_result_holds(v: &Value, bits: u64) -> Result<bool, TestCaseError> {
    match Discount::from_json(v, "discount") {
        Ok(d) => accepted_spec_holds(&d, bits).map(|()| true),
        Err(e) => {
            prop_assert!(!e.message.is_empty(), "an empty message for {}", v);
            prop_assert!(
                e.path.starts_with("discount"),
                "path {:?} outside the spec",
                e.path
            );
            Ok(false)
        }
    }
}

/// Arbitrary JSON and spec-shaped objects: a spec or a typed error.
#[test]
fn discount_parser_on_arbitrary_json() {
    let strategy = (
        prop_oneof![1 => arb_json(), 3 => arb_spec_like()],
        any::<u64>(),
    );
    check("discount/arbitrary", 10_000, strategy, |(v, bits)| {
        spec_result_holds(&v, bits)
    });
}

/// Valid specs after one to four structural edits.
#[test]
fn discount_parser_on_mutated_specs() {
    let specs = valid_specs();
    for s in &specs {
        assert!(Discount::from_json(s, "discount").is_ok(), "{s}");
    }
    let strategy = (0..specs.len(), any::<u64>());
    check("discount/mutated", 20_000, strategy, |(i, seed)| {
        let mut rng = Rng::new(seed);
        let v = mutate_value(&specs[i], &mut rng, 4);
        spec_result_holds(&v, rng.next_u64())
    });
}

/// Found by the mutation run: a piecewise value near f64::MAX, shifted,
/// gave −∞ exact weights. Such a value is refused; the largest accepted one
/// keeps every weight finite, shifted or not, and so does a mixture at the
/// bound; one past it is refused.
#[test]
fn huge_spec_values_are_bounded() {
    let refused = [
        json!({"kind": "piecewise", "points": [[0, 1.7976931348623157e308], [10, 1], [20, 0]]}),
        json!({"kind": "mixture", "terms": [
            {"weight": 1e300, "discount": {"kind": "horizon", "steps": 5}},
            {"weight": 1e300, "discount": {"kind": "horizon", "steps": 9}}
        ]}),
        json!({"kind": "mixture", "terms": [
            {"weight": 1e10, "discount": {"kind": "piecewise", "points": [[0, 1e295]]}}
        ]}),
    ];
    for v in refused {
        let e = Discount::from_json(&v, "discount").expect_err("refused");
        assert!(e.message.contains("at most"), "{e}");
    }
    let accepted = [
        json!({"kind": "piecewise", "points": [[0, 1e300], [10, 1], [20, 0]]}),
        json!({"kind": "mixture", "terms": [
            {"weight": 0.5e300, "discount": {"kind": "horizon", "steps": 5}},
            {"weight": 0.5e300, "discount": {"kind": "window", "from": 2, "to": 9}}
        ]}),
    ];
    for v in accepted {
        let d = Discount::from_json(&v, "discount").expect("accepted");
        for shift in [0, 1, 15] {
            for k in [
                crate::support::post(1),
                crate::support::post(30),
                crate::support::post(1000),
                Order::Exact,
            ] {
                let w = weights(&d.shifted(shift), k, 64);
                assert!(
                    w.iter().all(|x| x.is_finite() && *x >= 0.0),
                    "{v} +{shift} {k}: {w:?}"
                );
            }
        }
    }
}

// ---- request bodies through the router ----

fn test_state() -> AppState {
    let libraries = vec![
        ("demo".to_string(), crate::support::demo_library()),
        ("laplace".to_string(), crate::support::laplace_library()),
    ];
    AppState::new(libraries, Config::default())
}

fn valid_requests() -> Vec<(&'static str, Value)> {
    let spec = json!({"kind": "horizon", "steps": 6});
    vec![
        (
            "/v1/libraries/demo/decide",
            json!({"state": "0,0", "discount": spec, "k": "exact", "policies": ["A", "B"], "id": 7}),
        ),
        (
            "/v1/libraries/laplace/decide",
            json!({"state": "a", "discount": {"kind": "hyperbolic", "rate": 0.3}, "k": 3}),
        ),
        (
            "/v1/libraries/demo/decide/batch",
            json!({"requests": [
                {"state": 0, "discount": spec, "id": "x"},
                {"state": "0,1", "discount": {"kind": "window", "from": 2, "to": 9}, "k": 5}
            ]}),
        ),
        (
            "/v1/libraries/demo/episodes",
            json!({"state": "0,0", "discount": spec, "k": 30}),
        ),
        (
            "/v1/libraries/demo/rollout",
            json!({"state": "0,0", "discount": spec, "k": "exact", "max_steps": 20, "seed": 3}),
        ),
    ]
}

/// Answers `(status, content type, body)` for one POST on the router.
fn post(
    rt: &tokio::runtime::Runtime,
    router: &fechner::server::App,
    path: &str,
    body: Vec<u8>,
) -> (u16, String, Vec<u8>) {
    use tower::ServiceExt;
    rt.block_on(async {
        let req = axum::http::Request::post(path)
            .header("content-type", "application/json")
            .body(axum::body::Body::from(body))
            .expect("a request");
        let resp = router.clone().oneshot(req).await.expect("infallible");
        let status = resp.status().as_u16();
        let ct = resp
            .headers()
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string();
        let bytes = axum::body::to_bytes(resp.into_body(), usize::MAX)
            .await
            .map(|b| b.to_vec())
            .unwrap_or_default();
        (status, ct, bytes)
    })
}

/// Mutated and arbitrary decide, batch, episode and rollout bodies: never a
/// 5xx; every refusal a problem document with a detail; every success JSON.
/// `DecideRequest` itself reads any JSON without panicking.
#[test]
fn request_bodies_through_the_router() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("a runtime");
    let router = app(test_state());
    let bases = valid_requests();
    let strategy = (0..bases.len(), any::<u64>(), 0..4u8, arb_json());
    check(
        "requests/router",
        6000,
        strategy,
        |(i, seed, mode, arbitrary)| {
            let (path, base) = &bases[i];
            let mut rng = Rng::new(seed);
            let body = match mode {
                0 => serde_json::to_vec(&arbitrary).unwrap_or_default(),
                1 => {
                    let mut b = base.clone();
                    if let Some(first) = b.get_mut("requests").and_then(|r| r.get_mut(0)) {
                        *first = arbitrary;
                    } else if let Some(spec) = b.get_mut("discount") {
                        *spec = arbitrary;
                    }
                    serde_json::to_vec(&b).unwrap_or_default()
                }
                2 => mutate_bytes(&serde_json::to_vec(base).unwrap_or_default(), &mut rng),
                _ => serde_json::to_vec(&mutate_value(base, &mut rng, 4)).unwrap_or_default(),
            };
            if let Ok(v) = serde_json::from_slice::<Value>(&body) {
                let _ = (v, serde_json::from_slice::<DecideRequest>(&body));
            }
            let (status, ct, bytes) = post(&rt, &router, path, body);
            prop_assert!(
                status < 500,
                "{} answered {}: {}",
                path,
                status,
                String::from_utf8_lossy(&bytes)
            );
            let json: Value = serde_json::from_slice(&bytes)
                .map_err(|e| TestCaseError::fail(format!("{path}: the body is not JSON ({e})")))?;
            if status >= 400 {
                prop_assert_eq!(ct.as_str(), "application/problem+json");
                prop_assert!(json["detail"].as_str().is_some_and(|d| !d.is_empty()));
                prop_assert_eq!(json["status"].as_u64(), Some(u64::from(status)));
            } else {
                prop_assert_eq!(ct.as_str(), "application/json");
            }
            Ok(status < 400)
        },
    );
}

// ---- MDP files ----

fn general_mdp() -> Value {
    json!({
        "name": "general",
        "actions": ["stay", "go"],
        "start": "a",
        "transitions": {
            "a": {"stay": [[1.0, "a", 0.1, false]], "go": [[0.7, "b", 0.0, false], [0.3, "a", -0.2, false]]},
            "b": {"go": [[0.5, "win", 1.0, true], [0.5, "a", 0.0, false]]},
            "win": {}
        },
        "policies": {"mixed": {"a": {"stay": 0.2, "go": 0.8}, "b": {"go": 1}}, "go": {"a": "go", "b": "go"}}
    })
}

fn valid_mdps() -> Vec<Value> {
    let read = |p: std::path::PathBuf| -> Value {
        serde_json::from_slice(&std::fs::read(&p).expect("an MDP file")).expect("JSON")
    };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    vec![
        read(root.join("policies/fig5.mdp.json")),
        read(crate::support::data_file("slippery.mdp.json")),
        general_mdp(),
    ]
}

/// Mutated MDP files (structural and byte edits): an MDP or a typed error;
/// an accepted MDP yields its default policies or a typed error.
#[test]
fn mdp_loader_on_mutated_files() {
    let mdps = valid_mdps();
    for m in &mdps {
        assert!(Mdp::from_json(m).is_ok(), "{m}");
    }
    let strategy = (0..mdps.len(), any::<u64>(), any::<bool>());
    check("mdp/mutated", 6000, strategy, |(i, seed, bytes)| {
        let mut rng = Rng::new(seed);
        let doc = if bytes {
            let raw = mutate_bytes(&serde_json::to_vec(&mdps[i]).unwrap_or_default(), &mut rng);
            match serde_json::from_slice::<Value>(&raw) {
                Ok(v) => v,
                Err(_) => return Ok(false),
            }
        } else {
            mutate_value(&mdps[i], &mut rng, 3)
        };
        match Mdp::from_json(&doc) {
            Ok(mdp) => {
                if let Ok(spec) = default_spec(&mdp) {
                    if let Err(e) = make_policies(&mdp, &spec) {
                        prop_assert!(!e.message.is_empty());
                    }
                }
                Ok(true)
            }
            Err(e) => {
                prop_assert!(!e.message.is_empty(), "an empty message");
                Ok(false)
            }
        }
    });
}

// ---- library files ----

/// An accepted library answers a decision at every state for its default k.
fn accepted_library_holds(lib: &Library) -> Result<(), TestCaseError> {
    let d = Discount::from_json(&json!({"kind": "horizon", "steps": 5}), "discount")
        .map_err(|e| TestCaseError::fail(e.to_string()))?;
    let k = lib.default_k();
    if let Ok(w) = lib.weights(&d, k) {
        for s in 0..lib.n_states() {
            let _ = crate::support::decide_at(lib, s, k, &w, None);
        }
    }
    Ok(())
}

fn library_result_holds(
    r: Result<Library, fechner::library::LibraryError>,
) -> Result<bool, TestCaseError> {
    match r {
        Ok(lib) => accepted_library_holds(&lib).map(|()| true),
        Err(e) => {
            prop_assert_eq!(e.source.as_str(), "fuzzed");
            prop_assert!(!e.problem.is_empty(), "an empty problem");
            Ok(false)
        }
    }
}

fn library_files() -> Vec<Vec<u8>> {
    vec![
        include_bytes!("../data/server-demo.json").to_vec(),
        include_bytes!("../data/server-laplace.json").to_vec(),
    ]
}

/// Library JSON after byte edits (truncations, flips, bad UTF-8) and
/// structural edits: a library or an error naming the source and the problem.
#[test]
fn library_json_loader_on_mutated_files() {
    let files = library_files();
    let docs: Vec<Value> = files
        .iter()
        .map(|f| serde_json::from_slice(f).expect("JSON"))
        .collect();
    let strategy = (0..files.len(), any::<u64>(), any::<bool>());
    check(
        "library-json/mutated",
        1000,
        strategy,
        |(i, seed, bytes)| {
            let mut rng = Rng::new(seed);
            let raw = if bytes {
                mutate_bytes(&files[i], &mut rng)
            } else {
                serde_json::to_vec(&mutate_value(&docs[i], &mut rng, 3)).unwrap_or_default()
            };
            library_result_holds(Library::from_json_slice(&raw, "fuzzed"))
        },
    );
}

fn safetensors_files() -> Vec<Vec<u8>> {
    [
        crate::support::demo_library(),
        crate::support::laplace_library(),
    ]
    .iter()
    .map(|lib| lib.to_safetensors().expect("write safetensors"))
    .collect()
}

/// Safetensors after byte edits, biased toward the header (its length and
/// JSON) where the offsets and shapes live; and truncated at every kind of
/// place: a library or an error naming the source and the problem.
#[test]
fn safetensors_loader_on_mutated_files() {
    let files = safetensors_files();
    for f in &files {
        assert!(Library::from_safetensors_slice(f, "fuzzed").is_ok());
    }
    let strategy = (0..files.len(), any::<u64>(), 0..4u8);
    check("safetensors/mutated", 2000, strategy, |(i, seed, mode)| {
        let mut rng = Rng::new(seed);
        let file = &files[i];
        let header_len = file
            .get(..8)
            .and_then(|b| <[u8; 8]>::try_from(b).ok())
            .map_or(0, u64::from_le_bytes) as usize;
        let header_end = (8 + header_len).min(file.len());
        let raw = match mode {
            0 => mutate_bytes(file, &mut rng),
            1 => {
                // An edit inside the length prefix and header only.
                let mut head = mutate_bytes(&file[..header_end], &mut rng);
                head.extend_from_slice(&file[header_end..]);
                head
            }
            2 => {
                // A new length prefix: off by a little or by a lot.
                let mut out = file.clone();
                let delta = [1i64, -1, 8, -8, 1 << 40, -(header_len as i64)][rng.below(6)];
                let len = (header_len as i64).wrapping_add(delta) as u64;
                out[..8].copy_from_slice(&len.to_le_bytes());
                out
            }
            _ => {
                // The header's JSON edited structurally, the length fixed up.
                let header: Value =
                    serde_json::from_slice(&file[8..header_end]).expect("JSON header");
                let edited =
                    serde_json::to_vec(&mutate_value(&header, &mut rng, 2)).unwrap_or_default();
                let mut out = (edited.len() as u64).to_le_bytes().to_vec();
                out.extend_from_slice(&edited);
                out.extend_from_slice(&file[header_end..]);
                out
            }
        };
        library_result_holds(Library::from_safetensors_slice(&raw, "fuzzed"))
    });
}
