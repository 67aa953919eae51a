//! The HTTP service against reference §7: every endpoint, every error status.

use crate::support::binary::Serve;
use crate::support::{spawn_app, spawn_app_with, spawn_state, Reply, TestApp, ADMIN_TOKEN};
use fechner::server::{app, AppState, Config};
use serde_json::{json, Value};
use std::time::Duration;

const HORIZON_4: &str = r#"{"kind":"horizon","steps":4}"#;

fn spec(text: &str) -> Value {
    serde_json::from_str(text).expect("a spec")
}

/// Values of a decision, by policy name.
fn values(decision: &Value) -> Vec<(String, f64)> {
    decision["values"]
        .as_array()
        .expect("values")
        .iter()
        .map(|v| {
            (
                v["policy"].as_str().unwrap_or("").to_string(),
                v["value"].as_f64().unwrap_or(f64::NAN),
            )
        })
        .collect()
}

async fn start_episode(app: &TestApp, state: &str, discount: Value) -> (String, Reply) {
    let r = app
        .post(
            "/v1/libraries/demo/episodes",
            &json!({"state": state, "discount": discount, "k": "exact"}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    let id = r.json()["episode"]
        .as_str()
        .expect("an episode id")
        .to_string();
    (id, r)
}

async fn step(app: &TestApp, episode: &str, state: &str) -> Reply {
    app.post(
        &format!("/v1/episodes/{episode}/step"),
        &json!({"state": state}),
    )
    .await
}

// ---- health, readiness, documents ----

/// `/healthz` answers 200 `{"status":"ok"}`.
#[tokio::test]
async fn healthz_is_ok() {
    let app = spawn_app().await;
    let r = app.get("/healthz").await;
    assert_eq!(r.status, 200);
    assert_eq!(r.json(), json!({"status": "ok"}));
}

/// `/readyz` answers 503 before libraries are installed and 200 after.
#[tokio::test]
async fn readyz_follows_loading() {
    let dir = tempfile::tempdir().expect("tempdir");
    let state = AppState::loading(Config::default());
    let app = spawn_state(state.clone(), dir).await;
    app.get("/readyz").await.problem(503);
    app.get("/v1/libraries").await.problem(503);
    state.install(vec![("demo".into(), crate::support::demo_library())]);
    let r = app.get("/readyz").await;
    assert_eq!(r.status, 200, "{}", r.text);
}

/// The router answers without a socket too (`tower::ServiceExt::oneshot`).
#[tokio::test]
async fn router_answers_in_process() {
    use tower::ServiceExt;
    let router = app(AppState::new(vec![], Config::default()));
    let req = axum::http::Request::builder()
        .uri("/healthz")
        .body(axum::body::Body::empty())
        .expect("a request");
    let resp = router.oneshot(req).await.expect("infallible");
    assert_eq!(resp.status(), 200);
    assert!(resp.headers().contains_key("x-request-id"));
}

/// Without a socket, the router answers a table of requests with the statuses
/// and shapes it gives over one: a decision, its 415, 400, 422 and 404.
#[tokio::test]
async fn router_answers_a_table_in_process() {
    use tower::ServiceExt;
    let state = AppState::new(
        vec![("demo".into(), crate::support::demo_library())],
        Config::default(),
    );
    let decide = "/v1/libraries/demo/decide";
    let body = r#"{"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "k": "exact"}"#;
    let cases: [(&str, &str, Option<&str>, &str, u16); 6] = [
        ("POST", decide, Some("application/json"), body, 200),
        ("POST", decide, Some("text/plain"), body, 415),
        ("POST", decide, Some("application/json"), "{", 400),
        (
            "POST",
            decide,
            Some("application/json"),
            r#"{"state": "9,9", "discount": {"kind": "horizon", "steps": 6}}"#,
            422,
        ),
        (
            "POST",
            "/v1/libraries/nope/decide",
            Some("application/json"),
            body,
            404,
        ),
        ("GET", "/v1/libraries/demo", None, "", 200),
    ];
    for (method, path, content_type, body, status) in cases {
        let mut req = axum::http::Request::builder().method(method).uri(path);
        if let Some(ct) = content_type {
            req = req.header("content-type", ct);
        }
        let req = req
            .body(axum::body::Body::from(body.to_string()))
            .expect("a request");
        let resp = app(state.clone()).oneshot(req).await.expect("infallible");
        assert_eq!(resp.status().as_u16(), status, "{method} {path} {body}");
        let ct = resp
            .headers()
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string();
        let bytes = axum::body::to_bytes(resp.into_body(), 1 << 20)
            .await
            .expect("a body");
        let v: Value = serde_json::from_slice(&bytes).expect("JSON");
        if status == 200 {
            assert_eq!(ct, "application/json");
        } else {
            assert_eq!(ct, "application/problem+json");
            assert_eq!(v["status"], status);
        }
        if path == decide && status == 200 {
            assert_eq!(v["policy"], "B", "{v}");
        }
    }
}

/// `/openapi.json` is the OpenAPI document as JSON.
#[tokio::test]
async fn openapi_is_served() {
    let app = spawn_app().await;
    let r = app.get("/openapi.json").await;
    assert_eq!(r.status, 200);
    assert!(r.json()["openapi"]
        .as_str()
        .is_some_and(|v| v.starts_with("3.")));
    assert!(r.json().get("paths").is_some());
}

/// Every response carries `x-request-id`: the client's if sent, else a fresh one.
#[tokio::test]
async fn request_id_is_echoed_or_made() {
    let app = spawn_app().await;
    let r = app
        .client
        .get(format!("{}/healthz", app.base))
        .header("x-request-id", "abc-123")
        .send()
        .await
        .expect("GET");
    assert_eq!(r.headers()["x-request-id"], "abc-123");
    let made = app.get("/healthz").await.header("x-request-id");
    assert!(made.is_some_and(|id| !id.is_empty()));
    let err = app.get("/nowhere").await.header("x-request-id");
    assert!(err.is_some(), "errors carry a request id too");
}

// ---- libraries ----

/// `/v1/libraries` lists summaries with every field of §7, sorted by id.
#[tokio::test]
async fn libraries_are_summarised() {
    let app = spawn_app().await;
    let r = app.get("/v1/libraries").await;
    assert_eq!(r.status, 200, "{}", r.text);
    let libs = r.json()["libraries"].as_array().expect("libraries").clone();
    assert_eq!(libs.len(), 2);
    let demo = &libs[0];
    assert_eq!(demo["id"], "demo");
    assert_eq!(demo["name"], "demo");
    assert_eq!(demo["states"], 14);
    assert_eq!(demo["policies"], json!(["A", "B"]));
    assert_eq!(demo["actions"], json!(["up", "down", "left", "right"]));
    assert_eq!(demo["gammas"], 3);
    assert_eq!(demo["horizon"], 64);
    assert_eq!(demo["timeline_source"], "exact");
    assert_eq!(demo["has_model"], true);
    assert_eq!(demo["default_k"], 30);
    assert_eq!(demo["max_k"], 1000);
    let lap = &libs[1];
    assert_eq!(lap["id"], "laplace");
    assert_eq!(lap["timeline_source"], "laplace");
    assert_eq!(lap["has_model"], false);
    assert_eq!(lap["horizon"], 32);
    assert_eq!(lap["default_k"], 10);

    let one = app.get("/v1/libraries/demo").await;
    assert_eq!(one.status, 200);
    assert_eq!(&one.json(), demo);
}

/// The model route gives the library's MDP document as stored; a library
/// without a model answers a 404 problem that says so.
#[tokio::test]
async fn library_model_or_404() {
    let app = spawn_app().await;
    let r = app.get("/v1/libraries/demo/model").await;
    assert_eq!(r.status, 200, "{}", r.text);
    let model = r.json();
    let map = &model["gridworld"]["map"];
    assert!(
        map.as_array().is_some_and(|rows| !rows.is_empty()),
        "{model}"
    );
    assert!(model["gridworld"]["rewards"].get("A").is_some(), "{model}");
    let p = app.get("/v1/libraries/laplace/model").await.problem(404);
    assert!(
        p["type"].as_str().unwrap_or("").ends_with("/no-model"),
        "{p}"
    );
    assert!(
        p["detail"].as_str().unwrap_or("").contains("has_model"),
        "{p}"
    );
    app.get("/v1/libraries/nope/model").await.problem(404);
    app.post("/v1/libraries/demo/model", &json!({}))
        .await
        .problem(405);
}

/// `GET /` is the web page: one HTML document that loads nothing from
/// elsewhere and calls only the public API.
#[tokio::test]
async fn web_page_is_served() {
    let app = spawn_app().await;
    let r = app.get("/").await;
    assert_eq!(r.status, 200, "{}", r.text);
    let ct = r.header("content-type").unwrap_or_default();
    assert!(ct.starts_with("text/html"), "{ct}");
    assert!(
        r.text.starts_with("<!doctype html>"),
        "{}",
        &r.text[..40.min(r.text.len())]
    );
    assert!(r.text.contains(r#"id="chosen-policy""#));
    for external in ["http://", "https://", "//cdn", "<script src", "<link "] {
        let found = r
            .text
            .match_indices(external)
            .map(|(i, _)| &r.text[i.saturating_sub(40)..(i + 60).min(r.text.len())])
            .find(|ctx| !ctx.contains("www.w3.org/2000/svg"));
        assert!(found.is_none(), "the page refers elsewhere: {found:?}");
    }
    app.post("/", &json!({})).await.problem(405);
}

/// An unknown library is a 404 problem on every library route.
#[tokio::test]
async fn unknown_library_is_404() {
    let app = spawn_app().await;
    app.get("/v1/libraries/nope").await.problem(404);
    let body = json!({"state": "0,0", "discount": spec(HORIZON_4)});
    app.decide("nope", body.clone()).await.problem(404);
    app.post("/v1/libraries/nope/decide/batch", &json!({"requests": []}))
        .await
        .problem(404);
    app.post("/v1/libraries/nope/episodes", &body)
        .await
        .problem(404);
    app.post("/v1/libraries/nope/rollout", &body)
        .await
        .problem(404);
    app.get("/v1/libraries/nope/timeline?state=0,0&policy=A")
        .await
        .problem(404);
    app.get("/v1/libraries/nope/model").await.problem(404);
}

// ---- decide ----

/// The demo vectors: horizon 4 exact ties at 0 (A wins, lowest index);
/// horizon 6 exact gives A 1.0, B 2.0, so B, whose action at the start is down.
#[tokio::test]
async fn decide_demo_horizons() {
    let app = spawn_app().await;
    let r = app
        .decide(
            "demo",
            json!({"state": "0,0", "discount": spec(HORIZON_4), "k": "exact"}),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let d = r.json();
    assert_eq!(d["state"], "0,0");
    assert_eq!(d["policy"], "A");
    assert_eq!(d["action"], "right");
    assert_eq!(d["k"], "exact");
    assert_eq!(values(&d), vec![("A".into(), 0.0), ("B".into(), 0.0)]);

    let r = app
        .decide(
            "demo",
            json!({"state": 0, "discount": {"kind": "horizon", "steps": 6}, "k": "exact"}),
        )
        .await;
    let d = r.json();
    assert_eq!(d["policy"], "B", "{d}");
    assert_eq!(d["action"], "down");
    assert_eq!(d["value"], 2.0);
    assert_eq!(values(&d), vec![("A".into(), 1.0), ("B".into(), 2.0)]);
    assert_eq!(d["values"][0]["action"], "right");
    assert_eq!(d["values"][1]["action"], "down");
    assert!(d["values"][0].get("action_probs").is_none());
}

/// Every decision of `tests/data/demo-gridworld.json` (slip 0), within §8's tolerance.
#[tokio::test]
async fn decide_matches_demo_vectors() {
    let app = spawn_app().await;
    let vectors: Value = serde_json::from_slice(
        &std::fs::read(crate::support::data_file("demo-gridworld.json")).expect("vectors"),
    )
    .expect("json");
    let case = &vectors["cases"][0];
    let tolerance = 1e-6 * 2.0 + 1e-9;
    for want in case["decisions"].as_array().expect("decisions") {
        let body = json!({"state": want["state"], "discount": want["discount"], "k": want["k"]});
        let r = app.decide("demo", body.clone()).await;
        assert_eq!(r.status, 200, "{body}: {}", r.text);
        let got = r.json();
        assert_eq!(got["policy"], want["policy"], "{body}");
        assert_eq!(got["k"], want["k"]);
        for (name, value) in values(&got) {
            let expected = want["values"][&name].as_f64().expect("a value");
            assert!(
                (value - expected).abs() <= tolerance,
                "{body}: {name} = {value}, want {expected}"
            );
        }
    }
}

/// `k` defaults to the library's; a subset restricts `values`, in library order; `id` is echoed.
#[tokio::test]
async fn decide_defaults_subset_and_id() {
    let app = spawn_app().await;
    let r = app
        .decide(
            "demo",
            json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "policies": ["B", "A"], "id": {"n": 7}}),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let d = r.json();
    assert_eq!(d["k"], 30);
    assert_eq!(d["id"], json!({"n": 7}));
    let names: Vec<String> = values(&d).into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, vec!["A", "B"]);

    let r = app
        .decide(
            "demo",
            json!({"state": "0,0", "discount": spec(HORIZON_4), "policies": ["B"], "k": "exact"}),
        )
        .await;
    let d = r.json();
    assert_eq!(d["policy"], "B", "{d}");
    assert_eq!(values(&d).len(), 1);
}

/// In a terminal state no policy acts: policy, action and value are null.
#[tokio::test]
async fn decide_terminal_state_is_null() {
    let app = spawn_app().await;
    let r = app
        .decide(
            "demo",
            json!({"state": "1,4", "discount": spec(HORIZON_4), "k": "exact"}),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let d = r.json();
    assert_eq!(d["policy"], Value::Null);
    assert_eq!(d["action"], Value::Null);
    assert_eq!(d["value"], Value::Null);
    assert_eq!(d["values"][0]["action"], Value::Null);
}

/// A stochastic policy reports its most probable action and its distribution.
#[tokio::test]
async fn decide_stochastic_policy_has_action_probs() {
    let app = spawn_app().await;
    let r = app
        .decide(
            "laplace",
            json!({"state": "a", "discount": {"kind": "exponential", "gamma": 0.9}}),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let d = r.json();
    assert_eq!(d["k"], 10);
    let mixed = &d["values"][0];
    assert_eq!(mixed["policy"], "mixed");
    assert_eq!(mixed["action"], "right");
    assert_eq!(mixed["action_probs"], json!({"left": 0.25, "right": 0.75}));
    assert!(d["values"][1].get("action_probs").is_none());
}

/// Well-formed but invalid requests are 422 with the path at fault in the detail.
#[tokio::test]
async fn decide_invalid_is_422() {
    let app = spawn_app().await;
    let cases = [
        (
            json!({"state": "9,9", "discount": spec(HORIZON_4)}),
            "state",
        ),
        (json!({"state": 99, "discount": spec(HORIZON_4)}), "state"),
        (json!({"state": true, "discount": spec(HORIZON_4)}), "state"),
        (
            json!({"state": "0,0", "discount": {"kind": "exponential", "gamma": 1.5}}),
            "discount.gamma",
        ),
        (
            json!({"state": "0,0", "discount": {"kind": "warp"}}),
            "discount.kind",
        ),
        (
            json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 4, "colour": 1}}),
            "discount",
        ),
        (
            json!({"state": "0,0", "discount": spec(HORIZON_4), "k": 0}),
            "k",
        ),
        (
            json!({"state": "0,0", "discount": spec(HORIZON_4), "k": 1001}),
            "k",
        ),
        (
            json!({"state": "0,0", "discount": spec(HORIZON_4), "k": "soon"}),
            "k",
        ),
        (
            json!({"state": "0,0", "discount": spec(HORIZON_4), "policies": ["Z"]}),
            "policies[0]",
        ),
        (
            json!({"state": "0,0", "discount": spec(HORIZON_4), "colour": "red"}),
            "colour",
        ),
        (json!({"discount": spec(HORIZON_4)}), "state"),
        (json!([1, 2]), ""),
    ];
    for (body, path) in cases {
        let p = app.decide("demo", body.clone()).await.problem(422);
        let detail = p["detail"].as_str().unwrap_or("");
        assert!(
            detail.contains(path),
            "{body}: detail {detail:?} should name {path:?}"
        );
    }
    let p = app
        .decide(
            "laplace",
            json!({"state": "a", "discount": spec(HORIZON_4), "k": "exact"}),
        )
        .await
        .problem(422);
    assert!(p["detail"].as_str().unwrap_or("").contains("exact"));
}

/// Malformed JSON is 400; a body that is not `application/json` is 415 and says how to send one.
#[tokio::test]
async fn decide_bad_body_is_400_or_415() {
    let app = spawn_app().await;
    let path = "/v1/libraries/demo/decide";
    app.post_text(path, "{\"state\": ").await.problem(400);
    app.post_text(path, "").await.problem(400);
    let p = app
        .post_raw(path, "{}", Some("text/plain"))
        .await
        .problem(415);
    let detail = p["detail"].as_str().unwrap_or("");
    assert!(
        detail.contains("curl --json") && detail.contains("content-type: application/json"),
        "{detail}"
    );
    app.post_raw(path, "{}", None).await.problem(415);
    let ok = app
        .post_raw(
            path,
            r#"{"state":"0,0","discount":{"kind":"horizon","steps":4}}"#,
            Some("application/json; charset=utf-8"),
        )
        .await;
    assert_eq!(ok.status, 200, "{}", ok.text);
}

/// A body over the limit is 413.
#[tokio::test]
async fn body_too_large_is_413() {
    let app = spawn_app_with(|c| {
        c.body_limit = 1024;
        c.batch_body_limit = 4096;
    })
    .await;
    let pad = "x".repeat(2000);
    let body = json!({"state": "0,0", "discount": spec(HORIZON_4), "id": pad});
    app.decide("demo", body.clone()).await.problem(413);
    // The batch route has its own, larger limit.
    let r = app
        .post(
            "/v1/libraries/demo/decide/batch",
            &json!({"requests": [body]}),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let big = json!({"requests": [{"id": "y".repeat(5000)}]});
    app.post("/v1/libraries/demo/decide/batch", &big)
        .await
        .problem(413);
}

// ---- batch ----

/// A batch answers in order, with per-item problems and ids echoed.
#[tokio::test]
async fn batch_mixes_results_and_errors() {
    let app = spawn_app().await;
    let body = json!({"requests": [
        {"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "k": "exact", "id": "first"},
        {"state": "nowhere", "discount": spec(HORIZON_4), "id": 2},
        {"state": "0,0", "discount": {"kind": "exponential", "gamma": 2}},
        "not an object",
        {"state": "0,0", "discount": spec(HORIZON_4), "k": "exact", "bogus": 1, "id": [4]}
    ]});
    let r = app.post("/v1/libraries/demo/decide/batch", &body).await;
    assert_eq!(r.status, 200, "{}", r.text);
    let results = r.json()["results"].as_array().expect("results").clone();
    assert_eq!(results.len(), 5);
    assert_eq!(results[0]["id"], "first");
    assert_eq!(results[0]["policy"], "B");
    assert_eq!(results[1]["id"], 2);
    assert_eq!(results[1]["error"]["status"], 422);
    assert!(results[1]["error"]["detail"]
        .as_str()
        .unwrap_or("")
        .contains("nowhere"));
    assert!(results[2].get("id").is_none());
    assert_eq!(results[2]["error"]["status"], 422);
    assert_eq!(results[3]["error"]["status"], 422);
    assert_eq!(results[4]["id"], json!([4]));
    assert_eq!(results[4]["error"]["status"], 422);
}

/// A large batch (answered off the async threads) keeps order; over 10 000 items is 422.
#[tokio::test]
async fn batch_large_and_too_large() {
    let app = spawn_app().await;
    let items: Vec<Value> = (0..500)
        .map(|i| json!({"state": i % 14, "discount": {"kind": "horizon", "steps": 6}, "k": "exact", "id": i}))
        .collect();
    let r = app
        .post(
            "/v1/libraries/demo/decide/batch",
            &json!({"requests": items}),
        )
        .await;
    assert_eq!(r.status, 200);
    let results = r.json()["results"].as_array().expect("results").clone();
    assert_eq!(results.len(), 500);
    for (i, item) in results.iter().enumerate() {
        assert_eq!(item["id"], i);
    }
    let too_many: Vec<Value> = (0..10_001).map(|_| json!({})).collect();
    let p = app
        .post(
            "/v1/libraries/demo/decide/batch",
            &json!({"requests": too_many}),
        )
        .await
        .problem(422);
    assert!(p["detail"].as_str().unwrap_or("").contains("10000"));
}

// ---- timeline ----

/// `k=exact` gives g(τ), τ = 1..H; the demo's A pays 1.0 at τ = 5 from the start.
#[tokio::test]
async fn timeline_exact() {
    let app = spawn_app().await;
    let r = app
        .get("/v1/libraries/demo/timeline?state=0,0&policy=A&k=exact&points=5")
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let t = r.json();
    assert_eq!(t["state"], "0,0");
    assert_eq!(t["policy"], "A");
    assert_eq!(t["k"], "exact");
    let tau = t["tau"].as_array().expect("tau");
    let g = t["g"].as_array().expect("g");
    assert_eq!(tau.len(), 64);
    assert_eq!(tau[0], 1);
    assert_eq!(tau[63], 64);
    assert_eq!(g[4], 1.0);
    assert_eq!(g.iter().filter_map(Value::as_f64).sum::<f64>(), 1.0);
}

/// Post-k timelines sample τ*_i = H^{i/(N−1)}: N points from 1 to H.
#[tokio::test]
async fn timeline_post_k_grid() {
    let app = spawn_app().await;
    let r = app
        .get("/v1/libraries/demo/timeline?state=0&policy=B&k=30")
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let t = r.json();
    assert_eq!(t["k"], 30);
    let tau: Vec<f64> = t["tau"]
        .as_array()
        .expect("tau")
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert_eq!(tau.len(), 64);
    assert!((tau[0] - 1.0).abs() < 1e-12);
    assert!((tau[63] - 64.0).abs() < 1e-9);
    assert!(tau.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(t["g"].as_array().map(Vec::len), Some(64));

    let r = app
        .get("/v1/libraries/laplace/timeline?state=a&policy=mixed&points=2")
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.json()["tau"], json!([1.0, 32.0]));
}

/// Bad timeline queries: 400 when they do not parse, 422 when out of range.
#[tokio::test]
async fn timeline_errors() {
    let app = spawn_app().await;
    let base = "/v1/libraries/demo/timeline";
    app.get(&format!("{base}?state=0,0&policy=A&points=many"))
        .await
        .problem(400);
    app.get(&format!("{base}?policy=A")).await.problem(400);
    app.get(&format!("{base}?state=0,0&policy=A&points=1"))
        .await
        .problem(422);
    app.get(&format!("{base}?state=0,0&policy=A&points=4097"))
        .await
        .problem(422);
    app.get(&format!("{base}?state=0,0&policy=A&k=0"))
        .await
        .problem(422);
    app.get(&format!("{base}?state=zz&policy=A"))
        .await
        .problem(422);
    app.get(&format!("{base}?state=0,0&policy=Q"))
        .await
        .problem(422);
    let p = app
        .get("/v1/libraries/laplace/timeline?state=a&policy=mixed&k=exact")
        .await
        .problem(422);
    assert!(p["detail"].as_str().unwrap_or("").contains("exact"));
}

// ---- episodes ----

/// A horizon shrinks by one per step: 6 → B (2.0 at τ = 6); at t = 1 the
/// remaining 5 steps reach only A; at t = 2 nothing is reachable (tie → A).
#[tokio::test]
async fn episode_horizon_shrinks() {
    let app = spawn_app().await;
    let (id, r) = start_episode(&app, "0,0", json!({"kind": "horizon", "steps": 6})).await;
    let body = r.json();
    assert_eq!(body["t"], 0);
    assert_eq!(body["decision"]["policy"], "B");
    assert_eq!(body["decision"]["k"], "exact");

    let r = step(&app, &id, "0,0").await;
    assert_eq!(r.status, 200, "{}", r.text);
    let body = r.json();
    assert_eq!(body["episode"], id.as_str());
    assert_eq!(body["t"], 1);
    assert_eq!(body["decision"]["policy"], "A");
    assert_eq!(
        values(&body["decision"]),
        vec![("A".into(), 1.0), ("B".into(), 0.0)]
    );

    let body = step(&app, &id, "0,0").await.json();
    assert_eq!(body["t"], 2);
    assert_eq!(
        values(&body["decision"]),
        vec![("A".into(), 0.0), ("B".into(), 0.0)]
    );
}

/// A window's bounds move left with t: (5, 6] picks B, then (4, 5] picks A.
#[tokio::test]
async fn episode_window_shifts() {
    let app = spawn_app().await;
    let (id, r) = start_episode(&app, "0,0", json!({"kind": "window", "from": 5, "to": 6})).await;
    assert_eq!(r.json()["decision"]["policy"], "B");
    let body = step(&app, &id, "0,0").await.json();
    assert_eq!(body["decision"]["policy"], "A", "{body}");
    // Following A's move keeps A at the window: from 0,1 it is 4 steps away, window (3, 4].
    let body = step(&app, &id, "0,1").await.json();
    assert_eq!(body["t"], 2);
    assert_eq!(
        values(&body["decision"]),
        vec![("A".into(), 1.0), ("B".into(), 0.0)]
    );
}

/// A bad state in a step is 422 and does not move the clock.
#[tokio::test]
async fn episode_bad_step_keeps_t() {
    let app = spawn_app().await;
    let (id, _) = start_episode(&app, "0,0", json!({"kind": "horizon", "steps": 6})).await;
    step(&app, &id, "nowhere").await.problem(422);
    app.post(
        &format!("/v1/episodes/{id}/step"),
        &json!({"state": "0,0", "extra": 1}),
    )
    .await
    .problem(422);
    assert_eq!(step(&app, &id, "0,0").await.json()["t"], 1);
}

/// DELETE ends an episode (204); afterwards it is unknown (404).
#[tokio::test]
async fn episode_delete_then_404() {
    let app = spawn_app().await;
    let (id, _) = start_episode(&app, "0,0", json!({"kind": "horizon", "steps": 6})).await;
    assert_eq!(app.state.episodes().live(), 1);
    let r = app.delete(&format!("/v1/episodes/{id}")).await;
    assert_eq!(r.status, 204);
    assert_eq!(app.state.episodes().live(), 0);
    app.delete(&format!("/v1/episodes/{id}")).await.problem(404);
    step(&app, &id, "0,0").await.problem(404);
    step(&app, "no-such-episode", "0,0").await.problem(404);
}

/// Episodes past the capacity are refused with 503 and Retry-After.
#[tokio::test]
async fn episodes_full_is_503() {
    let app = spawn_app_with(|c| c.max_episodes = 1).await;
    let (id, _) = start_episode(&app, "0,0", json!({"kind": "horizon", "steps": 6})).await;
    let r = app
        .post(
            "/v1/libraries/demo/episodes",
            &json!({"state": "0,0", "discount": spec(HORIZON_4)}),
        )
        .await;
    r.problem(503);
    assert!(r.header("retry-after").is_some());
    assert_eq!(app.delete(&format!("/v1/episodes/{id}")).await.status, 204);
    start_episode(&app, "0,0", spec(HORIZON_4)).await;
}

/// An episode idle past the timeout is dropped by the sweeper.
#[tokio::test]
async fn idle_episodes_expire() {
    let app = spawn_app_with(|c| c.episode_idle_timeout = Duration::from_millis(100)).await;
    let (id, _) = start_episode(&app, "0,0", spec(HORIZON_4)).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    step(&app, &id, "0,0").await.problem(404);
    assert_eq!(app.state.episodes().live(), 0);
}

/// Invalid episode starts are 422 and create nothing.
#[tokio::test]
async fn episode_start_invalid_is_422() {
    let app = spawn_app().await;
    let path = "/v1/libraries/demo/episodes";
    app.post(
        path,
        &json!({"state": "0,0", "discount": {"kind": "horizon", "steps": -1}}),
    )
    .await
    .problem(422);
    app.post(path, &json!({"state": "x", "discount": spec(HORIZON_4)}))
        .await
        .problem(422);
    app.post(
        path,
        &json!({"state": "0,0", "discount": spec(HORIZON_4), "k": 5000}),
    )
    .await
    .problem(422);
    assert_eq!(app.state.episodes().live(), 0);
}

// ---- rollout ----

/// With 6 steps left the re-selecting agent collects B (2.0) in 6 steps; with 5, A.
#[tokio::test]
async fn rollout_reaches_reachable_reward() {
    let app = spawn_app().await;
    let r = app
        .post(
            "/v1/libraries/demo/rollout",
            &json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "k": "exact"}),
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let out = r.json();
    assert_eq!(out["total_reward"], 2.0);
    assert_eq!(out["terminated"], true);
    assert_eq!(out["final_state"], "2,4");
    let steps = out["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), 6);
    assert_eq!(
        steps[0],
        json!({"t": 0, "state": "0,0", "policy": "B", "action": "down", "reward": 0.0})
    );
    assert_eq!(steps[5]["reward"], 2.0);

    let out = app
        .post(
            "/v1/libraries/demo/rollout",
            &json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 5}, "k": "exact"}),
        )
        .await
        .json();
    assert_eq!(out["total_reward"], 1.0);
    assert_eq!(out["final_state"], "1,4");
}

/// `max_steps` defaults to the spec's end; a run stopped by it is not terminated.
#[tokio::test]
async fn rollout_stops_at_max_steps() {
    let app = spawn_app().await;
    let out = app
        .post(
            "/v1/libraries/demo/rollout",
            &json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 3}, "k": "exact"}),
        )
        .await
        .json();
    assert_eq!(out["steps"].as_array().map(Vec::len), Some(3), "{out}");
    assert_eq!(out["terminated"], false);
    assert_eq!(out["total_reward"], 0.0);

    let out = app
        .post(
            "/v1/libraries/demo/rollout",
            &json!({"state": "0,0", "discount": {"kind": "exponential", "gamma": 0.9}, "max_steps": 2, "seed": 9}),
        )
        .await
        .json();
    assert_eq!(out["steps"].as_array().map(Vec::len), Some(2), "{out}");
}

