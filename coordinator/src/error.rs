//! The coordinator's one error type for its callers: every API error has
//! one code, one HTTP status and one gRPC code, mapped here and nowhere
//! else. The service produces it (a bad run configuration, an unknown
//! genome); REST (`api`) and gRPC (`grpc`) only convert it.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use crate::service::EngineError;

/// An API error: one code, one HTTP status, one gRPC code.
#[derive(Debug)]
pub enum ApiError {
    /// The request names something that does not exist.
    NotFound(String),
    /// The request is malformed or a value is out of range.
    Invalid(String),
    /// The request is valid but the resource's state does not allow it
    /// (pausing a finished run).
    Conflict(String),
    /// A request without the right token.
    Unauthorized,
    /// A token that may not do this (a reader's, for a change).
    Forbidden(String),
    /// The service cannot do it now, and says why (the database's disk is
    /// full); the same request can succeed later.
    Unavailable(String),
    /// Our fault.
    Internal(anyhow::Error),
}

impl ApiError {
    pub fn invalid(field: &str, reason: &str) -> ApiError {
        ApiError::Invalid(format!("{field}: {reason}"))
    }

    pub fn code(&self) -> ErrorCode {
        match self {
            ApiError::NotFound(_) => ErrorCode::NotFound,
            ApiError::Invalid(_) => ErrorCode::InvalidRequest,
            ApiError::Conflict(_) => ErrorCode::Conflict,
            ApiError::Unauthorized => ErrorCode::Unauthorized,
            ApiError::Forbidden(_) => ErrorCode::Forbidden,
            ApiError::Unavailable(_) => ErrorCode::Unavailable,
            ApiError::Internal(_) => ErrorCode::Internal,
        }
    }

    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Invalid(_) => StatusCode::BAD_REQUEST,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn grpc(&self) -> tonic::Code {
        match self {
            ApiError::NotFound(_) => tonic::Code::NotFound,
            ApiError::Invalid(_) => tonic::Code::InvalidArgument,
            ApiError::Conflict(_) => tonic::Code::FailedPrecondition,
            ApiError::Unauthorized => tonic::Code::Unauthenticated,
            ApiError::Forbidden(_) => tonic::Code::PermissionDenied,
            ApiError::Unavailable(_) => tonic::Code::Unavailable,
            ApiError::Internal(_) => tonic::Code::Internal,
        }
    }

    fn message(&self) -> String {
        match self {
            ApiError::NotFound(m)
            | ApiError::Invalid(m)
            | ApiError::Conflict(m)
            | ApiError::Forbidden(m)
            | ApiError::Unavailable(m) => m.clone(),
            ApiError::Unauthorized => "this request needs `Authorization: Bearer TOKEN`".into(),
            ApiError::Internal(e) => format!("{e:#}"),
        }
    }
}

impl From<dashboard::charts::ChartError> for ApiError {
    fn from(e: dashboard::charts::ChartError) -> Self {
        ApiError::Internal(anyhow::Error::new(e).context("cannot draw the chart"))
    }
}

/// The one mapping of the engine's errors to the API's (and so to an HTTP
/// status and a gRPC code).
impl From<EngineError> for ApiError {
    fn from(e: EngineError) -> Self {
        match e {
            EngineError::Invalid { field, reason } => ApiError::invalid(&field, &reason),
            EngineError::NotFound(m) => ApiError::NotFound(m),
            EngineError::Conflict(m) => ApiError::Conflict(m),
            EngineError::Unavailable(m) => ApiError::Unavailable(m),
            EngineError::Storage { what, source } if source.is_full() => {
                ApiError::Unavailable(full_disk(&format!("{what}: {source}")))
            }
            e @ (EngineError::Storage { .. } | EngineError::Broken(_)) => {
                // Our fault: said here, whichever door it goes out of.
                tracing::error!(error = %e, "a request failed on the coordinator's side");
                ApiError::Internal(anyhow::anyhow!("{e}"))
            }
        }
    }
}

/// What a write refused for a full disk says.
fn full_disk(cause: &str) -> String {
    format!(
        "the database's disk is full ({cause}); reads still work, and writes resume when there is space"
    )
}

impl From<ApiError> for tonic::Status {
    fn from(e: ApiError) -> Self {
        tonic::Status::new(e.grpc(), e.message())
    }
}

/// What kind of error an answer reports (`error.code`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    NotFound,
    InvalidRequest,
    Conflict,
    Unauthorized,
    Forbidden,
    Unavailable,
    Internal,
}

/// The body of every error answer of the REST API.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Error)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorDetail {
    pub code: ErrorCode,
    /// What is wrong, naming the field or the resource.
    pub message: String,
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(e) = &self {
            tracing::error!(error = format!("{e:#}"), "request failed");
        }
        let body = ErrorBody {
            error: ErrorDetail {
                code: self.code(),
                message: self.message(),
            },
        };
        (self.status(), Json(body)).into_response()
    }
}

impl From<crate::store::StoreError> for ApiError {
    fn from(e: crate::store::StoreError) -> Self {
        if e.is_full() {
            return ApiError::Unavailable(full_disk(&e.to_string()));
        }
        ApiError::Internal(anyhow::Error::new(e))
    }
}
