//! A real server under a storm of hostile requests: more than 10 000
//! mutated, truncated and mistyped bodies over every POST endpoint, from 8
//! connections at once, plus raw HTTP with broken framing. No answer is a
//! 5xx, every refusal is a problem document with a detail, and afterwards
//! the server answers a fixed set of good requests byte for byte as before.

use crate::support::mutate::{mutate_bytes, mutate_value, nested, Rng, EDGE_NUMBERS};
use crate::support::raw;
use crate::support::{spawn_app, TestApp, ADMIN_TOKEN};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Requests of the storm, spread evenly over the endpoints.
const STORM: usize = 10_200;
/// Connections at once.
const WORKERS: usize = 8;
const SEED: u64 = 0x5EED_F0E5_0000_0001;

/// What the good requests answered: status, content type, body.
type Answer = (u16, String, Vec<u8>);

async fn good_answers(app: &TestApp) -> Vec<Answer> {
    let spec = json!({"kind": "horizon", "steps": 6});
    let posts = [
        (
            "/v1/libraries/demo/decide",
            json!({"state": "0,0", "discount": spec, "k": "exact", "id": 1}),
        ),
        (
            "/v1/libraries/demo/decide",
            json!({"state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0.2}, "k": 30}),
        ),
        (
            "/v1/libraries/laplace/decide",
            json!({"state": "a", "discount": {"kind": "horizon", "steps": 3}, "k": 3}),
        ),
        (
            "/v1/libraries/demo/decide/batch",
            json!({"requests": [
                {"state": "0,0", "discount": spec, "id": "a"},
                {"state": "nowhere", "discount": spec, "id": "b"},
                {"state": 3, "discount": {"kind": "window", "from": 2, "to": 9}, "k": 4}
            ]}),
        ),
        (
            "/v1/libraries/demo/rollout",
            json!({"state": "0,0", "discount": spec, "k": "exact", "seed": 11}),
        ),
    ];
    let mut out = Vec::new();
    for path in [
        "/v1/libraries",
        "/v1/libraries/demo",
        "/v1/libraries/demo/timeline?state=0,0&policy=A&k=5&points=16",
        "/v1/libraries/demo/timeline?state=0,0&policy=B&k=exact",
    ] {
        let r = app
            .client
            .get(format!("{}{path}", app.base))
            .send()
            .await
            .expect("GET");
        out.push(answer(r).await);
    }
    for (path, body) in posts {
        let r = app
            .client
            .post(format!("{}{path}", app.base))
            .json(&body)
            .send()
            .await
            .expect("POST");
        out.push(answer(r).await);
    }
    for a in &out {
        assert_eq!(a.0, 200, "{}", String::from_utf8_lossy(&a.2));
    }
    out
}

async fn answer(r: reqwest::Response) -> Answer {
    let status = r.status().as_u16();
    let ct = r
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    let body = r.bytes().await.map(|b| b.to_vec()).unwrap_or_default();
    (status, ct, body)
}

/// The endpoints, each with a valid body to start from.
fn endpoints(episode: &str) -> Vec<(String, Value)> {
    let spec = json!({"kind": "mixture", "terms": [
        {"weight": 0.5, "discount": {"kind": "horizon", "steps": 6}},
        {"weight": 0.5, "discount": {"kind": "hyperbolic", "rate": 0.1, "deadline": 20}}
    ]});
    vec![
        (
            "/v1/libraries/demo/decide".into(),
            json!({"state": "0,0", "discount": spec, "k": 30, "policies": ["B"], "id": [1, "x"]}),
        ),
        (
            "/v1/libraries/laplace/decide".into(),
            json!({"state": 1, "discount": {"kind": "piecewise", "points": [[0, 1], [8, 0]]}, "k": 2}),
        ),
        (
            "/v1/libraries/demo/decide/batch".into(),
            json!({"requests": [
                {"state": "0,0", "discount": spec, "id": 1},
                {"state": "0,1", "discount": {"kind": "exponential", "gamma": 0.9}, "k": "exact"}
            ]}),
        ),
        (
            "/v1/libraries/demo/episodes".into(),
            json!({"state": "0,0", "discount": {"kind": "window", "from": 1, "to": 9}, "k": 10}),
        ),
        (
            format!("/v1/episodes/{episode}/step"),
            json!({"state": "0,1"}),
        ),
        (
            "/v1/libraries/demo/rollout".into(),
            json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 8}, "max_steps": 12, "seed": 5}),
        ),
        ("/admin/reload".into(), json!({})),
    ]
}

