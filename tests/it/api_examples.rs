//! The HTTP API against its documents: the real `fechner serve` (built-in library `fig5`)
//! answers every operation of `api/openapi.yaml` with bodies that validate against the
//! schemas the document declares for that path, method, status and content type; the curl
//! scripts of `api/examples/` all run; and `GET /openapi.json` is the YAML document.

use crate::support::binary::Server;
use crate::support::tolerance::TIE_RELATIVE;

use crate::support::schema::{json_eq, Validator};
use reqwest::Method;
use serde_json::{json, Value};
use std::collections::BTreeSet;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Every operation of the document, each exercised by [`contract`].
const OPERATIONS: &[(&str, &str)] = &[
    ("get", "/"),
    ("get", "/healthz"),
    ("get", "/readyz"),
    ("get", "/metrics"),
    ("get", "/openapi.json"),
    ("get", "/v1/libraries"),
    ("get", "/v1/libraries/{id}"),
    ("get", "/v1/libraries/{id}/model"),
    ("post", "/v1/libraries/{id}/decide"),
    ("post", "/v1/libraries/{id}/decide/batch"),
    ("get", "/v1/libraries/{id}/timeline"),
    ("post", "/v1/libraries/{id}/episodes"),
    ("post", "/v1/episodes/{id}/step"),
    ("delete", "/v1/episodes/{id}"),
    ("post", "/v1/libraries/{id}/rollout"),
    ("post", "/v1/libraries/{id}/transitions"),
    ("post", "/v1/weights"),
    ("post", "/v1/decide"),
    ("post", "/v1/decide/batch"),
    ("post", "/v1/libraries/{id}/timeline"),
    ("post", "/admin/reload"),
];

const HTTP_METHODS: &[&str] = &[
    "get", "put", "post", "delete", "options", "head", "patch", "trace",
];

/// The built-in library.
const LIB: &str = "fig5";

/// How long the server may take to print its address, and a script to run.
const STARTUP: Duration = Duration::from_secs(60);
const SCRIPT_TIMEOUT: Duration = Duration::from_secs(60);

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn document() -> Value {
    let text =
        std::fs::read_to_string(root().join("api/openapi.yaml")).expect("read api/openapi.yaml");
    serde_yaml::from_str(&text).expect("api/openapi.yaml is YAML that converts to JSON")
}

fn document_operations(doc: &Value) -> BTreeSet<(String, String)> {
    let mut ops = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().expect("paths") {
        for method in item.as_object().expect("path item").keys() {
            if HTTP_METHODS.contains(&method.as_str()) {
                ops.insert((method.clone(), path.clone()));
            }
        }
    }
    ops
}

fn operations() -> BTreeSet<(String, String)> {
    OPERATIONS
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect()
}

// ---------------------------------------------------------------------------------------
// The server under test.

// ---------------------------------------------------------------------------------------
// A client that checks every response against the document.

enum Body {
    None,
    Json(Value),
    Raw(Option<&'static str>, Vec<u8>),
}

struct Api {
    http: reqwest::Client,
    base: String,
    doc: Value,
    covered: Mutex<BTreeSet<(String, String)>>,
}

struct Call<'a> {
    api: &'a Api,
    method: Method,
    template: &'static str,
    path: String,
    query: Vec<(String, String)>,
    headers: Vec<(&'static str, String)>,
    body: Body,
    request_invalid: bool,
}

/// A response that matched the document.
struct Reply {
    headers: reqwest::header::HeaderMap,
    text: String,
    json: Value,
}

impl Api {
    fn new(base: &str, doc: Value) -> Api {
        let http = reqwest::Client::builder()
            .timeout(Duration::from_secs(60))
            .build()
            .expect("http client");
        Api {
            http,
            base: base.to_string(),
            doc,
            covered: Mutex::new(BTreeSet::new()),
        }
    }

    /// A request to `template` with its `{…}` parameters filled in order from `params`.
    /// `template` may be a path the document does not have (a 404 or 405 is expected then).
    fn call(&self, method: Method, template: &'static str, params: &[&str]) -> Call<'_> {
        let mut path = String::new();
        let mut params = params.iter();
        let mut rest = template;
        while let Some(open) = rest.find('{') {
            let close = rest[open..].find('}').expect("closing brace") + open;
            path.push_str(&rest[..open]);
            path.push_str(&encode_segment(
                params.next().expect("a value for every path parameter"),
            ));
            rest = &rest[close + 1..];
        }
        path.push_str(rest);
        assert!(
            params.next().is_none(),
            "more parameters than placeholders in {template}"
        );
        Call {
            api: self,
            method,
            template,
            path,
            query: Vec::new(),
            headers: Vec::new(),
            body: Body::None,
            request_invalid: false,
        }
    }

    fn get(&self, template: &'static str, params: &[&str]) -> Call<'_> {
        self.call(Method::GET, template, params)
    }

    fn post(&self, template: &'static str, params: &[&str], body: Value) -> Call<'_> {
        self.call(Method::POST, template, params).json(body)
    }

    fn validator(&self) -> Validator<'_> {
        Validator::new(&self.doc)
    }

    fn covered(&self) -> BTreeSet<(String, String)> {
        self.covered.lock().unwrap().clone()
    }

    /// The response object the document declares for this call and status.
    fn response_spec(&self, method: &str, template: &str, status: u16) -> &Value {
        let v = self.validator();
        let code = status.to_string();
        let Some(item) = self.doc["paths"].get(template) else {
            assert_eq!(
                status, 404,
                "{method} {template}: not a path of the document, so only 404 is expected"
            );
            return v.deref(&self.doc["components"]["responses"]["NotFound"]);
        };
        match item.get(method) {
            Some(op) => {
                let spec = op["responses"].get(&code).unwrap_or_else(|| {
                    panic!("{method} {template}: status {status} is not documented")
                });
                v.deref(spec)
            }
            None => {
                assert_eq!(
                    status, 405,
                    "{method} {template}: no such operation, so only 405 is expected"
                );
                let spec = HTTP_METHODS
                    .iter()
                    .find_map(|m| item.get(*m).and_then(|op| op["responses"].get("405")))
                    .unwrap_or_else(|| panic!("{template}: no operation documents 405"));
                v.deref(spec)
            }
        }
    }

    fn request_schema(&self, method: &str, template: &str) -> Option<&Value> {
        let body = self.doc["paths"]
            .get(template)?
            .get(method)?
            .get("requestBody")?;
        self.validator().deref(body)["content"]["application/json"].get("schema")
    }
}

impl Call<'_> {
    fn json(mut self, body: Value) -> Self {
        self.body = Body::Json(body);
        self
    }

    fn raw(mut self, content_type: Option<&'static str>, bytes: impl Into<Vec<u8>>) -> Self {
        self.body = Body::Raw(content_type, bytes.into());
        self
    }

    fn query(mut self, pairs: &[(&str, &str)]) -> Self {
        self.query
            .extend(pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())));
        self
    }

    fn header(mut self, name: &'static str, value: &str) -> Self {
        self.headers.push((name, value.to_string()));
        self
    }

    /// The JSON body is one the document's request schema refuses (checked by `expect`).
    fn invalid_by_schema(mut self) -> Self {
        self.request_invalid = true;
        self
    }

