//! Operating the service: reloads under load, SIGHUP, request logs and
//! metrics, through a real socket and through the real binary.

use crate::support::binary::{Serve, Server};
use crate::support::{data_file, spawn_app, ADMIN_TOKEN};
use serde_json::{json, Value};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// What a directory holds before one reload, and what that reload must answer.
#[derive(Debug, Clone, Copy)]
enum Contents {
    /// `demo.json` and `laplace.json` as shipped in `tests/data`.
    Plain,
    /// The same two re-serialised pretty-printed, plus a copy of demo as `extra.json`.
    Pretty,
    /// `Plain` plus a file that is not JSON.
    NotJson,
    /// `Plain` with `demo.json` a JSON document that is not a library.
    NotALibrary,
    /// `Plain` plus `demo.safetensors`: two files with the id `demo`.
    TwoStems,
}

impl Contents {
    /// The status of the reload and, for a refusal, a text the detail must name.
    fn expected(self) -> (u16, Option<&'static str>) {
        match self {
            Contents::Plain | Contents::Pretty => (200, None),
            Contents::NotJson => (422, Some("broken.json")),
            Contents::NotALibrary => (422, Some("demo.json")),
            Contents::TwoStems => (422, Some("demo")),
        }
    }
}

fn pretty(name: &str) -> Vec<u8> {
    let bytes = std::fs::read(data_file(name)).expect("read test data");
    let v: Value = serde_json::from_slice(&bytes).expect("test data is JSON");
    serde_json::to_vec_pretty(&v).expect("serialise")
}

/// Empties `dir` and writes `contents` into it.
fn lay_out(dir: &Path, contents: Contents) {
    for entry in std::fs::read_dir(dir).expect("read dir") {
        std::fs::remove_file(entry.expect("entry").path()).expect("remove");
    }
    let copy = |from: &str, to: &str| {
        std::fs::copy(data_file(from), dir.join(to)).expect("copy");
    };
    match contents {
        Contents::Pretty => {
            std::fs::write(dir.join("demo.json"), pretty("server-demo.json")).expect("write");
            std::fs::write(dir.join("laplace.json"), pretty("server-laplace.json")).expect("write");
            copy("server-demo.json", "extra.json");
        }
        _ => {
            copy("server-demo.json", "demo.json");
            copy("server-laplace.json", "laplace.json");
        }
    }
    match contents {
        Contents::NotJson => std::fs::write(dir.join("broken.json"), b"{ not json").expect("write"),
        Contents::NotALibrary => std::fs::write(
            dir.join("demo.json"),
            br#"{"format": "fechner.library/v1", "name": "half a library"}"#,
        )
        .expect("write"),
        Contents::TwoStems => std::fs::write(dir.join("demo.safetensors"), b"").expect("write"),
        _ => {}
    }
}

