//! The web page at `GET /` in a real browser: headless Chromium loads the page from the
//! real `fechner serve` (built-in library `fig5`), runs its script against the API, and
//! the test reads the resulting DOM (`--dump-dom`). The chosen policy the page shows must
//! be the one `POST /v1/libraries/fig5/decide` gives, both when the horizon comes from the
//! query string and when the page's own script changes the horizon input after the first
//! picture (`then_steps=…`, an `input` event as a user's edit fires).
//!
//! Needs Debian's `chromium` package (`/usr/bin/chromium`, or the path in `CHROMIUM`).
//! Without it the test prints why and passes, except under CI (`CI` set), where it fails.

use crate::support::binary::Server;
use serde_json::{json, Value};
use std::io::Read;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Real time one Chromium run may take.
const BROWSER_TIMEOUT: Duration = Duration::from_secs(120);
/// Virtual time budgets (ms) of the page's timers, tried in turn while the page is not done.
const BUDGETS: &[u32] = &[5_000, 30_000];

/// The browser, or `None` (with the reason printed) when the test should skip.
fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    if path.exists() {
        return Some(path);
    }
    if std::env::var_os("CI").is_some() {
        panic!(
            "{} not found: CI must install Debian's `chromium` package (apt-get install -y chromium)",
            path.display()
        );
    }
    eprintln!(
        "SKIPPED tests/browser.rs: {} not found; install Debian's `chromium` package \
         (apt-get install -y chromium) to run the browser test",
        path.display()
    );
    None
}

// ---------------------------------------------------------------------------------------
// The browser.

/// What the page shows once its script is done.
#[derive(Debug)]
struct Page {
    /// `#chosen-policy`'s text.
    chosen: String,
    /// The chosen policy after each update, oldest first (`data-history`).
    history: Vec<String>,
    /// Number of completed updates (`body[data-updates]`).
    updates: u32,
    /// The clickable state cells drawn on the map.
    cells: usize,
    /// The whole DOM, for failure messages.
    dom: String,
}

/// Runs Chromium on `url` and returns its stdout, failing after [`BROWSER_TIMEOUT`].
fn run_chromium(browser: &PathBuf, args: &[String]) -> String {
    let profile = tempfile::tempdir().expect("a browser profile directory");
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--disable-background-networking",
            "--no-first-run",
            "--disable-component-update",
            "--disable-sync",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", browser.display()));
    let mut stdout = child.stdout.take().expect("stdout");
    let mut stderr = child.stderr.take().expect("stderr");
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let deadline = Instant::now() + BROWSER_TIMEOUT;
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            Ok(None) => {
                let _ = child.kill();
                let _ = child.wait();
                panic!(
                    "chromium took longer than {BROWSER_TIMEOUT:?} on {args:?}; its stderr:\n{}",
                    err.join().unwrap_or_default()
                );
            }
            Err(e) => panic!("waiting for chromium: {e}"),
        }
    };
    let stdout = out.join().unwrap_or_default();
    let stderr = err.join().unwrap_or_default();
    assert!(
        status.success(),
        "chromium exited with {status} on {args:?}; its stderr:\n{stderr}"
    );
    stdout
}

/// Loads `url` in the browser until the page's script has finished (`data-ready="true"`).
fn load(browser: &PathBuf, url: &str) -> Page {
    let mut last = String::new();
    for budget in BUDGETS {
        let dom = run_chromium(
            browser,
            &[
                format!("--virtual-time-budget={budget}"),
                "--dump-dom".to_string(),
                url.to_string(),
            ],
        );
        let body = start_tag(&dom, "<body").unwrap_or_default();
        if attribute(&body, "data-ready").as_deref() == Some("true") {
            return parse(dom);
        }
        last = dom;
    }
    panic!("the page at {url} never finished its updates; its last DOM:\n{last}");
}

