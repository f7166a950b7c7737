//! The engine's one error: what a caller of the engine (REST, gRPC,
//! `main`) can be told, typed. HTTP and gRPC each map it in one place
//! (`crate::error`); nothing downcasts to learn what it is.

use crate::store::StoreError;

/// Why the engine could not do what it was asked.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// A value of the request is out of range or names nothing.
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    /// The request names something that does not exist.
    #[error("{0}")]
    NotFound(String),
    /// The request is valid, but the state of what it names does not
    /// allow it now (deleting a running run).
    #[error("{0}")]
    Conflict(String),
    /// It cannot now, and says why (it is shutting down); the same request
    /// may succeed later or elsewhere.
    #[error("{0}")]
    Unavailable(String),
    /// The store failed; `what` says what the engine was doing.
    #[error("{what}: {source}")]
    Storage {
        what: String,
        #[source]
        source: StoreError,
    },
    /// What the store holds or the engine computed contradicts itself (a
    /// stored configuration that no longer validates, a tournament of
    /// another size than planned): our fault, named.
    #[error("{0}")]
    Broken(String),
}

impl EngineError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> EngineError {
        EngineError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// Whether it is the database's disk being full (the engine waits for
    /// storage; the same request succeeds later).
    pub fn is_full(&self) -> bool {
        matches!(self, EngineError::Storage { source, .. } if source.is_full())
    }
}

impl From<StoreError> for EngineError {
    fn from(source: StoreError) -> EngineError {
        EngineError::Storage {
            what: "the store".into(),
            source,
        }
    }
}

/// Names what the engine was doing when the store failed.
pub(crate) trait Doing<T> {
    fn doing(self, what: impl FnOnce() -> String) -> Result<T, EngineError>;
}

impl<T> Doing<T> for Result<T, StoreError> {
    fn doing(self, what: impl FnOnce() -> String) -> Result<T, EngineError> {
        self.map_err(|source| EngineError::Storage {
            what: what(),
            source,
        })
    }
}

/// Something the engine expected to find.
pub(crate) trait Present<T> {
    /// `Broken` with `what` if it is not there.
    fn or_broken(self, what: impl FnOnce() -> String) -> Result<T, EngineError>;
}

impl<T> Present<T> for Option<T> {
    fn or_broken(self, what: impl FnOnce() -> String) -> Result<T, EngineError> {
        self.ok_or_else(|| EngineError::Broken(what()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_is_known_by_its_type() {
        let damaged = StoreError::Damaged("not a database".into());
        let e = EngineError::from(damaged);
        assert!(!e.is_full(), "a damaged file is not a full disk");
        assert_eq!(e.to_string(), "the store: not a database");
        assert_eq!(
            EngineError::invalid("population", "must be even").to_string(),
            "population: must be even"
        );
    }
}
