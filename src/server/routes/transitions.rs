//! `POST /v1/libraries/{id}/transitions`: transitions for a library that
//! learns while serving (`fechner serve --learn`), answered once the batch
//! is durable in the log.

use crate::learning::log::{Entry, MAX_KEY_BYTES};
use crate::learning::transition::{parse_batch, BatchError};
use crate::learning::Refusal;
use crate::server::bearer;
use crate::server::decision::json_response;
use crate::server::error::ApiError;
use crate::server::extract::{JsonBytes, PathParam};
use crate::server::state::AppState;
use axum::extract::{Request, State};
use axum::http::HeaderMap;
use axum::response::Response;

/// The header that makes a batch idempotent.
pub const IDEMPOTENCY_KEY: &str = "idempotency-key";

/// The client's `Idempotency-Key`, checked: 1 to 128 visible ASCII characters.
fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, ApiError> {
    let Some(v) = headers.get(IDEMPOTENCY_KEY) else {
        return Ok(None);
    };
    let text = v
        .to_str()
        .ok()
        .filter(|t| {
            !t.is_empty()
                && t.len() <= MAX_KEY_BYTES
                && t.bytes().all(|b| (0x21..0x7f).contains(&b))
        })
        .ok_or_else(|| {
            ApiError::invalid(
                "Idempotency-Key",
                format!("must be 1 to {MAX_KEY_BYTES} visible ASCII characters (no spaces)"),
            )
        })?;
    Ok(Some(text.to_string()))
}

/// `POST /v1/libraries/{id}/transitions` → `{"accepted", "sequence"}`.
///
/// The token is checked before the body is read; then every transition of
/// the batch, and only a batch that is wholly valid is appended.
pub async fn transitions(
    State(state): State<AppState>,
    PathParam(id): PathParam,
    req: Request,
) -> Result<Response, ApiError> {
    let path = format!("/v1/libraries/{id}/transitions");
    let Some(config) = state.config().learn.as_ref() else {
        return Err(ApiError::LearningOff(path));
    };
    if !bearer::carries(req.headers(), &config.token) {
        return Err(ApiError::LearnUnauthorized);
    }
    let key = idempotency_key(req.headers())?;
    let learning = state.learning().ok_or(ApiError::NotReady)?;
    let learner = match learning.learner(&id) {
        Ok(l) => l,
        Err(Refusal::Unavailable(why)) => return Err(ApiError::LogUnavailable(why)),
        Err(Refusal::Cannot(why)) => {
            return Err(ApiError::invalid(
                "",
                format!("library {id:?} does not learn: {why}"),
            ))
        }
        Err(Refusal::Unknown) => {
            state.library(&id)?;
            return Err(ApiError::invalid(
                "",
                format!("library {id:?} does not learn"),
            ));
        }
    };
    let JsonBytes(bytes) = JsonBytes::read(req, &state).await?;
    let limits = learning.settings().limits;
    let transitions =
        parse_batch(&bytes, learner.base().library(), &limits).map_err(|e| match e {
            BatchError::Syntax(m) => ApiError::MalformedJson(m),
            BatchError::Invalid(e) => ApiError::Invalid(e),
        })?;
    let accepted = transitions.len();
    let range = learner
        .append(Entry::Batch { key, transitions })
        .await
        .map_err(|e| ApiError::LogUnavailable(e.0))?;
    let body = format!("{{\"accepted\":{accepted},\"sequence\":{}}}", range.last);
    Ok(json_response(body.into_bytes()))
}