/// The decide requests the clients send: one per library, by different paths
/// through the code (exact timelines with k = 30; Laplace samples with k = 3).
fn client_requests() -> [(&'static str, Value); 2] {
    [
        (
            "demo",
            json!({"state": "0,0", "discount": {"kind": "hyperbolic", "rate": 0.3, "deadline": 20}, "k": 30}),
        ),
        (
            "laplace",
            json!({"state": "a", "discount": {"kind": "horizon", "steps": 3}, "k": 3}),
        ),
    ]
}

/// Sends `body` to `lib` until `stop`, checking every answer against
/// `reference`; returns how many were sent.
async fn hammer(
    base: String,
    lib: &'static str,
    body: Value,
    reference: String,
    stop: Arc<AtomicBool>,
) -> usize {
    let client = reqwest::Client::new();
    let url = format!("{base}/v1/libraries/{lib}/decide");
    let mut sent = 0;
    while !stop.load(Ordering::Relaxed) {
        let resp = client.post(&url).json(&body).send().await;
        let resp = match resp {
            Ok(r) => r,
            Err(e) => panic!("request {sent} to {lib} lost: {e}"),
        };
        let status = resp.status().as_u16();
        let text = resp.text().await.unwrap_or_default();
        assert_eq!(status, 200, "request {sent} to {lib}: {text}");
        assert_eq!(
            text, reference,
            "request {sent} to {lib}: the answer changed"
        );
        sent += 1;
    }
    sent
}

/// Ten reloads (alternating between two directory contents that give the same
/// answers, with three invalid ones between) while four clients decide
/// continuously: every request answers 200 with the reference bytes, valid
/// reloads answer 200 and invalid ones 422 naming the file, and the counters
/// agree.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reloads_under_load_lose_nothing() {
    let app = spawn_app().await;
    let mut references = Vec::new();
    for (lib, body) in client_requests() {
        let r = app.decide(lib, body.clone()).await;
        assert_eq!(r.status, 200, "{}", r.text);
        references.push((lib, body, r.text));
    }

    let stop = Arc::new(AtomicBool::new(false));
    let clients: Vec<_> = (0..4)
        .map(|i| {
            let (lib, body, reference) = references[i % references.len()].clone();
            tokio::spawn(hammer(
                app.base.clone(),
                lib,
                body,
                reference,
                Arc::clone(&stop),
            ))
        })
        .collect();

    use Contents::*;
    let plan = [
        Plain,
        Pretty,
        NotJson,
        Plain,
        Pretty,
        NotALibrary,
        Plain,
        TwoStems,
        Pretty,
        Plain,
    ];
    for (i, contents) in plan.into_iter().enumerate() {
        tokio::time::sleep(Duration::from_millis(30)).await;
        lay_out(app.dir.path(), contents);
        let r = app.reload(Some(ADMIN_TOKEN)).await;
        let (status, names) = contents.expected();
        assert_eq!(r.status, status, "reload {i} ({contents:?}): {}", r.text);
        match names {
            Some(file) => {
                let p = r.problem(422);
                let detail = p["detail"].as_str().unwrap_or("");
                assert!(detail.contains(file), "reload {i} ({contents:?}): {detail}");
            }
            None => {
                let ids = r.json()["libraries"].clone();
                let want = match contents {
                    Pretty => json!(["demo", "extra", "laplace"]),
                    _ => json!(["demo", "laplace"]),
                };
                assert_eq!(ids, want, "reload {i} ({contents:?})");
            }
        }
    }
    tokio::time::sleep(Duration::from_millis(30)).await;
    stop.store(true, Ordering::Relaxed);

    let mut total = 0;
    for c in clients {
        let sent = c.await.expect("a client failed");
        assert!(sent > 0, "a client sent nothing");
        total += sent;
    }
    eprintln!("reloads under load: {total} decisions across 10 reloads, none lost or changed");

    let text = app.get("/metrics").await.text;
    for needle in [
        "fechner_reloads_total{trigger=\"http\",result=\"ok\"} 7",
        "fechner_reloads_total{trigger=\"http\",result=\"failed\"} 3",
        "fechner_requests_total{route=\"/admin/reload\",status=\"200\"} 7",
        "fechner_requests_total{route=\"/admin/reload\",status=\"422\"} 3",
        "fechner_last_reload_successful 1",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in\n{text}");
    }
}

/// After traffic that includes a refused reload, `/metrics` reports requests
/// and latency by route and status, decisions by library and policy, cache
/// hits and misses, live episodes, reloads by result and errors by kind.
#[tokio::test]
async fn metrics_after_traffic_and_a_failed_reload() {
    let app = spawn_app().await;
    let body = json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "k": "exact"});
    app.decide("demo", body.clone()).await;
    app.decide("demo", body).await;
    let r = app
        .post(
            "/v1/libraries/demo/episodes",
            &json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 4}}),
        )
        .await;
    assert_eq!(r.status, 201, "{}", r.text);
    std::fs::write(app.dir.path().join("broken.json"), b"[]").expect("write");
    app.reload(Some(ADMIN_TOKEN)).await.problem(422);
    app.reload(Some("wrong")).await.problem(401);
    let text = app.get("/metrics").await.text;
    let route = "/v1/libraries/{id}/decide";
    for needle in [
        format!("fechner_requests_total{{route=\"{route}\",status=\"200\"}} 2"),
        format!("fechner_request_duration_seconds_bucket{{route=\"{route}\",status=\"200\",le=\"+Inf\"}} 2"),
        format!("fechner_request_duration_seconds_count{{route=\"{route}\",status=\"200\"}} 2"),
        format!("fechner_request_duration_seconds_sum{{route=\"{route}\",status=\"200\"}} "),
        "fechner_requests_total{route=\"/admin/reload\",status=\"422\"} 1".into(),
        "fechner_requests_total{route=\"/admin/reload\",status=\"401\"} 1".into(),
        "fechner_request_duration_seconds_count{route=\"/admin/reload\",status=\"422\"} 1".into(),
        "fechner_decisions_total{library=\"demo\",policy=\"B\"} 2".into(),
        "fechner_weight_cache_hits_total ".into(),
        "fechner_weight_cache_misses_total ".into(),
        "fechner_live_episodes 1".into(),
        "fechner_reloads_total{trigger=\"http\",result=\"ok\"} 0".into(),
        "fechner_reloads_total{trigger=\"http\",result=\"failed\"} 1".into(),
        "fechner_reloads_total{trigger=\"signal\",result=\"failed\"} 0".into(),
        "fechner_last_reload_successful 0".into(),
        "fechner_errors_total{kind=\"reload-failed\"} 1".into(),
        "fechner_errors_total{kind=\"unauthorized\"} 1".into(),
        "# TYPE fechner_reloads_total counter".into(),
        "# TYPE fechner_request_duration_seconds histogram".into(),
    ] {
        assert!(text.contains(&needle), "missing {needle:?} in\n{text}");
    }
    // Every sample line is `name{labels} number` or `name number`.
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let value = line.rsplit(' ').next().unwrap_or("");
        assert!(value.parse::<f64>().is_ok(), "bad sample line {line:?}");
    }
}

