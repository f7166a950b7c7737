//! The REST API and the dashboard's pages (axum), one module a resource.
//! `router()` builds the whole service as a value, so tests call it with
//! `tower::ServiceExt::oneshot` and no socket.
//!
//! The extractors here do what every handler would otherwise repeat:
//! [`RunPath`] turns `{id}` into the stored run (or a 404), [`ApiQuery`]
//! parses a query string, [`Authorized`] checks the token of a mutating
//! call; [`access`] decides who may read. Each rejection is the API's JSON error, like every other error
//! ([`ApiError`]).

pub mod access;
mod champions;
mod charts;
mod credentials;
mod events;
mod experiments;
mod games;
mod genomes;
mod metrics;
mod openapi;
mod pages;
mod process;
mod readers;
mod runs;
pub mod schemas;

use crate::error::ApiError;
pub use crate::game::RunId;

use crate::service::Coordinator;
use crate::service::read::{Paged, RunRow, Window};
use axum::Router;
use axum::extract::{DefaultBodyLimit, FromRequestParts, Path, Query};
use axum::http::Uri;
use axum::http::request::Parts;
use axum::response::Response;
use axum::routing::get;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use utoipa::OpenApi;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Largest request body accepted.
pub const MAX_BODY_BYTES: usize = 4 * 1024 * 1024;

#[derive(Clone, Debug)]
pub struct AppState {
    pub coordinator: Arc<Coordinator>,
    /// The operator's token: reads and changes.
    pub token: Option<String>,
    /// Whether reads need a token.
    pub reads: access::Reads,
    /// A token that reads `/metrics` only (a Prometheus's).
    pub scrape_token: Option<String>,
    /// The dashboard's sessions.
    pub logins: Arc<access::Logins>,
}

impl AppState {
    /// The state of a coordinator with `token` whose reads are public (as
    /// on loopback).
    pub fn new(coordinator: Arc<Coordinator>, token: Option<String>) -> AppState {
        AppState {
            coordinator,
            token,
            reads: access::Reads::Public,
            scrape_token: None,
            logins: Arc::default(),
        }
    }

    /// The same with reads private.
    pub fn private_reads(self) -> AppState {
        AppState {
            reads: access::Reads::Private,
            ..self
        }
    }
}

/// The service: the REST API, each route registered together with its
/// operation in the OpenAPI document (`#[utoipa::path]` on its handler), so
/// no route goes undocumented and no documented path is left unrouted; and
/// the dashboard's pages, which are not part of the API.
pub fn router(state: AppState) -> Router {
    let (api, document) = api().split_for_parts();
    api.route("/", get(pages::index))
        .route("/runs/{id}", get(pages::run))
        .route("/experiments/{id}", get(pages::experiment))
        .route("/compare", get(pages::compare))
        .route("/static/dashboard.js", get(pages::script))
        .route("/login", get(access::login_form).post(access::login))
        .route("/logout", axum::routing::post(access::logout))
        .fallback(|| async { ApiError::NotFound("no such endpoint".into()) })
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            access::guard,
        ))
        .layer(axum::Extension(Arc::new(document)))
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(axum::middleware::from_fn(traced))
        .with_state(state)
}

/// A span for each request (`http.*`, the route as matched: no id of a
/// path is in a span's name), over every layer of the router, so a
/// request refused by [`access::guard`] is traced too.
async fn traced(request: axum::extract::Request, next: axum::middleware::Next) -> Response {
    use tracing::Instrument;
    if !shell::traces_on() {
        return next.run(request).await;
    }
    let route = request
        .extensions()
        .get::<axum::extract::MatchedPath>()
        .map(|p| p.as_str().to_owned());
    let span = tracing::info_span!(
        target: shell::SPANS,
        parent: None,
        "http",
        otel.name = format!("{} {}", request.method(), route.as_deref().unwrap_or("(no route)")),
        otel.kind = "server",
        otel.status_code = tracing::field::Empty,
        http.request.method = %request.method(),
        url.scheme = "http",
        http.route = route.as_deref(),
        url.path = request.uri().path(),
        http.response.status_code = tracing::field::Empty,
    );
    let response = next.run(request).instrument(span.clone()).await;
    let status = response.status();
    span.record("http.response.status_code", status.as_u16());
    if status.is_server_error() {
        span.record("otel.status_code", "ERROR");
    }
    response
}

