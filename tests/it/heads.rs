//! Value heads sent inline (reference §7.10): `POST /v1/weights`,
//! `POST /v1/decide` and `POST /v1/decide/batch` on a real socket, the error
//! bound they state held to its definition, and the `error_bound` of
//! Laplace-only library decisions.

use crate::support::{spawn_app, tolerance::TIE_RELATIVE};
use fechner::maths::discount::{Discount, Order, PostK};
use fechner::maths::heads::Grid;
use fechner::maths::rng::SplitMix64;
use fechner::maths::weights::weights;
use serde_json::{json, Value};

/// The default grid of a library (reference §6.1): m factors, σ log-spaced
/// over [1/(4H), 4], increasing γ.
pub fn default_grid(m: usize, h: usize) -> Vec<f64> {
    let (hi, lo) = (4.0f64.ln(), (0.25 / h as f64).ln());
    let mut g: Vec<f64> = (0..m)
        .map(|j| (-(hi + (lo - hi) * j as f64 / (m - 1) as f64).exp()).exp())
        .collect();
    g.sort_by(f64::total_cmp);
    g
}

fn spec(v: Value) -> Discount {
    Discount::from_json(&v, "discount").expect("a valid spec")
}

fn uniform(rng: &mut SplitMix64) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// `V_j = Σ_τ γ_j^{τ−1} g(τ)`, summed exactly over g's support.
fn samples(gammas: &[f64], g: &[f64]) -> Vec<f64> {
    gammas
        .iter()
        .map(|&gam| {
            let mut p = 1.0;
            let mut v = 0.0;
            for &x in g {
                v += p * x;
                p *= gam;
            }
            v
        })
        .collect()
}

/// A random non-negative timeline over τ = 1..H: sparse spikes, a smooth
/// bump or white noise.
fn timeline(rng: &mut SplitMix64, h: usize) -> Vec<f64> {
    let mut g = vec![0.0; h];
    match rng.next_u64() % 3 {
        0 => {
            for _ in 0..1 + rng.next_u64() % 5 {
                let at = (rng.next_u64() % h as u64) as usize;
                g[at] += uniform(rng) * 5.0;
            }
        }
        1 => {
            let (mid, width) = (uniform(rng) * h as f64, 1.0 + uniform(rng) * 30.0);
            for (t, x) in g.iter_mut().enumerate() {
                *x = (-((t as f64 - mid) / width).powi(2)).exp();
            }
        }
        _ => {
            for x in &mut g {
                *x = uniform(rng) * uniform(rng);
            }
        }
    }
    g
}

