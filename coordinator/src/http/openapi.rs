//! The OpenAPI document of this API, generated: its metadata and shared
//! pieces are here, each operation is the `#[utoipa::path]` of its handler,
//! and [`super::api`] registers route and operation together.
//! `coordinator/tests/api.rs` checks that every documented operation is
//! served, and `tests/contract.rs` has Schemathesis check the running API
//! against the document.

use super::{ApiError, DEFAULT_PAGE, MAX_PAGE, typed};
use crate::error::ErrorBody;
use axum::Extension;
use std::collections::BTreeMap;
use std::sync::Arc;
use utoipa::Number;
use utoipa::openapi::path::{Parameter, ParameterBuilder, ParameterIn};
use utoipa::openapi::response::ResponseBuilder;
use utoipa::openapi::schema::{ObjectBuilder, Schema, Type};
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::openapi::{Content, RefOr, Required, Response};
use utoipa::{IntoParams, IntoResponses, Modify, OpenApi, ToResponse, ToSchema};

#[derive(OpenApi)]
#[openapi(
    info(
        title = "evoctf coordinator",
        description = "Evolving neural controllers for robot teams playing Capture the Flag (Nelson, Grant and Lee, IRI 2003). Every error is {\"error\": {\"code\", \"message\"}} with a 4xx status (503 while the database's disk is full). Mutating endpoints need the operator's `Authorization: Bearer TOKEN` when the coordinator has a token (a reader's read-only token answers 403). When the API is served beyond loopback, reads need a token too (the operator's, a reader's from POST /api/readers, or the scrape token for /metrics), unless the coordinator runs with --public-reads; /healthz is always open. Lists take `limit` and `offset` and answer {items, total, next}: `next` is the path and query of the next page, null on the last.",
    ),
    components(
        schemas(super::schemas::RunConfigSchema, super::schemas::GenomeSchema, ErrorBody),
        responses(ErrorResponse)
    ),
    modifiers(&BearerToken, &WhoMayRead)
)]
pub(super) struct Document;

/// Every operation but `/healthz` may answer 401 (reads are private
/// when the API is served beyond loopback: docs/RELIABILITY.md, "Who may
/// read"), and every change 403 (a reader's token, which reads only).
struct WhoMayRead;

impl Modify for WhoMayRead {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::HttpMethod;
        for (path, item) in openapi.paths.paths.iter_mut() {
            if path == "/healthz" {
                continue;
            }
            for (method, operation) in [
                (HttpMethod::Get, item.get.as_mut()),
                (HttpMethod::Post, item.post.as_mut()),
                (HttpMethod::Put, item.put.as_mut()),
                (HttpMethod::Patch, item.patch.as_mut()),
                (HttpMethod::Delete, item.delete.as_mut()),
            ] {
                let Some(operation) = operation else { continue };
                let statuses: &[u16] = if method == HttpMethod::Get {
                    &[401]
                } else {
                    &[401, 403]
                };
                for (status, response) in errors(statuses) {
                    operation
                        .responses
                        .responses
                        .entry(status)
                        .or_insert(response);
                }
            }
        }
    }
}

/// The security scheme of mutating calls (`security(("token" = []))`).
struct BearerToken;

impl Modify for BearerToken {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        if let Some(components) = openapi.components.as_mut() {
            components.add_security_scheme(
                "token",
                SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
            );
        }
    }
}

/// Every error answer: `{"error": {"code", "message"}}`.
pub(super) struct ErrorResponse;

impl<'r> ToResponse<'r> for ErrorResponse {
    fn response() -> (&'r str, RefOr<Response>) {
        (
            "error",
            ResponseBuilder::new()
                .description("A problem with the request")
                .content(
                    "application/json",
                    Content::new(Some(RefOr::Ref(utoipa::openapi::Ref::from_schema_name(
                        ErrorBody::name(),
                    )))),
                )
                .into(),
        )
    }
}

/// The error answers an operation has, each the [`ErrorResponse`].
fn errors(statuses: &[u16]) -> BTreeMap<String, RefOr<Response>> {
    statuses
        .iter()
        .map(|status| {
            (
                status.to_string(),
                RefOr::Ref(utoipa::openapi::Ref::from_response_name("error")),
            )
        })
        .collect()
}

/// Reading something that may not exist: 400 (a bad path or query), 404.
pub(super) struct ReadErrors;

impl IntoResponses for ReadErrors {
    fn responses() -> BTreeMap<String, RefOr<Response>> {
        errors(&[400, 404])
    }
}

/// A list: 400 (a bad page).
pub(super) struct ListErrors;

impl IntoResponses for ListErrors {
    fn responses() -> BTreeMap<String, RefOr<Response>> {
        errors(&[400])
    }
}

/// Creating: 400 (a bad body), 401 (no token).
pub(super) struct CreateErrors;

impl IntoResponses for CreateErrors {
    fn responses() -> BTreeMap<String, RefOr<Response>> {
        errors(&[400, 401])
    }
}

/// Creating runs: 400 (a bad body, or a run too big for the memory limit
/// by itself), 401 (no token), 409 (it would not fit the memory limit
/// beside the runs held now).
pub(super) struct RunCreateErrors;

impl IntoResponses for RunCreateErrors {
    fn responses() -> BTreeMap<String, RefOr<Response>> {
        errors(&[400, 401, 409])
    }
}

