//! Several replicas, one log (reference §7.10): `fechner serve --learn --log
//! nats://…` against a real `nats-server -js` on a loopback port, started by
//! the test itself. Three replicas fed round-robin converge to the same
//! version with byte-identical decisions; one killed and restarted catches
//! up from its snapshot and the stream; the broker restarted mid-run loses
//! nothing acknowledged.
//!
//! They need Debian's `nats-server` (`apt-get install nats-server`; `.ci/run`
//! installs it). Without it they fail under `CI`, and are skipped with a
//! message elsewhere.

use crate::learning::{client, decisions, learning_server, post_batch, random_batch, summary};
use fechner::maths::rng::SplitMix64;
use serde_json::Value;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The nats-server binary, if there is one.
fn nats_binary() -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("NATS_SERVER").map(PathBuf::from),
        Some(PathBuf::from("/usr/sbin/nats-server")),
        Some(PathBuf::from("/usr/bin/nats-server")),
    ];
    candidates.into_iter().flatten().find(|p| p.is_file())
}

/// The binary, or `None` after saying why the test does not run; under
/// `CI` a missing binary fails the test.
fn require_nats(test: &str) -> Option<PathBuf> {
    match nats_binary() {
        Some(p) => Some(p),
        None if std::env::var_os("CI").is_some() => {
            panic!("{test}: nats-server is not installed (apt-get install nats-server); CI must have it")
        }
        None => {
            eprintln!("SKIPPED {test}: nats-server is not installed (apt-get install nats-server)");
            None
        }
    }
}

/// A nats-server with JetStream on a free loopback port and its own store,
/// killed when dropped.
struct Nats {
    bin: PathBuf,
    port: u16,
    store: tempfile::TempDir,
    child: Option<Child>,
}

impl Nats {
    fn start(bin: PathBuf) -> Nats {
        let port = TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let mut nats = Nats {
            bin,
            port,
            store: tempfile::tempdir().expect("tempdir"),
            child: None,
        };
        nats.spawn();
        nats
    }

    fn url(&self) -> String {
        format!("nats://127.0.0.1:{}", self.port)
    }

    fn spawn(&mut self) {
        let child = Command::new(&self.bin)
            .args([
                "-js",
                "-a",
                "127.0.0.1",
                "-p",
                &self.port.to_string(),
                "-sd",
            ])
            .arg(self.store.path())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start nats-server");
        self.child = Some(child);
        let deadline = Instant::now() + Duration::from_secs(20);
        while std::net::TcpStream::connect(("127.0.0.1", self.port)).is_err() {
            assert!(Instant::now() < deadline, "nats-server did not listen");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Stops it (SIGTERM, as a restart does); [`Nats::spawn`] starts it
    /// again on the same port and store.
    fn stop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = Command::new("kill")
                .args(["-TERM", &c.id().to_string()])
                .status();
            let _ = c.wait();
        }
    }
}

