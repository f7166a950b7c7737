//! The OpenAPI document of this API. `coordinator/tests/api.rs` checks
//! both ways that it lists exactly the routed paths, and `tests/contract.rs`
//! has Schemathesis check the API against it.

use super::typed;
use axum::response::Response;

pub const OPENAPI: &str = include_str!("openapi.json");

pub(super) async fn document() -> Response {
    typed("application/json", OPENAPI)
}
