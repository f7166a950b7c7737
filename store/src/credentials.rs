//! Worker credentials: a name (or a pool's), the SHA-256 of its token, and
//! a version that counts every change (a running coordinator polls it to
//! notice a credential added, rotated or revoked from the command line).
//! Tokens themselves are never stored; the caller hashes them.

use super::*;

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
        let mut tx = self.write().await?;
        let added = sqlx::query(
            "INSERT INTO credentials (name, token_hash, pool) VALUES (?, ?, ?)
             ON CONFLICT (name) DO NOTHING",
        )
        .bind(name)
        .bind(&token_hash[..])
        .bind(pool)
        .execute(&mut *tx)
        .await?
        .rows_affected()
            == 1;
        if added {
            bump_version(&mut tx).await?;
        }
        tx.commit().await?;
        Ok(added)
    }

    /// Gives credential `name` a new token; `false` if there is none.
    pub async fn rotate_credential(&self, name: &str, token_hash: &[u8; 32]) -> Result<bool> {
        let mut tx = self.write().await?;
        let rotated = sqlx::query(
            "UPDATE credentials SET token_hash = ?,
                 rotated_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
             WHERE name = ?",
        )
        .bind(&token_hash[..])
        .bind(name)
        .execute(&mut *tx)
        .await?
        .rows_affected()
            == 1;
        if rotated {
            bump_version(&mut tx).await?;
        }
        tx.commit().await?;
        Ok(rotated)
    }

    /// Revokes (deletes) credential `name`, and the trust its identities
    /// earned (a credential issued again under the name starts untrusted);
    /// `false` if there is none.
    pub async fn revoke_credential(&self, name: &str) -> Result<bool> {
        let mut tx = self.write().await?;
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
            bump_version(&mut tx).await?;
        }
        tx.commit().await?;
        Ok(revoked)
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
        .fetch_optional(&self.pool)
        .await?;
        n.map(|n| int("credentials.members", n)).transpose()
    }
}

impl Store {
    /// Identity `name` (a credential's name, or a pool member's `NAME/N`)
    /// earned trust: kept across restarts, if its credential is still
    /// there (a revocation may have come between).
    pub async fn trust_identity(&self, name: &str) -> Result<()> {
        sqlx::query(
            "INSERT OR IGNORE INTO trusted_identities (name)
             SELECT ?1 WHERE EXISTS (SELECT 1 FROM credentials
                 WHERE name = ?1 OR substr(?1, 1, length(name) + 1) = name || '/')",
        )
        .bind(name)
        .execute(&self.pool)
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
        .execute(&self.pool)
        .await?
        .rows_affected())
    }
}

async fn bump_version(tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>) -> Result<()> {
    sqlx::query(
        "UPDATE settings SET value = CAST(value AS INTEGER) + 1 WHERE key = 'credentials_version'",
    )
    .execute(&mut **tx)
    .await?;
    Ok(())
}