impl Drop for Nats {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

const EVERY: u64 = 150;

fn replica(nats: &Nats, data: &Path) -> crate::support::binary::Server {
    learning_server(
        data,
        &[
            "--log",
            &nats.url(),
            "--publish-every",
            "150",
            "--snapshot-every",
            "300",
        ],
    )
}

/// Waits until every replica has applied `total` transitions and serves the
/// version of the last publish point; their summaries.
async fn converged(c: &reqwest::Client, bases: &[String], total: u64) -> Vec<Value> {
    let mut out = Vec::new();
    for b in bases {
        out.push(crate::learning::wait_applied(c, b, "fig5", total, EVERY).await);
    }
    out
}

/// Posts `batches` round-robin over `bases` (the base of a replica may
/// change while it runs: `bases` is read at each post), resending each with
/// its key until it is acknowledged; the (first, last) sequence of each.
async fn feed(
    c: &reqwest::Client,
    bases: &std::sync::Mutex<Vec<String>>,
    batches: &[(String, Value)],
    mut between: impl FnMut(usize),
) -> Vec<(u64, u64)> {
    let mut ranges = Vec::with_capacity(batches.len());
    for (i, (key, batch)) in batches.iter().enumerate() {
        between(i);
        let deadline = Instant::now() + Duration::from_secs(90);
        let mut r = i;
        loop {
            let base = {
                let b = bases.lock().unwrap();
                b[r % b.len()].clone()
            };
            match post_batch(c, &base, "fig5", batch, Some(key)).await {
                Some((200, body)) => {
                    let last = body["sequence"].as_u64().unwrap();
                    let n = body["accepted"].as_u64().unwrap();
                    ranges.push((last + 1 - n, last));
                    break;
                }
                other => {
                    assert!(
                        Instant::now() < deadline,
                        "batch {i} never acknowledged: {other:?}"
                    );
                    r += 1;
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        }
    }
    ranges
}

/// The ranges tile 1..=total, each batch once: total.
fn tiled(ranges: &[(u64, u64)], batches: &[(String, Value)]) -> u64 {
    let mut all: Vec<(u64, u64, usize)> = ranges
        .iter()
        .enumerate()
        .map(|(i, &(a, b))| (a, b, i))
        .collect();
    all.sort_unstable();
    let mut next = 1;
    for (a, b, i) in all {
        assert_eq!(a, next, "batch {i} is not where the one before ended");
        assert_eq!(
            b + 1 - a,
            batches[i].1["transitions"].as_array().unwrap().len() as u64
        );
        next = b + 1;
    }
    next - 1
}

fn batches(seed: u64, count: usize, tag: &str) -> Vec<(String, Value)> {
    let mut rng = SplitMix64::new(seed);
    (0..count)
        .map(|i| {
            let n = 1 + (rng.next_f64() * 40.0) as usize;
            (format!("{tag}-{i}"), random_batch(&mut rng, n))
        })
        .collect()
}

/// Three replicas fed round-robin converge: the same version, the same
/// decisions byte for byte. One killed with SIGKILL and restarted catches up
/// from its snapshot and the stream, and decides as the others do.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replicas_converge_and_a_restarted_one_catches_up() {
    let Some(bin) = require_nats("replicas_converge_and_a_restarted_one_catches_up") else {
        return;
    };
    let nats = Nats::start(bin);
    let dirs: Vec<tempfile::TempDir> = (0..3)
        .map(|_| tempfile::tempdir().expect("tempdir"))
        .collect();
    let mut servers: Vec<_> = dirs.iter().map(|d| replica(&nats, d.path())).collect();
    let c = client();
    let bases = std::sync::Mutex::new(servers.iter().map(|s| s.base.clone()).collect::<Vec<_>>());
    let first = batches(11, 60, "rr");
    let ranges = feed(&c, &bases, &first, |_| {}).await;
    let total = tiled(&ranges, &first);
    let now: Vec<String> = bases.lock().unwrap().clone();
    let summaries = converged(&c, &now, total).await;
    for s in &summaries {
        assert_eq!(s["version"], total / EVERY, "{s}");
        assert_eq!(s["learning"]["log"], "nats");
    }
    let d0 = decisions(&c, &servers[0].base, "fig5").await;
    for s in &servers[1..] {
        assert_eq!(
            decisions(&c, &s.base, "fig5").await,
            d0,
            "replicas decide differently"
        );
    }

    // Kill one, go on feeding the other two, restart it on its data.
    servers[2].signal("KILL");
    servers[2].wait_exit(Duration::from_secs(20));
    bases.lock().unwrap().truncate(2);
    let second = batches(12, 40, "after-kill");
    let more = feed(&c, &bases, &second, |_| {}).await;
    let mut all_batches = first.clone();
    all_batches.extend(second.iter().cloned());
    let mut all_ranges = ranges.clone();
    all_ranges.extend(more);
    let total = tiled(&all_ranges, &all_batches);
    servers[2] = replica(&nats, dirs[2].path());
    assert!(servers[2].output().contains("learning: log recovered"));
    let now: Vec<String> = servers.iter().map(|s| s.base.clone()).collect();
    let summaries = converged(&c, &now, total).await;
    assert!(summaries
        .iter()
        .all(|s| s["version"] == summaries[0]["version"]));
    let d0 = decisions(&c, &now[0], "fig5").await;
    for b in &now[1..] {
        assert_eq!(
            decisions(&c, b, "fig5").await,
            d0,
            "the restarted replica decides differently"
        );
    }
    assert!(
        std::fs::read_dir(dirs[2].path().join("snapshots")).is_ok_and(|mut d| d.next().is_some()),
        "the killed replica wrote no snapshot"
    );
}

/// The broker restarted while two replicas take batches: every batch ends up
/// acknowledged, the acknowledged ones are in the stream exactly once, and
/// the replicas converge.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_broker_restart_loses_nothing_acknowledged() {
    let Some(bin) = require_nats("a_broker_restart_loses_nothing_acknowledged") else {
        return;
    };
    let nats = std::sync::Arc::new(std::sync::Mutex::new(Nats::start(bin)));
    let dirs: Vec<tempfile::TempDir> = (0..2)
        .map(|_| tempfile::tempdir().expect("tempdir"))
        .collect();
    let servers: Vec<_> = {
        let n = nats.lock().unwrap();
        dirs.iter().map(|d| replica(&n, d.path())).collect()
    };
    let c = client();
    let bases = std::sync::Mutex::new(servers.iter().map(|s| s.base.clone()).collect::<Vec<_>>());
    let all = batches(21, 80, "broker");
    // At batch 25 the broker goes away for 1.5 s while batches keep coming.
    let mut restart = None;
    let ranges = feed(&c, &bases, &all, |i| {
        if i == 25 {
            let nats = std::sync::Arc::clone(&nats);
            restart = Some(std::thread::spawn(move || {
                nats.lock().unwrap().stop();
                std::thread::sleep(Duration::from_millis(1500));
                nats.lock().unwrap().spawn();
            }));
        }
    })
    .await;
    restart.expect("restarted").join().expect("restart");
    let total = tiled(&ranges, &all);
    let now = bases.lock().unwrap().clone();
    let summaries = converged(&c, &now, total).await;
    for s in &summaries {
        assert_eq!(s["learning"]["last_sequence"], total, "{s}");
    }
    assert_eq!(
        decisions(&c, &now[0], "fig5").await,
        decisions(&c, &now[1], "fig5").await
    );
    let _ = summary(&c, &now[0], "fig5").await;
}
