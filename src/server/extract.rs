//! Extractors that answer their failures in the service's error shape.

use super::error::ApiError;
use super::state::AppState;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::header::CONTENT_TYPE;
use axum::http::request::Parts;
use axum::http::{HeaderMap, StatusCode};
use serde::de::{Deserialize, DeserializeOwned};

/// A JSON body: 415 unless the content type is JSON, 413 over the route's
/// body limit, 400 if it is not JSON, 422 if it is JSON of the wrong shape
/// (unknown fields included).
#[derive(Debug)]
#[allow(dead_code)] // The decide routes read JsonBytes: a model library's body has another shape.
pub struct JsonBody<T>(pub T);

fn is_json(headers: &HeaderMap) -> bool {
    let Some(ct) = headers.get(CONTENT_TYPE).and_then(|v| v.to_str().ok()) else {
        return false;
    };
    let essence = ct
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    essence == "application/json"
        || (essence.starts_with("application/") && essence.ends_with("+json"))
}

/// Maps a failure to read the body.
fn body_error(rejection: BytesRejection, limit: usize) -> ApiError {
    if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::PayloadTooLarge(limit)
    } else {
        ApiError::MalformedJson(format!(
            "the body could not be read: {}",
            rejection.body_text()
        ))
    }
}

/// Parses JSON, telling syntax (400) from shape (422).
pub fn parse_json<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<T, ApiError> {
    serde_json::from_slice(bytes).map_err(|e| match e.classify() {
        serde_json::error::Category::Data => ApiError::invalid("", e.to_string()),
        _ => ApiError::MalformedJson(e.to_string()),
    })
}

impl<T> FromRequest<AppState> for JsonBody<T>
where
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        let JsonBytes(bytes) = JsonBytes::from_request(req, state).await?;
        parse_json(&bytes).map(JsonBody)
    }
}

/// A JSON request's body, unparsed: [`JsonBody`]'s checks of content type
/// and size, for handlers that parse it themselves (borrowing from it).
#[derive(Debug)]
pub struct JsonBytes(pub Bytes);

impl FromRequest<AppState> for JsonBytes {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        if !is_json(req.headers()) {
            return Err(ApiError::UnsupportedMediaType);
        }
        let limit = state.config().body_limit_for(req.uri().path());
        Bytes::from_request(req, state)
            .await
            .map(JsonBytes)
            .map_err(|r| body_error(r, limit))
    }
}

/// A body read and discarded (413 over the route's limit), for routes that
/// take none: reading it keeps the connection reusable.
#[derive(Debug)]
pub struct IgnoredBody;

impl FromRequest<AppState> for IgnoredBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        let limit = state.config().body_limit_for(req.uri().path());
        Bytes::from_request(req, state)
            .await
            .map(|_| IgnoredBody)
            .map_err(|r| body_error(r, limit))
    }
}

/// A query string: 400 if it does not parse into `T`.
#[derive(Debug)]
pub struct QueryParams<T>(pub T);

impl<S, T> FromRequestParts<S> for QueryParams<T>
where
    S: Send + Sync,
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        axum::extract::Query::<T>::from_request_parts(parts, state)
            .await
            .map(|q| QueryParams(q.0))
            .map_err(|e| ApiError::BadQuery(e.body_text()))
    }
}

/// Path parameters: 400 if they do not parse (e.g. bad percent-encoding).
#[derive(Debug)]
pub struct PathParam<T>(pub T);

impl<S, T> FromRequestParts<S> for PathParam<T>
where
    S: Send + Sync,
    T: DeserializeOwned + Send,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        axum::extract::Path::<T>::from_request_parts(parts, state)
            .await
            .map(|p| PathParam(p.0))
            .map_err(|e| ApiError::BadQuery(e.body_text()))
    }
}
