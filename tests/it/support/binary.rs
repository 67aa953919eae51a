//! The real `fechner serve` binary on a free port, for the tests that drive
//! it from outside (the API contract, the browser): started on the built-in
//! library, its output collected, killed when dropped.

use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

/// How long the server may take to print its address.
const STARTUP: Duration = Duration::from_secs(60);

/// A running `fechner serve`, killed when dropped (also when a test fails).
pub struct Server {
    child: Child,
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    log: Arc<Mutex<Vec<String>>>,
    _dir: tempfile::TempDir,
}

impl Server {
    /// Starts the binary on a free port with a policies directory that does not exist, so it
    /// serves the built-in library; `admin_token` sets `FECHNER_ADMIN_TOKEN`.
    pub fn start(admin_token: Option<&str>) -> Server {
        let dir = tempfile::tempdir().expect("temp dir");
        let policies = dir.path().join("no-policies-here");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_fechner"));
        cmd.args(["serve", "--addr", "127.0.0.1:0", "--policies"])
            .arg(&policies)
            .current_dir(dir.path())
            .env_remove("FECHNER_ADMIN_TOKEN")
            .env_remove("FECHNER_ADDR")
            .env_remove("FECHNER_POLICIES")
            .env("NO_COLOR", "1")
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if let Some(token) = admin_token {
            cmd.env("FECHNER_ADMIN_TOKEN", token);
        }
        let mut child = cmd.spawn().expect("start the fechner binary");
        let log = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = mpsc::channel();
        drain(
            child.stderr.take().expect("stderr"),
            Arc::clone(&log),
            tx.clone(),
        );
        drain(child.stdout.take().expect("stdout"), Arc::clone(&log), tx);
        let mut server = Server {
            child,
            base: String::new(),
            log,
            _dir: dir,
        };
        match rx.recv_timeout(STARTUP) {
            Ok(addr) => server.base = format!("http://{addr}"),
            Err(e) => panic!(
                "the server printed no `listening on 127.0.0.1:PORT` line ({e}); its output:\n{}",
                server.output()
            ),
        }
        server
    }

    /// Everything the server printed so far.
    pub fn output(&self) -> String {
        self.log.lock().map(|l| l.join("\n")).unwrap_or_default()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if std::thread::panicking() {
            eprintln!("--- fechner serve output ---\n{}", self.output());
        }
    }
}

/// Copies the lines of a pipe into `log` (so the pipe never fills) and sends the address of
/// the first `listening on` line.
fn drain(pipe: impl Read + Send + 'static, log: Arc<Mutex<Vec<String>>>, tx: mpsc::Sender<String>) {
    std::thread::spawn(move || {
        let mut sent = false;
        for line in BufReader::new(pipe).lines() {
            let Ok(line) = line else { break };
            let line = strip_ansi(&line);
            if !sent {
                if let Some(addr) = listening_addr(&line) {
                    sent = tx.send(addr).is_ok();
                }
            }
            if let Ok(mut l) = log.lock() {
                l.push(line);
            }
        }
    });
}

fn strip_ansi(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            // CSI: ESC [ parameters final-byte
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// `127.0.0.1:PORT` from a line containing `listening on … 127.0.0.1:PORT`.
fn listening_addr(line: &str) -> Option<String> {
    let rest = &line[line.find("listening on")?..];
    let host = rest.find("127.0.0.1:")?;
    let port: String = rest[host + "127.0.0.1:".len()..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    (!port.is_empty()).then(|| format!("127.0.0.1:{port}"))
}