// ---- the binary ----

/// `fechner serve` on `dir` with JSON logs at info, on a free port.
fn spawn_serve(dir: &Path) -> JsonLogs {
    let mut server = JsonLogs(Serve::new(dir).json_logs().start());
    server.wait_for(|v| {
        v["fields"]["message"]
            .as_str()
            .is_some_and(|m| m.starts_with("listening on "))
    });
    server
}

/// A running `fechner serve` whose every log line must be one JSON object.
struct JsonLogs(Server);

/// One log line as JSON, or a failure naming it.
fn json_line(line: &str) -> Value {
    match serde_json::from_str(line) {
        Ok(v @ Value::Object(_)) => v,
        _ => panic!("a log line that is not one JSON object: {line:?}"),
    }
}

impl JsonLogs {
    /// The first log line from now on that `pred` accepts (every line must be
    /// one JSON object); fails after 10 s.
    fn wait_for(&mut self, pred: impl Fn(&Value) -> bool) -> Value {
        let line = self
            .0
            .next_line(
                Duration::from_secs(10),
                |l| {
                    json_line(l);
                },
                |l| pred(&json_line(l)),
            )
            .unwrap_or_else(|| panic!("no such log line; seen:\n{}", self.0.output()));
        json_line(&line)
    }

    /// Sends `signal` (`HUP`, `TERM`).
    fn signal(&self, signal: &str) {
        self.0.signal(signal);
    }

    /// SIGTERM, then the exit status; every line logged must be JSON.
    fn stop(self) -> Option<i32> {
        self.stop_and_check(|_| {})
    }

    /// [`JsonLogs::stop`], giving each line logged after now to `check`.
    fn stop_and_check(mut self, check: impl Fn(&Value)) -> Option<i32> {
        self.0.signal("TERM");
        let (code, _) = self.0.wait_exit(Duration::from_secs(10));
        for line in self.0.remaining_lines(Duration::from_secs(5)) {
            check(&json_line(&line));
        }
        code
    }
}

impl std::ops::Deref for JsonLogs {
    type Target = Server;
    fn deref(&self) -> &Server {
        &self.0
    }
}

fn message_is(v: &Value, text: &str) -> bool {
    v["fields"]["message"]
        .as_str()
        .is_some_and(|m| m.starts_with(text))
}

async fn decide_text(client: &reqwest::Client, base: &str, lib: &str, body: &Value) -> String {
    let r = client
        .post(format!("{base}/v1/libraries/{lib}/decide"))
        .json(body)
        .send()
        .await
        .expect("POST");
    assert_eq!(r.status(), 200);
    r.text().await.expect("a body")
}