    /// Sends the request, asserts the status, the `x-request-id` header, the content type and
    /// the body against the document, and returns the reply.
    async fn expect(self, status: u16) -> Reply {
        let api = self.api;
        let method = self.method.as_str().to_ascii_lowercase();
        let what = format!("{} {}", self.method, self.path);

        if let (Body::Json(body), Some(schema)) =
            (&self.body, api.request_schema(&method, self.template))
        {
            let verdict = api.validator().validate(schema, body);
            if self.request_invalid {
                assert!(verdict.is_err(), "{what}: the document's request schema accepts {body}, which the test sends as invalid");
            } else if (200..300).contains(&status) {
                if let Err(e) = verdict {
                    panic!("{what}: the request body {body} does not match the document: {e:?}");
                }
            }
        }

        let mut req = api
            .http
            .request(self.method.clone(), format!("{}{}", api.base, self.path));
        if !self.query.is_empty() {
            req = req.query(&self.query);
        }
        for (name, value) in &self.headers {
            req = req.header(*name, value);
        }
        match self.body {
            Body::None => {}
            Body::Json(v) => {
                req = req
                    .header("content-type", "application/json")
                    .body(serde_json::to_vec(&v).unwrap())
            }
            Body::Raw(ct, bytes) => {
                if let Some(ct) = ct {
                    req = req.header("content-type", ct);
                }
                req = req.body(bytes);
            }
        }
        let resp = req.send().await.unwrap_or_else(|e| panic!("{what}: {e}"));
        let got = resp.status().as_u16();
        let headers = resp.headers().clone();
        let bytes = resp
            .bytes()
            .await
            .unwrap_or_else(|e| panic!("{what}: reading the body: {e}"));
        let text = String::from_utf8_lossy(&bytes).into_owned();
        assert_eq!(
            got, status,
            "{what}: expected status {status}, got {got}: {text}"
        );

        let request_id = headers
            .get("x-request-id")
            .and_then(|v| v.to_str().ok())
            .unwrap_or_else(|| panic!("{what}: no x-request-id header"));
        assert!(!request_id.is_empty(), "{what}: empty x-request-id");
        if let Some((_, sent)) = self
            .headers
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case("x-request-id"))
        {
            assert_eq!(request_id, sent, "{what}: x-request-id not echoed");
        }

        let spec = api.response_spec(&method, self.template, status);
        let json = match spec.get("content").and_then(Value::as_object) {
            None => {
                assert!(
                    bytes.is_empty(),
                    "{what}: status {status} documents no body, got {text}"
                );
                Value::Null
            }
            Some(content) => {
                let ct = headers
                    .get("content-type")
                    .and_then(|v| v.to_str().ok())
                    .unwrap_or_else(|| panic!("{what}: no content-type"));
                let media = ct.split(';').next().unwrap().trim().to_ascii_lowercase();
                let declared = content.get(&media).unwrap_or_else(|| {
                    panic!("{what}: content-type {ct:?} is not one the document declares for {status}: {:?}", content.keys())
                });
                let instance = if media.ends_with("json") {
                    serde_json::from_slice(&bytes)
                        .unwrap_or_else(|e| panic!("{what}: the body is not JSON ({e}): {text}"))
                } else {
                    Value::String(text.clone())
                };
                let schema = declared
                    .get("schema")
                    .unwrap_or_else(|| panic!("{what}: no schema for {media}"));
                if let Err(e) = api.validator().validate(schema, &instance) {
                    panic!("{what} → {status}: the body does not match the document:\n  {}\nbody: {text}", e.join("\n  "));
                }
                instance
            }
        };
        if api.doc["paths"]
            .get(self.template)
            .and_then(|item| item.get(&method))
            .is_some()
        {
            api.covered
                .lock()
                .unwrap()
                .insert((method, self.template.to_string()));
        }
        Reply {
            headers,
            text,
            json,
        }
    }
}

fn encode_segment(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// Checks of response contents beyond their schemas.

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|s| s.as_str().expect("string").to_string())
        .collect()
}

/// `values` follows the library's policy order (only `subset`, if given), and the chosen
/// policy is the first of largest value among those that act (reference §4 and §7).
fn check_decision(d: &Value, policies: &[String], subset: Option<&[&str]>) {
    let names: Vec<&str> = d["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["policy"].as_str().unwrap())
        .collect();
    let expected: Vec<&str> = policies
        .iter()
        .map(String::as_str)
        .filter(|p| subset.is_none_or(|s| s.contains(p)))
        .collect();
    assert_eq!(
        names, expected,
        "decision values are not in library order: {d}"
    );
    let acting: Vec<(usize, f64)> = d["values"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .filter(|(_, v)| !v["action"].is_null())
        .map(|(i, v)| (i, v["value"].as_f64().unwrap()))
        .collect();
    if acting.is_empty() {
        assert!(
            d["policy"].is_null() && d["action"].is_null() && d["value"].is_null(),
            "no policy acts, yet: {d}"
        );
        return;
    }
    let largest = acting
        .iter()
        .map(|&(_, v)| v)
        .fold(f64::NEG_INFINITY, f64::max);
    let slack = TIE_RELATIVE * (1.0 + largest.abs());
    let chosen = acting
        .iter()
        .find(|&&(_, v)| v >= largest - slack)
        .unwrap()
        .0;
    let entry = &d["values"][chosen];
    assert_eq!(
        d["policy"], entry["policy"],
        "not the first policy of largest value: {d}"
    );
    assert_eq!(
        d["action"], entry["action"],
        "the action is not the chosen policy's: {d}"
    );
    assert!(
        json_eq(&d["value"], &entry["value"]),
        "the value is not the chosen policy's: {d}"
    );
}

fn assert_close(a: &Value, b: &Value, what: &str) {
    fn walk(a: &Value, b: &Value) -> bool {
        match (a, b) {
            (Value::Number(x), Value::Number(y)) => {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                (x - y).abs() <= 1e-12 * (1.0 + x.abs().max(y.abs()))
            }
            (Value::Array(x), Value::Array(y)) => {
                x.len() == y.len() && x.iter().zip(y).all(|(a, b)| walk(a, b))
            }
            (Value::Object(x), Value::Object(y)) => {
                x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| walk(v, w)))
            }
            _ => a == b,
        }
    }
    assert!(walk(a, b), "{what}: {a} differs from {b}");
}

/// The cell one move from "row,col" (the gridworld's labels); no action stays put.
fn moved(state: &str, action: &Value) -> String {
    let (r, c) = state.split_once(',').expect("a row,col label");
    let (mut r, mut c): (i64, i64) = (r.parse().unwrap(), c.parse().unwrap());
    match action.as_str() {
        Some("up") => r -= 1,
        Some("down") => r += 1,
        Some("left") => c -= 1,
        Some("right") => c += 1,
        _ => {}
    }
    format!("{r},{c}")
}

fn horizon(steps: u64) -> Value {
    json!({"kind": "horizon", "steps": steps})
}

// ---------------------------------------------------------------------------------------
// Tests of the document and of the validator (no server).

/// The document's operations are exactly the ones this file exercises.
#[test]
fn document_operations_are_the_tested_ones() {
    let doc = document();
    let in_doc = document_operations(&doc);
    let tested = operations();
    let untested: Vec<_> = in_doc.difference(&tested).collect();
    let missing: Vec<_> = tested.difference(&in_doc).collect();
    assert!(
        untested.is_empty(),
        "operations in api/openapi.yaml that no test exercises: {untested:?}"
    );
    assert!(
        missing.is_empty(),
        "operations tested but missing from api/openapi.yaml: {missing:?}"
    );
}

/// Every schema in the document uses only keywords the validator checks, and every
/// `$ref` resolves.
#[test]
fn document_uses_only_checked_keywords() {
    let doc = document();
    assert_eq!(doc["openapi"], "3.1.0");
    let v = Validator::new(&doc);
    for (name, schema) in doc["components"]["schemas"].as_object().unwrap() {
        v.check_keywords(schema, &format!("#/components/schemas/{name}"));
    }
    let mut count = 0;
    visit_schemas(&doc, &mut |schema, at| {
        v.check_keywords(schema, at);
        count += 1;
    });
    assert!(count > 20, "found only {count} schemas outside components");
}

/// Calls `f` on every schema under `paths`, `components.parameters`, `components.headers` and
/// `components.responses` (media types, parameters, headers), following no `$ref`.
fn visit_schemas(doc: &Value, f: &mut dyn FnMut(&Value, &str)) {
    fn walk(value: &Value, at: String, f: &mut dyn FnMut(&Value, &str)) {
        match value {
            Value::Object(map) => {
                for (k, sub) in map {
                    let here = format!("{at}/{k}");
                    if k == "schema" {
                        f(sub, &here);
                    } else if k != "example" && k != "examples" {
                        walk(sub, here, f);
                    }
                }
            }
            Value::Array(items) => {
                for (i, sub) in items.iter().enumerate() {
                    walk(sub, format!("{at}/{i}"), f);
                }
            }
            _ => {}
        }
    }
    walk(&doc["paths"], "#/paths".into(), f);
    for part in ["parameters", "headers", "responses"] {
        walk(&doc["components"][part], format!("#/components/{part}"), f);
    }
}

