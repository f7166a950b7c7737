//! Worker credentials: a name (or a pool's), the SHA-256 of its token, and
//! a version that counts every change (a running coordinator polls it to
//! notice a credential added, rotated or revoked from the command line).
//! Tokens themselves are never stored; the caller hashes them.

use super::*;
use crate::wall::stamp;

/// A credential as stored (never its token).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, sqlx::FromRow)]
pub struct CredentialRow {
    pub name: String,
    /// Many workers share it, joining as `NAME/1`, `NAME/2`, ...
    pub pool: bool,
    #[serde(skip)]
    pub token_hash: Vec<u8>,
    pub created_at: String,
    pub rotated_at: Option<String>,
}

impl Store {
    /// Adds a credential; `false` if one of that name exists (nothing is
    /// changed then).
    pub async fn add_credential(
        &self,
        name: &str,
        pool: bool,
        token_hash: &[u8; 32],
    ) -> Result<bool> {
        self.durably("store add_credential", async |tx| {
            let added = sqlx::query(concat!(
                "INSERT INTO credentials (name, token_hash, pool, created_at) VALUES (?, ?, ?, ",
                stamp!(),
                ") ON CONFLICT (name) DO NOTHING"
            ))
            .bind(name)
            .bind(&token_hash[..])
            .bind(pool)
            .bind(self.now_ms())
            .execute(&mut *tx)
            .await?
            .rows_affected()
                == 1;
            if added {
                bump_version(tx).await?;
            }
            Ok(added)
        })
        .await
    }

    /// Gives credential `name` a new token; `false` if there is none.
    pub async fn rotate_credential(&self, name: &str, token_hash: &[u8; 32]) -> Result<bool> {
        self.durably("store rotate_credential", async |tx| {
            let rotated = sqlx::query(concat!(
                "UPDATE credentials SET token_hash = ?, rotated_at = ",
                stamp!(),
                " WHERE name = ?"
            ))
            .bind(&token_hash[..])
            .bind(self.now_ms())
            .bind(name)
            .execute(&mut *tx)
            .await?
            .rows_affected()
                == 1;
            if rotated {
                bump_version(tx).await?;
            }
            Ok(rotated)
        })
        .await
    }

    /// Revokes (deletes) credential `name`, and the trust its identities
    /// earned (a credential issued again under the name starts untrusted);
    /// `false` if there is none.
    pub async fn revoke_credential(&self, name: &str) -> Result<bool> {
        // Durable before the caller says it is done (as every change of
        // credentials is): a revocation a power cut undid would let the
        // worker back in.
        self.durably("store revoke_credential", async |tx| {
        let revoked = sqlx::query("DELETE FROM credentials WHERE name = ?")
            .bind(name)
            .execute(&mut *tx)
            .await?
            .rows_affected()
            == 1;
        if revoked {
            sqlx::query(
                "DELETE FROM trusted_identities WHERE name = ?1 OR substr(name, 1, length(?1) + 1) = ?1 || '/'",
            )
            .bind(name)
            .execute(&mut *tx)
            .await?;
            bump_version(tx).await?;
        }
        Ok(revoked)
        })
        .await
    }

    /// Every credential, by name.
    pub async fn credentials(&self) -> Result<Vec<CredentialRow>> {
        Ok(sqlx::query_as(
            "SELECT name, pool, token_hash, created_at, rotated_at FROM credentials ORDER BY name",
        )
        .fetch_all(&self.pool)
        .await?)
    }

    /// The number that every change of the credentials moves on.
    pub async fn credentials_version(&self) -> Result<u64> {
        let v: String =
            sqlx::query_scalar("SELECT value FROM settings WHERE key = 'credentials_version'")
                .fetch_one(&self.pool)
                .await?;
        v.parse()
            .map_err(|e| StoreError::corrupt("settings.credentials_version", e))
    }

    /// The next member of pool `name` (1, 2, ...); `None` if there is no
    /// such pool.
    pub async fn next_pool_member(&self, name: &str) -> Result<Option<u32>> {
        let n: Option<i64> = sqlx::query_scalar(
            "UPDATE credentials SET members = members + 1 WHERE name = ? AND pool = 1
             RETURNING members",
        )
        .bind(name)
        .fetch_optional(&self.writer)
        .instrument(crate::transaction_span("store next_pool_member"))
        .await?;
        n.map(|n| int("credentials.members", n)).transpose()
    }
}

impl Store {
    /// Identity `name` (a credential's name, or a pool member's `NAME/N`)
    /// earned trust: kept across restarts, if its credential is still
    /// there (a revocation may have come between).
    pub async fn trust_identity(&self, name: &str) -> Result<()> {
        sqlx::query(concat!(
            "INSERT OR IGNORE INTO trusted_identities (name, trusted_at) SELECT ?1, ",
            stamp!(2),
            " WHERE EXISTS (SELECT 1 FROM credentials
                     WHERE name = ?1 OR substr(?1, 1, length(name) + 1) = name || '/')"
        ))
        .bind(name)
        .bind(self.now_ms())
        .execute(&self.writer)
        .instrument(crate::transaction_span("store trust_identity"))
        .await?;
        Ok(())
    }

    /// Whether identity `name` earned trust before.
    pub async fn identity_trusted(&self, name: &str) -> Result<bool> {
        Ok(
            sqlx::query_scalar::<_, i64>("SELECT COUNT(*) FROM trusted_identities WHERE name = ?")
                .bind(name)
                .fetch_one(&self.pool)
                .await?
                > 0,
        )
    }

    /// Clears the quarantine of the workers named `name` (an operator's
    /// decision: they may join again; what they reported stays
    /// discarded). Returns how many workers' rows it cleared.
    pub async fn clear_quarantine(&self, name: &str) -> Result<u64> {
        Ok(sqlx::query(
            "UPDATE workers SET quarantined_at = NULL, quarantine_reason = NULL
             WHERE name = ? AND quarantined_at IS NOT NULL",
        )
        .bind(name)
        .execute(&self.writer)
        .instrument(crate::transaction_span("store clear_quarantine"))
        .await?
        .rows_affected())
    }
}

pub(crate) async fn bump_version(tx: &mut sqlx::SqliteConnection) -> Result<()> {
    sqlx::query(
        "UPDATE settings SET value = CAST(value AS INTEGER) + 1 WHERE key = 'credentials_version'",
    )
    .execute(&mut *tx)
    .await?;
    Ok(())
}
