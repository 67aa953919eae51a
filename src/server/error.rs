//! The one error type of the service and its RFC 9457 `application/problem+json`
//! rendering.

use crate::maths::InputError;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

/// Prefix of every problem `type`; the slug of [`ApiError::slug`] follows.
pub const PROBLEM_TYPE_BASE: &str = "https://fechner.dev/problems/";

/// Seconds a client is asked to wait when the episode table is full.
pub const EPISODES_FULL_RETRY_AFTER_SECS: u64 = 30;

/// Everything a request can fail with.
#[derive(Debug, Clone, PartialEq)]
pub enum ApiError {
    /// The body is not JSON (400).
    MalformedJson(String),
    /// The query string does not parse (400).
    BadQuery(String),
    /// A path parameter does not decode (400, of the same type as a query).
    BadPath(String),
    /// A missing or wrong admin token (401).
    Unauthorized,
    /// No library with this id (404).
    UnknownLibrary(String),
    /// No live episode with this id (404).
    UnknownEpisode(String),
    /// The library with this id has no model (404).
    NoModel(String),
    /// No route for this path (404).
    NoRoute(String),
    /// An admin route on a server started without an admin token (404).
    AdminDisabled(String),
    /// The route exists but not for this method (405).
    MethodNotAllowed(String),
    /// The body is larger than the limit, in bytes (413).
    PayloadTooLarge(usize),
    /// The body is not `application/json` (415).
    UnsupportedMediaType,
    /// Well-formed but invalid input, with the JSON path at fault (422).
    Invalid(InputError),
    /// Reloading refused: a file did not validate (422); the old set stays.
    ReloadFailed(String),
    /// The episode table is full (503).
    EpisodesFull,
    /// The libraries are not loaded yet (503).
    NotReady,
    /// The request took longer than the configured timeout (503).
    Timeout,
    /// Too many requests in flight (503): this one was refused unread.
    Overloaded,
    /// A fault of the service itself (500): logged, answered generically.
    Internal(String),
    /// A learning route on a server started without `--learn` (404).
    LearningOff(String),
    /// A missing or wrong learn token (401).
    LearnUnauthorized,
    /// The transition log cannot store a batch (503): nothing of it was
    /// acknowledged; the detail says why.
    LogUnavailable(String),
}

impl ApiError {
    /// A 422 at `path` saying `message`.
    pub fn invalid(path: impl Into<String>, message: impl Into<String>) -> ApiError {
        ApiError::Invalid(InputError::new(path, message))
    }

    /// The HTTP status.
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::MalformedJson(_) | ApiError::BadQuery(_) | ApiError::BadPath(_) => {
                StatusCode::BAD_REQUEST
            }
            ApiError::Unauthorized | ApiError::LearnUnauthorized => StatusCode::UNAUTHORIZED,
            ApiError::LearningOff(_) => StatusCode::NOT_FOUND,
            ApiError::LogUnavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::UnknownLibrary(_)
            | ApiError::UnknownEpisode(_)
            | ApiError::NoModel(_)
            | ApiError::NoRoute(_)
            | ApiError::AdminDisabled(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Invalid(_) | ApiError::ReloadFailed(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::EpisodesFull
            | ApiError::NotReady
            | ApiError::Timeout
            | ApiError::Overloaded => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// A stable, short name of the kind of error: the last segment of the
    /// problem `type`, and the `kind` label of the error metric.
    pub fn slug(&self) -> &'static str {
        match self {
            ApiError::MalformedJson(_) => "malformed-json",
            ApiError::BadQuery(_) | ApiError::BadPath(_) => "bad-query",
            ApiError::Unauthorized => "unauthorized",
            ApiError::UnknownLibrary(_) => "unknown-library",
            ApiError::UnknownEpisode(_) => "unknown-episode",
            ApiError::NoModel(_) => "no-model",
            ApiError::NoRoute(_) => "not-found",
            ApiError::AdminDisabled(_) => "admin-disabled",
            ApiError::MethodNotAllowed(_) => "method-not-allowed",
            ApiError::PayloadTooLarge(_) => "payload-too-large",
            ApiError::UnsupportedMediaType => "unsupported-media-type",
            ApiError::Invalid(_) => "invalid-input",
            ApiError::ReloadFailed(_) => "reload-failed",
            ApiError::EpisodesFull => "episodes-full",
            ApiError::NotReady => "not-ready",
            ApiError::Timeout => "timeout",
            ApiError::Overloaded => "overloaded",
            ApiError::Internal(_) => "internal",
            ApiError::LearningOff(_) => "learning-off",
            ApiError::LearnUnauthorized => "unauthorized",
            ApiError::LogUnavailable(_) => "log-unavailable",
        }
    }

    fn title(&self) -> &'static str {
        match self {
            ApiError::MalformedJson(_) => "malformed JSON",
            ApiError::BadQuery(_) => "unparseable query string",
            ApiError::BadPath(_) => "unparseable path",
            ApiError::Unauthorized => "missing or wrong admin token",
            ApiError::UnknownLibrary(_) => "unknown library",
            ApiError::UnknownEpisode(_) => "unknown episode",
            ApiError::NoModel(_) => "no model",
            ApiError::NoRoute(_) => "not found",
            ApiError::AdminDisabled(_) => "admin routes disabled",
            ApiError::MethodNotAllowed(_) => "method not allowed",
            ApiError::PayloadTooLarge(_) => "body too large",
            ApiError::UnsupportedMediaType => "unsupported media type",
            ApiError::Invalid(_) => "invalid input",
            ApiError::ReloadFailed(_) => "reload refused",
            ApiError::EpisodesFull => "too many live episodes",
            ApiError::NotReady => "not ready",
            ApiError::Timeout => "request timed out",
            ApiError::Overloaded => "too many requests in flight",
            ApiError::Internal(_) => "internal error",
            ApiError::LearningOff(_) => "learning is off",
            ApiError::LearnUnauthorized => "missing or wrong learn token",
            ApiError::LogUnavailable(_) => "the transition log is unavailable",
        }
    }

