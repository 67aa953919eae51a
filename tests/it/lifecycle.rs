//! `fechner serve` through the real binary: a corrupt library stops it at
//! start with the file and the problem; SIGTERM and Ctrl-C (SIGINT) stop it
//! accepting, let a request in flight finish, and exit 0; a request still in
//! flight after `--shutdown-grace` does not hold the exit up.

use crate::support::binary::{Serve, Server};
use crate::support::raw;
use serde_json::{json, Value};
use std::path::Path;
use std::time::Duration;
use tokio::net::TcpStream;

/// A directory holding the demo library as `demo.json`.
fn demo_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::copy(
        crate::support::data_file("server-demo.json"),
        dir.path().join("demo.json"),
    )
    .expect("copy");
    dir
}

/// Runs `serve` on `dir` to its end (it must not start): exit code, stderr.
fn refused_start(dir: &Path) -> (Option<i32>, String) {
    let out = Serve::new(dir).refused();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

/// Truncated JSON and safetensors libraries, and one with a bad value, each
/// stop `serve` with exit status 1 and a message naming the file and the
/// problem.
#[test]
fn corrupt_library_stops_the_start() {
    let good = std::fs::read(crate::support::data_file("server-demo.json")).expect("read");

    let truncated = demo_dir();
    std::fs::write(
        truncated.path().join("broken.json"),
        &good[..good.len() / 3],
    )
    .expect("write");
    let (code, err) = refused_start(truncated.path());
    assert_eq!(code, Some(1), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains("broken.json"))
        .unwrap_or_else(|| panic!("no line names broken.json:\n{err}"));
    assert!(line.contains("EOF"), "the problem is not stated: {line}");

    let bad_value = tempfile::tempdir().expect("tempdir");
    let mut doc: Value = serde_json::from_slice(&good).expect("JSON");
    doc["gammas"][0] = json!(1.5);
    std::fs::write(
        bad_value.path().join("gamma.json"),
        serde_json::to_vec(&doc).expect("JSON"),
    )
    .expect("write");
    let (code, err) = refused_start(bad_value.path());
    assert_eq!(code, Some(1), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains("gamma.json"))
        .unwrap_or_else(|| panic!("no line names gamma.json:\n{err}"));
    assert!(line.contains("gammas"), "the problem is not stated: {line}");

    let st = tempfile::tempdir().expect("tempdir");
    let mut bytes = crate::support::demo_library()
        .to_safetensors()
        .expect("write");
    bytes.truncate(bytes.len() - 17);
    std::fs::write(st.path().join("cut.safetensors"), &bytes).expect("write");
    let (code, err) = refused_start(st.path());
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.lines()
            .any(|l| l.contains("cut.safetensors") && l.len() > "cut.safetensors".len() + 20),
        "no line names cut.safetensors and its problem:\n{err}"
    );
}

fn start(dir: &Path, extra: &[&str]) -> Server {
    Serve::new(dir).args(extra.iter().copied()).start()
}

/// A decide whose body is sent in part, the rest on [`finish`].
async fn hold(addr: &str) -> (TcpStream, Vec<u8>) {
    let body = serde_json::to_vec(
        &json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 6}, "k": "exact"}),
    )
    .expect("JSON");
    let s = TcpStream::connect(addr).await.expect("connect");
    let head = format!(
        "POST /v1/libraries/demo/decide HTTP/1.1\r\nhost: {addr}\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n",
        body.len()
    );
    raw::write_all(&s, head.as_bytes()).await.expect("write");
    raw::write_all(&s, &body[..10]).await.expect("write");
    (s, body[10..].to_vec())
}

/// Sends the rest of the body; reads the connection to its end (the server
/// closes it after answering, as it is shutting down).
async fn finish(s: TcpStream, rest: &[u8]) -> String {
    raw::write_all(&s, rest).await.expect("write");
    let mut buf = Vec::new();
    tokio::time::timeout(Duration::from_secs(10), raw::read_to_end(&s, &mut buf))
        .await
        .expect("the answer within 10 s")
        .expect("read");
    String::from_utf8_lossy(&buf).to_string()
}