/// Starting in a terminal state gives no steps and `terminated: true`; one seed, one run.
#[tokio::test]
async fn rollout_terminal_start_and_reproducible() {
    let app = spawn_app().await;
    let out = app
        .post(
            "/v1/libraries/demo/rollout",
            &json!({"state": "2,4", "discount": spec(HORIZON_4)}),
        )
        .await
        .json();
    assert_eq!(out["steps"], json!([]));
    assert_eq!(out["terminated"], true);
    assert_eq!(out["final_state"], "2,4");

    let body = json!({"state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0.5}, "seed": 42});
    let a = app.post("/v1/libraries/demo/rollout", &body).await;
    let b = app.post("/v1/libraries/demo/rollout", &body).await;
    assert_eq!(a.status, 200, "{}", a.text);
    assert_eq!(a.json(), b.json());
}

/// Rollouts need a model (422), and at most 100 000 steps (422).
#[tokio::test]
async fn rollout_errors() {
    let app = spawn_app().await;
    let p = app
        .post(
            "/v1/libraries/laplace/rollout",
            &json!({"state": "a", "discount": spec(HORIZON_4)}),
        )
        .await
        .problem(422);
    assert!(p["detail"].as_str().unwrap_or("").contains("model"));
    app.post(
        "/v1/libraries/demo/rollout",
        &json!({"state": "0,0", "discount": spec(HORIZON_4), "max_steps": 100_001}),
    )
    .await
    .problem(422);
    app.post(
        "/v1/libraries/demo/rollout",
        &json!({"state": "0,0", "discount": spec(HORIZON_4), "seed": -1}),
    )
    .await
    .problem(422);
}

// ---- routing errors ----

/// Unknown paths are 404 and wrong methods 405, both as problems.
#[tokio::test]
async fn routing_errors_are_problems() {
    let app = spawn_app().await;
    let p = app.get("/v2/nothing").await.problem(404);
    assert!(p["type"].as_str().unwrap_or("").starts_with("https://"));
    app.get("/v1/libraries/demo/decide").await.problem(405);
    app.delete("/v1/libraries").await.problem(405);
    app.get("/v1/episodes/x/step").await.problem(405);
    app.get("/admin/reload").await.problem(405);
}

/// A 405 names the methods the route answers in `Allow`; `HEAD` is answered
/// as `GET` without the body, its length kept; a percent-encoded id is
/// decoded, and one that is not UTF-8 once decoded is a 400 that says so.
#[tokio::test]
async fn methods_head_and_encoded_ids() {
    let app = spawn_app().await;
    let r = app.get("/v1/libraries/demo/decide").await;
    r.problem(405);
    assert_eq!(r.header("allow").as_deref(), Some("POST"));
    let r = app.delete("/v1/libraries/demo/timeline").await;
    r.problem(405);
    assert_eq!(r.header("allow").as_deref(), Some("GET, HEAD, POST"));
    let r = app.post("/healthz", &json!({})).await;
    r.problem(405);
    assert_eq!(r.header("allow").as_deref(), Some("GET, HEAD"));
    let r = app.get("/v2/nothing").await;
    r.problem(404);
    assert_eq!(r.header("allow"), None);

    let get = app.get("/v1/libraries/demo").await;
    assert_eq!(get.status, 200);
    let head = app
        .client
        .head(format!("{}/v1/libraries/demo", app.base))
        .send()
        .await
        .expect("HEAD");
    assert_eq!(head.status(), 200);
    assert_eq!(
        head.headers()
            .get("content-length")
            .and_then(|v| v.to_str().ok()),
        Some(get.text.len().to_string().as_str())
    );
    assert_eq!(head.text().await.expect("a body"), "");

    let encoded = app.get("/v1/libraries/d%65mo").await;
    assert_eq!(encoded.status, 200);
    assert_eq!(encoded.json(), get.json());
    let p = app
        .post("/v1/libraries/%FF/decide", &json!({"state": "0,0"}))
        .await
        .problem(400);
    assert_eq!(
        p["type"].as_str().map(|t| t.ends_with("bad-query")),
        Some(true)
    );
    assert_eq!(
        p["detail"],
        "the path segment \"%FF\" is not UTF-8 once percent-decoded: send the id's UTF-8 bytes, percent-encoded"
    );
}

// ---- admin ----

/// Reload needs the bearer token: 401 without it or with a wrong one.
#[tokio::test]
async fn reload_needs_token() {
    let app = spawn_app().await;
    let r = app.reload(None).await;
    r.problem(401);
    assert_eq!(r.header("www-authenticate").as_deref(), Some("Bearer"));
    app.reload(Some("wrong")).await.problem(401);
    app.reload(Some(&format!("{ADMIN_TOKEN}x")))
        .await
        .problem(401);
}

/// Without a configured token the admin routes do not exist (404).
#[tokio::test]
async fn reload_disabled_without_token() {
    let app = spawn_app_with(|c| c.admin_token = None).await;
    app.reload(Some(ADMIN_TOKEN)).await.problem(404);
    app.reload(None).await.problem(404);
}

/// Reload swaps in the directory's libraries; a bad file is refused (422)
/// and the old set stays; a running episode keeps its library.
#[tokio::test]
async fn reload_swaps_or_keeps() {
    let app = spawn_app().await;
    let (episode, _) = start_episode(&app, "0,0", json!({"kind": "horizon", "steps": 6})).await;
    std::fs::copy(
        crate::support::data_file("server-demo.json"),
        app.dir.path().join("fresh.json"),
    )
    .expect("copy");
    let r = app.reload(Some(ADMIN_TOKEN)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(r.json()["libraries"], json!(["fresh"]));
    app.get("/v1/libraries/demo").await.problem(404);
    assert_eq!(app.get("/v1/libraries/fresh").await.status, 200);
    // The episode started on the old `demo` still answers.
    assert_eq!(step(&app, &episode, "0,0").await.json()["t"], 1);

    std::fs::write(app.dir.path().join("broken.json"), b"{ not json").expect("write");
    let p = app.reload(Some(ADMIN_TOKEN)).await.problem(422);
    assert!(
        p["detail"].as_str().unwrap_or("").contains("broken.json"),
        "{p}"
    );
    assert_eq!(app.get("/v1/libraries/fresh").await.status, 200);
}

// ---- metrics ----

/// `/metrics` reports requests by route and status, latencies, decisions by
/// library and policy, cache hits and misses, live episodes and errors.
#[tokio::test]
async fn metrics_report_traffic() {
    let app = spawn_app().await;
    let body = json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "k": "exact"});
    app.decide("demo", body.clone()).await;
    app.decide("demo", body).await;
    app.get("/nowhere").await;
    start_episode(&app, "0,0", spec(HORIZON_4)).await;
    let r = app.get("/metrics").await;
    assert_eq!(r.status, 200);
    assert!(r
        .header("content-type")
        .is_some_and(|c| c.starts_with("text/plain")));
    let text = r.text;
    for needle in [
        "fechner_requests_total{route=\"/v1/libraries/{id}/decide\",status=\"200\"} 2",
        "fechner_requests_total{route=\"unmatched\",status=\"404\"} 1",
        "fechner_request_duration_seconds_bucket{route=\"/v1/libraries/{id}/decide\",status=\"200\",le=\"+Inf\"} 2",
        "fechner_request_duration_seconds_count{route=\"/v1/libraries/{id}/decide\",status=\"200\"} 2",
        "fechner_decisions_total{library=\"demo\",policy=\"B\"} 2",
        "fechner_weight_cache_hits_total 1",
        "fechner_weight_cache_misses_total 2",
        "fechner_live_episodes 1",
        "fechner_errors_total{kind=\"not-found\"} 1",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in\n{text}");
    }
}

// ---- the binary ----

/// `fechner serve` refuses an empty directory, a bad file and two files with one stem (exit 1).
#[test]
fn serve_refuses_bad_directories() {
    let empty = tempfile::tempdir().expect("tempdir");
    let out = Serve::new(empty.path()).refused();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let bad = tempfile::tempdir().expect("tempdir");
    std::fs::write(bad.path().join("oops.json"), b"[]").expect("write");
    let out = Serve::new(bad.path()).refused();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("oops.json"));

    let twice = tempfile::tempdir().expect("tempdir");
    std::fs::copy(
        crate::support::data_file("server-demo.json"),
        twice.path().join("demo.json"),
    )
    .expect("copy");
    std::fs::write(twice.path().join("demo.safetensors"), b"").expect("write");
    let out = Serve::new(twice.path()).refused();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("demo"));
}