/// `--log-format json` with `RUST_LOG=info` writes one JSON object per line,
/// and each request logs a line whose fields carry its request id (the
/// client's `x-request-id`), method, route, status and latency.
#[cfg(unix)]
#[tokio::test]
async fn json_logs_carry_the_request_id() {
    let dir = tempfile::tempdir().expect("tempdir");
    lay_out(dir.path(), Contents::Plain);
    let mut server = spawn_serve(dir.path());
    let client = reqwest::Client::new();
    let r = client
        .post(format!("{}/v1/libraries/demo/decide", server.base))
        .header("x-request-id", "trace-me-42")
        .json(&client_requests()[0].1)
        .send()
        .await
        .expect("POST");
    assert_eq!(r.status(), 200);
    let line = server.wait_for(|v| v["fields"]["request_id"] == "trace-me-42");
    assert!(message_is(&line, "answered"), "{line}");
    assert_eq!(line["target"], "fechner::request");
    assert_eq!(line["level"], "INFO");
    let fields = &line["fields"];
    assert_eq!(fields["method"], "POST");
    assert_eq!(fields["route"], "/v1/libraries/{id}/decide");
    assert_eq!(fields["status"], 200);
    assert!(
        fields["latency_ms"].as_f64().is_some_and(|ms| ms >= 0.0),
        "{line}"
    );

    // A made-up id for a request without one, and the unmatched route.
    let r = client
        .get(format!("{}/nowhere", server.base))
        .send()
        .await
        .expect("GET");
    let id = r
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    assert!(!id.is_empty());
    let line = server.wait_for(|v| v["fields"]["request_id"] == id.as_str());
    assert_eq!(line["fields"]["route"], "unmatched");
    assert_eq!(line["fields"]["status"], 404);
    assert_eq!(server.stop(), Some(0));
}

/// A request that times out logs its one line (status 503), and no second
/// line at ERROR: a timeout is the client's to fix, not a fault.
#[cfg(unix)]
#[tokio::test]
async fn a_timeout_logs_one_line() {
    use std::io::Write;
    let dir = tempfile::tempdir().expect("tempdir");
    lay_out(dir.path(), Contents::Plain);
    let mut server = JsonLogs(
        Serve::new(dir.path())
            .json_logs()
            .args(["--request-timeout", "1"])
            .start(),
    );
    // A body that never comes: the request times out.
    let mut s = std::net::TcpStream::connect(&server.addr).expect("connect");
    let head = "POST /v1/libraries/demo/decide HTTP/1.1\r\nhost: x\r\nx-request-id: slow-1\r\ncontent-type: application/json\r\ncontent-length: 50\r\n\r\n{";
    s.write_all(head.as_bytes()).expect("write");
    let line = server.wait_for(|v| v["fields"]["request_id"] == "slow-1");
    assert_eq!(line["fields"]["status"], 503, "{line}");
    assert_eq!(line["level"], "INFO", "{line}");
    drop(s);
    let code = server.stop_and_check(|v| {
        assert_ne!(v["level"], "ERROR", "a line at ERROR: {v}");
    });
    assert_eq!(code, Some(0));
}

/// SIGHUP through the real binary: a directory with a bad file is refused,
/// logged with the file and the problem, and the old set keeps answering the
/// same; a valid directory is swapped in and logged with its ids.
#[cfg(unix)]
#[tokio::test]
async fn sighup_reloads_or_keeps() {
    let dir = tempfile::tempdir().expect("tempdir");
    lay_out(dir.path(), Contents::Plain);
    let mut server = spawn_serve(dir.path());
    let client = reqwest::Client::new();
    let (lib, body) = client_requests()[0].clone();
    let reference = decide_text(&client, &server.base, lib, &body).await;

    lay_out(dir.path(), Contents::NotJson);
    server.signal("HUP");
    let refused = server.wait_for(|v| message_is(v, "reload refused"));
    assert_eq!(refused["level"], "WARN");
    let fields = &refused["fields"];
    assert_eq!(fields["trigger"], "signal");
    assert!(
        fields["file"]
            .as_str()
            .is_some_and(|f| f.ends_with("broken.json")),
        "{refused}"
    );
    assert!(
        fields["problem"].as_str().is_some_and(|p| !p.is_empty()),
        "{refused}"
    );
    assert_eq!(
        decide_text(&client, &server.base, lib, &body).await,
        reference
    );

    lay_out(dir.path(), Contents::Pretty);
    server.signal("HUP");
    let reloaded = server.wait_for(|v| message_is(v, "libraries reloaded"));
    assert_eq!(reloaded["fields"]["trigger"], "signal");
    let ids = reloaded["fields"]["libraries"].as_str().unwrap_or("");
    assert!(ids.contains("extra"), "{reloaded}");
    assert_eq!(
        decide_text(&client, &server.base, lib, &body).await,
        reference
    );
    assert_eq!(
        decide_text(&client, &server.base, "extra", &body).await,
        reference
    );
    let metrics = client
        .get(format!("{}/metrics", server.base))
        .send()
        .await
        .expect("GET")
        .text()
        .await
        .expect("a body");
    for needle in [
        "fechner_reloads_total{trigger=\"signal\",result=\"ok\"} 1",
        "fechner_reloads_total{trigger=\"signal\",result=\"failed\"} 1",
    ] {
        assert!(metrics.contains(needle), "missing {needle:?} in\n{metrics}");
    }
    assert_eq!(server.stop(), Some(0));
}

