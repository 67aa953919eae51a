//! The service's limits on a real socket: requests in flight, the request
//! timeout, the configured body limits, and the timeline's query.
//!
//! A request is held in flight deterministically by a slow client: the head
//! and part of the body are sent, the rest only when the test says so.

use crate::support::raw;
use crate::support::{spawn_app, spawn_app_with};
use serde_json::{json, Value};
use std::time::{Duration, Instant};
use tokio::net::TcpStream;

const DECIDE: &str = "/v1/libraries/demo/decide";

fn decide_body() -> Vec<u8> {
    serde_json::to_vec(
        &json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "k": "exact"}),
    )
    .expect("JSON")
}

/// A POST whose body is sent only in part: in flight until [`finish`].
struct Held {
    stream: TcpStream,
    rest: Vec<u8>,
}

async fn hold(base: &str, path: &str, body: &[u8]) -> Held {
    let addr = base.trim_start_matches("http://");
    let stream = TcpStream::connect(addr).await.expect("connect");
    let head = format!(
        "POST {path} HTTP/1.1\r\nhost: {addr}\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n",
        body.len()
    );
    let split = body.len() / 2;
    raw::write_all(&stream, head.as_bytes())
        .await
        .expect("write");
    raw::write_all(&stream, &body[..split])
        .await
        .expect("write");
    Held {
        stream,
        rest: body[split..].to_vec(),
    }
}

/// A response read off a raw connection: status, headers (lowercase), body.
#[derive(Debug)]
struct RawReply {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl RawReply {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }
}

/// Reads one response (head, then content-length bytes).
async fn read_reply(stream: &TcpStream) -> RawReply {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&buf[..end]).to_string();
            let mut lines = head.split("\r\n");
            let status = lines
                .next()
                .and_then(|l| l.split(' ').nth(1))
                .and_then(|s| s.parse().ok())
                .expect("a status line");
            let headers: Vec<(String, String)> = lines
                .filter_map(|l| l.split_once(':'))
                .map(|(n, v)| (n.trim().to_ascii_lowercase(), v.trim().to_string()))
                .collect();
            let len: usize = headers
                .iter()
                .find(|(n, _)| n == "content-length")
                .and_then(|(_, v)| v.parse().ok())
                .unwrap_or(0);
            let mut body = buf[end + 4..].to_vec();
            while body.len() < len {
                let n = raw::read_some(stream, &mut chunk).await.expect("read");
                assert!(n > 0, "the connection closed mid-body");
                body.extend_from_slice(&chunk[..n]);
            }
            body.truncate(len);
            return RawReply {
                status,
                headers,
                body,
            };
        }
        let n = raw::read_some(stream, &mut chunk).await.expect("read");
        assert!(n > 0, "the connection closed before a response");
        buf.extend_from_slice(&chunk[..n]);
    }
}

impl Held {
    async fn finish(self) -> RawReply {
        raw::write_all(&self.stream, &self.rest)
            .await
            .expect("write");
        read_reply(&self.stream).await
    }
}