/// `fechner serve` without a library directory serves the built-in `fig5`,
/// and on the repository's `policies/` serves `fig5.json` (skipping the MDP
/// source `fig5.mdp.json` beside it); it logs `listening on ADDR`, and exits
/// 0 on SIGTERM.
#[cfg(unix)]
#[tokio::test]
async fn serve_runs_and_stops_on_sigterm() {
    let missing = tempfile::tempdir().expect("tempdir");
    serve_fig5_then_stop(&missing.path().join("absent")).await;
    serve_fig5_then_stop(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("policies")).await;
}

#[cfg(unix)]
async fn serve_fig5_then_stop(dir: &std::path::Path) {
    let mut server = Serve::new(dir).start();
    let client = reqwest::Client::new();
    let libs: Value = client
        .get(format!("{}/v1/libraries", server.base))
        .send()
        .await
        .expect("GET")
        .json()
        .await
        .expect("json");
    assert_eq!(libs["libraries"][0]["id"], "fig5");
    assert_eq!(libs["libraries"].as_array().map(Vec::len), Some(1));
    server.signal("TERM");
    let (code, _) = server.wait_exit(Duration::from_secs(10));
    assert_eq!(code, Some(0));
}

// ---- the paper's Fig. 5 claim, over HTTP ----

/// fig5's rewards and their shortest distances from the start (see
/// `policies/fig5.mdp.json`).
const FIG5_GOALS: [(f64, u32); 5] = [(1.0, 4), (2.0, 10), (3.0, 16), (4.0, 27), (5.0, 37)];

