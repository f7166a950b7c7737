//! The REST API and the dashboard's pages (axum), one module a resource.
//! `router()` builds the whole service as a value, so tests call it with
//! `tower::ServiceExt::oneshot` and no socket.
//!
//! The extractors here do what every handler would otherwise repeat:
//! [`RunPath`] turns `{id}` into the stored run (or a 404), [`ApiQuery`]
//! parses a query string, [`Authorized`] checks the token of a mutating
//! call. Each rejection is the API's JSON error, like every other error
//! ([`ApiError`]).

mod champions;
mod charts;
mod events;
mod games;
mod genomes;
mod metrics;
mod openapi;
mod pages;
mod runs;

pub use crate::error::ApiError;
pub use openapi::OPENAPI;

use crate::service::Coordinator;
use crate::store::RunRow;
use axum::Router;
use axum::extract::{DefaultBodyLimit, FromRequestParts, Path, Query};
use axum::http::request::Parts;
use axum::routing::{get, post};
use serde::Deserialize;
use std::sync::Arc;

/// Largest request body accepted.
pub const MAX_BODY_BYTES: usize = 4 * 1024 * 1024;

#[derive(Clone, Debug)]
pub struct AppState {
    pub coordinator: Arc<Coordinator>,
    pub token: Option<String>,
}

pub fn router(state: AppState) -> Router {
    Router::new()
        .route("/healthz", get(metrics::healthz))
        .route("/api/runs", get(runs::list).post(runs::create))
        .route("/api/runs/{id}", get(runs::get).delete(runs::delete))
        .route("/api/runs/{id}/pause", post(runs::pause))
        .route("/api/runs/{id}/resume", post(runs::resume))
        .route("/api/runs/{id}/generations", get(runs::generations))
        .route("/api/runs/{id}/generations.csv", get(runs::generations_csv))
        .route("/api/runs/{id}/absolute", get(runs::absolute))
        .route("/api/runs/{id}/rollbacks", get(runs::rollbacks))
        .route("/api/runs/{id}/champion", get(champions::json))
        .route("/api/runs/{id}/champion.bin", get(champions::compact))
        .route("/api/runs/{id}/champion.dot", get(champions::dot))
        .route("/api/runs/{id}/champion.svg", get(champions::svg))
        .route("/api/runs/{id}/charts/fitness.svg", get(charts::fitness))
        .route("/api/runs/{id}/charts/wins.svg", get(charts::wins))
        .route("/api/runs/{id}/charts/absolute.svg", get(charts::absolute))
        .route("/api/runs/{id}/games", get(games::of_generation))
        .route("/api/runs/{id}/replay", get(games::replay))
        .route("/api/games/{id}", get(games::one))
        .route("/api/genomes", post(genomes::import))
        .route("/api/genomes/{hash}", get(genomes::get))
        .route("/api/workers", get(metrics::workers))
        .route("/api/events", get(events::stream))
        .route("/api/openapi.json", get(openapi::document))
        .route("/metrics", get(metrics::prometheus))
        .route("/", get(pages::index))
        .route("/runs/{id}", get(pages::run))
        .route("/static/dashboard.js", get(pages::script))
        .fallback(|| async { ApiError::NotFound("no such endpoint".into()) })
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .with_state(state)
}

/// A path parameter whose rejection (say, percent-encoded bytes that are not
/// UTF-8) is the API's JSON error like every other, not axum's plain text.
#[derive(Debug)]
pub struct ApiPath<T>(pub T);

impl<T, S> FromRequestParts<S> for ApiPath<T>
where
    T: serde::de::DeserializeOwned + Send,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        Path::<T>::from_request_parts(parts, state)
            .await
            .map(|Path(t)| ApiPath(t))
            .map_err(|e| ApiError::Invalid(format!("path: {}", e.body_text())))
    }
}

/// A query string, read strictly (unknown parameters are refused).
#[derive(Debug)]
pub struct ApiQuery<T>(pub T);

impl<T, S> FromRequestParts<S> for ApiQuery<T>
where
    T: serde::de::DeserializeOwned + Send,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        Query::<T>::from_request_parts(parts, state)
            .await
            .map(|Query(t)| ApiQuery(t))
            .map_err(|e| ApiError::Invalid(e.body_text()))
    }
}

/// The run named by the `{id}` of the path: 404 if there is none.
#[derive(Debug)]
pub struct RunPath(pub RunRow);

impl FromRequestParts<AppState> for RunPath {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        let ApiPath(raw) = ApiPath::<String>::from_request_parts(parts, state).await?;
        let id = parse_id(&raw, "run")?;
        state
            .coordinator
            .store
            .run(id)
            .await?
            .map(RunPath)
            .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))
    }
}

/// A mutating call: it must carry the coordinator's token, if it has one
/// (`Authorization: Bearer TOKEN`, compared in constant time).
#[derive(Debug)]
pub struct Authorized;

impl FromRequestParts<AppState> for Authorized {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        let Some(token) = &state.token else {
            return Ok(Authorized);
        };
        let given = parts
            .headers
            .get(axum::http::header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok());
        if crate::token::bearer_carries(given, token) {
            Ok(Authorized)
        } else {
            Err(ApiError::Unauthorized)
        }
    }
}

/// A positive id of a `what` (`run`, `game`), or a 404 naming it.
fn parse_id(raw: &str, what: &str) -> Result<i64, ApiError> {
    raw.parse::<i64>()
        .ok()
        .filter(|id| *id > 0)
        .ok_or_else(|| ApiError::NotFound(format!("no {what} {raw:?}")))
}

/// Lists are paginated: `?limit=N&offset=M` (default limit 1000, at most
/// 10000), oldest first.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Page {
    limit: Option<usize>,
    offset: Option<usize>,
}

pub const DEFAULT_PAGE: usize = 1000;
pub const MAX_PAGE: usize = 10_000;

impl Page {
    fn apply<T>(&self, items: Vec<T>) -> Result<Vec<T>, ApiError> {
        let limit = self.limit.unwrap_or(DEFAULT_PAGE);
        if limit == 0 || limit > MAX_PAGE {
            return Err(ApiError::invalid(
                "limit",
                &format!("must be within 1..={MAX_PAGE}, found {limit}"),
            ));
        }
        Ok(items
            .into_iter()
            .skip(self.offset.unwrap_or(0))
            .take(limit)
            .collect())
    }
}

/// A body with its content type.
fn typed(kind: &'static str, body: impl Into<axum::body::Body>) -> axum::response::Response {
    use axum::response::IntoResponse;
    ([(axum::http::header::CONTENT_TYPE, kind)], body.into()).into_response()
}
