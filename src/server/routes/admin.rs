//! `POST /admin/reload`: re-read the library directory, guarded by a bearer token.

use crate::server::bearer;
use crate::server::error::ApiError;
use crate::server::extract::IgnoredBody;
use crate::server::metrics::ReloadTrigger;
use crate::server::state::AppState;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::Json;
use serde_json::{json, Value};

/// Checks `Authorization: Bearer TOKEN`.
///
/// # Errors
/// 404 when no token is configured, 401 when it is missing or wrong.
pub fn authorize(state: &AppState, headers: &HeaderMap, path: &str) -> Result<(), ApiError> {
    let Some(token) = state.config().admin_token.as_deref() else {
        return Err(ApiError::AdminDisabled(path.to_string()));
    };
    if bearer::carries(headers, token) {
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
