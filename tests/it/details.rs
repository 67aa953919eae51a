//! Error details in one style, over a real socket: every bad input below gets
//! exactly this status and detail, `path: what is wrong and what is accepted`,
//! and no detail shows a Rust type name or serde's `at line 1 column N`.

use crate::support::binary::Serve;
use crate::support::spawn_app;
use serde_json::Value;

/// What a detail may never contain: Rust type names and serde's positions.
const RUST_WORDS: &[&str] = &[
    "u64",
    "u32",
    "usize",
    "i64",
    "f64",
    "struct ",
    "Option<",
    "Vec<",
    "serde",
    "line 1 column",
];

fn assert_style(detail: &str) {
    for w in RUST_WORDS {
        assert!(!detail.contains(w), "{w:?} in {detail:?}");
    }
}

/// (method, path, body or None, status, detail)
type Case = (
    &'static str,
    &'static str,
    Option<&'static str>,
    u16,
    &'static str,
);

const DECIDE: &str = "/v1/libraries/demo/decide";

const CASES: &[Case] = &[
    (
        "POST",
        DECIDE,
        Some(r#"{"state": "0,0", "discont": {"kind": "horizon", "steps": 4}}"#),
        422,
        "discont: unknown field; accepted: state, discount, k, policies, id",
    ),
    (
        "POST",
        DECIDE,
        Some(r#"{"state": "0,0"}"#),
        422,
        "discount: is required",
    ),
    (
        "POST",
        DECIDE,
        Some(r#"["0,0", {"kind": "horizon", "steps": 4}]"#),
        422,
        "must be a JSON object, got an array",
    ),
    (
        "POST",
        DECIDE,
        Some(r#"{"state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0}}"#),
        422,
        "discount.rate: must be > 0, got 0",
    ),
    (
        "POST",
        DECIDE,
        Some(r#"{"state": "9,9", "discount": {"kind": "horizon", "steps": 4}}"#),
        422,
        "state: unknown state \"9,9\": give a label such as \"0,0\" or an index below 14",
    ),
    (
        "POST",
        DECIDE,
        Some(r#"{"state": "0,0", "discount": {"kind": "horizon", "steps": 4}, "policies": "A"}"#),
        422,
        "policies: must be an array, got a string",
    ),
    (
        "POST",
        DECIDE,
        Some(r#"{"state": "0,0", "discount": {"kind": "horizon", "steps": 4}, "k": 0}"#),
        422,
        "k: must be an integer from 1 to 1000 or \"exact\", got 0",
    ),
    (
        "POST",
        "/v1/libraries/demo/rollout",
        Some(r#"{"state": "0,0", "discount": {"kind": "horizon", "steps": 4}, "max_steps": -1}"#),
        422,
        "max_steps: must be a non-negative integer, got -1",
    ),
    (
        "POST",
        "/v1/libraries/demo/rollout",
        Some(r#"{"state": "0,0", "discount": {"kind": "horizon", "steps": 4}, "seed": "x"}"#),
        422,
        "seed: must be a non-negative integer, got a string",
    ),
    (
        "GET",
        "/v1/libraries/demo/timeline?policy=A",
        None,
        400,
        "the query string does not parse: state: is required",
    ),
    (
        "GET",
        "/v1/libraries/demo/timeline?state=0,0&state=0,1&policy=A",
        None,
        400,
        "the query string does not parse: state: is given twice: give it once",
    ),
    (
        "GET",
        "/v1/libraries/demo/timeline?state=0,0&policy=A&colour=red",
        None,
        400,
        "the query string does not parse: colour: unknown field; accepted: state, policy, k, points",
    ),
    (
        "GET",
        "/v1/libraries/demo/timeline?state=0,0&policy=A&points=many",
        None,
        400,
        "the query string does not parse: points: must be a non-negative integer",
    ),
    (
        "GET",
        "/v1/libraries/demo/timeline?state=zz&policy=A",
        None,
        422,
        "state: unknown state \"zz\": give a label such as \"0,0\" or an index below 14",
    ),
    (
        "POST",
        "/v1/episodes/nope/step",
        Some(r#"{"state": "0,0", "t": 1}"#),
        404,
        "no live episode \"nope\": it ended, was deleted, or timed out; start one with POST /v1/libraries/{id}/episodes",
    ),
    (
        "GET",
        "/v1/libraries/%C3%28/timeline?state=0,0&policy=A",
        None,
        400,
        "the path segment \"%C3%28\" is not UTF-8 once percent-decoded: send the id's UTF-8 bytes, percent-encoded",
    ),
    (
        "GET",
        "/v1/libraries/d%65m%6F/timeline?state=0,0&policy=zz",
        None,
        422,
        "policy: unknown policy \"zz\"; accepted: A, B",
    ),
    (
        "POST",
        DECIDE,
        Some(r#"{"state": "0,0", "discount": {"kind": "horizon", "steps": 4}, "policies": ["B", "C"]}"#),
        422,
        "policies[1]: unknown policy \"C\"; accepted: A, B",
    ),
];

/// Every case of [`CASES`] answers its status and exact detail.
#[tokio::test]
async fn bad_inputs_get_exact_details() {
    let app = spawn_app().await;
    for &(method, path, body, status, detail) in CASES {
        let r = match (method, body) {
            ("GET", _) => app.get(path).await,
            (_, Some(b)) => app.post_text(path, b).await,
            _ => unreachable!("a POST case without a body"),
        };
        let p = r.problem(status);
        let got = p["detail"].as_str().unwrap_or("");
        assert_eq!(got, detail, "{method} {path} {body:?}");
        assert_style(got);
    }
}

/// A live episode's step checks its body against what the episode takes
/// (a state on a tabular library), and the refusal leaves the clock alone.
#[tokio::test]
async fn a_live_episode_step_names_the_fields_it_takes() {
    let app = spawn_app().await;
    let started: Value = app
        .post(
            "/v1/libraries/demo/episodes",
            &serde_json::json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 6}}),
        )
        .await
        .json();
    let id = started["episode"].as_str().unwrap_or("");
    let path = format!("/v1/episodes/{id}/step");
    let p = app
        .post_text(&path, r#"{"state": "0,0", "t": 1}"#)
        .await
        .problem(422);
    assert_eq!(p["detail"], "t: unknown field; accepted: state");
    let stepped: Value = app.post_text(&path, r#"{"state": "0,0"}"#).await.json();
    assert_eq!(stepped["t"], 1, "{stepped}");
}

/// A batch item's shape errors carry the item's path in the same style.
#[tokio::test]
async fn batch_item_details_name_the_item() {
    let app = spawn_app().await;
    let r = app
        .post_text(
            "/v1/libraries/demo/decide/batch",
            r#"{"requests": [{"state": "0,0", "discount": {"kind": "horizon", "steps": 4}, "x": 1},
                             {"state": "0,0", "discount": {"kind": "horizon", "steps": 4}, "policies": [7]}]}"#,
        )
        .await;
    assert_eq!(r.status, 200, "{}", r.text);
    let v: Value = r.json();
    let details: Vec<&str> = v["results"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|x| x["error"]["detail"].as_str().unwrap_or(""))
        .collect();
    assert_eq!(
        details,
        [
            "requests[0].x: unknown field; accepted: state, discount, k, policies, id",
            "requests[1].policies[0]: must be a string, got 7",
        ]
    );
}

/// The admin route of a server without a token says it is disabled and how
/// to enable it (404, not "no route").
#[test]
fn admin_route_without_a_token_says_how_to_enable_it() {
    let server = Serve::builtin().start();
    let r = reqwest::blocking_post(&format!("{}/admin/reload", server.base));
    assert_eq!(r.0, 404);
    let v: Value = serde_json::from_str(&r.1).unwrap_or(Value::Null);
    let detail = v["detail"].as_str().unwrap_or("");
    assert_eq!(
        detail,
        "/admin/reload is disabled: this server was started without an admin token; set FECHNER_ADMIN_TOKEN (or --admin-token) to enable it"
    );
    assert_style(detail);
}

mod reqwest {
    /// A POST with no body, blocking: (status, body).
    pub fn blocking_post(url: &str) -> (u16, String) {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("a runtime");
        rt.block_on(async {
            let r = ::reqwest::Client::new()
                .post(url)
                .send()
                .await
                .expect("POST");
            let status = r.status().as_u16();
            (status, r.text().await.unwrap_or_default())
        })
    }
}