    fn detail(&self) -> String {
        match self {
            ApiError::MalformedJson(m) => format!("the body is not valid JSON: {m}"),
            ApiError::BadQuery(m) => format!("the query string does not parse: {m}"),
            ApiError::BadPath(m) => m.clone(),
            ApiError::Unauthorized => "send the admin token as `Authorization: Bearer $FECHNER_ADMIN_TOKEN`".into(),
            ApiError::UnknownLibrary(id) => format!("no library {id:?}: GET /v1/libraries lists them"),
            ApiError::UnknownEpisode(id) => {
                format!("no live episode {id:?}: it ended, was deleted, or timed out; start one with POST /v1/libraries/{{id}}/episodes")
            }
            ApiError::NoModel(id) => {
                format!("library {id:?} was built without its model (its summary says has_model: false)")
            }
            ApiError::NoRoute(path) => format!("no route {path:?}: GET /openapi.json lists the API"),
            ApiError::AdminDisabled(path) => format!(
                "{path} is disabled: this server was started without an admin token; set FECHNER_ADMIN_TOKEN (or --admin-token) to enable it"
            ),
            ApiError::MethodNotAllowed(m) => format!("method {m} is not allowed here: see the Allow header"),
            ApiError::PayloadTooLarge(limit) => format!("the body is larger than {limit} bytes"),
            ApiError::UnsupportedMediaType => {
                "the body must be JSON: send it with `curl --json` or `-H 'content-type: application/json'`".into()
            }
            ApiError::Invalid(e) => e.to_string(),
            ApiError::ReloadFailed(m) => format!("{m}; the libraries in service are unchanged"),
            ApiError::EpisodesFull => "the episode table is full: end episodes with DELETE /v1/episodes/{id}, or retry later".into(),
            ApiError::NotReady => "the libraries are still loading; retry shortly".into(),
            ApiError::Timeout => "the request took longer than the service's timeout (--request-timeout) and its work was stopped: split the batch or ask for fewer steps, or raise the limit; the same request will time out again".into(),
            ApiError::Overloaded => "the service is answering as many requests as it is configured to (--max-concurrent-requests); retry after the Retry-After delay".into(),
            ApiError::Internal(_) => "the service failed to answer this request; it has been logged".into(),
            ApiError::LearningOff(path) => format!(
                "{path} takes transitions only on a server started with --learn (FECHNER_LEARN=true) and a --learn-token; this one was not"
            ),
            ApiError::LearnUnauthorized => "send the learn token as `Authorization: Bearer $FECHNER_LEARN_TOKEN`".into(),
            ApiError::LogUnavailable(m) => format!("{m}; nothing of this batch was acknowledged: retry later (with the same Idempotency-Key)"),
        }
    }

    /// Whether this error is answered before the request body has been read
    /// (or with part of it unread). The connection is then closed after the
    /// answer, and says so (`Connection: close`), so that a client does not
    /// send its next request on a connection the server is about to drop.
    pub fn leaves_body_unread(&self) -> bool {
        matches!(
            self,
            ApiError::BadQuery(_)
                | ApiError::BadPath(_)
                | ApiError::Unauthorized
                | ApiError::NoRoute(_)
                | ApiError::AdminDisabled(_)
                | ApiError::MethodNotAllowed(_)
                | ApiError::PayloadTooLarge(_)
                | ApiError::UnsupportedMediaType
                | ApiError::Overloaded
                | ApiError::Timeout
                | ApiError::LearningOff(_)
                | ApiError::LearnUnauthorized
        )
    }

    /// The problem document (RFC 9457).
    pub fn problem(&self) -> Problem {
        Problem {
            kind: format!("{PROBLEM_TYPE_BASE}{}", self.slug()),
            title: self.title(),
            status: self.status().as_u16(),
            detail: self.detail(),
        }
    }
}

impl From<InputError> for ApiError {
    fn from(e: InputError) -> Self {
        ApiError::Invalid(e)
    }
}

/// An RFC 9457 problem document.
#[derive(Debug, Clone, Serialize)]
pub struct Problem {
    /// `type`: a URI naming the kind of problem.
    #[serde(rename = "type")]
    pub kind: String,
    /// A short summary of the kind.
    pub title: &'static str,
    /// The HTTP status.
    pub status: u16,
    /// What went wrong and what to fix.
    pub detail: String,
}

/// Marks a response as an error of this kind, for the error metric.
#[derive(Debug, Clone, Copy)]
pub struct ErrorKind(pub &'static str);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(m) = &self {
            tracing::error!(error = %m, "internal error");
        }
        let problem = self.problem();
        let body = serde_json::to_vec(&problem).unwrap_or_default();
        let mut resp = (self.status(), body).into_response();
        let headers = resp.headers_mut();
        headers.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        if self.leaves_body_unread() {
            headers.insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        match self {
            ApiError::EpisodesFull => {
                headers.insert(
                    header::RETRY_AFTER,
                    HeaderValue::from(EPISODES_FULL_RETRY_AFTER_SECS),
                );
            }
            // Not a timeout: the same request would time out again.
            ApiError::NotReady | ApiError::Overloaded | ApiError::LogUnavailable(_) => {
                headers.insert(header::RETRY_AFTER, HeaderValue::from(1u64));
            }
            ApiError::Unauthorized | ApiError::LearnUnauthorized => {
                headers.insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            }
            _ => {}
        }
        resp.extensions_mut().insert(ErrorKind(self.slug()));
        resp
    }
}
