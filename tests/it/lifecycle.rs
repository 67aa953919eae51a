//! `fechner serve` through the real binary: a corrupt library stops it at
//! start with the file and the problem; SIGTERM and Ctrl-C (SIGINT) stop it
//! accepting, let a request in flight finish, and exit 0; a request still in
//! flight after `--shutdown-grace` does not hold the exit up.

use crate::support::raw;
use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::TcpStream;

fn serve(dir: &Path, extra: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_fechner"));
    cmd.args(["serve", "--addr", "127.0.0.1:0", "--policies"])
        .arg(dir)
        .args(extra)
        .env_remove("FECHNER_ADMIN_TOKEN")
        .env_remove("FECHNER_ADDR")
        .env_remove("FECHNER_POLICIES")
        .env_remove("FECHNER_MAX_CONCURRENT_REQUESTS")
        .env_remove("FECHNER_SHUTDOWN_GRACE")
        .env("RUST_LOG", "info");
    cmd
}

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
    let mut child = serve(dir, &[])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn fechner");
    let deadline = Instant::now() + Duration::from_secs(20);
    while child.try_wait().ok().flatten().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("fechner serve kept running on a corrupt library");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().expect("wait");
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

/// A running `fechner serve`, its stderr collected in the background.
struct Server {
    child: Child,
    addr: String,
    log: Arc<Mutex<String>>,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

async fn start(dir: &Path, extra: &[&str]) -> Server {
    let mut child = serve(dir, extra)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn fechner");
    let stderr = child.stderr.take().expect("stderr");
    let log = Arc::new(Mutex::new(String::new()));
    let (tx, rx) = tokio::sync::oneshot::channel::<Option<String>>();
    let sink = Arc::clone(&log);
    std::thread::spawn(move || {
        let mut tx = Some(tx);
        for line in BufReader::new(stderr).lines() {
            let line = line.unwrap_or_default();
            if let Some(rest) = line.split("listening on ").nth(1) {
                if let Some(tx) = tx.take() {
                    let _ = tx.send(Some(rest.trim().to_string()));
                }
            }
            if let Ok(mut l) = sink.lock() {
                l.push_str(&line);
                l.push('\n');
            }
        }
        if let Some(tx) = tx.take() {
            let _ = tx.send(None);
        }
    });
    let addr = tokio::time::timeout(Duration::from_secs(30), rx)
        .await
        .ok()
        .and_then(Result::ok)
        .flatten();
    let Some(addr) = addr else {
        let _ = child.kill();
        panic!(
            "fechner serve did not log `listening on`: {}",
            log.lock().map(|l| l.clone()).unwrap_or_default()
        );
    };
    Server { child, addr, log }
}

impl Server {
    fn signal(&self, name: &str) {
        let ok = Command::new("kill")
            .args([format!("-{name}"), self.child.id().to_string()])
            .status()
            .expect("kill");
        assert!(ok.success());
    }

    /// Waits at most `limit` for the exit; its code and how long it took.
    fn wait_exit(&mut self, limit: Duration) -> (Option<i32>, Duration) {
        let t = Instant::now();
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                return (status.code(), t.elapsed());
            }
            if t.elapsed() > limit {
                panic!(
                    "fechner serve did not exit within {limit:?}:\n{}",
                    self.log.lock().map(|l| l.clone()).unwrap_or_default()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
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
        let mut server = start(dir.path(), &["--max-concurrent-requests", "1"]).await;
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

/// A request still in flight after `--shutdown-grace` (its body never
/// comes) does not hold the process: it exits 0 about the grace later.
#[tokio::test]
async fn shutdown_grace_bounds_the_drain() {
    let dir = demo_dir();
    let mut server = start(
        dir.path(),
        &["--max-concurrent-requests", "1", "--shutdown-grace", "1"],
    )
    .await;
    let (_held, _rest) = hold_in_flight(&server.addr).await;
    server.signal("TERM");
    let (code, took) = server.wait_exit(Duration::from_secs(8));
    assert_eq!(code, Some(0));
    assert!(
        took >= Duration::from_millis(800),
        "exited before the grace period: {took:?}"
    );
    let log = server.log.lock().map(|l| l.clone()).unwrap_or_default();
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
        let out = serve(dir.path(), &args).output().expect("run fechner");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(args[0]), "{err}");
    }
}