/// Every example in the document validates against the schema it illustrates.
#[test]
fn document_examples_match_their_schemas() {
    let doc = document();
    let v = Validator::new(&doc);
    let mut checked = 0;
    for (name, schema) in doc["components"]["schemas"].as_object().unwrap() {
        for (i, example) in schema
            .get("examples")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
            .enumerate()
        {
            if let Err(e) = v.validate(schema, example) {
                panic!("#/components/schemas/{name}/examples/{i}: {e:?}");
            }
            checked += 1;
        }
    }
    fn media_types<'a>(value: &'a Value, at: String, out: &mut Vec<(String, &'a Value)>) {
        if let Value::Object(map) = value {
            for (k, sub) in map {
                let here = format!("{at}/{k}");
                if k == "content" {
                    for (media, mt) in sub.as_object().unwrap() {
                        out.push((format!("{here}/{media}"), mt));
                    }
                } else {
                    media_types(sub, here, out);
                }
            }
        }
    }
    let mut found = Vec::new();
    media_types(&doc["paths"], "#/paths".into(), &mut found);
    for (at, mt) in found {
        let schema = &mt["schema"];
        let mut examples: Vec<&Value> = mt.get("example").into_iter().collect();
        if let Some(map) = mt.get("examples").and_then(Value::as_object) {
            examples.extend(map.values().map(|e| &e["value"]));
        }
        for example in examples {
            if let Err(e) = v.validate(schema, example) {
                panic!("{at}: example {example} does not match its schema: {e:?}");
            }
            checked += 1;
        }
    }
    assert!(checked >= 10, "only {checked} examples checked");
}

/// The validator refuses wrong bodies, so a passing check means something.
#[test]
fn validator_rejects_wrong_bodies() {
    let doc = document();
    let v = Validator::new(&doc);
    let s = |name: &str| json!({"$ref": format!("#/components/schemas/{name}")});
    let decision = json!({"state": "0,0", "policy": "B", "action": "right", "value": 1.5, "k": 30,
                          "values": [{"policy": "A", "value": 0.5, "action": "up"},
                                     {"policy": "B", "value": 1.5, "action": "right", "action_probs": {"right": 1.0}}],
                          "version": 0});
    let problem = json!({"type": "about:blank", "title": "invalid input", "status": 422, "detail": "discount.gamma: must be in (0, 1)"});
    let good: &[(&str, Value)] = &[
        ("Decision", decision.clone()),
        (
            "Decision",
            json!({"state": "4,4", "policy": null, "action": null, "value": null, "k": "exact", "values": [], "version": 3, "id": [1]}),
        ),
        ("Problem", problem.clone()),
        (
            "Problem",
            json!({"type": "https://example.com/p", "title": "t", "status": 404, "detail": "d", "instance": "/x"}),
        ),
        ("Discount", json!({"kind": "window", "from": 0, "to": null})),
        (
            "Discount",
            json!({"kind": "mixture", "terms": [{"weight": 1, "discount": {"kind": "mixture", "terms": [{"weight": 0, "discount": {"kind": "horizon", "steps": 0}}]}}]}),
        ),
        (
            "Discount",
            json!({"kind": "piecewise", "points": [[0, 1], [10.5, 0]], "deadline": 3}),
        ),
        ("K", json!(1)),
        ("K", json!(1000)),
        ("K", json!("exact")),
        ("State", json!(0)),
        (
            "BatchResponse",
            json!({"results": [decision.clone(), {"error": problem.clone(), "id": 3}, {"error": problem.clone()}]}),
        ),
        ("Health", json!({"status": "ok"})),
        (
            "EpisodeCreateResponse",
            json!({"episode": "e1", "t": 0, "decision": decision.clone()}),
        ),
        (
            "EpisodeStepResponse",
            json!({"episode": "e1", "t": 2, "decision": decision.clone()}),
        ),
        (
            "Timeline",
            json!({"state": "0,0", "policy": "A", "k": 30, "tau": [1, 16], "g": [0, 0.1]}),
        ),
    ];
    for (name, body) in good {
        if let Err(e) = v.validate(&s(name), body) {
            panic!("{name} should accept {body}: {e:?}");
        }
    }
    let mut wrong_decision = decision.clone();
    wrong_decision.as_object_mut().unwrap().remove("values");
    let bad: &[(&str, Value)] = &[
        ("Decision", wrong_decision),
        (
            "Decision",
            json!({"state": "0,0", "policy": "B", "action": "right", "value": "1.5", "k": 30, "values": []}),
        ),
        (
            "Decision",
            json!({"state": "0,0", "policy": "B", "action": "right", "value": 1.5, "k": 0, "values": []}),
        ),
        (
            "Decision",
            json!({"state": "0,0", "policy": "B", "action": "right", "value": 1.5, "k": 30, "values": [], "extra": 1}),
        ),
        (
            "Decision",
            json!({"state": "0,0", "policy": "B", "action": "right", "value": 1.5, "k": 30, "values": [{"policy": "A", "value": 1}]}),
        ),
        (
            "Decision",
            json!({"state": "0,0", "policy": "B", "action": "right", "value": 1.5, "k": 30,
                           "values": [{"policy": "A", "value": 1, "action": null, "action_probs": {"up": 1.5}}]}),
        ),
        (
            "Problem",
            json!({"type": "about:blank", "title": "t", "detail": "d"}),
        ),
        (
            "Problem",
            json!({"type": "about:blank", "title": "t", "status": 200, "detail": "d"}),
        ),
        (
            "Problem",
            json!({"type": "about:blank", "title": "t", "status": 422.5, "detail": "d"}),
        ),
        ("Discount", json!({"kind": "exponential", "gamma": 1.0})),
        ("Discount", json!({"kind": "exponential", "gamma": 0})),
        (
            "Discount",
            json!({"kind": "exponential", "gamma": 0.9, "rate": 1}),
        ),
        ("Discount", json!({"kind": "linear", "slope": 1})),
        (
            "Discount",
            json!({"kind": "hyperbolic", "rate": 0.2, "power": 0}),
        ),
        ("Discount", json!({"kind": "horizon", "steps": 2.5})),
        ("Discount", json!({"kind": "horizon", "steps": -1})),
        (
            "Discount",
            json!({"kind": "horizon", "steps": 5, "deadline": -1}),
        ),
        ("Discount", json!({"kind": "window", "from": -1})),
        (
            "Discount",
            json!({"kind": "piecewise", "points": [[0, -1]]}),
        ),
        (
            "Discount",
            json!({"kind": "piecewise", "points": [[0, 1, 2]]}),
        ),
        ("Discount", json!({"kind": "mixture", "terms": []})),
        (
            "Discount",
            json!({"kind": "mixture", "terms": [{"weight": -1, "discount": {"kind": "horizon", "steps": 1}}]}),
        ),
        (
            "Discount",
            json!({"kind": "mixture", "terms": [{"weight": 1, "discount": {"kind": "horizon"}}]}),
        ),
        (
            "Discount",
            json!({"kind": "mixture", "terms": vec![json!({"weight": 1, "discount": horizon(1)}); 17]}),
        ),
        ("K", json!(1001)),
        ("K", json!("Exact")),
        ("K", json!(2.5)),
        ("State", json!(-1)),
        ("State", json!("")),
        ("State", json!(null)),
        (
            "BatchResponse",
            json!({"results": [{"error": problem.clone(), "state": "0,0"}]}),
        ),
        (
            "BatchRequest",
            json!({"requests": vec![json!({"state": 0, "discount": horizon(1)}); 10_001]}),
        ),
        ("Health", json!({"status": "fine"})),
        (
            "EpisodeCreateResponse",
            json!({"episode": "e1", "t": 1, "decision": decision.clone()}),
        ),
        (
            "EpisodeStepResponse",
            json!({"episode": "e1", "t": 0, "decision": decision.clone()}),
        ),
        (
            "EpisodeStepResponse",
            json!({"episode": 7, "t": 1, "decision": decision.clone()}),
        ),
        (
            "RolloutRequest",
            json!({"state": 0, "discount": horizon(1), "max_steps": 100_001}),
        ),
        (
            "RolloutRequest",
            json!({"state": 0, "discount": horizon(1), "seed": -1}),
        ),
        ("LibrarySummary", json!({"id": "x"})),
    ];
    for (name, body) in bad {
        assert!(!v.is_valid(&s(name), body), "{name} should refuse {body}");
    }
}