/// A spec shifted by t steps, as the client computes it.
type Shift = fn(u32) -> Value;

/// An episode kept client-side (what `Running at scale` in the README
/// describes): at step t a plain decide with the spec shifted by t — horizon
/// steps T − t, deadline D − t, window bounds max(a − t, 0) and b − t, the
/// shape unchanged — answers exactly what the server-side episode's step does.
#[tokio::test]
async fn a_client_side_episode_matches_the_server_side_one() {
    let app = spawn_app().await;
    let path = ["0,0", "0,1", "0,2", "1,2", "2,2", "2,3"];
    let cases: [(Value, Shift); 3] = [
        (
            json!({"kind": "horizon", "steps": 8}),
            |t| json!({"kind": "horizon", "steps": 8u32.saturating_sub(t)}),
        ),
        (
            json!({"kind": "hyperbolic", "rate": 0.3, "deadline": 20}),
            |t| json!({"kind": "hyperbolic", "rate": 0.3, "deadline": 20 - t}),
        ),
        (
            json!({"kind": "window", "from": 3, "to": 9}),
            |t| json!({"kind": "window", "from": 3u32.saturating_sub(t), "to": 9 - t}),
        ),
    ];
    for (discount, shifted) in cases {
        for k in [json!(30), json!("exact")] {
            let start = app
                .post(
                    "/v1/libraries/demo/episodes",
                    &json!({"state": path[0], "discount": discount, "k": k}),
                )
                .await;
            assert_eq!(start.status, 201, "{}", start.text);
            let id = start.json()["episode"].as_str().unwrap_or("").to_string();
            let plain = app
                .decide(
                    "demo",
                    json!({"state": path[0], "discount": discount, "k": k}),
                )
                .await;
            assert_eq!(start.json()["decision"], plain.json(), "{discount} t = 0");
            for (t, state) in (1u32..).zip(&path[1..]) {
                let stepped = app
                    .post(&format!("/v1/episodes/{id}/step"), &json!({"state": state}))
                    .await;
                assert_eq!(stepped.status, 200, "{}", stepped.text);
                assert_eq!(stepped.json()["t"], t);
                let plain = app
                    .decide(
                        "demo",
                        json!({"state": state, "discount": shifted(t), "k": k}),
                    )
                    .await;
                assert_eq!(plain.status, 200, "{}", plain.text);
                assert_eq!(
                    stepped.json()["decision"],
                    plain.json(),
                    "{discount} k = {k} t = {t}"
                );
            }
        }
    }
}

/// A server whose stderr goes away (a log collector that closed the pipe)
/// keeps answering: a log line that cannot be written is dropped, and
/// neither the request nor the process fails over it.
#[cfg(unix)]
#[tokio::test]
async fn requests_survive_a_closed_stderr() {
    let dir = tempfile::tempdir().expect("tempdir");
    lay_out(dir.path(), Contents::Plain);
    let mut server = Serve::new(dir.path()).close_stderr_after_start().start();
    let addr = server.addr.clone();
    let client = reqwest::Client::new();
    let (lib, body) = client_requests()[0].clone();
    for i in 0..20 {
        let r = client
            .post(format!("http://{addr}/v1/libraries/{lib}/decide"))
            .json(&body)
            .send()
            .await;
        let ok = r.as_ref().map(|r| r.status().as_u16()).ok() == Some(200);
        assert!(ok, "request {i} failed with stderr closed: {r:?}");
    }
    server.signal("TERM");
    let (code, _) = server.wait_exit(Duration::from_secs(10));
    assert_eq!(code, Some(0));
}
