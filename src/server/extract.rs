//! Extractors that answer their failures in the service's error shape.

use super::error::ApiError;
use super::shape;
use super::state::AppState;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRef, FromRequest, FromRequestParts, Request};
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
    // Compared without case and without a lowercased copy: this runs on
    // every request with a body.
    let essence = ct.split(';').next().unwrap_or("").trim().as_bytes();
    essence.eq_ignore_ascii_case(b"application/json")
        || (essence.len() >= 17
            && essence[..12].eq_ignore_ascii_case(b"application/")
            && essence[essence.len() - 5..].eq_ignore_ascii_case(b"+json"))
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

/// Parses a JSON object, telling syntax (400) from shape (422, in the
/// service's words: see [`shape`]).
pub fn parse_json<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<T, ApiError> {
    parse_json_at(bytes, "")
}

/// [`parse_json`] of the object at `base` (`requests[3]` for a batch item),
/// which prefixes the paths of its errors.
pub fn parse_json_at<'a, T: Deserialize<'a>>(bytes: &'a [u8], base: &str) -> Result<T, ApiError> {
    // An array would otherwise be read as the struct's fields in order.
    if bytes.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        let v: serde_json::Value =
            serde_json::from_slice(bytes).map_err(|e| ApiError::MalformedJson(e.to_string()))?;
        return Err(ApiError::invalid(
            base,
            format!("must be a JSON object, got {}", crate::maths::json_kind(&v)),
        ));
    }
    // The plain parse first; the path-aware one only to say what failed.
    if let Ok(value) = serde_json::from_slice(bytes) {
        return Ok(value);
    }
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        match inner.classify() {
            serde_json::error::Category::Data => {
                let (path, detail) = shape::translate(base, &path, &inner.to_string());
                ApiError::invalid(path, detail)
            }
            _ => ApiError::MalformedJson(inner.to_string()),
        }
    })?;
    de.end()
        .map_err(|e| ApiError::MalformedJson(e.to_string()))?;
    Ok(value)
}

impl<T> FromRequest<Routed> for JsonBody<T>
where
    T: DeserializeOwned,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &Routed) -> Result<Self, Self::Rejection> {
        let JsonBytes(bytes) = JsonBytes::from_request(req, state).await?;
        parse_json(&bytes).map(JsonBody)
    }
}

/// A JSON request's body, unparsed: [`JsonBody`]'s checks of content type
/// and size, for handlers that parse it themselves (borrowing from it).
#[derive(Debug)]
pub struct JsonBytes(pub Bytes);

impl JsonBytes {
    /// The body of `req`, read under `state`'s limit of its route: for a
    /// handler that reads it after checks of its own.
    pub async fn read(req: Request, state: &AppState) -> Result<JsonBytes, ApiError> {
        if !is_json(req.headers()) {
            return Err(ApiError::UnsupportedMediaType);
        }
        let limit = state.config().body_limit_for(req.uri().path());
        read_body(req.into_body(), limit).await.map(JsonBytes)
    }
}

impl FromRequest<Routed> for JsonBytes {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &Routed) -> Result<Self, Self::Rejection> {
        JsonBytes::read(req, &state.app).await
    }
}

/// A body read whole, up to `limit` bytes (413 past it). A body that came in
/// one piece (most do) is that piece, not a copy.
async fn read_body(body: axum::body::Body, limit: usize) -> Result<Bytes, ApiError> {
    use http_body_util::BodyExt;
    let mut body = body;
    let mut single: Option<Bytes> = None;
    let mut joined: Vec<u8> = Vec::new();
    let mut total = 0usize;
    while let Some(frame) = body.frame().await {
        let frame = frame
            .map_err(|e| ApiError::MalformedJson(format!("the body could not be read: {e}")))?;
        let Ok(data) = frame.into_data() else {
            continue;
        };
        total = total.saturating_add(data.len());
        if total > limit {
            return Err(ApiError::PayloadTooLarge(limit));
        }
        match single.take() {
            Some(first) => {
                joined.reserve(first.len() + data.len());
                joined.extend_from_slice(&first);
                joined.extend_from_slice(&data);
            }
            None if joined.is_empty() => single = Some(data),
            None => joined.extend_from_slice(&data),
        }
    }
    Ok(single.unwrap_or_else(|| Bytes::from(joined)))
}

/// A body read and discarded (413 over the route's limit), for routes that
/// take none: reading it keeps the connection reusable.
#[derive(Debug)]
pub struct IgnoredBody;

impl FromRequest<Routed> for IgnoredBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &Routed) -> Result<Self, Self::Rejection> {
        let limit = state.app.config().body_limit_for(req.uri().path());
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

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        let query = parts.uri.query().unwrap_or("");
        let de = serde_urlencoded::Deserializer::new(form_urlencoded::parse(query.as_bytes()));
        serde_path_to_error::deserialize(de)
            .map(QueryParams)
            .map_err(|e| {
                let path = e.path().to_string();
                let (path, detail) = shape::translate("", &path, &e.into_inner().to_string());
                ApiError::BadQuery(if path.is_empty() {
                    detail
                } else {
                    format!("{path}: {detail}")
                })
            })
    }
}

/// The state every handler is called with: the service's state, and where
/// the matched route's parameter (`{id}`), if it has one, lies in the
/// request's path (see [`super::route`]). `State<AppState>` extracts the
/// service's state from it.
#[derive(Debug, Clone)]
pub struct Routed {
    /// The service's state.
    pub app: AppState,
    /// The byte range of the route's parameter in the path, as matched.
    pub param: Option<(usize, usize)>,
}

impl FromRef<Routed> for AppState {
    fn from_ref(routed: &Routed) -> AppState {
        routed.app.clone()
    }
}

/// The route's path parameter (`{id}`), percent-decoded: 400 if it is not
/// UTF-8 once decoded.
#[derive(Debug)]
pub struct PathParam(pub String);

impl FromRequestParts<Routed> for PathParam {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &Routed,
    ) -> Result<Self, Self::Rejection> {
        let raw = state
            .param
            .and_then(|(start, end)| parts.uri.path().get(start..end))
            .ok_or_else(|| ApiError::BadPath("this route has no path parameter".into()))?;
        decode_segment(raw).map(PathParam)
    }
}

/// A path segment, percent-decoded.
fn decode_segment(raw: &str) -> Result<String, ApiError> {
    if !raw.contains('%') {
        return Ok(raw.to_string());
    }
    percent_encoding::percent_decode_str(raw)
        .decode_utf8()
        .map(|s| s.into_owned())
        .map_err(|_| {
            ApiError::BadPath(format!(
                "the path segment {raw:?} is not UTF-8 once percent-decoded: send the id's UTF-8 bytes, percent-encoded"
            ))
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Segments are percent-decoded; a decoding that is not UTF-8 is a 400
    /// that shows the segment as sent.
    #[test]
    fn path_segments_are_percent_decoded() {
        assert_eq!(decode_segment("fig5").ok().as_deref(), Some("fig5"));
        assert_eq!(decode_segment("fig%35").ok().as_deref(), Some("fig5"));
        assert_eq!(decode_segment("a%20b%C3%A9").ok().as_deref(), Some("a bé"));
        assert_eq!(decode_segment("100%").ok().as_deref(), Some("100%"));
        assert_eq!(
            decode_segment("%FF").err(),
            Some(ApiError::BadPath(
                "the path segment \"%FF\" is not UTF-8 once percent-decoded: send the id's UTF-8 bytes, percent-encoded".into()
            ))
        );
    }
}
