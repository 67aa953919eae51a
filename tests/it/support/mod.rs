//! Helpers of the integration tests: a real server on `127.0.0.1:0` and a
//! client with one method per kind of call.

pub mod binary;
pub mod logs;
pub mod mutate;
pub mod raw;
pub mod schema;
pub mod tolerance;

use fechner::library::Library;
use fechner::server::{run, AppState, Config};
use serde_json::Value;
use std::path::PathBuf;

/// The admin token of [`spawn_app`].
pub const ADMIN_TOKEN: &str = "test-admin-token";

/// The demo gridworld library (exact timelines, H = 64, with its model).
pub fn demo_library() -> Library {
    Library::from_json_slice(
        include_bytes!("../../data/server-demo.json"),
        "server-demo.json",
    )
    .expect("tests/data/server-demo.json is a valid library")
}

/// A Laplace-only two-state library with a stochastic policy, no model.
pub fn laplace_library() -> Library {
    Library::from_json_slice(
        include_bytes!("../../data/server-laplace.json"),
        "server-laplace.json",
    )
    .expect("tests/data/server-laplace.json is a valid library")
}

/// Path of a file in `tests/data`.
pub fn data_file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// A running server and a client for it.
pub struct TestApp {
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    /// The client.
    pub client: reqwest::Client,
    /// The server's state, to look inside.
    pub state: AppState,
    /// The library directory the server reloads from.
    pub dir: tempfile::TempDir,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
}

impl Drop for TestApp {
    fn drop(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
    }
}

/// The settings of [`spawn_app`]: defaults, an admin token, and a fresh
/// library directory.
pub fn test_config(dir: &tempfile::TempDir) -> Config {
    Config {
        policies_dir: dir.path().to_path_buf(),
        admin_token: Some(ADMIN_TOKEN.to_string()),
        ..Config::default()
    }
}

/// A server with the libraries `demo` and `laplace` and [`test_config`].
pub async fn spawn_app() -> TestApp {
    spawn_app_with(|_| {}).await
}

/// As [`spawn_app`], with the settings changed by `tweak`.
pub async fn spawn_app_with(tweak: impl FnOnce(&mut Config)) -> TestApp {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let mut config = test_config(&dir);
    tweak(&mut config);
    let libraries = vec![
        ("demo".to_string(), demo_library()),
        ("laplace".to_string(), laplace_library()),
    ];
    spawn_state(AppState::new(libraries, config), dir).await
}

/// A server answering from `state`.
pub async fn spawn_state(state: AppState, dir: tempfile::TempDir) -> TestApp {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind 127.0.0.1:0");
    let addr = listener.local_addr().expect("a local address");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let served = state.clone();
    tokio::spawn(async move {
        let _ = run(listener, served, async {
            let _ = rx.await;
        })
        .await;
    });
    TestApp {
        base: format!("http://{addr}"),
        client: reqwest::Client::new(),
        state,
        dir,
        shutdown: Some(tx),
    }
}

/// A response read whole.
#[derive(Debug)]
pub struct Reply {
    /// The status code.
    pub status: u16,
    /// The headers.
    pub headers: reqwest::header::HeaderMap,
    /// The body as text.
    pub text: String,
}

impl Reply {
    /// The body as JSON (`Value::Null` if it is not JSON).
    pub fn json(&self) -> Value {
        serde_json::from_str(&self.text).unwrap_or(Value::Null)
    }

    /// A header as text.
    pub fn header(&self, name: &str) -> Option<String> {
        self.headers
            .get(name)
            .and_then(|v| v.to_str().ok())
            .map(str::to_string)
    }

    /// Asserts a problem document of this status and returns it.
    pub fn problem(&self, status: u16) -> Value {
        assert_eq!(self.status, status, "body: {}", self.text);
        assert_eq!(
            self.header("content-type").as_deref(),
            Some("application/problem+json")
        );
        let p = self.json();
        for field in ["type", "title", "status", "detail"] {
            assert!(p.get(field).is_some(), "problem without {field}: {p}");
        }
        assert_eq!(p["status"], status);
        p
    }
}

async fn read(resp: reqwest::Response) -> Reply {
    let status = resp.status().as_u16();
    let headers = resp.headers().clone();
    let text = resp.text().await.expect("a body");
    Reply {
        status,
        headers,
        text,
    }
}

impl TestApp {
    /// `GET path`.
    pub async fn get(&self, path: &str) -> Reply {
        read(
            self.client
                .get(format!("{}{path}", self.base))
                .send()
                .await
                .expect("GET"),
        )
        .await
    }

    /// `POST path` with a JSON body.
    pub async fn post(&self, path: &str, body: &Value) -> Reply {
        let resp = self
            .client
            .post(format!("{}{path}", self.base))
            .json(body)
            .send()
            .await
            .expect("POST");
        read(resp).await
    }

    /// `POST path` with JSON text sent exactly as written.
    pub async fn post_text(&self, path: &str, body: &str) -> Reply {
        self.post_raw(path, body.as_bytes().to_vec(), Some("application/json"))
            .await
    }

    /// `POST path` with a raw body and content type.
    pub async fn post_raw(
        &self,
        path: &str,
        body: impl Into<reqwest::Body>,
        content_type: Option<&str>,
    ) -> Reply {
        let mut req = self.client.post(format!("{}{path}", self.base)).body(body);
        if let Some(ct) = content_type {
            req = req.header("content-type", ct);
        }
        read(req.send().await.expect("POST")).await
    }

    /// `DELETE path`.
    pub async fn delete(&self, path: &str) -> Reply {
        read(
            self.client
                .delete(format!("{}{path}", self.base))
                .send()
                .await
                .expect("DELETE"),
        )
        .await
    }

    /// `POST /v1/libraries/{lib}/decide`.
    pub async fn decide(&self, lib: &str, body: Value) -> Reply {
        self.post(&format!("/v1/libraries/{lib}/decide"), &body)
            .await
    }

    /// `POST /admin/reload` with this bearer token, or none.
    pub async fn reload(&self, token: Option<&str>) -> Reply {
        let mut req = self.client.post(format!("{}/admin/reload", self.base));
        if let Some(t) = token {
            req = req.bearer_auth(t);
        }
        read(req.send().await.expect("POST")).await
    }
}

/// Post order `k` (a constant of a test: in 1..=1000).
pub const fn post(k: u32) -> fechner::maths::discount::Order {
    fechner::maths::discount::Order::Post(fechner::maths::discount::PostK::saturating(k))
}

/// The decision of `lib` at state `s` (the library API's decide, as a
/// tabular source).
pub fn decide_at(
    lib: &Library,
    s: usize,
    k: fechner::maths::discount::Order,
    weights: &[f64],
    subset: Option<&[usize]>,
) -> fechner::decision::Decision {
    fechner::decision::decide(&fechner::decision::AtState::new(lib, s), k, weights, subset)
}

/// The decision JSON of `d`, made by `lib` at state `s`.
pub fn decision_json(lib: &Library, s: usize, d: &fechner::decision::Decision) -> Value {
    fechner::decision::to_json(&fechner::decision::AtState::new(lib, s), d)
}