fn fig5_best_within(steps: u32) -> f64 {
    FIG5_GOALS
        .iter()
        .filter(|&&(_, d)| d <= steps)
        .map(|&(r, _)| r)
        .fold(0.0, f64::max)
}

async fn fig5_rollout_totals(app: &TestApp, k: Value) -> Vec<(u32, f64)> {
    let mut out = Vec::new();
    for steps in 1..=60u32 {
        let r = app
            .post(
                "/v1/libraries/fig5/rollout",
                &json!({"state": "0,0", "discount": {"kind": "horizon", "steps": steps}, "k": k}),
            )
            .await;
        assert_eq!(r.status, 200, "{}", r.text);
        let body = r.json();
        assert!(body["steps"].as_array().map_or(0, Vec::len) <= steps as usize);
        out.push((steps, body["total_reward"].as_f64().unwrap_or(f64::NAN)));
    }
    out
}

/// Paper Fig. 5 on `policies/fig5.json` through `POST …/rollout`: with
/// `k: "exact"` the agent reaches the largest reward reachable within T steps
/// for every T from 1 to 60; with k = 30 the fraction is reported (README).
#[tokio::test]
async fn fig5_rollouts_reach_the_best_reward() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = crate::support::test_config(&dir);
    let state = AppState::new(
        vec![("fig5".to_string(), fechner::library::Library::reference())],
        config,
    );
    let app = spawn_state(state, dir).await;
    for (steps, total) in fig5_rollout_totals(&app, json!("exact")).await {
        assert_eq!(total, fig5_best_within(steps), "T = {steps}");
    }
    let k30 = fig5_rollout_totals(&app, json!(30)).await;
    let hits = k30
        .iter()
        .filter(|&&(steps, total)| total == fig5_best_within(steps))
        .count();
    eprintln!("fig5 over HTTP, k = 30: best reward reached for {hits} of 60 horizons");
    assert!(hits >= 50, "only {hits} of 60");
}