/// Polls `decide` until it is refused as overloaded (the held request has
/// reached its handler); returns that refusal.
async fn until_overloaded(app: &crate::support::TestApp) -> Option<crate::support::Reply> {
    let body: Value = serde_json::from_slice(&decide_body()).expect("JSON");
    for _ in 0..50 {
        let r = app.decide("demo", body.clone()).await;
        if r.status == 503 {
            return Some(r);
        }
        assert_eq!(r.status, 200, "{}", r.text);
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    None
}

/// Holds a decide inside its handler with the only permit, and returns the
/// refusal a second request then gets. A probe that reaches the permit before
/// the held request does makes that one lose the race (it is refused at
/// once), so the hold is retried until it is the one in flight.
async fn hold_the_only_permit(app: &crate::support::TestApp) -> (Held, crate::support::Reply) {
    for _ in 0..20 {
        let held = hold(&app.base, DECIDE, &decide_body()).await;
        tokio::time::sleep(Duration::from_millis(20)).await;
        if let Some(refused) = until_overloaded(app).await {
            return (held, refused);
        }
    }
    panic!("the held request never took the only permit");
}

/// With one request allowed in flight, a second is refused at once with 503,
/// `Retry-After` and a problem naming the limit; probes still answer; once
/// the first finishes (200, whole) the next is served.
#[tokio::test]
async fn concurrency_limit_refuses_past_it() {
    let app = spawn_app_with(|c| c.max_concurrent_requests = 1).await;
    let t = Instant::now();
    let (held, refused) = hold_the_only_permit(&app).await;
    let p = refused.problem(503);
    assert!(t.elapsed() < Duration::from_secs(5), "refused, not queued");
    assert_eq!(p["type"], "https://fechner.dev/problems/overloaded");
    assert!(p["detail"]
        .as_str()
        .is_some_and(|d| d.contains("--max-concurrent-requests")));
    assert_eq!(refused.header("retry-after").as_deref(), Some("1"));
    for probe in ["/healthz", "/readyz", "/metrics", "/openapi.json"] {
        assert_eq!(
            app.get(probe).await.status,
            200,
            "{probe} bypasses the limit"
        );
    }
    let reply = held.finish().await;
    assert_eq!(reply.status, 200);
    let d: Value = serde_json::from_slice(&reply.body).expect("a whole JSON body");
    assert_eq!(d["policy"], "B");
    let after = app
        .decide(
            "demo",
            serde_json::from_slice(&decide_body()).expect("JSON"),
        )
        .await;
    assert_eq!(after.status, 200, "{}", after.text);
    let metrics = app.get("/metrics").await.text;
    assert!(metrics.contains("fechner_errors_total{kind=\"overloaded\"}"));
}

/// The default allows many requests at once: 16 held in flight and one more all succeed.
#[tokio::test]
async fn default_limit_admits_concurrent_requests() {
    let app = spawn_app().await;
    let mut held = Vec::new();
    for _ in 0..16 {
        held.push(hold(&app.base, DECIDE, &decide_body()).await);
    }
    let body: Value = serde_json::from_slice(&decide_body()).expect("JSON");
    let r = app.decide("demo", body).await;
    assert_eq!(r.status, 200, "{}", r.text);
    for h in held {
        assert_eq!(h.finish().await.status, 200);
    }
}

/// A request not answered within the timeout (here: its body never comes)
/// gets 503 soon after the timeout, without `Retry-After` (the same request
/// would time out again), and a detail that says what to change.
#[tokio::test]
async fn request_timeout_is_503() {
    let app = spawn_app_with(|c| c.request_timeout = Duration::from_millis(300)).await;
    let held = hold(&app.base, DECIDE, &decide_body()).await;
    let t = Instant::now();
    let reply = read_reply(&held.stream).await;
    let waited = t.elapsed();
    assert_eq!(reply.status, 503);
    assert!(
        waited >= Duration::from_millis(250) && waited < Duration::from_secs(5),
        "{waited:?}"
    );
    assert_eq!(
        reply.header("content-type"),
        Some("application/problem+json")
    );
    assert_eq!(reply.header("retry-after"), None);
    let p: Value = serde_json::from_slice(&reply.body).expect("a problem");
    assert_eq!(p["type"], "https://fechner.dev/problems/timeout");
    let detail = p["detail"].as_str().unwrap_or("");
    assert!(
        detail.contains("split the batch") && detail.contains("raise the limit"),
        "{detail}"
    );
}

/// Configured body limits hold per route: 413 past the general limit, while
/// a batch of the same size is under its own.
#[tokio::test]
async fn configured_body_limits_are_413() {
    let app = spawn_app_with(|c| {
        c.body_limit = 128;
        c.batch_body_limit = 512;
    })
    .await;
    let pad = "x".repeat(100);
    let body = json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "id": pad});
    let p = app.decide("demo", body.clone()).await.problem(413);
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("128")));
    let batch = app
        .post(
            "/v1/libraries/demo/decide/batch",
            &json!({"requests": [body.clone()]}),
        )
        .await;
    assert_eq!(batch.status, 200, "{}", batch.text);
    let big = json!({"requests": [body.clone(), body.clone(), body.clone(), body]});
    app.post("/v1/libraries/demo/decide/batch", &big)
        .await
        .problem(413);
}

/// The timeline's query: `points` from 2 to 4096 (else 422), ignored for
/// `k=exact`; `state` a label or an index; a repeated or unknown parameter
/// is a 400 that names it.
#[tokio::test]
async fn timeline_query_limits() {
    let app = spawn_app().await;
    let base = "/v1/libraries/demo/timeline";
    for n in [2usize, 4096] {
        let r = app
            .get(&format!("{base}?state=0,0&policy=A&k=3&points={n}"))
            .await;
        assert_eq!(r.status, 200, "{}", r.text);
        assert_eq!(r.json()["tau"].as_array().map(Vec::len), Some(n));
    }
    for n in ["0", "1", "4097", "4294967295"] {
        app.get(&format!("{base}?state=0,0&policy=A&points={n}"))
            .await
            .problem(422);
    }
    for n in ["-1", "4294967296", "2.5", ""] {
        app.get(&format!("{base}?state=0,0&policy=A&points={n}"))
            .await
            .problem(400);
    }
    let exact = app
        .get(&format!("{base}?state=0,0&policy=A&k=exact&points=1"))
        .await;
    assert_eq!(
        exact.status, 200,
        "points are ignored for k=exact: {}",
        exact.text
    );
    let by_index = app.get(&format!("{base}?state=0&policy=A&k=3")).await;
    assert_eq!(by_index.status, 200, "{}", by_index.text);
    assert_eq!(by_index.json()["state"], "0,0");
    for k in ["0", "1001", "-3", "x", ""] {
        app.get(&format!("{base}?state=0,0&policy=A&k={k}"))
            .await
            .problem(422);
    }
    let p = app
        .get(&format!("{base}?state=0,0&policy=A&colour=blue"))
        .await
        .problem(400);
    assert!(p["detail"].as_str().is_some_and(|d| d.contains("colour")));
    app.get(&format!("{base}?state=0,0&policy=A&points=3&points=4"))
        .await
        .problem(400);
}

