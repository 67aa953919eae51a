//! Work that outlives its request stops: a batch past `--request-timeout`,
//! a batch whose client went away, and one decide whose weights take seconds
//! of quadrature all stop spending CPU within about 100 ms, measured on the
//! real binary's CPU time (`/proc/PID/stat`).

use crate::support::binary::{Serve, Server};
use serde_json::{json, Value};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// CPU the server may still spend in the second after its work should have
/// stopped: the ~100 ms the work takes to notice, and the idle server's own.
const CPU_AFTER_STOP: Duration = Duration::from_millis(300);

/// The process's user + system CPU time so far.
fn cpu_time(pid: u32) -> Duration {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("/proc/PID/stat");
    // Fields after the command name (which may hold spaces) start at ") ".
    let rest = stat.rsplit_once(") ").map_or("", |(_, r)| r);
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the whole line: 12 and 13 here.
    let ticks: u64 =
        fields[11].parse::<u64>().unwrap_or(0) + fields[12].parse::<u64>().unwrap_or(0);
    let hz = std::process::Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| {
            String::from_utf8_lossy(&o.stdout)
                .trim()
                .parse::<u64>()
                .ok()
        })
        .unwrap_or(100);
    Duration::from_millis(ticks * 1000 / hz)
}

/// CPU the server spends over the next second.
fn cpu_over_a_second(server: &Server) -> Duration {
    let before = cpu_time(server.pid());
    std::thread::sleep(Duration::from_secs(1));
    cpu_time(server.pid()).saturating_sub(before)
}

/// A spec whose weights need 16 quadratures, different for each `i`.
fn costly_spec(i: usize) -> Value {
    let terms: Vec<Value> = (0..16)
        .map(|j| {
            json!({"weight": 1.0 / 16.0,
                   "discount": {"kind": "hyperbolic", "rate": 0.01 + 1e-4 * (i * 16 + j) as f64}})
        })
        .collect();
    json!({"kind": "mixture", "terms": terms})
}

/// A batch of `n` items, each with its own costly spec.
fn costly_batch(n: usize) -> Vec<u8> {
    let requests: Vec<Value> = (0..n)
        .map(|i| json!({"state": "0,0", "discount": costly_spec(i)}))
        .collect();
    serde_json::to_vec(&json!({"requests": requests})).expect("JSON")
}

/// Sends `body` to `path` on a raw socket; the stream, to read or to drop.
fn send(addr: &str, path: &str, body: &[u8]) -> std::net::TcpStream {
    let mut s = std::net::TcpStream::connect(addr).expect("connect");
    let head = format!(
        "POST {path} HTTP/1.1\r\nhost: {addr}\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).expect("write");
    s.write_all(body).expect("write");
    s
}

/// The status line and headers of the answer on `s`, read whole.
fn read_answer(mut s: std::net::TcpStream) -> String {
    s.set_read_timeout(Some(Duration::from_secs(30)))
        .expect("timeout");
    let mut buf = Vec::new();
    let _ = s.read_to_end(&mut buf);
    String::from_utf8_lossy(&buf).into_owned()
}

/// A batch of 3000 costly items (about 15 s of work) past a 1 s timeout:
/// answered 503 at about 1 s, without `Retry-After`, and the server's CPU
/// stops climbing.
#[test]
fn a_timed_out_batch_stops_its_work() {
    let server = Serve::builtin().args(["--request-timeout", "1"]).start();
    let t = Instant::now();
    let answer = read_answer(send(
        &server.addr,
        "/v1/libraries/fig5/decide/batch",
        &costly_batch(3000),
    ));
    let took = t.elapsed();
    assert!(answer.starts_with("HTTP/1.1 503"), "{answer}");
    assert!(took < Duration::from_secs(4), "answered after {took:?}");
    assert!(
        !answer.to_ascii_lowercase().contains("retry-after"),
        "{answer}"
    );
    assert!(answer.contains("split the batch"), "{answer}");
    let spent = cpu_over_a_second(&server);
    assert!(
        spent < CPU_AFTER_STOP,
        "{spent:?} of CPU in the second after the 503"
    );
}

/// A client that sends a costly batch and goes away after 300 ms: the work
/// stops with it.
#[test]
fn a_batch_whose_client_went_away_stops() {
    let server = Serve::builtin().args(["--request-timeout", "60"]).start();
    let s = send(
        &server.addr,
        "/v1/libraries/fig5/decide/batch",
        &costly_batch(3000),
    );
    std::thread::sleep(Duration::from_millis(300));
    drop(s);
    // The first tenth of a second may still see the work noticing.
    std::thread::sleep(Duration::from_millis(100));
    let spent = cpu_over_a_second(&server);
    assert!(
        spent < CPU_AFTER_STOP,
        "{spent:?} of CPU in the second after the client left"
    );
}

/// One decide whose weights need seconds of quadrature (H = 2^17, a 16-term
/// mixture) past a 1 s timeout: 503, and the quadrature stops.
#[test]
fn costly_weights_stop_at_the_timeout() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mdp = dir.path().join("demo.mdp.json");
    std::fs::write(
        &mdp,
        r#"{"name": "demo", "gridworld": {"map": ["S....", ".#..A", "....B"], "rewards": {"A": 1.0, "B": 2.0}}}"#,
    )
    .expect("write");
    let lib = dir.path().join("long.safetensors");
    let built = std::process::Command::new(env!("CARGO_BIN_EXE_fechner"))
        .args(["build"])
        .arg(&mdp)
        .arg("-o")
        .arg(&lib)
        .args(["--horizon", "131072"])
        .output()
        .expect("build");
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );
    std::fs::remove_file(&mdp).expect("remove the source");
    let server = Serve::new(dir.path())
        .args(["--request-timeout", "1"])
        .start();
    let body =
        serde_json::to_vec(&json!({"state": "0,0", "discount": costly_spec(0)})).expect("JSON");
    let t = Instant::now();
    let answer = read_answer(send(&server.addr, "/v1/libraries/long/decide", &body));
    let took = t.elapsed();
    assert!(answer.starts_with("HTTP/1.1 503"), "{answer}");
    assert!(took < Duration::from_secs(4), "answered after {took:?}");
    let spent = cpu_over_a_second(&server);
    assert!(
        spent < CPU_AFTER_STOP,
        "{spent:?} of CPU in the second after the 503"
    );
}