/// Batch items that are not objects, or nest deeper than a reader of the
/// answer could follow, fail on their own; the answer stays valid JSON.
#[tokio::test]
async fn batch_items_too_deep_or_not_objects_fail_alone() {
    let app = spawn_app().await;
    let deep_id = format!("{}1{}", "[".repeat(125), "]".repeat(125));
    let body = format!(
        r#"{{"requests": [["0,0", {{"kind": "horizon", "steps": 6}}], {{"state": "0,0", "discount": {{"kind": "horizon", "steps": 6}}, "id": {deep_id}}}, {{"state": "0,0", "discount": {{"kind": "horizon", "steps": 6}}, "id": 3}}]}}"#
    );
    let r = app
        .post_text("/v1/libraries/demo/decide/batch", &body)
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let results = r.json()["results"].as_array().cloned().unwrap_or_default();
    assert_eq!(results.len(), 3);
    assert_eq!(results[0]["error"]["status"], 422);
    assert!(results[0]["error"]["detail"]
        .as_str()
        .is_some_and(|d| d.contains("object")));
    assert_eq!(results[1]["error"]["status"], 422);
    assert!(results[1]["error"]["detail"]
        .as_str()
        .is_some_and(|d| d.contains("nested")));
    assert_eq!(results[2]["id"], 3);
    assert_eq!(results[2]["policy"], "B");
}

