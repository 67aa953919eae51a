//! The web page at `GET /` in a real browser: headless Chromium loads the page from the
//! real `fechner serve` (built-in library `fig5`), runs its script against the API, and
//! the test reads the resulting DOM (`--dump-dom`). The chosen policy the page shows must
//! be the one `POST /v1/libraries/fig5/decide` gives, both when the horizon comes from the
//! query string and when the page's own script changes the horizon input after the first
//! picture (`then_steps=…`, an `input` event as a user's edit fires).
//!
//! A value the page does not accept (`gamma=1.5`, `steps=abc`, `k=0` in the link, or
//! `then_steps=-3` typed after the first picture) is named in a message beside its
//! control, and the map, the state selector and the timelines still show a picture: the
//! default's for a value of the link, the last good one for an edit. The timeline caption
//! names what is drawn (g(τ) for k = exact, g̃_k(τ*) with the value of k otherwise).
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

impl Page {
    /// The text of the message beside control `id` (`#ID-msg`), "" when there is none.
    fn message(&self, id: &str) -> String {
        inner(&self.dom, &format!(r#"id="{id}-msg""#), "span")
    }

    /// Every control with a message beside it, as `(id, message)`.
    fn messages(&self) -> Vec<(String, String)> {
        [
            "library", "kind", "steps", "rate", "gamma", "from", "to", "k", "state",
        ]
        .iter()
        .map(|id| (id.to_string(), self.message(id)))
        .filter(|(_, m)| !m.is_empty())
        .collect()
    }

    /// Whether control `id` is marked as not accepted (`aria-invalid="true"`, class `invalid`).
    fn marked_invalid(&self, id: &str) -> bool {
        let tag = start_tag(&self.dom, &format!(r#" id="{id}""#)).unwrap_or_default();
        attribute(&tag, "aria-invalid").as_deref() == Some("true")
            && attribute(&tag, "class").is_some_and(|c| c.split(' ').any(|c| c == "invalid"))
    }

    /// The options of the state selector.
    fn state_options(&self) -> usize {
        inner(&self.dom, r#"id="state""#, "select")
            .matches("<option")
            .count()
    }

    /// The timeline chart's caption, as HTML.
    fn caption(&self) -> String {
        inner(&self.dom, r#"id="timeline-caption""#, "figcaption")
    }

    /// The status line beside the map.
    fn status(&self) -> String {
        inner(&self.dom, r#"id="status""#, "p")
    }
}

/// What lies between the start tag that contains `needle` and the next `</name>`.
fn inner(dom: &str, needle: &str, name: &str) -> String {
    let Some(at) = dom.find(needle) else {
        return String::new();
    };
    let open = at + dom[at..].find('>').unwrap_or(0) + 1;
    let close = format!("</{name}>");
    let end = open + dom[open..].find(&close).unwrap_or(0);
    dom[open..end].trim().to_string()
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
    decide_with(
        http,
        base,
        json!({"kind": "horizon", "steps": steps}),
        json!("exact"),
    )
    .await
}

/// The policy `POST …/decide` chooses at fig5's start under `discount` and `k`.
async fn decide_with(http: &reqwest::Client, base: &str, discount: Value, k: Value) -> String {
    let resp = http
        .post(format!("{base}/v1/libraries/fig5/decide"))
        .json(&json!({"state": "0,0", "discount": discount, "k": k}))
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
    assert_eq!(
        first.messages(),
        vec![],
        "a good link: no message beside any control"
    );
    assert!(
        first.caption().contains("Exact timelines g(τ)"),
        "k = exact: the caption names the exact timeline: {}",
        first.caption()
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

/// The map, the state selector and the caption of a page that shows a picture of fig5.
fn assert_full_picture(page: &Page, states: usize, what: &str) {
    assert!(
        page.updates >= 1,
        "{what}: no picture was drawn:\n{}",
        page.dom
    );
    assert_eq!(page.cells, states, "{what}: the map has every state");
    assert_eq!(
        page.state_options(),
        states,
        "{what}: the state selector has every state"
    );
    assert!(
        page.dom.contains(r#"id="selected-state">0,0<"#),
        "{what}: the start is selected:\n{}",
        page.dom
    );
    assert!(
        page.caption()
            .contains("at state <strong>0,0</strong>, policies A, B, C, D, E"),
        "{what}: the caption names the state and the policies: {}",
        page.caption()
    );
}

/// A bad value in the link is named beside its control and replaced by the control's
/// default, so the first picture is drawn; a bad value typed after the first picture is
/// marked invalid and the picture stays the last good one.
#[tokio::test(flavor = "multi_thread")]
async fn bad_values_are_named_beside_their_controls_and_the_picture_stays() {
    let Some(browser) = chromium() else { return };
    let server = Server::start(None);
    let base = server.base.clone();
    let http = reqwest::Client::new();
    let states = state_count(&http, &base).await;
    let exact = json!("exact");
    let gamma_default = decide_with(
        &http,
        &base,
        json!({"kind": "exponential", "gamma": 0.95}),
        exact.clone(),
    )
    .await;
    let steps_default = decide(&http, &base, 20).await;
    let k_default = decide_with(
        &http,
        &base,
        json!({"kind": "horizon", "steps": 10}),
        json!(30),
    )
    .await;
    let short = decide(&http, &base, 10).await;

    let url = |query: &str| format!("{base}/?library=fig5&state=0,0&{query}");
    let urls = [
        url("kind=exponential&gamma=1.5&k=exact"),
        url("kind=horizon&steps=abc&k=exact"),
        url("kind=horizon&steps=10&k=0"),
        url("kind=horizon&steps=10&k=exact&then_steps=-3"),
    ];
    let [gamma, steps, k, typed] =
        tokio::task::spawn_blocking(move || urls.map(|u| load(&browser, &u)))
            .await
            .expect("the browser runs");

    // gamma=1.5: γ must be in (0, 1); the page shows γ = 0.95, its default.
    assert_eq!(
        gamma.messages(),
        vec![(
            "gamma".to_string(),
            "The link's gamma=1.5 is not accepted: it must be a number in (0, 1); showing 0.95."
                .to_string()
        )],
        "gamma=1.5: the message beside γ"
    );
    assert!(!gamma.marked_invalid("gamma"), "γ holds its default, 0.95");
    assert_full_picture(&gamma, states, "gamma=1.5");
    assert_eq!(
        gamma.chosen, gamma_default,
        "gamma=1.5: the choice under γ = 0.95"
    );
    assert!(
        gamma
            .caption()
            .starts_with("<strong>Exact timelines g(τ)</strong>"),
        "{}",
        gamma.caption()
    );

    // steps=abc: the horizon is 20, its default, not 0.
    assert_eq!(
        steps.message("steps"),
        "The link's steps=abc is not accepted: it must be an integer ≥ 0; showing 20.",
        "steps=abc: the message beside the horizon steps"
    );
    assert_full_picture(&steps, states, "steps=abc");
    assert_eq!(
        steps.chosen, steps_default,
        "steps=abc: the choice under horizon 20"
    );

    // k=0: k is 30, fig5's default, and the chart shows the Post-k timelines of k = 30.
    assert_eq!(
        k.message("k"),
        "The link's k=0 is not accepted: it must be an integer from 1 to 1000, or exact; showing 30.",
        "k=0: the message beside k"
    );
    assert_full_picture(&k, states, "k=0");
    assert_eq!(k.chosen, k_default, "k=0: the choice under k = 30");
    assert!(
        k.caption()
            .starts_with("<strong>Post-k timelines g̃<sub>k</sub>(τ*), k = 30</strong>"),
        "k = 30: the caption names g̃_k and k: {}",
        k.caption()
    );

    // then_steps=-3 after horizon 10's picture: marked, nothing sent, horizon 10's picture stays.
    assert_eq!(
        typed.message("steps"),
        "must be an integer ≥ 0",
        "-3 typed: the message beside the steps"
    );
    assert!(
        typed.marked_invalid("steps"),
        "-3 typed: the input is marked invalid:\n{}",
        typed.dom
    );
    assert!(
        typed.status().starts_with("not updated"),
        "the status says so: {}",
        typed.status()
    );
    assert_eq!(typed.updates, 1, "-3 typed: no second picture");
    assert_eq!(
        typed.history,
        vec![short.clone()],
        "-3 typed: only horizon 10's choice was shown"
    );
    assert_eq!(typed.chosen, short, "-3 typed: horizon 10's choice stays");
    assert_full_picture(&typed, states, "then_steps=-3");
    assert!(
        typed
            .caption()
            .starts_with("<strong>Exact timelines g(τ)</strong>"),
        "{}",
        typed.caption()
    );
    drop(server);
}