/// For random non-negative timelines, `|Σ c_j V_j − Σ_τ F_k(τ) g(τ)| ≤
/// error_bound · Σ|g|`, with V exact and with V perturbed by relative noise
/// ε (each sample off by up to ε·Σ|g|, of either sign): the bound as
/// `POST /v1/weights` documents it.
#[test]
fn error_bound_holds_for_random_timelines() {
    let mut rng = SplitMix64::new(7);
    let mut checked = 0;
    for (m, h, eps) in [
        (64, 256, 1e-10),
        (32, 256, 1e-4),
        (16, 128, 1e-3),
        (64, 1024, 1e-6),
    ] {
        let gammas = default_grid(m, h);
        let grid = Grid::new(&gammas, h, eps).expect("a valid grid");
        let specs = [
            json!({"kind": "horizon", "steps": 20}),
            json!({"kind": "hyperbolic", "rate": 0.1}),
            json!({"kind": "exponential", "gamma": 0.97}),
            json!({"kind": "window", "from": 5, "to": 60}),
        ];
        for s in specs {
            let d = spec(s);
            let mut ks = vec![1, 2.min(grid.max_k()), grid.default_k(), grid.max_k()];
            ks.dedup();
            for k in ks {
                let c = grid.coefficients(&d, k).expect("k within max_k");
                let f = weights(&d, Order::Post(PostK::saturating(k)), h);
                for _ in 0..20 {
                    let g = timeline(&mut rng, h);
                    let mass: f64 = g.iter().map(|x| x.abs()).sum();
                    let truth: f64 = g.iter().zip(&f).map(|(a, b)| a * b).sum();
                    let v = samples(&gammas, &g);
                    let exact: f64 = v.iter().zip(&c.c).map(|(a, b)| a * b).sum();
                    // Noise at the stated precision, the worst sign for each term.
                    let noisy: f64 = v
                        .iter()
                        .zip(&c.c)
                        .map(|(a, b)| (a + eps * mass * b.signum()) * b)
                        .sum();
                    let slack = 1e-12 * (1.0 + mass);
                    for got in [exact, noisy] {
                        assert!(
                            (got - truth).abs() <= c.error_bound * mass + slack,
                            "m {m} H {h} ε {eps} k {k}: |{got} − {truth}| > {} · {mass}",
                            c.error_bound
                        );
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 800, "{checked}");
}

/// `POST /v1/weights` answers the coefficients a Laplace-only library on the
/// same grid, H and precision uses (bit for bit), its max_k, and k by
/// default `min(max_k, 10)`; the coefficients reproduce a reward's Post-k
/// value within the stated bound.
#[tokio::test]
async fn weights_route() {
    let app = spawn_app().await;
    let lib = crate::support::laplace_library();
    let body = json!({
        "gammas": lib.gammas(), "discount": {"kind": "horizon", "steps": 3},
        "precision": 1e-10, "horizon": lib.horizon(), "k": 5,
    });
    let r = app.post("/v1/weights", &body).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let w = r.json();
    let expected = lib
        .weights(
            &spec(json!({"kind": "horizon", "steps": 3})),
            crate::support::post(5),
        )
        .expect("the library's weights");
    let got: Vec<f64> = w["coefficients"]
        .as_array()
        .expect("coefficients")
        .iter()
        .map(|c| c.as_f64().expect("a number"))
        .collect();
    assert_eq!(got, expected);
    assert_eq!(w["k"], 5);
    assert_eq!(w["max_k"], lib.max_k());
    assert!(w["error_bound"].as_f64().is_some_and(|b| b >= 0.0));

    // Defaults: H = 1024, k = min(max_k, 10).
    let gammas = default_grid(64, 1024);
    let r = app
        .post(
            "/v1/weights",
            &json!({"gammas": gammas, "discount": {"kind": "horizon", "steps": 20}, "precision": 1e-6}),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let w = r.json();
    let grid = Grid::new(&gammas, 1024, 1e-6).expect("grid");
    assert_eq!(w["k"], grid.max_k().min(10));
    assert_eq!(w["max_k"], grid.max_k());
    let c: Vec<f64> = serde_json::from_value(w["coefficients"].clone()).expect("numbers");
    let b = w["error_bound"].as_f64().expect("a bound");
    let k = grid.max_k().min(10);
    for d in [1usize, 5, 19, 20, 21, 40] {
        let v: f64 = gammas
            .iter()
            .zip(&c)
            .map(|(g, c)| c * g.powi(d as i32 - 1))
            .sum();
        let truth = weights(
            &spec(json!({"kind": "horizon", "steps": 20})),
            crate::support::post(k),
            1024,
        )[d - 1];
        assert!((v - truth).abs() <= b, "τ = {d}: {v} vs {truth}, bound {b}");
    }
    // Seen again: the same answer from the caches.
    let again = app
        .post(
            "/v1/weights",
            &json!({"gammas": gammas, "discount": {"kind": "horizon", "steps": 20}, "precision": 1e-6}),
        )
        .await;
    assert_eq!(again.text, r.text);
    assert_eq!(app.state.grids().len(), 2);
}

/// Every refusal is a 422 whose detail names the field and says what to give.
#[tokio::test]
async fn weights_refusals() {
    let app = spawn_app().await;
    let g = default_grid(16, 256);
    let ok = json!({"gammas": g, "discount": {"kind": "horizon", "steps": 20}, "precision": 1e-3});
    let with = |key: &str, v: Value| {
        let mut b = ok.clone();
        b[key] = v;
        b
    };
    let without = |key: &str| {
        let mut b = ok.clone();
        b.as_object_mut().expect("object").remove(key);
        b
    };
    let mut reversed = g.clone();
    reversed.reverse();
    let cases = [
        (without("precision"), "precision: required"),
        (without("gammas"), "gammas: required"),
        (without("discount"), "discount: required"),
        (
            with("precision", json!(0)),
            "precision: must be a number in (0, 1)",
        ),
        (
            with("precision", json!(1.5)),
            "precision: must be a number in (0, 1)",
        ),
        (
            with("gammas", json!(reversed)),
            "gammas[1]: discount factors must be strictly increasing",
        ),
        (
            with("gammas", json!([0.5, 0.6, 0.7])),
            "gammas: a Laplace-only library needs 8 to 512",
        ),
        (
            with("gammas", json!([0.5, "0.6"])),
            "gammas[1]: must be a number, got a string",
        ),
        (
            with("k", json!("exact")),
            "k: \"exact\" needs exact timelines",
        ),
        (
            with("k", json!(999)),
            "k: k = 999 is not answered on this grid",
        ),
        (with("k", json!(0)), "k:"),
        (
            with("horizon", json!(0)),
            "horizon: must be an integer from 1 to 65536",
        ),
        (with("horizon", json!(10.5)), "horizon: must be an integer"),
        (
            with("discount", json!({"kind": "exponential", "gamma": 1.5})),
            "discount.gamma",
        ),
        (
            with("values", json!([[1.0]])),
            "values: POST /v1/weights takes a grid and a spec only",
        ),
        (
            with("colour", json!("red")),
            "colour: unknown field; accepted:",
        ),
    ];
    for (body, want) in cases {
        let r = app.post("/v1/weights", &body).await;
        let p = r.problem(422);
        let detail = p["detail"].as_str().unwrap_or("");
        assert!(detail.contains(want), "{body}: {detail:?} lacks {want:?}");
    }
}

/// Value heads of a reward `distance` steps away: `V_j = reward · γ_j^{distance−1}`.
fn heads(gammas: &[f64], reward: f64, distance: i32) -> Vec<f64> {
    gammas
        .iter()
        .map(|g| reward * g.powi(distance - 1))
        .collect()
}

/// `POST /v1/decide`: the near reward under a short horizon, the far one
/// under a long horizon; values within the bound of the Post-k values; names
/// echoed, else the row indices; an id echoed.
#[tokio::test]
async fn decide_inline() {
    let app = spawn_app().await;
    let gammas = default_grid(64, 256);
    let rows = vec![heads(&gammas, 1.0, 3), heads(&gammas, 3.0, 12)];
    let body = |steps: u32, names: Option<Value>| {
        let mut b = json!({
            "gammas": gammas, "discount": {"kind": "horizon", "steps": steps},
            "precision": 1e-8, "horizon": 256, "k": 10, "values": rows,
        });
        if let Some(n) = names {
            b["names"] = n;
        }
        b
    };
    let short = app
        .post("/v1/decide", &body(8, Some(json!(["near", "far"]))))
        .await;
    assert_eq!(short.status, 200, "{}", short.text);
    let d = short.json();
    assert_eq!(
        (d["index"].clone(), d["policy"].clone()),
        (json!(0), json!("near"))
    );
    assert_eq!(d["k"], 10);
    let bound = d["error_bound"].as_f64().expect("an error bound");
    let f = weights(
        &spec(json!({"kind": "horizon", "steps": 8})),
        crate::support::post(10),
        256,
    );
    let want = [f[2], 3.0 * f[11]];
    for (i, w) in want.iter().enumerate() {
        let v = d["values"][i]["value"].as_f64().expect("a value");
        // Σ|g| is 1 for the near row and 3 for the far one.
        assert!(
            (v - w).abs() <= bound * [1.0, 3.0][i] + 1e-12,
            "row {i}: {v} vs {w}"
        );
    }
    assert_eq!(d["values"][1]["policy"], "far");
    assert_eq!(d["action"], Value::Null);
    let long = app.post("/v1/decide", &body(40, None)).await.json();
    assert_eq!(
        (long["index"].clone(), long["policy"].clone()),
        (json!(1), json!("1"))
    );
    assert_eq!(long["value"], long["values"][1]["value"]);
    let mut with_id = body(40, None);
    with_id["id"] = json!({"env": 7});
    assert_eq!(
        app.post("/v1/decide", &with_id).await.json()["id"],
        json!({"env": 7})
    );

    // A tie goes to the first row.
    let tie = json!({"gammas": gammas, "discount": {"kind": "horizon", "steps": 8},
                     "precision": 1e-8, "values": [rows[0], rows[0]]});
    let t = app.post("/v1/decide", &tie).await.json();
    assert_eq!(t["index"], 0);
    let (a, b) = (
        t["values"][0]["value"].as_f64(),
        t["values"][1]["value"].as_f64(),
    );
    assert!(a.zip(b).is_some_and(|(a, b)| (a - b).abs() <= TIE_RELATIVE));

    let bad = [
        (
            json!({"values": [rows[0][..5].to_vec()]}),
            "values[0]: has 5 numbers, expected 64",
        ),
        (json!({"values": []}), "values: must hold at least one row"),
        (
            json!({"values": [[1.0, "x"]]}),
            "values[0][1]: must be a number, got a string",
        ),
        (json!({"names": ["only-one"]}), "names: 1 names for 2 rows"),
        (json!({"values": null}), "values: required"),
        (json!({"id": "\\ud800"}), ""),
    ];
    for (change, want) in bad {
        let mut b = body(8, None);
        for (key, v) in change.as_object().expect("object") {
            if v.is_null() {
                b.as_object_mut().expect("object").remove(key);
            } else {
                b[key] = v.clone();
            }
        }
        let r = app.post("/v1/decide", &b).await;
        if want.is_empty() {
            // The lone surrogate, sent as text.
            let text = r#"{"gammas": [0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8], "discount": {"kind": "horizon", "steps": 3}, "precision": 0.001, "values": [[1,1,1,1,1,1,1,1]], "id": "\ud800"}"#;
            let p = app.post_text("/v1/decide", text).await.problem(422);
            assert!(p["detail"].as_str().unwrap_or("").starts_with("id:"), "{p}");
            continue;
        }
        let p = r.problem(422);
        let detail = p["detail"].as_str().unwrap_or("");
        assert!(detail.contains(want), "{b}: {detail:?} lacks {want:?}");
    }
}

/// `POST /v1/decide/batch`: one result per matrix, each the decision a lone
/// `POST /v1/decide` gives, a bad matrix failing on its own.
#[tokio::test]
async fn decide_inline_batch() {
    let app = spawn_app().await;
    let gammas = default_grid(32, 256);
    let near = heads(&gammas, 1.0, 3);
    let far = heads(&gammas, 3.0, 12);
    let matrices = json!([
        [near, far],
        [far, near],
        [near[..4].to_vec(), far],
        [near, far]
    ]);
    let base = json!({"gammas": gammas, "discount": {"kind": "horizon", "steps": 8},
                      "precision": 1e-6, "names": ["a", "b"]});
    let mut body = base.clone();
    body["values"] = matrices.clone();
    let r = app.post("/v1/decide/batch", &body).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let results = r.json()["results"].as_array().expect("results").clone();
    assert_eq!(results.len(), 4);
    for (i, m) in matrices.as_array().expect("matrices").iter().enumerate() {
        let mut one = base.clone();
        one["values"] = m.clone();
        let lone = app.post("/v1/decide", &one).await;
        if i == 2 {
            let detail = results[i]["error"]["detail"].as_str().unwrap_or("");
            assert!(
                detail.starts_with("values[2][0]: has 4 numbers"),
                "{detail}"
            );
            assert_eq!(lone.status, 422);
        } else {
            assert_eq!(results[i], lone.json(), "matrix {i}");
        }
    }
    assert_eq!(results[0]["policy"], "a");
    assert_eq!(results[1]["policy"], "b");

    let mut too_many = base.clone();
    too_many["values"] = json!(vec![[near.clone()]; 10_001]);
    let p = app.post("/v1/decide/batch", &too_many).await.problem(422);
    assert!(p["detail"].as_str().unwrap_or("").contains("10000"), "{p}");
    let mut not_matrices = base.clone();
    not_matrices["values"] = json!("many");
    app.post("/v1/decide/batch", &not_matrices)
        .await
        .problem(422);
    let mut bad_k = base;
    bad_k["values"] = matrices;
    bad_k["k"] = json!("exact");
    app.post("/v1/decide/batch", &bad_k).await.problem(422);
}

/// A Laplace-only library's decisions carry the error bound of their values
/// (the bound of its grid for that spec and k); an exact library's do not.
#[tokio::test]
async fn library_decisions_state_their_bound() {
    let app = spawn_app().await;
    let lib = crate::support::laplace_library();
    let body = json!({"state": "a", "discount": {"kind": "horizon", "steps": 2}, "k": 3});
    let d = app.decide("laplace", body.clone()).await.json();
    let grid = lib.grid().expect("a Laplace-only library");
    let c = grid
        .coefficients(&spec(json!({"kind": "horizon", "steps": 2})), 3)
        .expect("coefficients");
    assert_eq!(d["error_bound"].as_f64(), Some(c.error_bound));
    let batch = app
        .post(
            "/v1/libraries/laplace/decide/batch",
            &json!({"requests": [body]}),
        )
        .await
        .json();
    assert_eq!(batch["results"][0], d);
    let exact = app
        .decide(
            "demo",
            json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 5}}),
        )
        .await
        .json();
    assert!(exact.get("error_bound").is_none(), "{exact}");
}

/// A point of a Post-k timeline from samples, `Σ_j c_j V_j` with `c` from
/// [`Grid::timeline_coefficients`], is within its error bound · Σ|g| of the
/// exact `g̃_k(τ*)`, for random timelines, exact samples and noisy ones; the
/// GET timeline of a Laplace-only library states that bound, an exact one none.
#[tokio::test]
async fn timeline_points_hold_to_their_bound() {
    let mut rng = SplitMix64::new(11);
    let (m, h, eps) = (32, 256, 1e-6);
    let gammas = default_grid(m, h);
    let grid = Grid::new(&gammas, h, eps).expect("grid");
    for k in [1, 3, grid.max_k()] {
        for tau_star in [1.0, 3.5, 17.0, 60.0, 200.0] {
            let c = grid.timeline_coefficients(k, tau_star);
            for _ in 0..20 {
                let g = timeline(&mut rng, h);
                let mass: f64 = g.iter().map(|x| x.abs()).sum();
                let truth = fechner::maths::weights::post_timeline(k, &g, tau_star);
                let v = samples(&gammas, &g);
                let noisy: f64 = v
                    .iter()
                    .zip(&c.c)
                    .map(|(a, b)| (a - eps * mass * b.signum()) * b)
                    .sum();
                assert!(
                    (noisy - truth).abs() <= c.error_bound * mass + 1e-12 * (1.0 + mass),
                    "k {k} τ* {tau_star}: {noisy} vs {truth}, bound {}",
                    c.error_bound
                );
            }
        }
    }
    let app = spawn_app().await;
    let t = app
        .get("/v1/libraries/laplace/timeline?state=a&policy=right&k=2&points=8")
        .await
        .json();
    assert!(t["error_bound"].as_f64().is_some_and(|b| b > 0.0), "{t}");
    let e = app
        .get("/v1/libraries/demo/timeline?state=0,0&policy=A&k=2&points=8")
        .await
        .json();
    assert!(e.get("error_bound").is_none(), "{e}");
}