/// The REST API's routes with the OpenAPI document they make.
pub fn api() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(openapi::Document::openapi())
        .routes(routes!(metrics::healthz))
        .routes(routes!(runs::list, runs::create))
        .routes(routes!(runs::get, runs::delete, runs::patch))
        .routes(routes!(runs::pause))
        .routes(routes!(runs::fork))
        .routes(routes!(runs::resume))
        .routes(routes!(runs::generations))
        .routes(routes!(runs::generations_csv))
        .routes(routes!(runs::absolute))
        .routes(routes!(runs::rollbacks))
        .routes(routes!(champions::json))
        .routes(routes!(champions::compact))
        .routes(routes!(champions::dot))
        .routes(routes!(champions::svg))
        .routes(routes!(charts::fitness))
        .routes(routes!(charts::wins))
        .routes(routes!(charts::absolute))
        .routes(routes!(games::of_generation))
        .routes(routes!(games::replay))
        .routes(routes!(games::replay_svg))
        .routes(routes!(games::one))
        .routes(routes!(genomes::import))
        .routes(routes!(genomes::get))
        .routes(routes!(metrics::workers, credentials::issue))
        .routes(routes!(credentials::list))
        .routes(routes!(credentials::revoke))
        .routes(routes!(credentials::rotate))
        .routes(routes!(credentials::clear))
        .routes(routes!(readers::list, readers::issue))
        .routes(routes!(readers::revoke))
        .routes(routes!(experiments::list, experiments::create))
        .routes(routes!(experiments::get, experiments::delete))
        .routes(routes!(experiments::pause))
        .routes(routes!(experiments::resume))
        .routes(routes!(experiments::export_json))
        .routes(routes!(experiments::export_csv))
        .routes(routes!(events::stream))
        .routes(routes!(openapi::document))
        .routes(routes!(metrics::prometheus))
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
        let id = parse_id(&raw, "run").map(RunId::new)?;
        state
            .coordinator
            .run(id)
            .await?
            .map(RunPath)
            .ok_or_else(|| ApiError::NotFound(format!("no run {id}")))
    }
}

/// A mutating call: it must come from the operator, if the coordinator has
/// a token (`Authorization: Bearer TOKEN`, compared in constant time, or
/// a dashboard session opened with it: a reader's token is refused with
/// 403), and come
/// from no other site: a body is JSON (`Content-Type: application/json`,
/// which a browser sends across sites only after asking), and a browser's
/// request from another origin (`Sec-Fetch-Site`, `Origin`) is refused, so
/// that a web page cannot change a coordinator that has no token (on
/// loopback every change is authorised), not even by a body-less form post
/// to `…/pause`.
#[derive(Debug)]
pub struct Authorized;

/// Why a change is refused as sent from another site, if it is.
fn cross_site(headers: &axum::http::HeaderMap) -> Option<String> {
    use axum::http::header::CONTENT_TYPE;
    let text = |name| {
        headers
            .get(name)
            .map(|v| v.to_str().unwrap_or("(not text)"))
    };
    if let Some(kind) = text(CONTENT_TYPE) {
        let essence = kind.split(';').next().unwrap_or("").trim();
        if !essence.eq_ignore_ascii_case("application/json") {
            return Some(format!(
                "Content-Type: a change takes application/json, not {kind:?}"
            ));
        }
    }
    other_site(headers)
}

