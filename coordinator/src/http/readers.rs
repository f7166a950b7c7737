//! Readers: read-only tokens for a coordinator whose reads are private
//! (served beyond loopback): issue one (its token shown once), list them
//! (never a token), revoke one. Only the operator issues and revokes.

use super::openapi::ChangeErrors;
use super::{ApiError, ApiPath, AppState, Authorized};
use axum::Json;
use axum::extract::State;
use axum::extract::rejection::JsonRejection;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A reader to issue.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct ReaderRequest {
    /// The reader's name: non-empty, printable, at most 256 bytes, without
    /// `/` and without white space at either end; unique among readers.
    #[schema(min_length = 1, max_length = 256)]
    name: String,
}

/// A reader and its token: shown once (only its hash is stored).
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct IssuedReader {
    name: String,
    /// Send it as `Authorization: Bearer TOKEN`, or log in with it on the
    /// dashboard's `/login`: it reads everything and changes nothing.
    token: String,
}

/// A reader, as listed (never its token).
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct ReaderView {
    name: String,
    created_at: String,
}

/// A path's `{name}` of a reader.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Path)]
pub(super) struct ReaderName {
    /// The reader's name.
    name: String,
}

/// Issue a read-only token
///
/// Its holder reads every route and page of a coordinator whose reads are
/// private, and changes nothing. The token is shown this once.
#[utoipa::path(
    post,
    operation_id = "readers_issue",
    path = "/api/readers",
    tag = "readers",
    security(("token" = [])),
    request_body(content = ReaderRequest, content_type = "application/json"),
    responses(
        (status = 201, description = "the reader and its token", body = IssuedReader),
        ChangeErrors,
    )
)]
pub(super) async fn issue(
    State(s): State<AppState>,
    _: Authorized,
    body: Result<Json<ReaderRequest>, JsonRejection>,
) -> Result<(StatusCode, Json<IssuedReader>), ApiError> {
    let Json(request) = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let token = s.coordinator.issue_reader(&request.name).await?;
    Ok((
        StatusCode::CREATED,
        Json(IssuedReader {
            name: request.name,
            token,
        }),
    ))
}

/// Readers
///
/// Every reader, by name; never a token.
#[utoipa::path(
    get,
    operation_id = "readers_list",
    path = "/api/readers",
    tag = "readers",
    responses((status = 200, description = "the readers", body = [ReaderView]))
)]
pub(super) async fn list(State(s): State<AppState>) -> Result<Json<Vec<ReaderView>>, ApiError> {
    Ok(Json(
        s.coordinator
            .reader_list()
            .await?
            .into_iter()
            .map(|r| ReaderView {
                name: r.name,
                created_at: r.created_at,
            })
            .collect(),
    ))
}

/// Revoke a read-only token
///
/// Its token, and the dashboard sessions opened with it, read nothing from
/// now on.
#[utoipa::path(
    delete,
    operation_id = "readers_revoke",
    path = "/api/readers/{name}",
    tag = "readers",
    security(("token" = [])),
    params(ReaderName),
    responses(
        (status = 200, description = "`{\"revoked\": name}`"),
        ChangeErrors,
    )
)]
pub(super) async fn revoke(
    State(s): State<AppState>,
    _: Authorized,
    ApiPath(ReaderName { name }): ApiPath<ReaderName>,
) -> Result<Json<serde_json::Value>, ApiError> {
    s.coordinator.revoke_reader(&name).await?;
    Ok(Json(serde_json::json!({ "revoked": name })))
}
