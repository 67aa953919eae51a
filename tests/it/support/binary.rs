//! The real `fechner serve` binary on a free port: the one way the tests
//! start it. [`Serve`] sets it up (a library directory or the built-in
//! library, flags, environment, JSON logs); [`Serve::start`] waits for its
//! `listening on 127.0.0.1:PORT` line and returns a [`Server`] whose log
//! lines are collected as they come, which can be signalled and waited
//! for, and which is killed when dropped (also when a test fails).

use std::ffi::OsString;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

/// How long the server may take to print its address.
const STARTUP: Duration = Duration::from_secs(60);
/// How long a start that must fail may run before it counts as started.
const REFUSAL: Duration = Duration::from_secs(20);

/// Settings of a `fechner serve` to start.
pub struct Serve {
    policies: PathBuf,
    args: Vec<OsString>,
    env: Vec<(String, String)>,
    close_stderr: bool,
    dir: Option<tempfile::TempDir>,
}

impl Serve {
    /// `fechner serve` on the library directory `policies`.
    pub fn new(policies: &Path) -> Serve {
        Serve {
            policies: policies.to_path_buf(),
            args: Vec::new(),
            env: Vec::new(),
            close_stderr: false,
            dir: None,
        }
    }

    /// `fechner serve` on a library directory that does not exist: the
    /// built-in reference library `fig5`.
    pub fn builtin() -> Serve {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut serve = Serve::new(&dir.path().join("no-policies-here"));
        serve.dir = Some(dir);
        serve
    }

    /// More command-line arguments.
    pub fn args<I: IntoIterator<Item = S>, S: Into<OsString>>(mut self, args: I) -> Serve {
        self.args.extend(args.into_iter().map(Into::into));
        self
    }

    /// An environment variable of the process.
    pub fn env(mut self, key: &str, value: &str) -> Serve {
        self.env.push((key.to_string(), value.to_string()));
        self
    }

    /// The admin token, if any (`FECHNER_ADMIN_TOKEN`).
    pub fn admin_token(self, token: Option<&str>) -> Serve {
        match token {
            Some(t) => self.env("FECHNER_ADMIN_TOKEN", t),
            None => self,
        }
    }

    /// JSON log lines (`--log-format json`).
    pub fn json_logs(self) -> Serve {
        self.args(["--log-format", "json"])
    }

    /// Stops reading stderr once the server listens, closing the pipe (a
    /// log collector that went away).
    pub fn close_stderr_after_start(mut self) -> Serve {
        self.close_stderr = true;
        self
    }

    /// The process, started with its output piped.
    fn spawn(&self) -> Child {
        self.command()
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start the fechner binary")
    }

    fn command(&self) -> Command {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_fechner"));
        cmd.args(["serve", "--addr", "127.0.0.1:0", "--policies"])
            .arg(&self.policies)
            .args(&self.args)
            .stdin(Stdio::null());
        if let Some(dir) = &self.dir {
            cmd.current_dir(dir.path());
        }
        // Settings of the environment the tests run in must not leak in.
        for (key, _) in std::env::vars() {
            if key.starts_with("FECHNER_") {
                cmd.env_remove(key);
            }
        }
        cmd.env("NO_COLOR", "1").env("RUST_LOG", "info");
        for (k, v) in &self.env {
            cmd.env(k, v);
        }
        cmd
    }