const CONTENT_TYPES: &[&str] = &[
    "text/plain",
    "application/x-www-form-urlencoded",
    "application/jsonx",
    "application/json; charset=utf-16",
    "multipart/form-data; boundary=x",
    "application/problem+json",
    "APPLICATION/JSON",
    "*/*",
    "",
    "json",
];

const HUGE_LITERALS: &[&str] = &[
    "1e999999",
    "-1e999999",
    "1e-999999",
    "123456789012345678901234567890123456789",
    "-0",
    "0.0000000000000000000000000000000000000000001",
    "18446744073709551616",
    "-9223372036854775809",
];

/// A hostile body for `base`, and how it was made.
fn hostile_body(base: &Value, rng: &mut Rng) -> (Vec<u8>, &'static str) {
    let valid = serde_json::to_vec(base).unwrap_or_default();
    match rng.below(11) {
        0..=3 => (
            serde_json::to_vec(&mutate_value(base, rng, 4)).unwrap_or_default(),
            "structural",
        ),
        4 | 5 => {
            let v = serde_json::to_vec(&mutate_value(base, rng, 2)).unwrap_or_default();
            (mutate_bytes(&v, rng), "bytes")
        }
        6 => {
            let cut = rng.below(valid.len().max(1));
            (valid[..cut].to_vec(), "truncated")
        }
        7 => {
            let depth = *rng.pick(&[64usize, 127, 128, 129, 1000, 50_000]);
            if rng.chance(0.5) {
                let mut b = "[".repeat(depth).into_bytes();
                b.extend("]".repeat(depth).bytes());
                (b, "deep")
            } else {
                let mut v = base.clone();
                if let Some(obj) = v.as_object_mut() {
                    obj.insert("discount".into(), nested(depth.min(300)));
                }
                (serde_json::to_vec(&v).unwrap_or_default(), "deep")
            }
        }
        8 => {
            let mut v = base.clone();
            set_some_number(&mut v, rng);
            let text = serde_json::to_string(&v).unwrap_or_default();
            let lit = *rng.pick(HUGE_LITERALS);
            (text.replace("\"__HUGE__\"", lit).into_bytes(), "huge")
        }
        9 => {
            let mut v = base.clone();
            if let Some(obj) = v.as_object_mut() {
                obj.insert(
                    (*rng.pick(&["kind", "State", "extra", "discount ", "k\u{0}"])).into(),
                    json!(*rng.pick(EDGE_NUMBERS)),
                );
            }
            (serde_json::to_vec(&v).unwrap_or_default(), "unknown-field")
        }
        _ => {
            let n = rng.below(160);
            let junk: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
            (junk, "junk")
        }
    }
}

/// Replaces one number of `v` (or adds a field) with a placeholder for a
/// literal serde_json cannot hold.
fn set_some_number(v: &mut Value, rng: &mut Rng) {
    fn walk(v: &mut Value, rng: &mut Rng) -> bool {
        match v {
            Value::Number(_) if rng.chance(0.5) => {
                *v = json!("__HUGE__");
                true
            }
            Value::Array(a) => a.iter_mut().any(|c| walk(c, rng)),
            Value::Object(m) => m.values_mut().any(|c| walk(c, rng)),
            _ => false,
        }
    }
    if !walk(v, rng) {
        if let Some(obj) = v.as_object_mut() {
            obj.insert("k".into(), json!("__HUGE__"));
        }
    }
}

#[derive(Default)]
struct Tally {
    by_status: BTreeMap<u16, usize>,
    by_kind: BTreeMap<&'static str, usize>,
    failures: Vec<String>,
    transport_errors: usize,
}

