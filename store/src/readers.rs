//! Readers: read-only tokens, by name, of which only the SHA-256 is stored
//! (the caller hashes them). A change moves `credentials_version` on, as a
//! worker credential's does, so that a running coordinator notices one
//! made on its file from the command line.

use super::*;
use crate::wall::stamp;

/// A reader as stored (never its token).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, sqlx::FromRow)]
pub struct ReaderRow {
    pub name: String,
    #[serde(skip)]
    pub token_hash: Vec<u8>,
    pub created_at: String,
}

impl Store {
    /// Adds reader `name`; `false` if one of that name exists (nothing is
    /// changed then).
    pub async fn add_reader(&self, name: &str, token_hash: &[u8; 32]) -> Result<bool> {
        self.durably("store add_reader", async |tx| {
            let added = sqlx::query(concat!(
                "INSERT INTO readers (name, token_hash, created_at) VALUES (?, ?, ",
                stamp!(),
                ") ON CONFLICT (name) DO NOTHING"
            ))
            .bind(name)
            .bind(&token_hash[..])
            .bind(self.now_ms())
            .execute(&mut *tx)
            .await?
            .rows_affected()
                == 1;
            if added {
                credentials::bump_version(tx).await?;
            }
            Ok(added)
        })
        .await
    }

    /// Revokes (deletes) reader `name`; `false` if there is none. Durable
    /// before it returns: a revocation a power cut undid would let the
    /// token read again.
    pub async fn revoke_reader(&self, name: &str) -> Result<bool> {
        self.durably("store revoke_reader", async |tx| {
            let revoked = sqlx::query("DELETE FROM readers WHERE name = ?")
                .bind(name)
                .execute(&mut *tx)
                .await?
                .rows_affected()
                == 1;
            if revoked {
                credentials::bump_version(tx).await?;
            }
            Ok(revoked)
        })
        .await
    }

    /// Every reader, by name.
    pub async fn readers(&self) -> Result<Vec<ReaderRow>> {
        Ok(
            sqlx::query_as("SELECT name, token_hash, created_at FROM readers ORDER BY name")
                .fetch_all(&self.pool)
                .await?,
        )
    }
}