    /// Runs the command to its end, which must come soon (a start that is
    /// refused): its output.
    pub fn refused(self) -> Output {
        let mut child = self.spawn();
        let deadline = Instant::now() + REFUSAL;
        while child.try_wait().ok().flatten().is_none() {
            if Instant::now() > deadline {
                let _ = child.kill();
                panic!("fechner serve kept running where it should have refused to start");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        child.wait_with_output().expect("wait")
    }

    /// Starts the server and waits for its address.
    pub fn start(self) -> Server {
        let mut child = self.spawn();
        let log = Arc::new(Mutex::new(Vec::new()));
        let (lines_tx, lines) = mpsc::channel();
        let (addr_tx, addr_rx) = mpsc::channel();
        let stderr = child.stderr.take().expect("stderr");
        let stdout = child.stdout.take().expect("stdout");
        drain(
            stderr,
            &log,
            lines_tx.clone(),
            addr_tx.clone(),
            self.close_stderr,
        );
        drain(stdout, &log, lines_tx, addr_tx, false);
        let mut server = Server {
            child,
            addr: String::new(),
            base: String::new(),
            log,
            lines,
            _dir: self.dir,
        };
        match addr_rx.recv_timeout(STARTUP) {
            Ok(addr) => {
                server.base = format!("http://{addr}");
                server.addr = addr;
            }
            Err(e) => panic!(
                "the server printed no `listening on 127.0.0.1:PORT` line ({e}); its output:\n{}",
                server.output()
            ),
        }
        server
    }
}

/// A running `fechner serve`, killed when dropped.
pub struct Server {
    child: Child,
    /// `127.0.0.1:PORT`.
    pub addr: String,
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    log: Arc<Mutex<Vec<String>>>,
    lines: mpsc::Receiver<String>,
    _dir: Option<tempfile::TempDir>,
}

impl Server {
    /// Starts the binary on a free port on the built-in library;
    /// `admin_token` sets `FECHNER_ADMIN_TOKEN`.
    pub fn start(admin_token: Option<&str>) -> Server {
        Serve::builtin().admin_token(admin_token).start()
    }

    /// Everything the server printed so far.
    pub fn output(&self) -> String {
        self.log.lock().map(|l| l.join("\n")).unwrap_or_default()
    }

    /// The first line printed from now on (after the lines already taken by
    /// earlier calls) that `pred` accepts, or `None` after `limit`. Every
    /// line passed over is also given to `seen`.
    pub fn next_line(
        &mut self,
        limit: Duration,
        mut seen: impl FnMut(&str),
        pred: impl Fn(&str) -> bool,
    ) -> Option<String> {
        let deadline = Instant::now() + limit;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let line = self.lines.recv_timeout(left).ok()?;
            seen(&line);
            if pred(&line) {
                return Some(line);
            }
        }
    }

    /// Every line printed from now on until the process ends (or `limit`).
    pub fn remaining_lines(&mut self, limit: Duration) -> Vec<String> {
        let mut out = Vec::new();
        while let Ok(line) = self.lines.recv_timeout(limit) {
            out.push(line);
        }
        out
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends a signal by name (`TERM`, `INT`, `HUP`).
    pub fn signal(&self, name: &str) {
        let ok = Command::new("kill")
            .args([format!("-{name}"), self.child.id().to_string()])
            .status()
            .expect("kill");
        assert!(ok.success(), "kill -{name} failed");
    }

    /// Waits at most `limit` for the exit: its code and how long it took.
    pub fn wait_exit(&mut self, limit: Duration) -> (Option<i32>, Duration) {
        let t = Instant::now();
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                return (status.code(), t.elapsed());
            }
            if t.elapsed() > limit {
                panic!(
                    "fechner serve did not exit within {limit:?}:\n{}",
                    self.output()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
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

/// Copies the lines of a pipe into `log` and `lines` (so the pipe never
/// fills) and sends the address of the first `listening on` line; with
/// `close_after_start`, stops reading (closing the pipe) after that line.
fn drain(
    pipe: impl Read + Send + 'static,
    log: &Arc<Mutex<Vec<String>>>,
    lines: mpsc::Sender<String>,
    addr: mpsc::Sender<String>,
    close_after_start: bool,
) {
    let log = Arc::clone(log);
    std::thread::spawn(move || {
        let mut sent = false;
        for line in BufReader::new(pipe).lines() {
            let Ok(line) = line else { break };
            let line = strip_ansi(&line);
            let listening = listening_addr(&line);
            if let Ok(mut l) = log.lock() {
                l.push(line.clone());
            }
            let _ = lines.send(line);
            if !sent {
                if let Some(a) = listening {
                    sent = addr.send(a).is_ok();
                    if close_after_start {
                        return;
                    }
                }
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