/// Why a request is refused as a browser's from another site's page, if
/// it is.
fn other_site(headers: &axum::http::HeaderMap) -> Option<String> {
    use axum::http::header::{HOST, ORIGIN};
    let text = |name| {
        headers
            .get(name)
            .map(|v| v.to_str().unwrap_or("(not text)"))
    };
    // A browser that says where a request comes from is believed (behind
    // a reverse proxy the Host may not be the page's); one that does not
    // (older browsers) is judged by its Origin against the Host.
    if let Some(site) = text(axum::http::HeaderName::from_static("sec-fetch-site")) {
        if matches!(site, "same-origin" | "none") {
            return None;
        }
        return Some(format!(
            "Sec-Fetch-Site: {site}: a change from another site's page is refused"
        ));
    }
    if let Some(origin) = text(ORIGIN) {
        let authority = origin.split_once("://").map(|(_, a)| a);
        if authority.is_none() || authority != text(HOST) {
            return Some(format!(
                "Origin: {origin}: a change from another site's page is refused"
            ));
        }
    }
    None
}

impl FromRequestParts<AppState> for Authorized {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        if let Some(why) = cross_site(&parts.headers) {
            return Err(ApiError::Invalid(why));
        }
        if state.token.is_none() {
            return Ok(Authorized);
        }
        // The layer over every route ([`access::guard`]) said who it is.
        let who = match parts.extensions.get::<access::Who>() {
            Some(who) => who.clone(),
            None => state.who(&parts.headers),
        };
        match who {
            access::Who::Operator => Ok(Authorized),
            access::Who::Reader(name) => Err(ApiError::Forbidden(format!(
                "the token of reader {name:?} reads only: a change needs the operator's"
            ))),
            access::Who::Scraper => Err(ApiError::Forbidden(
                "the scrape token reads /metrics only: a change needs the operator's".into(),
            )),
            access::Who::Anyone => Err(ApiError::Unauthorized),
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
/// 10000).
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Page {
    limit: Option<usize>,
    offset: Option<u64>,
}

pub const DEFAULT_PAGE: usize = 1000;
pub const MAX_PAGE: usize = 10_000;

impl Page {
    /// The page asked for, as the store reads it.
    fn window(&self) -> Result<Window, ApiError> {
        let limit = self.limit.unwrap_or(DEFAULT_PAGE);
        if limit == 0 || limit > MAX_PAGE {
            return Err(ApiError::invalid(
                "limit",
                &format!("must be within 1..={MAX_PAGE}, found {limit}"),
            ));
        }
        Ok(Window {
            limit: limit as u32,
            offset: self.offset.unwrap_or(0),
        })
    }
}

/// A page of a list as the API answers it: the items, how many the whole
/// list holds, and the path and query of the next page (`None` on the
/// last).
#[derive(Debug, Serialize, ToSchema)]
pub struct Listed<T> {
    items: Vec<T>,
    total: u64,
    next: Option<String>,
}

impl<T> Listed<T> {
    /// The page `window` of a list, asked for by `uri`.
    fn new<S>(paged: Paged<S>, window: Window, uri: &Uri, view: impl FnMut(S) -> T) -> Listed<T> {
        let end = window.offset.saturating_add(paged.items.len() as u64);
        let next = (!paged.items.is_empty() && end < paged.total).then(|| next_page(uri, end));
        Listed {
            items: paged.items.into_iter().map(view).collect(),
            total: paged.total,
            next,
        }
    }
}

/// `uri` with its `offset` set to `offset` (every other parameter kept).
fn next_page(uri: &Uri, offset: u64) -> String {
    let mut pairs: Vec<(String, String)> = uri
        .query()
        .and_then(|q| serde_urlencoded::from_str(q).ok())
        .unwrap_or_default();
    pairs.retain(|(k, _)| k != "offset");
    pairs.push(("offset".into(), offset.to_string()));
    let query = serde_urlencoded::to_string(&pairs).unwrap_or_default();
    format!("{}?{query}", uri.path())
}

/// A body with its content type.
fn typed(kind: &'static str, body: impl Into<axum::body::Body>) -> axum::response::Response {
    use axum::response::IntoResponse;
    ([(axum::http::header::CONTENT_TYPE, kind)], body.into()).into_response()
}