/// A keyword the validator does not implement fails loudly instead of passing silently.
#[test]
#[should_panic(expected = "not supported")]
fn validator_panics_on_unknown_keywords() {
    let doc = json!({});
    let v = Validator::new(&doc);
    let _ = v.validate(&json!({"type": "string", "pattern": "^a"}), &json!("b"));
}

/// Every script of `api/examples/` is executable, starts the way the README says, and is
/// listed in the README.
#[test]
fn example_scripts_are_well_formed() {
    let readme = std::fs::read_to_string(root().join("api/examples/README.md"))
        .expect("api/examples/README.md");
    let scripts = example_scripts();
    assert!(
        scripts.len() >= 13,
        "expected a script per endpoint, found {scripts:?}"
    );
    for script in &scripts {
        let name = script.file_name().unwrap().to_str().unwrap();
        let text = std::fs::read_to_string(script).unwrap();
        assert!(
            text.starts_with("#!/usr/bin/env bash\n"),
            "{name}: must start with #!/usr/bin/env bash"
        );
        assert!(
            text.contains("set -euo pipefail"),
            "{name}: must set -euo pipefail"
        );
        assert!(
            text.contains(r#"BASE="${FECHNER_URL:-http://127.0.0.1:8080}""#),
            "{name}: must read FECHNER_URL"
        );
        assert!(
            readme.contains(&format!("`{name}`")),
            "{name}: not listed in api/examples/README.md"
        );
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(script).unwrap().permissions().mode();
            assert!(mode & 0o111 != 0, "{name}: not executable");
        }
    }
}

fn example_scripts() -> Vec<PathBuf> {
    let mut scripts: Vec<PathBuf> = std::fs::read_dir(root().join("api/examples"))
        .expect("api/examples")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "sh"))
        .collect();
    scripts.sort();
    scripts
}

// ---------------------------------------------------------------------------------------
// Tests against the running server.

/// Every curl script of `api/examples/` exits 0 against the built-in library.
#[tokio::test(flavor = "multi_thread")]
async fn example_scripts_run() {
    let token = "example-token";
    let server = Server::start(Some(token));
    wait_ready(&Api::new(&server.base, document())).await;
    for script in example_scripts() {
        let base = server.base.clone();
        let path = script.clone();
        let (code, stdout, stderr) =
            tokio::task::spawn_blocking(move || run_script(&path, &base, token))
                .await
                .unwrap();
        let name = script.file_name().unwrap().to_string_lossy();
        assert_eq!(
            code,
            Some(0),
            "{name} failed:\n--- stdout\n{stdout}\n--- stderr\n{stderr}"
        );
        assert!(!stdout.trim().is_empty(), "{name} printed nothing");
    }
}

fn run_script(path: &Path, base: &str, token: &str) -> (Option<i32>, String, String) {
    let mut child = Command::new(path)
        .env("FECHNER_URL", base)
        .env("FECHNER_ADMIN_TOKEN", token)
        .env_remove("LIBRARY")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("run {}: {e}", path.display()));
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let out_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = out.read_to_string(&mut s);
        s
    });
    let err_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let deadline = Instant::now() + SCRIPT_TIMEOUT;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break Some(status);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stdout = out_reader.join().unwrap();
    let mut stderr = err_reader.join().unwrap();
    if status.is_none() {
        stderr.push_str(&format!("\n(killed after {SCRIPT_TIMEOUT:?})"));
    }
    (status.and_then(|s| s.code()), stdout, stderr)
}

/// Polls `/readyz` until it answers 200 (503 before, as documented).
async fn wait_ready(api: &Api) {
    let deadline = Instant::now() + STARTUP;
    loop {
        let resp = api
            .http
            .get(format!("{}/readyz", api.base))
            .send()
            .await
            .expect("GET /readyz");
        match resp.status().as_u16() {
            200 => break,
            503 if Instant::now() < deadline => tokio::time::sleep(Duration::from_millis(50)).await,
            s => panic!("GET /readyz answered {s}"),
        }
    }
    let ready = api.get("/readyz", &[]).expect(200).await;
    assert_eq!(ready.json, json!({"status": "ready", "libraries": 1}));
}

/// Every operation of the document, with its success and error statuses, against the real
/// server; every body validates against the document.
#[tokio::test(flavor = "multi_thread")]
async fn contract() {
    let server = Server::start(None);
    let api = Api::new(&server.base, document());
    wait_ready(&api).await;

    health(&api).await;
    let summary = libraries(&api).await;
    decide(&api, &summary).await;
    batch(&api, &summary).await;
    timeline(&api, &summary).await;
    episodes(&api, &summary).await;
    rollout(&api, &summary).await;
    heads(&api).await;
    generic_errors(&api).await;

    // Model libraries: a second server on tests/data/models.
    let models_server =
        crate::support::binary::Serve::new(&root().join("tests/data/models")).start();
    let models = Api::new(&models_server.base, document());
    model_libraries(&models).await;
    api.covered.lock().unwrap().extend(models.covered());

    // Admin routes are disabled without a token (404), and need the right one.
    api.call(Method::POST, "/admin/reload", &[])
        .expect(404)
        .await;
    let admin_server = Server::start(Some("s3cret"));
    let admin = Api::new(&admin_server.base, document());
    wait_ready(&admin).await;
    admin
        .call(Method::POST, "/admin/reload", &[])
        .expect(401)
        .await;
    admin
        .call(Method::POST, "/admin/reload", &[])
        .header("authorization", "Bearer wrong")
        .expect(401)
        .await;
    let reloaded = admin
        .call(Method::POST, "/admin/reload", &[])
        .header("authorization", "Bearer s3cret")
        .expect(200)
        .await;
    assert!(reloaded.json["libraries"]
        .as_array()
        .unwrap()
        .iter()
        .any(|l| l == LIB));
    admin
        .post(
            "/v1/libraries/{id}/decide",
            &[LIB],
            json!({"state": "0,0", "discount": horizon(20)}),
        )
        .expect(200)
        .await;
    api.covered.lock().unwrap().extend(admin.covered());

    metrics(&api).await;
    transitions(&api).await;

    let covered = api.covered();
    let missed: Vec<_> = operations().difference(&covered).cloned().collect();
    assert!(missed.is_empty(), "operations not exercised: {missed:?}");
}

