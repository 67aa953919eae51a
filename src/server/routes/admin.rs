//! `POST /admin/reload`: re-read the library directory, guarded by a bearer token.

use crate::server::error::ApiError;
use crate::server::extract::IgnoredBody;
use crate::server::metrics::ReloadTrigger;
use crate::server::state::AppState;
use axum::extract::State;
use axum::http::{header, HeaderMap};
use axum::Json;
use serde_json::{json, Value};

/// Compares in time that depends only on the lengths, not on where the
/// inputs first differ.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    let mut diff = u8::from(a.len() != b.len());
    for (i, x) in a.iter().enumerate() {
        diff |= x ^ b.get(i).copied().unwrap_or(!x);
    }
    diff == 0
}

/// Checks `Authorization: Bearer TOKEN`.
///
/// # Errors
/// 404 when no token is configured, 401 when it is missing or wrong.
pub fn authorize(state: &AppState, headers: &HeaderMap, path: &str) -> Result<(), ApiError> {
    let Some(token) = state.config().admin_token.as_deref() else {
        return Err(ApiError::AdminDisabled(path.to_string()));
    };
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim)
        .unwrap_or("");
    if !given.is_empty() && constant_time_eq(given.as_bytes(), token.as_bytes()) {
        Ok(())
    } else {
        Err(ApiError::Unauthorized)
    }
}

/// `POST /admin/reload` → `{"libraries": [ids]}`; 422 (old set kept) if a file fails.
pub async fn reload(
    State(state): State<AppState>,
    headers: HeaderMap,
    _body: IgnoredBody,
) -> Result<Json<Value>, ApiError> {
    authorize(&state, &headers, "/admin/reload")?;
    match state.reload_from(ReloadTrigger::Http).await {
        Ok(ids) => Ok(Json(json!({ "libraries": ids }))),
        Err(e) => Err(ApiError::ReloadFailed(e.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::constant_time_eq;

    /// Equal only for equal byte strings, whatever the lengths.
    #[test]
    fn compares_exactly() {
        assert!(constant_time_eq(b"secret", b"secret"));
        assert!(!constant_time_eq(b"secret", b"secreT"));
        assert!(!constant_time_eq(b"secret", b"secret2"));
        assert!(!constant_time_eq(b"secret2", b"secret"));
        assert!(!constant_time_eq(b"", b"x"));
        assert!(constant_time_eq(b"", b""));
    }
}
