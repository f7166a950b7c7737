//! Genomes: import one (a run's `seed_genomes` can then name it), read one.

use super::openapi::{CreateErrors, GenomeHash, ReadErrors};
use super::schemas::GenomeSchema;
use super::{ApiError, ApiPath, AppState, Authorized, typed};
use crate::game::GenomeId;
use axum::Json;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::http::StatusCode;
use axum::response::Response;
use serde_json::{Value, json};

/// A stored genome
#[utoipa::path(
    get,
    operation_id = "genomes_get",
    path = "/api/genomes/{hash}",
    tag = "genomes",
    params(GenomeHash),
    responses(
        (status = 200, description = "evoctf-genome/1", body = GenomeSchema),
        ReadErrors,
    )
)]
pub(super) async fn get(
    State(s): State<AppState>,
    ApiPath(hash): ApiPath<String>,
) -> Result<Response, ApiError> {
    let Some(id) = GenomeId::parse(&hash.to_ascii_lowercase()) else {
        return Err(ApiError::NotFound(format!(
            "no genome {hash:?} (ids are 64 hex digits)"
        )));
    };
    let genome = s
        .coordinator
        .genome(&id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no genome {hash}")))?;
    Ok(typed("application/json", genome.to_json()))
}

/// Import a genome (validated)
#[utoipa::path(
    post,
    operation_id = "genomes_import",
    path = "/api/genomes",
    tag = "genomes",
    security(("token" = [])),
    request_body(content = GenomeSchema, content_type = "application/json"),
    responses(
        (status = 201, description = "its id, and its size"),
        CreateErrors,
    )
)]
pub(super) async fn import(
    State(s): State<AppState>,
    _: Authorized,
    body: Result<axum::body::Bytes, BytesRejection>,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    let body = body.map_err(|e| ApiError::Invalid(e.body_text()))?;
    let body = std::str::from_utf8(&body)
        .map_err(|_| ApiError::Invalid("genome: the body is not UTF-8 text".into()))?;
    let doc = neural::GenomeDocument::from_json(body)
        .map_err(|e| ApiError::Invalid(format!("genome: {e}")))?;
    let id = s.coordinator.import_genome(&doc.genome).await?;
    let g = &doc.genome;
    Ok((
        StatusCode::CREATED,
        Json(json!({
            "id": id, "inputs": g.inputs(), "neurons": g.neuron_count(),
            "connections": g.connection_count(),
        })),
    ))
}