/// Each batch item's answer is, byte for byte, what `decide` answers for the
/// same request alone (its problem, for an item that fails): the batch's
/// shortcuts (spec text reused from the item before, states read from their
/// text) change nothing.
#[tokio::test]
async fn batch_items_answer_as_decide_does() {
    let app = spawn_app().await;
    let items: Vec<&str> = vec![
        r#"{"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "k": "exact", "id": 1}"#,
        r#"{"state": 0, "discount": {"kind": "horizon", "steps": 6}, "k": "exact"}"#,
        r#"{"state": 0, "discount": {"kind":"horizon","steps":6}, "k": "exact"}"#,
        r#"{"state": "0\u002c1", "discount": {"kind": "horizon", "steps": 6}, "k": "exact"}"#,
        r#"{"state": 3, "discount": {"kind": "horizon", "steps": 6}, "k": 30}"#,
        r#"{"state": 3, "discount": {"kind": "horizon", "steps": 6}}"#,
        r#"{"state": 3, "discount": {"kind": "horizon", "steps": 6}, "k": null}"#,
        r#"{"state": 1.0, "discount": {"kind": "horizon", "steps": 6}}"#,
        r#"{"state": -1, "discount": {"kind": "horizon", "steps": 6}}"#,
        r#"{"state": 99999999999999999999999, "discount": {"kind": "horizon", "steps": 6}}"#,
        r#"{"state": 14, "discount": {"kind": "horizon", "steps": 6}}"#,
        r#"{"state": "14", "discount": {"kind": "horizon", "steps": 6}}"#,
        r#"{"state": true, "discount": {"kind": "horizon", "steps": 6}}"#,
        r#"{"state": 2, "discount": {"kind": "hyperbolic", "rate": 0.3}, "k": 5, "policies": ["B"]}"#,
        r#"{"state": 2, "discount": {"kind": "hyperbolic", "rate": 0.3}, "k": 5, "policies": ["B", "B"]}"#,
        r#"{"state": 2, "discount": {"kind": "hyperbolic", "rate": 0.3}, "k": 5000}"#,
        r#"{"state": 2, "discount": {"kind": "hyperbolic", "rate": -1}, "k": 5}"#,
        r#"{"state": 2, "discount": "soon"}"#,
        r#"{"state": "1,0", "discount": {"kind": "window", "from": 2, "to": 9}, "id": {"trace": [1, "x"]}}"#,
    ];
    let body = format!(r#"{{"requests": [{}]}}"#, items.join(", "));
    let r = app
        .post_text("/v1/libraries/demo/decide/batch", &body)
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    #[derive(serde::Deserialize)]
    struct Results {
        results: Vec<Box<serde_json::value::RawValue>>,
    }
    let results: Results = serde_json::from_str(&r.text).expect("a batch answer");
    assert_eq!(results.results.len(), items.len());
    for (item, answer) in items.iter().zip(&results.results) {
        let alone = app.post_text("/v1/libraries/demo/decide", item).await;
        if alone.status == 200 {
            assert_eq!(answer.get(), alone.text, "{item}");
        } else {
            assert_eq!(alone.status, 422, "{item}: {}", alone.text);
            let answer: Value = serde_json::from_str(answer.get()).expect("JSON");
            assert_eq!(answer["error"], alone.json(), "{item}");
        }
    }
}

/// An `id` comes back as the client wrote it, less the whitespace between
/// its tokens (numbers beyond f64 and escapes kept as sent), from decide and
/// from batch alike; an `id` whose escapes do not decode is refused rather
/// than echoed into an answer a strict parser would reject.
#[tokio::test]
async fn ids_are_echoed_as_sent() {
    let app = spawn_app().await;
    let sent =
        "{ \"n\" : [1, 2.50e0 ,\n \"a b\\u00e9\\\"\"], \"big\": 123456789012345678901234567890 }";
    let echoed = r#""id":{"n":[1,2.50e0,"a b\u00e9\""],"big":123456789012345678901234567890}"#;
    let item = format!(
        r#"{{"state": "0,0", "discount": {{"kind": "horizon", "steps": 6}}, "id": {sent}}}"#
    );
    let alone = app.post_text("/v1/libraries/demo/decide", &item).await;
    assert_eq!(alone.status, 200, "{}", alone.text);
    assert!(
        alone.text.ends_with(&format!("{echoed}}}")),
        "{}",
        alone.text
    );
    let lone = r#"{"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "id": "x\ud800"}"#;
    let refused = app
        .post_text("/v1/libraries/demo/decide", lone)
        .await
        .problem(422);
    assert!(
        refused["detail"]
            .as_str()
            .is_some_and(|d| d.starts_with("id:")),
        "{refused}"
    );
    let batch = format!(r#"{{"requests": [{item}, {lone}]}}"#);
    let r = app
        .post_text("/v1/libraries/demo/decide/batch", &batch)
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert!(r.text.contains(echoed), "{}", r.text);
    let results = r.json()["results"].as_array().cloned().unwrap_or_default();
    assert_eq!(results.len(), 2, "{}", r.text);
    assert_eq!(results[1]["error"]["status"], 422);
    assert!(results[1].get("id").is_none());
}

/// `--cors-origin` lets a page on that origin call the API: a preflight
/// `OPTIONS` is answered 204 with the methods and headers the API takes, and
/// answers carry `Access-Control-Allow-Origin`; other origins get none, and
/// without the setting OPTIONS stays 405 and no answer carries it.
#[tokio::test]
async fn cors_is_opt_in() {
    let page = "http://localhost:8888";
    let app = spawn_app_with(|c| c.cors_origins = vec![page.to_string()]).await;
    let pre = app
        .client
        .request(
            reqwest::Method::OPTIONS,
            format!("{}/v1/libraries/demo/decide", app.base),
        )
        .header("origin", page)
        .header("access-control-request-method", "POST")
        .header("access-control-request-headers", "content-type")
        .send()
        .await
        .expect("OPTIONS");
    assert_eq!(pre.status(), 204);
    let h = |r: &reqwest::Response, name: &str| {
        r.headers()
            .get(name)
            .and_then(|v| v.to_str().ok())
            .map(str::to_string)
    };
    assert_eq!(
        h(&pre, "access-control-allow-origin").as_deref(),
        Some(page)
    );
    assert!(h(&pre, "access-control-allow-methods").is_some_and(|m| m.contains("POST")));
    assert!(h(&pre, "access-control-allow-headers").is_some_and(|m| m.contains("content-type")));
    let r = app
        .client
        .post(format!("{}/v1/libraries/demo/decide", app.base))
        .header("origin", page)
        .json(&json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 4}}))
        .send()
        .await
        .expect("POST");
    assert_eq!(r.status(), 200);
    assert_eq!(h(&r, "access-control-allow-origin").as_deref(), Some(page));
    let other = app
        .client
        .get(format!("{}/v1/libraries", app.base))
        .header("origin", "http://evil.example")
        .send()
        .await
        .expect("GET");
    assert!(h(&other, "access-control-allow-origin").is_none());

    let plain = spawn_app().await;
    let pre = plain
        .client
        .request(
            reqwest::Method::OPTIONS,
            format!("{}/v1/libraries/demo/decide", plain.base),
        )
        .header("origin", page)
        .header("access-control-request-method", "POST")
        .send()
        .await
        .expect("OPTIONS");
    assert_eq!(pre.status(), 405);
    assert!(h(&pre, "access-control-allow-origin").is_none());
}