/// Checks one answer; records what is wrong with it.
fn judge(t: &mut Tally, what: &str, status: u16, ct: &str, body: &[u8]) {
    *t.by_status.entry(status).or_default() += 1;
    let mut fail = |m: String| {
        if t.failures.len() < 20 {
            t.failures.push(format!("{what}: {m}"));
        }
    };
    if status >= 500 {
        fail(format!("{status}: {}", String::from_utf8_lossy(body)));
        return;
    }
    if status >= 400 {
        if ct != "application/problem+json" {
            fail(format!("{status} with content type {ct:?}"));
        }
        let p: Value = serde_json::from_slice(body).unwrap_or(Value::Null);
        if p["detail"].as_str().is_none_or(|d| d.is_empty()) {
            fail(format!(
                "{status} without a detail: {}",
                String::from_utf8_lossy(body)
            ));
        }
        if p["status"].as_u64() != Some(u64::from(status)) {
            fail(format!("{status} with problem status {}", p["status"]));
        }
    } else if serde_json::from_slice::<Value>(body).is_err() {
        fail(format!("{status} whose body is not JSON"));
    }
}

async fn worker(base: String, endpoints: Arc<Vec<(String, Value)>>, seed: u64, n: usize) -> Tally {
    let client = reqwest::Client::new();
    let mut rng = Rng::new(seed);
    let mut t = Tally::default();
    let mut last = (0u16, "");
    for i in 0..n {
        let (path, valid) = &endpoints[i % endpoints.len()];
        let (body, kind) = hostile_body(valid, &mut rng);
        *t.by_kind.entry(kind).or_default() += 1;
        let mut req = client.post(format!("{base}{path}"));
        if rng.chance(0.8) {
            req = req.header("content-type", "application/json");
        } else if rng.chance(0.8) {
            req = req.header("content-type", *rng.pick(CONTENT_TYPES));
        }
        if path == "/admin/reload" {
            match rng.below(3) {
                0 => req = req.bearer_auth(ADMIN_TOKEN),
                1 => req = req.bearer_auth("wrong"),
                _ => {}
            }
        }
        match req.body(body).send().await {
            Ok(r) => {
                let (status, ct, bytes) = answer(r).await;
                judge(&mut t, &format!("{path} ({kind})"), status, &ct, &bytes);
                last = (status, kind);
            }
            Err(e) => {
                t.transport_errors += 1;
                if t.failures.len() < 20 {
                    let mut chain = e.to_string();
                    let mut src = std::error::Error::source(&e);
                    while let Some(s) = src {
                        chain.push_str(&format!(": {s}"));
                        src = s.source();
                    }
                    t.failures.push(format!(
                        "{path} ({kind}, after {last:?}): no answer: {chain}"
                    ));
                }
            }
        }
    }
    t
}

/// Raw HTTP/1.1 with broken framing: short bodies, bad lengths, bad chunks,
/// bad request lines. The server may refuse or close; it must not 5xx.
fn raw_request(i: usize, rng: &mut Rng) -> Vec<u8> {
    let body = br#"{"state":"0,0","discount":{"kind":"horizon","steps":6}}"#;
    let path = "/v1/libraries/demo/decide";
    let head = |extra: &str| {
        format!("POST {path} HTTP/1.1\r\nhost: x\r\ncontent-type: application/json\r\n{extra}\r\n")
    };
    let mut out = match i % 6 {
        0 => head(&format!(
            "content-length: {}\r\n",
            body.len() + 1 + rng.below(100)
        ))
        .into_bytes(),
        1 => head("content-length: nope\r\n").into_bytes(),
        2 => head("transfer-encoding: chunked\r\n").into_bytes(),
        3 => head("content-length: 5\r\ncontent-length: 6\r\n").into_bytes(),
        4 => b"POST /v1/libraries/demo/decide HTTP/9.9\r\n\r\n".to_vec(),
        _ => {
            let mut b = head(&format!("content-length: {}\r\n", body.len())).into_bytes();
            let n = b.len();
            let at = rng.below(n);
            b[at] = rng.next_u64() as u8;
            b
        }
    };
    if i % 6 == 2 {
        out.extend_from_slice(b"zz\r\n{}\r\n0\r\n\r\n");
    } else {
        out.extend_from_slice(body);
    }
    out
}

