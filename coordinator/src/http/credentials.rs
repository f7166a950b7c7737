//! Worker credentials: issue one (its token shown once), list them (never
//! a token), rotate a token, revoke a credential.

use super::openapi::ChangeErrors;
use super::{ApiError, ApiPath, AppState, Authorized};
use axum::Json;
use axum::extract::State;
use axum::extract::rejection::JsonRejection;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A credential to issue.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct IssueRequest {
    /// The worker's name: non-empty, printable, at most 256 bytes, without
    /// `/` and without white space at either end; unique among
    /// credentials (`credentials` is reserved).
    #[schema(min_length = 1, max_length = 256)]
    name: String,
    /// Shared by many workers (a Kubernetes Deployment's replicas), which
    /// join as `NAME/1`, `NAME/2`, ... (default false).
    #[serde(default)]
    pool: bool,
}

/// A credential and its token: shown once (only its hash is stored).
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct Issued {
    name: String,
    pool: bool,
    /// Give it to the worker as `--token` (`EVOCTF_TOKEN`).
    token: String,
}

/// A credential, as listed (never its token).
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct CredentialView {
    name: String,
    pool: bool,
    created_at: String,
    rotated_at: Option<String>,
}

/// A path's `{name}` of a credential.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Path)]
pub(super) struct CredentialName {
    /// The credential's name.
    name: String,
}

/// Issue a worker credential
///
/// A worker started with the token it answers joins as `name` (for a
/// pool, as `name/1`, `name/2`, ...). The token is shown this once.
#[utoipa::path(
    post,
    operation_id = "workers_issue_credential",
    path = "/api/workers",
    tag = "workers",
    security(("token" = [])),
    request_body(content = IssueRequest, content_type = "application/json"),
    responses(
        (status = 201, description = "the credential and its token", body = Issued),
        ChangeErrors,
    )
)]
pub(super) async fn issue(
    State(s): State<AppState>,
    _: Authorized,
    body: Result<Json<IssueRequest>, JsonRejection>,
) -> Result<(StatusCode, Json<Issued>), ApiError> {
    let Json(request) = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let token = s
        .coordinator
        .issue_credential(&request.name, request.pool)
        .await?;
    Ok((
        StatusCode::CREATED,
        Json(Issued {
            name: request.name,
            pool: request.pool,
            token,
        }),
    ))
}

/// Worker credentials
///
/// Every credential, by name; never a token.
#[utoipa::path(
    get,
    operation_id = "workers_credentials",
    path = "/api/workers/credentials",
    tag = "workers",
    responses((status = 200, description = "the credentials", body = [CredentialView]))
)]
pub(super) async fn list(State(s): State<AppState>) -> Result<Json<Vec<CredentialView>>, ApiError> {
    Ok(Json(
        s.coordinator
            .credential_list()
            .await?
            .into_iter()
            .map(|c| CredentialView {
                name: c.name,
                pool: c.pool,
                created_at: c.created_at,
                rotated_at: c.rotated_at,
            })
            .collect(),
    ))
}

/// Revoke a worker credential
///
/// Its token is refused from now on; the workers that joined with it are
/// cut off at once (their leases go back to the queue, their results that
/// wait for a second opinion are dropped; results that count stay).
#[utoipa::path(
    delete,
    operation_id = "workers_revoke_credential",
    path = "/api/workers/{name}",
    tag = "workers",
    security(("token" = [])),
    params(CredentialName),
    responses(
        (status = 200, description = "`{\"revoked\": name}`"),
        ChangeErrors,
    )
)]
pub(super) async fn revoke(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(CredentialName { name }): ApiPath<CredentialName>,
) -> Result<Json<serde_json::Value>, ApiError> {
    s.coordinator.revoke_credential(&name).await?;
    Ok(Json(serde_json::json!({ "revoked": name })))
}

/// Clear a quarantine
///
/// The workers named `name` (a credential's name, a pool member's
/// `NAME/N` written `NAME%2FN`, or any worker's name) were quarantined;
/// they may join again, untrusted. What they reported stays discarded.
#[utoipa::path(
    post,
    operation_id = "workers_clear_quarantine",
    path = "/api/workers/{name}/clear",
    tag = "workers",
    security(("token" = [])),
    params(CredentialName),
    responses(
        (status = 200, description = "`{\"cleared\": name, \"workers\": n}`"),
        ChangeErrors,
    )
)]
pub(super) async fn clear(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(CredentialName { name }): ApiPath<CredentialName>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let workers = s.coordinator.clear_quarantine(&name).await?;
    Ok(Json(
        serde_json::json!({ "cleared": name, "workers": workers }),
    ))
}

/// Rotate a worker credential's token
///
/// A new token (shown this once); the old one is refused from now on.
#[utoipa::path(
    post,
    operation_id = "workers_rotate_credential",
    path = "/api/workers/{name}/rotate",
    tag = "workers",
    security(("token" = [])),
    params(CredentialName),
    responses(
        (status = 200, description = "the credential and its new token", body = Issued),
        ChangeErrors,
    )
)]
pub(super) async fn rotate(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(CredentialName { name }): ApiPath<CredentialName>,
) -> Result<Json<Issued>, ApiError> {
    let token = s.coordinator.rotate_credential(&name).await?;
    let pool = s
        .coordinator
        .credential_list()
        .await?
        .into_iter()
        .find(|c| c.name == name)
        .is_some_and(|c| c.pool);
    Ok(Json(Issued { name, pool, token }))
}