fn parse(dom: String) -> Page {
    let body = start_tag(&dom, "<body").unwrap_or_default();
    let tag = start_tag(&dom, r#"id="chosen-policy""#)
        .unwrap_or_else(|| panic!("no #chosen-policy in the page:\n{dom}"));
    let start = dom.find(r#"id="chosen-policy""#).unwrap_or(0);
    let text_start = start + dom[start..].find('>').unwrap_or(0) + 1;
    let text_end = text_start + dom[text_start..].find('<').unwrap_or(0);
    Page {
        chosen: dom[text_start..text_end].trim().to_string(),
        history: attribute(&tag, "data-history")
            .unwrap_or_default()
            .split_whitespace()
            .map(str::to_string)
            .collect(),
        updates: attribute(&body, "data-updates")
            .and_then(|v| v.parse().ok())
            .unwrap_or(0),
        cells: dom.matches(r#"class="cell""#).count(),
        dom,
    }
}

/// The whole start tag that contains `needle`.
fn start_tag(dom: &str, needle: &str) -> Option<String> {
    let at = dom.find(needle)?;
    let open = dom[..=at].rfind('<')?;
    let close = at + dom[at..].find('>')?;
    Some(dom[open..=close].to_string())
}

/// The value of attribute `name` in a start tag.
fn attribute(tag: &str, name: &str) -> Option<String> {
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    let end = at + tag[at..].find('"')?;
    Some(tag[at..end].to_string())
}

// ---------------------------------------------------------------------------------------
// The API, for the expected answers.

async fn decide(http: &reqwest::Client, base: &str, steps: u32) -> String {
    let resp = http
        .post(format!("{base}/v1/libraries/fig5/decide"))
        .json(
            &json!({"state": "0,0", "discount": {"kind": "horizon", "steps": steps}, "k": "exact"}),
        )
        .send()
        .await
        .expect("POST decide");
    assert_eq!(resp.status().as_u16(), 200);
    let d: Value = resp.json().await.expect("a decision");
    d["policy"].as_str().expect("a chosen policy").to_string()
}

async fn state_count(http: &reqwest::Client, base: &str) -> usize {
    let s: Value = http
        .get(format!("{base}/v1/libraries/fig5"))
        .send()
        .await
        .expect("GET the summary")
        .json()
        .await
        .expect("a summary");
    s["states"].as_u64().expect("states") as usize
}

/// fig5 at the start with exact timelines: horizon 10 reaches B, horizon 40 reaches E. The
/// page shows what the API decides, from the query string and after an in-page edit.
#[tokio::test(flavor = "multi_thread")]
async fn page_shows_the_decision_as_the_horizon_changes() {
    let Some(browser) = chromium() else { return };
    let server = Server::start(None);
    let base = server.base.clone();
    let http = reqwest::Client::new();
    let short = decide(&http, &base, 10).await;
    let long = decide(&http, &base, 40).await;
    assert_eq!(
        (short.as_str(), long.as_str()),
        ("B", "E"),
        "fig5 at 0,0, k exact: horizon 10 → B, 40 → E"
    );
    let states = state_count(&http, &base).await;

    let url = |query: &str| format!("{base}/?library=fig5&state=0,0&kind=horizon&k=exact&{query}");
    let (first, second, edited) = tokio::task::spawn_blocking({
        let (a, b, c) = (
            url("steps=10"),
            url("steps=40"),
            url("steps=10&then_steps=40"),
        );
        move || (load(&browser, &a), load(&browser, &b), load(&browser, &c))
    })
    .await
    .expect("the browser runs");

    assert_eq!(first.chosen, short, "horizon 10 from the query string");
    assert_eq!(first.updates, 1, "one update: {:?}", first.history);
    assert_eq!(
        first.cells, states,
        "one map cell per state of the gridworld:\n{}",
        first.dom
    );
    assert_eq!(second.chosen, long, "horizon 40 from the query string");
    assert_eq!(
        edited.chosen, long,
        "horizon 10, then the horizon input set to 40 in the page"
    );
    assert_eq!(
        edited.history,
        vec![short, long],
        "the page showed horizon 10's choice, then horizon 40's ({} updates)",
        edited.updates
    );
    drop(server);
}