async fn raw_worker(addr: String, seed: u64, n: usize) -> Tally {
    let mut rng = Rng::new(seed);
    let mut t = Tally::default();
    for i in 0..n {
        let req = raw_request(i, &mut rng);
        let Ok(s) = tokio::net::TcpStream::connect(&addr).await else {
            t.transport_errors += 1;
            continue;
        };
        let _ = raw::write_all(&s, &req).await;
        let Ok(s) = raw::shutdown_write(s) else {
            continue;
        };
        let mut buf = Vec::new();
        let _ = tokio::time::timeout(Duration::from_secs(5), raw::read_to_end(&s, &mut buf)).await;
        let text = String::from_utf8_lossy(&buf);
        if let Some(status) = text
            .strip_prefix("HTTP/1.1 ")
            .and_then(|r| r.get(..3))
            .and_then(|c| c.parse::<u16>().ok())
        {
            *t.by_status.entry(status).or_default() += 1;
            if status >= 500 {
                t.failures.push(format!("raw request {i}: {text}"));
            }
        }
    }
    t
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_requests_never_hurt() {
    let app = spawn_app().await;
    let before = good_answers(&app).await;
    let started = app
        .post(
            "/v1/libraries/demo/episodes",
            &json!({"state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0.5}}),
        )
        .await;
    assert_eq!(started.status, 201, "{}", started.text);
    let episode = started.json()["episode"]
        .as_str()
        .expect("an episode id")
        .to_string();

    let endpoints = Arc::new(endpoints(&episode));
    let start = Instant::now();
    let per_worker = STORM.div_ceil(WORKERS);
    let mut tasks = Vec::new();
    for w in 0..WORKERS {
        tasks.push(tokio::spawn(worker(
            app.base.clone(),
            Arc::clone(&endpoints),
            SEED ^ (w as u64).wrapping_mul(0x9E37_79B9),
            per_worker,
        )));
    }
    let addr = app.base.trim_start_matches("http://").to_string();
    let raw_per_worker = 30;
    for w in 0..WORKERS {
        tasks.push(tokio::spawn(raw_worker(
            addr.clone(),
            SEED.rotate_left(w as u32 + 1),
            raw_per_worker,
        )));
    }
    let mut total = Tally::default();
    for task in tasks {
        let t = task.await.expect("a worker");
        for (s, n) in t.by_status {
            *total.by_status.entry(s).or_default() += n;
        }
        for (k, n) in t.by_kind {
            *total.by_kind.entry(k).or_default() += n;
        }
        total.failures.extend(t.failures);
        total.transport_errors += t.transport_errors;
    }
    let elapsed = start.elapsed();
    let sent = per_worker * WORKERS;
    eprintln!(
        "{sent} hostile requests over {} endpoints and {} raw ones on {WORKERS} connections in {elapsed:.2?}",
        endpoints.len(),
        raw_per_worker * WORKERS
    );
    eprintln!("statuses: {:?}", total.by_status);
    eprintln!("bodies: {:?}", total.by_kind);
    assert!(sent >= 10_000);
    assert!(
        total.failures.is_empty(),
        "{} bad answers, e.g.:\n{}",
        total.failures.len(),
        total.failures.join("\n")
    );
    assert_eq!(total.transport_errors, 0, "requests without an answer");
    assert!(
        total.by_status.keys().any(|s| *s == 200) && total.by_status.keys().any(|s| *s == 422),
        "the storm should reach both the handlers and the validators: {:?}",
        total.by_status
    );

    let health = app.get("/healthz").await;
    assert_eq!(health.status, 200);
    let step = app
        .post(
            &format!("/v1/episodes/{episode}/step"),
            &json!({"state": "0,0"}),
        )
        .await;
    assert_eq!(step.status, 200, "{}", step.text);
    let after = good_answers(&app).await;
    for (b, a) in before.iter().zip(&after) {
        assert_eq!(
            b,
            a,
            "an answer changed: {} → {}",
            String::from_utf8_lossy(&b.2),
            String::from_utf8_lossy(&a.2)
        );
    }
    let metrics = app.get("/metrics").await.text;
    assert!(
        !metrics.contains("status=\"5"),
        "the metrics count a 5xx:\n{metrics}"
    );
}

/// The routes of value heads and model libraries under the same storm: mutated, truncated
/// and mistyped bodies to `POST /v1/weights`, `/v1/decide`, `/v1/decide/batch` and to every
/// route of a model library; none gets a 5xx, and a good request answers as before.
#[tokio::test(flavor = "multi_thread")]
async fn hostile_requests_to_heads_and_models_never_hurt() {
    let app = crate::models::spawn_models().await;
    let obs = json!([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
    let gammas = json!([0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 0.999]);
    let spec = json!({"kind": "horizon", "steps": 12});
    let started = app
        .post(
            "/v1/libraries/mlp/episodes",
            &json!({"observation": obs, "discount": spec}),
        )
        .await;
    assert_eq!(started.status, 201, "{}", started.text);
    let episode = started.json()["episode"]
        .as_str()
        .expect("an id")
        .to_string();
    let good = json!({"observation": obs, "discount": spec, "k": 2, "id": [1]});
    let before = app.post("/v1/libraries/mlp/decide", &good).await.text;
    let endpoints = Arc::new(vec![
        (
            "/v1/weights".to_string(),
            json!({"gammas": gammas, "discount": spec, "precision": 1e-4, "k": 1, "horizon": 64}),
        ),
        (
            "/v1/decide".to_string(),
            json!({"gammas": gammas, "discount": spec, "precision": 1e-4, "values": [[1, 1, 1, 1, 1, 1, 1, 1], [0, 0, 0, 0.1, 0.5, 1, 2, 3]], "names": ["a", "b"], "id": 4}),
        ),
        (
            "/v1/decide/batch".to_string(),
            json!({"gammas": gammas, "discount": spec, "precision": 1e-4, "values": [[[1, 1, 1, 1, 1, 1, 1, 1]], [[0, 0, 0, 0.1, 0.5, 1, 2, 3]]]}),
        ),
        ("/v1/libraries/mlp/decide".to_string(), good.clone()),
        (
            "/v1/libraries/qheads/decide/batch".to_string(),
            json!({"requests": [{"observation": [0.1, 0.2], "discount": spec}, {"observation": [1, 2], "discount": spec, "k": 1}]}),
        ),
        (
            "/v1/libraries/mlp/timeline".to_string(),
            json!({"observation": obs, "policy": "p1", "k": 2, "points": 9}),
        ),
        (
            "/v1/libraries/mlp/episodes".to_string(),
            json!({"observation": obs, "discount": spec}),
        ),
        (
            format!("/v1/episodes/{episode}/step"),
            json!({"observation": obs}),
        ),
    ]);
    let per_worker = 4_800usize.div_ceil(WORKERS);
    let mut tasks = Vec::new();
    for w in 0..WORKERS {
        tasks.push(tokio::spawn(worker(
            app.base.clone(),
            Arc::clone(&endpoints),
            SEED ^ 0xABCD ^ (w as u64).wrapping_mul(0x9E37_79B9),
            per_worker,
        )));
    }
    let mut total = Tally::default();
    for task in tasks {
        let t = task.await.expect("a worker");
        for (s, n) in t.by_status {
            *total.by_status.entry(s).or_default() += n;
        }
        total.failures.extend(t.failures);
        total.transport_errors += t.transport_errors;
    }
    eprintln!("heads and models: statuses {:?}", total.by_status);
    assert!(
        total.failures.is_empty(),
        "{} bad answers, e.g.:\n{}",
        total.failures.len(),
        total.failures.join("\n")
    );
    assert_eq!(total.transport_errors, 0, "requests without an answer");
    assert!(total.by_status.contains_key(&200) && total.by_status.contains_key(&422));
    assert_eq!(
        app.post("/v1/libraries/mlp/decide", &good).await.text,
        before
    );
}