/// JSON nested deeper than 128 is a 400 (the parser's recursion limit), not
/// a stack overflow; shallower nesting of the wrong shape is a 422.
#[tokio::test]
async fn deep_nesting_is_400() {
    let app = spawn_app().await;
    let deep = format!("{}{}", "[".repeat(200), "]".repeat(200));
    app.post_raw(DECIDE, deep, Some("application/json"))
        .await
        .problem(400);
    let deeper = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    app.post_raw(DECIDE, deeper, Some("application/json"))
        .await
        .problem(400);
    let shallow = format!("{}{}", "[".repeat(100), "]".repeat(100));
    app.post_raw(DECIDE, shallow, Some("application/json"))
        .await
        .problem(422);
}

/// A refusal that leaves the body unread closes the connection and says so;
/// one that read the body keeps the connection open.
#[tokio::test]
async fn unread_bodies_close_the_connection() {
    let app = spawn_app().await;
    let r = app
        .post_raw(DECIDE, decide_body(), Some("text/plain"))
        .await;
    r.problem(415);
    assert_eq!(r.header("connection").as_deref(), Some("close"));
    let r = app
        .decide(
            "demo",
            json!({"state": "nowhere", "discount": {"kind": "horizon", "steps": 1}}),
        )
        .await;
    r.problem(422);
    assert_eq!(r.header("connection"), None);
}

/// A batch whose first item is large (a 10 MB id) and whose other 9 999 are
/// small is answered like any other: the answer's buffer is not sized as
/// 10 000 copies of the first item (which once aborted the process).
#[tokio::test]
async fn a_large_first_batch_item_is_answered() {
    let app = spawn_app().await;
    let big_id = "x".repeat(10_000_000);
    let mut body = format!(
        r#"{{"requests": [{{"state": "0,0", "discount": {{"kind": "horizon", "steps": 6}}, "id": "{big_id}"}}"#
    );
    for _ in 0..9_999 {
        body.push_str(r#", {"state": 0, "discount": {"kind": "horizon", "steps": 6}}"#);
    }
    body.push_str("]}");
    let r = app
        .post_text("/v1/libraries/demo/decide/batch", &body)
        .await;
    assert_eq!(r.status, 200, "{}", &r.text[..r.text.len().min(300)]);
    let results = r.json()["results"].as_array().map_or(0, Vec::len);
    assert_eq!(results, 10_000);
    assert_eq!(app.get("/healthz").await.status, 200);
}

/// A declared `Content-Length` above the limit is answered 413 at once,
/// before any body is read: a client that sends its headers and waits for
/// the answer gets it well before the request timeout.
#[tokio::test]
async fn a_declared_oversize_body_is_413_at_once() {
    let app = spawn_app_with(|c| c.request_timeout = Duration::from_secs(10)).await;
    let addr = app.base.trim_start_matches("http://").to_string();
    let s = TcpStream::connect(&addr).await.expect("connect");
    let head = format!(
        "POST {DECIDE} HTTP/1.1\r\nhost: {addr}\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n",
        10 << 20
    );
    raw::write_all(&s, head.as_bytes()).await.expect("write");
    let t = Instant::now();
    let reply = tokio::time::timeout(Duration::from_secs(5), read_reply(&s))
        .await
        .expect("an answer before the timeout");
    assert_eq!(reply.status, 413);
    assert!(t.elapsed() < Duration::from_secs(2), "{:?}", t.elapsed());
    assert_eq!(reply.header("connection"), Some("close"));
}

/// A client that writes its whole oversized body before it reads (as
/// Python's urllib does) still reads the 413: the server reads and discards
/// the body (a lingering close) instead of resetting the connection.
#[test]
fn a_client_writing_its_whole_oversized_body_reads_the_413() {
    use std::io::{Read, Write};
    let server = crate::support::binary::Serve::builtin().start();
    let body = vec![b' '; 4 << 20];
    let mut s = std::net::TcpStream::connect(&server.addr).expect("connect");
    s.set_write_timeout(Some(Duration::from_secs(20)))
        .expect("timeout");
    s.set_read_timeout(Some(Duration::from_secs(20)))
        .expect("timeout");
    let head = format!(
        "POST /v1/libraries/fig5/decide HTTP/1.1\r\nhost: {}\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n",
        server.addr,
        body.len()
    );
    s.write_all(head.as_bytes()).expect("write the head");
    s.write_all(&body)
        .expect("the whole body is taken, not reset");
    let mut answer = Vec::new();
    let read = s.read_to_end(&mut answer);
    let text = String::from_utf8_lossy(&answer);
    assert!(read.is_ok(), "{read:?} after {text}");
    assert!(text.starts_with("HTTP/1.1 413"), "{text}");
    assert!(text.contains("1048576"), "{text}");
}