/// Polls until the only permit is taken (a decide is refused): the held
/// request is in its handler. `false` if that does not happen soon.
async fn until_in_flight(addr: &str) -> bool {
    let client = reqwest::Client::new();
    let body = json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 6}});
    for _ in 0..50 {
        let r = client
            .post(format!("http://{addr}/v1/libraries/demo/decide"))
            .json(&body)
            .send()
            .await
            .expect("POST");
        if r.status() == 503 {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    false
}

/// A decide held inside its handler with the only permit. A probe that
/// reaches the permit first makes the held request lose the race (it is
/// refused at once), so the hold is retried until it is the one in flight.
async fn hold_in_flight(addr: &str) -> (TcpStream, Vec<u8>) {
    for _ in 0..20 {
        let held = hold(addr).await;
        tokio::time::sleep(Duration::from_millis(20)).await;
        if until_in_flight(addr).await {
            return held;
        }
    }
    panic!("the held request never reached its handler");
}

async fn refused_connection(addr: &str) -> bool {
    for _ in 0..200 {
        if TcpStream::connect(addr).await.is_err() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    false
}

/// SIGTERM, then SIGINT: a request in flight when the signal arrives is
/// answered whole (200), new connections are refused, the exit status is 0.
#[tokio::test]
async fn signals_drain_in_flight_requests_then_exit_0() {
    let dir = demo_dir();
    for sig in ["TERM", "INT"] {
        let mut server = start(dir.path(), &["--max-concurrent-requests", "1"]);
        let (held, rest) = hold_in_flight(&server.addr).await;
        server.signal(sig);
        assert!(
            refused_connection(&server.addr).await,
            "SIG{sig}: new connections are still accepted"
        );
        let reply = finish(held, &rest).await;
        assert!(reply.starts_with("HTTP/1.1 200"), "SIG{sig}: {reply}");
        let body = reply.split("\r\n\r\n").nth(1).unwrap_or("");
        let d: Value = serde_json::from_str(body).unwrap_or(Value::Null);
        assert_eq!(d["policy"], "B", "SIG{sig}: not a whole decision: {reply}");
        let (code, _) = server.wait_exit(Duration::from_secs(10));
        assert_eq!(code, Some(0), "SIG{sig}");
    }
}

/// Request lines wait in their worker's buffer for up to the flush
/// interval: those of requests answered just before SIGTERM are written out
/// on the way down, none lost (a client's id is logged quoted).
#[tokio::test]
async fn request_lines_answered_before_a_signal_are_written_at_exit() {
    let dir = demo_dir();
    let mut server = start(dir.path(), &[]);
    let client = reqwest::Client::new();
    let ids: Vec<String> = (0..20).map(|i| format!("last-{i}")).collect();
    for id in &ids {
        let reply = client
            .get(format!("{}/healthz", server.base))
            .header("x-request-id", id)
            .send()
            .await
            .expect("healthz");
        assert_eq!(reply.status(), 200);
    }
    server.signal("TERM");
    let (code, _) = server.wait_exit(Duration::from_secs(10));
    assert_eq!(code, Some(0));
    let log = server.output();
    for id in &ids {
        assert!(
            log.contains(&format!("request_id=\"{id}\" ")),
            "no line for {id}:\n{log}"
        );
    }
}

/// A request still in flight after `--shutdown-grace` (its body never
/// comes) does not hold the process: it exits 0 about the grace later.
#[tokio::test]
async fn shutdown_grace_bounds_the_drain() {
    let dir = demo_dir();
    let mut server = start(
        dir.path(),
        &["--max-concurrent-requests", "1", "--shutdown-grace", "1"],
    );
    let (_held, _rest) = hold_in_flight(&server.addr).await;
    server.signal("TERM");
    let (code, took) = server.wait_exit(Duration::from_secs(8));
    assert_eq!(code, Some(0));
    assert!(
        took >= Duration::from_millis(800),
        "exited before the grace period: {took:?}"
    );
    let log = server.output();
    assert!(log.contains("grace"), "{log}");
}

/// `--max-concurrent-requests 0` would refuse every request: it is a usage
/// error (exit 2), as is a grace that is not a number.
#[test]
fn limits_are_checked_at_start() {
    let dir = demo_dir();
    for args in [
        ["--max-concurrent-requests", "0"],
        ["--shutdown-grace", "soon"],
    ] {
        let out = Serve::new(dir.path()).args(args).refused();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(args[0]), "{err}");
    }
}
