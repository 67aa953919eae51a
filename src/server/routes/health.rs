//! `GET /healthz`, `GET /readyz` and `GET /openapi.json`.

use crate::server::error::ApiError;
use crate::server::state::AppState;
use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderValue};
use axum::response::Response;
use axum::Json;
use serde_json::{json, Value};
use std::sync::OnceLock;

/// `GET /healthz`: 200 while the process runs. The body is a constant: a
/// probe costs no allocation and no serialisation, and its one header is
/// set once (a `&str` answer would set `text/plain` first, to be replaced).
pub async fn healthz() -> Response {
    let mut resp = Response::new(Body::from(r#"{"status":"ok"}"#));
    resp.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    resp
}

/// `GET /readyz`: 200 once the libraries are loaded, 503 before.
pub async fn readyz(State(state): State<AppState>) -> Result<Json<Value>, ApiError> {
    if !state.is_ready() {
        return Err(ApiError::NotReady);
    }
    let registry = state.registry();
    let n = registry.libraries().len() + registry.models().len();
    Ok(Json(json!({"status": "ready", "libraries": n})))
}

const OPENAPI_YAML: &str = include_str!("../../../api/openapi.yaml");

/// The OpenAPI document as JSON, converted once.
///
/// # Errors
/// The YAML does not parse (a build defect; a test guards against it).
pub fn openapi_document() -> Result<&'static Value, String> {
    static DOC: OnceLock<Result<Value, String>> = OnceLock::new();
    DOC.get_or_init(|| serde_yaml::from_str::<Value>(OPENAPI_YAML).map_err(|e| e.to_string()))
        .as_ref()
        .map_err(Clone::clone)
}

/// `GET /openapi.json`.
pub async fn openapi() -> Result<Json<Value>, ApiError> {
    openapi_document()
        .map(|v| Json(v.clone()))
        .map_err(|e| ApiError::Internal(format!("api/openapi.yaml does not parse: {e}")))
}

#[cfg(test)]
mod tests {
    /// The embedded OpenAPI document parses and is version 3.1.
    #[test]
    fn openapi_parses() {
        let doc = super::openapi_document();
        assert!(doc.is_ok(), "{doc:?}");
        let version = doc
            .ok()
            .and_then(|d| d.get("openapi"))
            .and_then(|v| v.as_str());
        assert!(version.is_some_and(|v| v.starts_with("3.1")));
    }
}