/// Changing a run: 400, 401, 404, and 409 when its state does not allow it.
pub(super) struct ChangeErrors;

impl IntoResponses for ChangeErrors {
    fn responses() -> BTreeMap<String, RefOr<Response>> {
        errors(&[400, 401, 404, 409])
    }
}

fn integer(min: impl Into<Number>, max: impl Into<Number>) -> Schema {
    ObjectBuilder::new()
        .schema_type(Type::Integer)
        .minimum(Some(min))
        .maximum(Some(max))
        .into()
}

fn parameter(
    name: &str,
    at: ParameterIn,
    required: bool,
    description: &str,
    schema: Schema,
) -> Parameter {
    ParameterBuilder::new()
        .name(name)
        .parameter_in(at)
        .required(if required {
            Required::True
        } else {
            Required::False
        })
        .description(Some(description))
        .schema(Some(schema))
        .build()
}

/// `{id}` of a path: a positive integer.
pub(super) fn id_param(description: &str) -> Vec<Parameter> {
    vec![parameter(
        "id",
        ParameterIn::Path,
        true,
        description,
        integer(1, i64::MAX),
    )]
}

/// `{id}` of a run's path.
pub(super) struct RunIdParam;

impl IntoParams for RunIdParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        id_param("Run id")
    }
}

/// `{id}` of a game's path.
pub(super) struct GameId;

impl IntoParams for GameId {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![parameter(
            "id",
            ParameterIn::Path,
            true,
            "Game id",
            integer(1, i64::MAX),
        )]
    }
}

/// `{hash}` of a genome's path.
pub(super) struct GenomeHash;

impl IntoParams for GenomeHash {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![parameter(
            "hash",
            ParameterIn::Path,
            true,
            "Genome id: the SHA-256 of its canonical JSON, 64 hex digits",
            ObjectBuilder::new()
                .schema_type(Type::String)
                .pattern(Some("^[0-9a-f]{64}$"))
                .into(),
        )]
    }
}

/// `?limit=N&offset=M` of a list ([`super::Page`]).
pub(super) struct PageParams;

impl IntoParams for PageParams {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![
            parameter(
                "limit",
                ParameterIn::Query,
                false,
                &format!("Items at most (default {DEFAULT_PAGE})"),
                integer(1, MAX_PAGE),
            ),
            parameter(
                "offset",
                ParameterIn::Query,
                false,
                "Items skipped (default 0)",
                integer(0, u64::MAX),
            ),
        ]
    }
}

/// The filters and order of the runs list (beside `config.KEY=VALUE`,
/// which no schema of a fixed name can hold: a dotted key of the run
/// configuration and the value it must have).
pub(super) struct RunListParams;

impl IntoParams for RunListParams {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        let text = |max: usize| -> Schema {
            ObjectBuilder::new()
                .schema_type(Type::String)
                .max_length(Some(max))
                .into()
        };
        let one_of = |values: &[&str]| -> Schema {
            ObjectBuilder::new()
                .schema_type(Type::String)
                .enum_values(Some(values.iter().copied()))
                .into()
        };
        vec![
            parameter(
                "status",
                ParameterIn::Query,
                false,
                "Only runs of this status",
                one_of(&["running", "paused", "finished", "failed"]),
            ),
            parameter(
                "tag",
                ParameterIn::Query,
                false,
                "Only runs carrying this tag",
                text(super::runs::MAX_TAG),
            ),
            parameter(
                "q",
                ParameterIn::Query,
                false,
                "Only runs whose name contains this (case ignored)",
                text(super::runs::MAX_QUERY),
            ),
            parameter(
                "sort",
                ParameterIn::Query,
                false,
                "`newest` first (the default) or `oldest` first",
                one_of(&["newest", "oldest"]),
            ),
        ]
    }
}

/// `?generation=G`: a finished generation, default the latest.
pub(super) struct GenerationParam;

impl IntoParams for GenerationParam {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![parameter(
            "generation",
            ParameterIn::Query,
            false,
            "A finished generation (default: the latest)",
            integer(0, u32::MAX),
        )]
    }
}

/// `?generation=G`, required.
pub(super) struct RequiredGeneration;

impl IntoParams for RequiredGeneration {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![parameter(
            "generation",
            ParameterIn::Query,
            true,
            "A generation, finished or current",
            integer(0, u32::MAX),
        )]
    }
}

/// `?index=I` of a replay: 0, the champion red; 1, green.
pub(super) struct ReplayIndex;

impl IntoParams for ReplayIndex {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![parameter(
            "index",
            ParameterIn::Query,
            false,
            "Which of the champion's two games: 0, the champion red (default); 1, green",
            ObjectBuilder::new()
                .schema_type(Type::Integer)
                .enum_values(Some([0, 1]))
                .into(),
        )]
    }
}

/// This document.
#[utoipa::path(
    get,
    operation_id = "openapi_document",
    path = "/api/openapi.json",
    tag = "meta",
    responses((status = 200, description = "OpenAPI 3.1", content_type = "application/json"))
)]
pub(super) async fn document(
    Extension(document): Extension<Arc<utoipa::openapi::OpenApi>>,
) -> Result<axum::response::Response, ApiError> {
    let text = serde_json::to_string(&*document).map_err(|e| ApiError::Internal(e.into()))?;
    Ok(typed("application/json", text))
}