/// Transitions: 404 without `--learn`; with it 401 without the token, 422 for
/// a bad item, 200 with the sequence, and the version in the summary and
/// decisions that follow.
async fn transitions(api: &Api) {
    let batch = json!({"transitions": [
        {"s": "0,0", "a": "right", "r": 0.0, "s2": "0,1", "done": false},
        {"s": "0,1", "a": 3, "r": 0.0, "s2": "0,2", "done": false, "prob": 0.25},
    ]});
    api.post("/v1/libraries/{id}/transitions", &[LIB], batch.clone())
        .expect(404)
        .await;
    let data = tempfile::tempdir().unwrap();
    let server = crate::support::binary::Serve::builtin()
        .args([
            "--learn",
            "--learn-token",
            "tok",
            "--publish-every",
            "2",
            "--publish-interval",
            "0",
            "--data-dir",
        ])
        .args([data.path().as_os_str()])
        .start();
    let learn = Api::new(&server.base, document());
    wait_ready(&learn).await;
    learn
        .post("/v1/libraries/{id}/transitions", &[LIB], batch.clone())
        .expect(401)
        .await;
    learn
        .post(
            "/v1/libraries/{id}/transitions",
            &[LIB],
            json!({"transitions": [{"s": "0,0", "a": "fly", "r": 0, "s2": "0,1", "done": false}]}),
        )
        .header("authorization", "Bearer tok")
        .expect(422)
        .await;
    let ok = learn
        .post("/v1/libraries/{id}/transitions", &[LIB], batch)
        .header("authorization", "Bearer tok")
        .header("idempotency-key", "contract-1")
        .expect(200)
        .await;
    assert_eq!(ok.json, json!({"accepted": 2, "sequence": 2}));
    let deadline = Instant::now() + STARTUP;
    loop {
        let s = learn.get("/v1/libraries/{id}", &[LIB]).expect(200).await;
        if s.json["version"] == 1 {
            assert_eq!(s.json["learning"]["transitions_applied"], 2);
            break;
        }
        assert!(Instant::now() < deadline, "no version 1: {}", s.json);
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let d = learn
        .post(
            "/v1/libraries/{id}/decide",
            &[LIB],
            json!({"state": "0,0", "discount": horizon(20)}),
        )
        .expect(200)
        .await;
    assert_eq!(d.json["version"], 1);
    api.covered.lock().unwrap().extend(learn.covered());
}

/// Value heads sent inline: `POST /v1/weights`, `/v1/decide`, `/v1/decide/batch`.
async fn heads(api: &Api) {
    let gammas = json!([0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 0.999]);
    let spec = horizon(10);
    let w = api
        .post(
            "/v1/weights",
            &[],
            json!({"gammas": gammas, "discount": spec, "precision": 1e-4}),
        )
        .expect(200)
        .await;
    assert_eq!(w.json["coefficients"].as_array().map(Vec::len), Some(8));
    api.post(
        "/v1/weights",
        &[],
        json!({"gammas": gammas, "discount": spec}),
    )
    .invalid_by_schema()
    .expect(422)
    .await;
    let rows = json!([
        [1, 1, 1, 1, 1, 1, 1, 1],
        [0, 0, 0.1, 0.2, 0.6, 1.2, 2.5, 2.9]
    ]);
    let d = api
        .post(
            "/v1/decide",
            &[],
            json!({"gammas": gammas, "discount": spec, "precision": 1e-4, "values": rows, "names": ["a", "b"], "id": 3}),
        )
        .expect(200)
        .await;
    assert_eq!(d.json["id"], 3);
    api.post(
        "/v1/decide",
        &[],
        json!({"gammas": gammas, "discount": spec, "precision": 1e-4, "values": [[1, 2]]}),
    )
    .invalid_by_schema()
    .expect(422)
    .await;
    let b = api
        .post(
            "/v1/decide/batch",
            &[],
            json!({"gammas": gammas, "discount": spec, "precision": 1e-4, "values": [rows, [[1, 1, 1, 1, 1, 1, 1, 1, 1]]]}),
        )
        .expect(200)
        .await;
    assert!(b.json["results"][1].get("error").is_some());
    api.post(
        "/v1/decide/batch",
        &[],
        json!({"gammas": gammas, "discount": spec, "precision": 2, "values": [rows]}),
    )
    .invalid_by_schema()
    .expect(422)
    .await;
}

/// A model library's routes, on a server of `tests/data/models`.
async fn model_libraries(api: &Api) {
    let deadline = Instant::now() + STARTUP;
    while api
        .http
        .get(format!("{}/readyz", api.base))
        .send()
        .await
        .map(|r| r.status().as_u16())
        .unwrap_or(0)
        != 200
    {
        assert!(
            Instant::now() < deadline,
            "the model libraries did not load"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let list = api.get("/v1/libraries", &[]).expect(200).await;
    assert_eq!(list.json["libraries"].as_array().map(Vec::len), Some(4));
    api.get("/v1/libraries/{id}", &["mlp"]).expect(200).await;
    let obs = json!([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
    let d = api
        .post(
            "/v1/libraries/{id}/decide",
            &["mlp"],
            json!({"observation": obs, "discount": horizon(20), "id": "x"}),
        )
        .expect(200)
        .await;
    assert!(d.json["index"].is_u64());
    api.post(
        "/v1/libraries/{id}/decide",
        &["mlp"],
        json!({"state": "0,0", "discount": horizon(20)}),
    )
    .expect(422)
    .await;
    api.post(
        "/v1/libraries/{id}/decide/batch",
        &["mlp"],
        json!({"requests": [{"observation": obs, "discount": horizon(20)}, {"observation": [1], "discount": horizon(20)}]}),
    )
    .expect(200)
    .await;
    api.post(
        "/v1/libraries/{id}/timeline",
        &["mlp"],
        json!({"observation": obs, "policy": "p0", "points": 8}),
    )
    .expect(200)
    .await;
    api.post(
        "/v1/libraries/{id}/timeline",
        &["onehot-table"],
        json!({"observation": obs, "policy": "A"}),
    )
    .expect(422)
    .await;
    let ep = api
        .post(
            "/v1/libraries/{id}/episodes",
            &["qheads"],
            json!({"observation": [0.5, -0.5], "discount": horizon(10)}),
        )
        .expect(201)
        .await;
    let id = ep.json["episode"].as_str().unwrap().to_string();
    api.post(
        "/v1/episodes/{id}/step",
        &[&id],
        json!({"observation": [0.4, -0.4]}),
    )
    .expect(200)
    .await;
    api.post(
        "/v1/libraries/{id}/rollout",
        &["mlp"],
        json!({"state": 0, "discount": horizon(20)}),
    )
    .expect(422)
    .await;
}

async fn health(api: &Api) {
    let r = api.get("/healthz", &[]).expect(200).await;
    assert_eq!(r.json, json!({"status": "ok"}));
    api.get("/healthz", &[])
        .header("x-request-id", "client-id-42")
        .expect(200)
        .await;

    // The web page: HTML, with the element that shows the chosen policy.
    let page = api.get("/", &[]).expect(200).await;
    assert!(page.text.starts_with("<!doctype html>"));
    assert!(page.text.contains(r#"id="chosen-policy""#));
    api.call(Method::POST, "/", &[]).expect(405).await;

    let served = api.get("/openapi.json", &[]).expect(200).await;
    assert!(
        json_eq(&served.json, &api.doc),
        "GET /openapi.json differs from api/openapi.yaml converted to JSON"
    );
}

async fn metrics(api: &Api) {
    let r = api.get("/metrics", &[]).expect(200).await;
    assert!(r.headers["content-type"]
        .to_str()
        .unwrap()
        .starts_with("text/plain"));
    let mut samples = 0;
    for line in r.text.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if line.starts_with('#') {
            assert!(
                line.starts_with("# HELP ")
                    || line.starts_with("# TYPE ")
                    || line.starts_with("# EOF"),
                "not a Prometheus comment: {line:?}"
            );
            continue;
        }
        let name_end = line
            .find(['{', ' '])
            .unwrap_or_else(|| panic!("not a sample: {line:?}"));
        let name = &line[..name_end];
        assert!(
            !name.is_empty()
                && name
                    .chars()
                    .next()
                    .is_some_and(|c| c.is_ascii_alphabetic() || c == '_' || c == ':')
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':'),
            "bad metric name in {line:?}"
        );
        let after_labels = if line[name_end..].starts_with('{') {
            &line[line
                .rfind('}')
                .unwrap_or_else(|| panic!("unclosed labels: {line:?}"))
                + 1..]
        } else {
            &line[name_end..]
        };
        let value = after_labels
            .split_whitespace()
            .next()
            .unwrap_or_else(|| panic!("no value: {line:?}"));
        assert!(
            value.parse::<f64>().is_ok() || ["+Inf", "-Inf", "NaN"].contains(&value),
            "bad sample value in {line:?}"
        );
        samples += 1;
    }
    assert!(samples > 0, "no samples in /metrics:\n{}", r.text);
}

/// The library list, and the summary of the built-in library.
async fn libraries(api: &Api) -> Value {
    let list = api.get("/v1/libraries", &[]).expect(200).await;
    let summary = list.json["libraries"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["id"] == LIB)
        .unwrap_or_else(|| panic!("no library {LIB} in {}", list.text))
        .clone();
    let one = api.get("/v1/libraries/{id}", &[LIB]).expect(200).await;
    assert_eq!(one.json, summary);
    assert_eq!(
        summary["actions"],
        json!(["up", "down", "left", "right"]),
        "the gridworld's actions (§4)"
    );
    assert!(
        summary["has_model"].as_bool().unwrap(),
        "the built-in library has a model"
    );
    if summary["timeline_source"] == "exact" {
        assert_eq!(summary["max_k"], 1000, "max_k is 1000 for exact libraries");
    }
    api.get("/v1/libraries/{id}", &["no-such-library"])
        .expect(404)
        .await;

    // The model: the gridworld the library was built from, one map cell per state.
    let model = api
        .get("/v1/libraries/{id}/model", &[LIB])
        .expect(200)
        .await
        .json;
    let map: Vec<String> = strings(&model["gridworld"]["map"]);
    let free = map
        .iter()
        .map(|row| row.chars().filter(|&c| c != '#').count())
        .sum::<usize>();
    assert_eq!(
        json!(free),
        summary["states"],
        "the model's map has one non-wall cell per state"
    );
    let rewards = model["gridworld"]["rewards"].as_object().unwrap();
    let keys: Vec<String> = rewards.keys().cloned().collect();
    assert_eq!(
        keys,
        strings(&summary["policies"]),
        "one goal policy per reward key (§4)"
    );
    api.get("/v1/libraries/{id}/model", &["no-such-library"])
        .expect(404)
        .await;
    api.call(Method::POST, "/v1/libraries/{id}/model", &[LIB])
        .json(json!({}))
        .expect(405)
        .await;
    summary
}

async fn decide(api: &Api, summary: &Value) {
    let policies = strings(&summary["policies"]);
    let exact = summary["timeline_source"] == "exact";
    let path = "/v1/libraries/{id}/decide";
    let decide = |body: Value| api.post(path, &[LIB], body);

    let d = decide(json!({"state": "0,0", "discount": horizon(20)}))
        .expect(200)
        .await
        .json;
    assert_eq!(d["state"], "0,0");
    assert!(
        json_eq(&d["k"], &summary["default_k"]),
        "k defaults to the library's: {d}"
    );
    assert!(d.get("id").is_none(), "no id was sent, none is echoed: {d}");
    check_decision(&d, &policies, None);

    // A state index is the same state: "0,0" is the first cell in row-major order.
    let by_index = decide(json!({"state": 0, "discount": horizon(20)}))
        .expect(200)
        .await
        .json;
    assert_close(&by_index, &d, "state 0 and state \"0,0\"");

    // k, subsets and ids.
    let k1 = decide(json!({"state": "0,0", "discount": horizon(20), "k": 1}))
        .expect(200)
        .await
        .json;
    assert_eq!(k1["k"], 1);
    check_decision(&k1, &policies, None);
    let max_k = summary["max_k"].as_u64().unwrap();
    let kmax = decide(json!({"state": "0,0", "discount": horizon(20), "k": max_k}))
        .expect(200)
        .await
        .json;
    assert_eq!(kmax["k"], max_k);
    if exact {
        let e = decide(json!({"state": "0,0", "discount": horizon(20), "k": "exact"}))
            .expect(200)
            .await
            .json;
        assert_eq!(e["k"], "exact");
        check_decision(&e, &policies, None);
    } else {
        decide(json!({"state": "0,0", "discount": horizon(20), "k": "exact"}))
            .expect(422)
            .await;
    }
    if policies.len() >= 2 {
        let (first, last) = (policies[0].as_str(), policies[policies.len() - 1].as_str());
        let sub = decide(json!({"state": "0,0", "discount": horizon(20), "policies": [last, first], "id": {"n": [1, "x"]}}))
            .expect(200)
            .await
            .json;
        check_decision(&sub, &policies, Some(&[first, last]));
        assert_eq!(sub["id"], json!({"n": [1, "x"]}), "the id is echoed");
    }

    // Every kind of spec (§3).
    let kinds = [
        json!({"kind": "exponential", "gamma": 0.95}),
        json!({"kind": "exponential", "gamma": 0.9, "deadline": 12.5}),
        json!({"kind": "hyperbolic", "rate": 0.2}),
        json!({"kind": "hyperbolic", "rate": 0.2, "power": 2.0, "deadline": 30}),
        json!({"kind": "horizon", "steps": 40, "deadline": 10}),
        json!({"kind": "window", "from": 10, "to": 50}),
        json!({"kind": "window", "from": 0, "to": null}),
        json!({"kind": "window", "from": 5}),
        json!({"kind": "piecewise", "points": [[0, 1], [10, 1], [20, 0]]}),
        json!({"kind": "piecewise", "points": [[3, 0.5]]}),
        json!({"kind": "mixture", "terms": [
            {"weight": 0.7, "discount": {"kind": "exponential", "gamma": 0.95}},
            {"weight": 0.3, "discount": {"kind": "mixture", "terms": [{"weight": 1, "discount": horizon(10)}]}}
        ]}),
    ];
    for spec in kinds {
        let d = decide(json!({"state": "0,0", "discount": spec, "k": 10}))
            .expect(200)
            .await
            .json;
        check_decision(&d, &policies, None);
    }
    // T = 0: every value is 0 (§3).
    let zero = decide(json!({"state": "0,0", "discount": horizon(0)}))
        .expect(200)
        .await
        .json;
    assert!(
        zero["values"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| v["value"].as_f64() == Some(0.0)),
        "{zero}"
    );
    check_decision(&zero, &policies, None);

    // 422s that the document's schemas also refuse.
    let refused_by_schema = [
        json!({"state": "0,0", "discount": {"kind": "exponential", "gamma": 1.5}}),
        json!({"state": "0,0", "discount": {"kind": "exponential", "gamma": 1.0}}),
        json!({"state": "0,0", "discount": {"kind": "exponential", "gamma": 0}}),
        json!({"state": "0,0", "discount": {"kind": "exponential", "gamma": 0.9, "extra": 1}}),
        json!({"state": "0,0", "discount": {"kind": "sigmoid", "steps": 3}}),
        json!({"state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0}}),
        json!({"state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0.2, "power": -1}}),
        json!({"state": "0,0", "discount": {"kind": "horizon", "steps": -1}}),
        json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 2.5}}),
        json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 20, "deadline": -1}}),
        json!({"state": "0,0", "discount": {"kind": "window", "from": -1, "to": 5}}),
        json!({"state": "0,0", "discount": {"kind": "piecewise", "points": [[0, -1], [5, 1]]}}),
        json!({"state": "0,0", "discount": {"kind": "mixture", "terms": []}}),
        json!({"state": "0,0", "discount": {"kind": "mixture", "terms": vec![json!({"weight": 1, "discount": horizon(1)}); 17]}}),
        json!({"state": "0,0", "discount": {"kind": "mixture", "terms": [{"weight": -0.5, "discount": horizon(1)}]}}),
        json!({"state": "0,0", "discount": horizon(20), "k": 0}),
        json!({"state": "0,0", "discount": horizon(20), "k": 1001}),
        json!({"state": "0,0", "discount": horizon(20), "k": "Exact"}),
        json!({"state": "0,0"}),
        json!({"state": true, "discount": horizon(20)}),
        json!({"discount": horizon(20)}),
    ];
    for body in refused_by_schema {
        let r = decide(body).invalid_by_schema().expect(422).await;
        assert_eq!(r.json["status"], 422);
    }
    // 422s that only the library can tell.
    let refused_by_library = [
        json!({"state": "no-such-state", "discount": horizon(20)}),
        json!({"state": 1_000_000, "discount": horizon(20)}),
        json!({"state": "0,0", "discount": horizon(20), "policies": ["no-such-policy"]}),
        json!({"state": "0,0", "discount": {"kind": "window", "from": 50, "to": 10}}),
        json!({"state": "0,0", "discount": {"kind": "piecewise", "points": [[10, 1], [5, 0]]}}),
    ];
    for body in refused_by_library {
        decide(body).expect(422).await;
    }

    // Unknown library, bad JSON, wrong content type, too large, wrong method.
    api.post(
        path,
        &["no-such-library"],
        json!({"state": "0,0", "discount": horizon(20)}),
    )
    .expect(404)
    .await;
    api.call(Method::POST, path, &[LIB])
        .raw(Some("application/json"), r#"{"state": "0,0", "discount": "#)
        .expect(400)
        .await;
    for ct in [Some("text/plain"), None] {
        let r = api
            .call(Method::POST, path, &[LIB])
            .raw(
                ct,
                r#"{"state": "0,0", "discount": {"kind": "horizon", "steps": 20}}"#,
            )
            .expect(415)
            .await;
        let detail = r.json["detail"].as_str().unwrap().to_ascii_lowercase();
        assert!(
            detail.contains("content-type") || detail.contains("--json"),
            "415 detail says how to fix it: {detail}"
        );
    }
    let padding = "x".repeat(1024 * 1024);
    let big = format!(
        r#"{{"state": "0,0", "discount": {{"kind": "horizon", "steps": 20}}, "id": "{padding}"}}"#
    );
    api.call(Method::POST, path, &[LIB])
        .raw(Some("application/json"), big)
        .expect(413)
        .await;
    api.get(path, &[LIB]).expect(405).await;
}

async fn batch(api: &Api, summary: &Value) {
    let policies = strings(&summary["policies"]);
    let path = "/v1/libraries/{id}/decide/batch";
    let body = json!({"requests": [
        {"id": 1, "state": "0,0", "discount": horizon(20)},
        {"state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0.2}, "k": 50},
        {"id": "three", "state": "0,0", "discount": {"kind": "exponential", "gamma": 1.5}},
        {"state": "no-such-state", "discount": horizon(20)},
    ]});
    // An item with a spec out of range fails alone (the batch is not a 422).
    let r = api
        .post(path, &[LIB], body)
        .invalid_by_schema()
        .expect(200)
        .await
        .json;
    let results = r["results"].as_array().unwrap();
    assert_eq!(results.len(), 4, "one result per request");
    assert_eq!(results[0]["id"], 1);
    check_decision(&results[0], &policies, None);
    assert!(results[1].get("id").is_none() && results[1]["k"] == 50);
    assert_eq!(results[2]["id"], "three", "a failing item carries its id");
    assert_eq!(results[2]["error"]["status"], 422);
    assert!(results[3].get("id").is_none());
    assert_eq!(results[3]["error"]["status"], 422);
    let single = api
        .post(
            "/v1/libraries/{id}/decide",
            &[LIB],
            json!({"state": "0,0", "discount": horizon(20)}),
        )
        .expect(200)
        .await
        .json;
    let mut first = results[0].clone();
    first.as_object_mut().unwrap().remove("id");
    assert_close(&first, &single, "a batch item and the same single decision");

    // 10 000 items, above the 1 MiB single-request limit, are accepted; 10 001 are not.
    let id = "i".repeat(120);
    let item = json!({"id": id, "state": "0,0", "discount": horizon(20), "policies": policies});
    let full = json!({"requests": vec![item.clone(); 10_000]});
    assert!(serde_json::to_vec(&full).unwrap().len() > 1024 * 1024);
    let r = api.post(path, &[LIB], full).expect(200).await.json;
    assert_eq!(r["results"].as_array().unwrap().len(), 10_000);
    let small = json!({"state": "0,0", "discount": horizon(20)});
    api.post(
        path,
        &[LIB],
        json!({"requests": vec![small.clone(); 10_001]}),
    )
    .invalid_by_schema()
    .expect(422)
    .await;

    api.post(
        path,
        &["no-such-library"],
        json!({"requests": [small.clone()]}),
    )
    .expect(404)
    .await;
    api.call(Method::POST, path, &[LIB])
        .raw(Some("application/json"), "{\"requests\": [")
        .expect(400)
        .await;
    api.call(Method::POST, path, &[LIB])
        .raw(Some("text/plain"), json!({"requests": [small]}).to_string())
        .expect(415)
        .await;
    api.get(path, &[LIB]).expect(405).await;
}

async fn timeline(api: &Api, summary: &Value) {
    let path = "/v1/libraries/{id}/timeline";
    let policy = summary["policies"][0].as_str().unwrap();
    let h = summary["horizon"].as_f64().unwrap();
    let get = |q: &[(&str, &str)]| api.get(path, &[LIB]).query(q);

    let t = get(&[("state", "0,0"), ("policy", policy)])
        .expect(200)
        .await
        .json;
    assert_eq!(
        (t["state"].as_str(), t["policy"].as_str()),
        (Some("0,0"), Some(policy))
    );
    assert!(json_eq(&t["k"], &summary["default_k"]));
    let tau: Vec<f64> = t["tau"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(tau.len(), 64, "points defaults to 64");
    assert_eq!(t["g"].as_array().unwrap().len(), 64);
    assert!(
        (tau[0] - 1.0).abs() < 1e-9 && (tau[63] - h).abs() < 1e-9 * h,
        "τ* runs from 1 to H: {tau:?}"
    );
    for (i, x) in tau.iter().enumerate() {
        let expected = h.powf(i as f64 / 63.0);
        assert!(
            (x - expected).abs() <= 1e-9 * expected,
            "τ*_{i} = H^(i/(N−1)): {x} vs {expected}"
        );
    }

    let t = get(&[
        ("state", "0"),
        ("policy", policy),
        ("k", "5"),
        ("points", "2"),
    ])
    .expect(200)
    .await
    .json;
    assert_eq!(t["state"], "0,0", "a state index is accepted");
    assert_eq!(t["k"], 5);
    assert_eq!(t["tau"].as_array().unwrap().len(), 2);
    get(&[("state", "0,0"), ("policy", policy), ("points", "4096")])
        .expect(200)
        .await;

    if summary["timeline_source"] == "exact" {
        let t = get(&[
            ("state", "0,0"),
            ("policy", policy),
            ("k", "exact"),
            ("points", "7"),
        ])
        .expect(200)
        .await
        .json;
        assert_eq!(t["k"], "exact");
        let tau = t["tau"].as_array().unwrap();
        assert_eq!(
            tau.len() as f64,
            h,
            "k=exact gives τ = 1..H, points ignored"
        );
        assert!(tau
            .iter()
            .enumerate()
            .all(|(i, x)| x.as_f64() == Some(i as f64 + 1.0)));
        assert_eq!(t["g"].as_array().unwrap().len(), tau.len());
    } else {
        get(&[("state", "0,0"), ("policy", policy), ("k", "exact")])
            .expect(422)
            .await;
    }

    for q in [
        [("state", "0,0"), ("policy", policy), ("points", "1")],
        [("state", "0,0"), ("policy", policy), ("points", "4097")],
        [("state", "0,0"), ("policy", policy), ("k", "0")],
        [("state", "0,0"), ("policy", policy), ("k", "1001")],
        [("state", "0,0"), ("policy", "no-such-policy"), ("k", "5")],
        [("state", "no-such-state"), ("policy", policy), ("k", "5")],
    ] {
        get(&q).expect(422).await;
    }
    get(&[("state", "0,0"), ("policy", policy), ("points", "many")])
        .expect(400)
        .await;
    api.get(path, &["no-such-library"])
        .query(&[("state", "0,0"), ("policy", policy)])
        .expect(404)
        .await;
    // POST is the form of model libraries (observations): a tabular library refuses it.
    api.call(Method::POST, path, &[LIB])
        .json(json!({}))
        .invalid_by_schema()
        .expect(422)
        .await;
    api.call(Method::DELETE, path, &[LIB]).expect(405).await;
}

async fn episodes(api: &Api, summary: &Value) {
    let policies = strings(&summary["policies"]);
    let create = "/v1/libraries/{id}/episodes";
    let step = "/v1/episodes/{id}/step";
    let end = "/v1/episodes/{id}";
    let direct = |state: &str, steps: u64| {
        api.post(
            "/v1/libraries/{id}/decide",
            &[LIB],
            json!({"state": state, "discount": horizon(steps)}),
        )
        .expect(200)
    };

    let r = api
        .post(
            create,
            &[LIB],
            json!({"state": "0,0", "discount": horizon(20)}),
        )
        .expect(201)
        .await
        .json;
    let id = r["episode"].as_str().unwrap().to_string();
    assert_eq!(r["t"], 0);
    check_decision(&r["decision"], &policies, None);
    assert_close(
        &r["decision"],
        &direct("0,0", 20).await.json,
        "an episode's first decision and decide",
    );

    // The client moves as told; the server shifts the horizon one step per call (§3).
    let mut state = "0,0".to_string();
    let mut decision = r["decision"].clone();
    for t in 1..=2u64 {
        state = moved(&state, &decision["action"]);
        let r = api
            .post(step, &[id.as_str()], json!({"state": state}))
            .expect(200)
            .await
            .json;
        assert_eq!(
            (r["episode"].as_str(), r["t"].as_u64()),
            (Some(id.as_str()), Some(t))
        );
        decision = r["decision"].clone();
        assert_close(
            &decision,
            &direct(&state, 20 - t).await.json,
            "step t under horizon 20 and decide under 20 − t",
        );
    }
    api.post(step, &[id.as_str()], json!({"state": "no-such-state"}))
        .expect(422)
        .await;
    api.post(step, &[id.as_str()], json!({"state": [1]}))
        .invalid_by_schema()
        .expect(422)
        .await;
    refuses_wrong_bodies(api, step, &[id.as_str()], r#"{"state": "0,0"}"#, "{").await;
    api.get(end, &[id.as_str()]).expect(405).await;
    let gone = api
        .call(Method::DELETE, end, &[id.as_str()])
        .expect(204)
        .await;
    assert!(gone.text.is_empty());
    api.post(step, &[id.as_str()], json!({"state": "0,0"}))
        .expect(404)
        .await;
    api.call(Method::DELETE, end, &[id.as_str()])
        .expect(404)
        .await;
    api.post(step, &["no-such-episode"], json!({"state": "0,0"}))
        .expect(404)
        .await;

    if summary["timeline_source"] == "exact" {
        let r = api
            .post(
                create,
                &[LIB],
                json!({"state": 0, "discount": horizon(20), "k": "exact"}),
            )
            .expect(201)
            .await
            .json;
        assert_eq!(r["decision"]["k"], "exact");
        api.call(Method::DELETE, end, &[r["episode"].as_str().unwrap()])
            .expect(204)
            .await;
    }
    api.post(
        create,
        &["no-such-library"],
        json!({"state": "0,0", "discount": horizon(20)}),
    )
    .expect(404)
    .await;
    api.post(
        create,
        &[LIB],
        json!({"state": "0,0", "discount": {"kind": "horizon", "steps": -3}}),
    )
    .invalid_by_schema()
    .expect(422)
    .await;
    api.post(
        create,
        &[LIB],
        json!({"state": "no-such-state", "discount": horizon(20)}),
    )
    .expect(422)
    .await;
    refuses_wrong_bodies(api, create, &[LIB], "{}", "[").await;
    api.get(create, &[LIB]).expect(405).await;
}

/// POST `template` refuses `body` sent as text/plain (415) and the malformed
/// JSON `malformed` (400).
async fn refuses_wrong_bodies(
    api: &Api,
    template: &'static str,
    params: &[&str],
    body: &'static str,
    malformed: &'static str,
) {
    api.call(Method::POST, template, params)
        .raw(Some("text/plain"), body)
        .expect(415)
        .await;
    api.call(Method::POST, template, params)
        .raw(Some("application/json"), malformed)
        .expect(400)
        .await;
}

async fn rollout(api: &Api, summary: &Value) {
    let policies = strings(&summary["policies"]);
    let actions = strings(&summary["actions"]);
    let path = "/v1/libraries/{id}/rollout";
    let body = json!({"state": "0,0", "discount": horizon(20), "seed": 7});

    let r = api.post(path, &[LIB], body.clone()).expect(200).await.json;
    let steps = r["steps"].as_array().unwrap();
    assert!(
        steps.len() <= 20,
        "max_steps defaults to the horizon's steps: {} steps",
        steps.len()
    );
    let mut total = 0.0;
    for (i, s) in steps.iter().enumerate() {
        assert_eq!(s["t"].as_u64(), Some(i as u64), "steps are numbered from 0");
        assert!(
            policies.contains(&s["policy"].as_str().unwrap().to_string()),
            "{s}"
        );
        assert!(
            actions.contains(&s["action"].as_str().unwrap().to_string()),
            "{s}"
        );
        total += s["reward"].as_f64().unwrap();
    }
    let reported = r["total_reward"].as_f64().unwrap();
    assert!(
        (reported - total).abs() <= 1e-9 * (1.0 + total.abs()),
        "total_reward {reported} is not the sum {total}"
    );
    if let Some(first) = steps.first() {
        assert_eq!(first["state"], "0,0");
        let d = api
            .post(
                "/v1/libraries/{id}/decide",
                &[LIB],
                json!({"state": "0,0", "discount": horizon(20)}),
            )
            .expect(200)
            .await
            .json;
        assert_eq!(
            (&first["policy"], &first["action"]),
            (&d["policy"], &d["action"]),
            "step 0 is the decision at the start"
        );
    }
    let again = api.post(path, &[LIB], body).expect(200).await.json;
    assert_eq!(again, r, "the same seed gives the same run");

    let one = api
        .post(
            path,
            &[LIB],
            json!({"state": 0, "discount": horizon(20), "max_steps": 1}),
        )
        .expect(200)
        .await
        .json;
    assert!(one["steps"].as_array().unwrap().len() <= 1);
    api.post(path, &[LIB], json!({"state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0.2, "deadline": 30}, "k": 50, "max_steps": 1000}))
        .expect(200)
        .await;

    for body in [
        json!({"state": "0,0", "discount": horizon(20), "max_steps": 100_001}),
        json!({"state": "0,0", "discount": horizon(20), "seed": -1}),
        json!({"state": "0,0", "discount": {"kind": "exponential", "gamma": 2}}),
    ] {
        api.post(path, &[LIB], body)
            .invalid_by_schema()
            .expect(422)
            .await;
    }
    api.post(
        path,
        &[LIB],
        json!({"state": "no-such-state", "discount": horizon(20)}),
    )
    .expect(422)
    .await;
    api.post(
        path,
        &["no-such-library"],
        json!({"state": "0,0", "discount": horizon(20)}),
    )
    .expect(404)
    .await;
    refuses_wrong_bodies(api, path, &[LIB], "{}", "{]").await;
    api.get(path, &[LIB]).expect(405).await;
}

/// Unknown paths and wrong methods anywhere answer problems too.
async fn generic_errors(api: &Api) {
    api.get("/no-such-path", &[]).expect(404).await;
    api.get("/v1/no-such-resource", &[])
        .header("x-request-id", "req-404")
        .expect(404)
        .await;
    api.call(Method::DELETE, "/healthz", &[]).expect(405).await;
    api.call(Method::POST, "/v1/libraries", &[])
        .json(json!({}))
        .expect(405)
        .await;
    api.call(Method::DELETE, "/v1/libraries/{id}", &[LIB])
        .expect(405)
        .await;
    api.call(Method::PUT, "/openapi.json", &[])
        .expect(405)
        .await;
}
