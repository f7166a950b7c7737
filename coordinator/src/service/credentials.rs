//! Workers with their own identity: credentials issued, rotated and revoked
//! (through REST, or `coordinator workers ...` on the database file, which
//! a running coordinator notices within a second), checked by the gRPC
//! door on every call. Only the SHA-256 of a token is stored or kept.

use super::*;
use sha2::{Digest, Sha256};
use std::sync::RwLock;

/// A credential the doors accept: who presents its token.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Credential {
    pub name: String,
    /// Shared by many workers, who join as `NAME/1`, `NAME/2`, ...
    pub pool: bool,
}

/// The credential a worker joined with, and the identity it joined as.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Joined {
    pub credential: String,
    /// The credential's name, or a pool member's `NAME/N`.
    pub name: String,
}

/// The credentials by the hash of their token, as the gRPC door checks
/// them on every call (a read lock and a hash lookup), and the store's
/// version they were read at.
#[derive(Debug, Default)]
pub struct Credentials {
    by_hash: RwLock<HashMap<[u8; 32], Credential>>,
    /// The store's version they were read at, plus one (0: never read).
    read_at: AtomicU64,
    /// Held by a refresh: one at a time, so that one that read the store
    /// before a change never replaces what one after it read.
    refreshing: tokio::sync::Mutex<()>,
    /// The readers' names by the hash of their token, as the REST door
    /// checks them on every read when reads are private.
    readers: RwLock<HashMap<[u8; 32], String>>,
}

impl Credentials {
    /// Whether a credential of that name is current.
    pub fn has(&self, name: &str) -> bool {
        self.by_hash
            .read()
            .expect("a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)")
            .values()
            .any(|c| c.name == name)
    }

    /// The credential whose token is `token`, if one is.
    pub fn of_token(&self, token: &str) -> Option<Credential> {
        let hash = token_hash(token);
        self.by_hash
            .read()
            .expect("a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)")
            .get(&hash)
            .cloned()
    }

    /// The reader whose token is `token`, if one is.
    pub fn reader_of_token(&self, token: &str) -> Option<String> {
        self.readers
            .read()
            .expect("a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)")
            .get(&token_hash(token))
            .cloned()
    }

    /// The reader whose token's hash is `hash`, if one is.
    pub fn reader_of_hash(&self, hash: &[u8; 32]) -> Option<String> {
        self.readers
            .read()
            .expect("a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)")
            .get(hash)
            .cloned()
    }

    fn replace_readers(&self, rows: &[store::ReaderRow]) {
        let fresh = rows
            .iter()
            .filter_map(|r| Some((r.token_hash.as_slice().try_into().ok()?, r.name.clone())))
            .collect();
        *self.readers.write().expect(
            "a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)",
        ) = fresh;
    }

    fn replace(&self, rows: &[store::CredentialRow], version: u64) -> Vec<String> {
        let mut by_hash = self.by_hash.write().expect(
            "a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)",
        );
        let fresh: HashMap<[u8; 32], Credential> = rows
            .iter()
            .filter_map(|r| {
                let hash: [u8; 32] = r.token_hash.as_slice().try_into().ok()?;
                Some((
                    hash,
                    Credential {
                        name: r.name.clone(),
                        pool: r.pool,
                    },
                ))
            })
            .collect();
        let kept: HashSet<&str> = fresh.values().map(|c| c.name.as_str()).collect();
        let mut gone: Vec<String> = by_hash
            .values()
            .filter(|c| !kept.contains(c.name.as_str()))
            .map(|c| c.name.clone())
            .collect();
        gone.sort();
        gone.dedup();
        *by_hash = fresh;
        self.read_at.store(version + 1, Ordering::Relaxed);
        gone
    }
}

/// The SHA-256 of a token: what is stored and looked up.
pub fn token_hash(token: &str) -> [u8; 32] {
    Sha256::digest(token.as_bytes()).into()
}

/// A new token: 32 random bytes from the operating system, in hex.
pub fn new_token() -> Result<String> {
    let mut bytes = [0u8; 32];
    getrandom::fill(&mut bytes)
        .map_err(|e| EngineError::Unavailable(format!("no randomness for a token: {e}")))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// What is wrong with `name` as a credential's name, if anything: a worker
/// name (non-empty, printable, not too long) without `/`, which a pool's
/// members are numbered after.
pub fn credential_name_problem(name: &str) -> Option<String> {
    if let Some(problem) = proto::worker_name_problem(name) {
        return Some(problem);
    }
    if name != name.trim() {
        return Some("name: must not start or end with white space".into());
    }
    if name == "credentials" {
        return Some("name: \"credentials\" is reserved (GET /api/workers/credentials)".into());
    }
    name.contains('/')
        .then(|| "name: must not contain '/' (a pool's members join as NAME/1, NAME/2, ...)".into())
}

/// `name` as a credential's or a reader's name, or why not.
fn check_name(name: &str) -> Result<()> {
    match credential_name_problem(name) {
        Some(problem) => Err(EngineError::invalid(
            "name",
            problem.trim_start_matches("name: "),
        )),
        None => Ok(()),
    }
}

/// Issues credential `name` in `store` (the engine's call, and
/// `coordinator workers add` on a database file): returns its token.
pub async fn issue(store: &Store, name: &str, pool: bool) -> Result<String> {
    check_name(name)?;
    let token = new_token()?;
    let added = store
        .add_credential(name, pool, &token_hash(&token))
        .await
        .doing(|| format!("storing the credential {name:?}"))?;
    if !added {
        return Err(EngineError::Conflict(format!(
            "a credential named {name:?} exists: revoke it first, or rotate its token"
        )));
    }
    Ok(token)
}

/// Issues reader `name` (a read-only token) in `store` (the engine's call,
/// and `coordinator readers add` on a database file): returns its token.
pub async fn issue_reader(store: &Store, name: &str) -> Result<String> {
    check_name(name)?;
    let token = new_token()?;
    let added = store
        .add_reader(name, &token_hash(&token))
        .await
        .doing(|| format!("storing the reader {name:?}"))?;
    if !added {
        return Err(EngineError::Conflict(format!(
            "a reader named {name:?} exists: revoke it first"
        )));
    }
    Ok(token)
}

/// Revokes reader `name` in `store`.
pub async fn revoke_reader(store: &Store, name: &str) -> Result<()> {
    let revoked = store
        .revoke_reader(name)
        .await
        .doing(|| format!("revoking the reader {name:?}"))?;
    if !revoked {
        return Err(EngineError::NotFound(format!("no reader named {name:?}")));
    }
    Ok(())
}

/// Gives credential `name` in `store` a new token; returns it.
pub async fn rotate(store: &Store, name: &str) -> Result<String> {
    let token = new_token()?;
    let rotated = store
        .rotate_credential(name, &token_hash(&token))
        .await
        .doing(|| format!("rotating the credential {name:?}"))?;
    if !rotated {
        return Err(EngineError::NotFound(format!(
            "no credential named {name:?}"
        )));
    }
    Ok(token)
}

/// Revokes credential `name` in `store`.
pub async fn revoke(store: &Store, name: &str) -> Result<()> {
    let revoked = store
        .revoke_credential(name)
        .await
        .doing(|| format!("revoking the credential {name:?}"))?;
    if !revoked {
        return Err(EngineError::NotFound(format!(
            "no credential named {name:?}"
        )));
    }
    Ok(())
}

impl Coordinator {
    /// The credentials the gRPC door checks (shared with it).
    pub fn credentials(&self) -> Arc<Credentials> {
        self.credentials.clone()
    }

    /// Issues a credential: returns its token, which is not stored (only
    /// its hash) and cannot be read again.
    pub async fn issue_credential(&self, name: &str, pool: bool) -> Result<String> {
        let token = issue(&self.store, name, pool).await?;
        self.refresh_credentials().await?;
        Ok(token)
    }

    /// Gives credential `name` a new token (the old one stops working at
    /// once); returns it.
    pub async fn rotate_credential(&self, name: &str) -> Result<String> {
        let token = rotate(&self.store, name).await?;
        self.refresh_credentials().await?;
        Ok(token)
    }

    /// Revokes credential `name`: its calls are refused from now on, and
    /// the workers that joined with it are cut off.
    pub async fn revoke_credential(&self, name: &str) -> Result<()> {
        revoke(&self.store, name).await?;
        self.refresh_credentials().await
    }

    /// Issues a reader: returns its read-only token, which is not stored
    /// (only its hash) and cannot be read again.
    pub async fn issue_reader(&self, name: &str) -> Result<String> {
        let token = issue_reader(&self.store, name).await?;
        self.refresh_credentials().await?;
        Ok(token)
    }

    /// Revokes reader `name`: its token, and the dashboard sessions it
    /// opened, read nothing from now on.
    pub async fn revoke_reader(&self, name: &str) -> Result<()> {
        revoke_reader(&self.store, name).await?;
        self.refresh_credentials().await
    }

    /// Every reader (never a token).
    pub async fn reader_list(&self) -> Result<Vec<store::ReaderRow>> {
        self.store
            .readers()
            .await
            .doing(|| "reading the readers".to_string())
    }

    /// Every credential (never a token).
    pub async fn credential_list(&self) -> Result<Vec<store::CredentialRow>> {
        self.store
            .credentials()
            .await
            .doing(|| "reading the credentials".to_string())
    }

    /// Reads the credentials again if they changed (here or from the
    /// command line, on the same file), and cuts off the workers of those
    /// revoked: their leases go back to the queue and their results that
    /// wait for a second opinion are dropped (results that count stay).
    pub async fn refresh_credentials(&self) -> Result<()> {
        let _one_at_a_time = self.credentials.refreshing.lock().await;
        let version = self
            .store
            .credentials_version()
            .await
            .doing(|| "reading the credentials' version".to_string())?;
        if self.credentials.read_at.load(Ordering::Relaxed) == version + 1 {
            return Ok(());
        }
        let rows = self.credential_list().await?;
        let readers = self.reader_list().await?;
        self.credentials.replace_readers(&readers);
        let gone = self.credentials.replace(&rows, version);
        if gone.is_empty() {
            return Ok(());
        }
        let mut guard = self.lock();
        let s = &mut *guard;
        let cut: Vec<WorkerId> = s
            .identities
            .iter()
            .filter(|(_, j)| gone.contains(&j.credential))
            .map(|(w, _)| w.clone())
            .collect();
        for w in &cut {
            s.referee.revoke(&mut s.sched, w);
            s.sent.remove(w);
            s.identities.remove(w);
        }
        drop(guard);
        if !cut.is_empty() {
            self.available.notify_waiters();
        }
        tracing::warn!(credentials = ?gone, workers = cut.len(), "credentials revoked: their workers are cut off");
        Ok(())
    }

    /// The name a worker presenting `credential` joins under: the
    /// credential's, or for a pool its next member's (`NAME/N`).
    pub async fn identity_name(&self, credential: &Credential) -> Result<String> {
        if !credential.pool {
            return Ok(credential.name.clone());
        }
        let n = self
            .store
            .next_pool_member(&credential.name)
            .await
            .doing(|| format!("numbering a member of pool {:?}", credential.name))?
            .ok_or_else(|| {
                EngineError::NotFound(format!("no pool named {:?} (revoked?)", credential.name))
            })?;
        Ok(format!("{}/{n}", credential.name))
    }

    /// Records that `worker` joined with `credential` as identity `name`
    /// (the credential's name, or a pool member's). `false` if the
    /// credential was revoked meanwhile: the worker is cut off then.
    pub fn joined_with(&self, worker: &WorkerId, credential: &str, name: &str) -> bool {
        // Under the state's lock, which a revocation's cut-off takes too:
        // either this sees the credential gone, or the cut-off sees this
        // worker.
        let mut guard = self.lock();
        let s = &mut *guard;
        if !self.credentials.has(credential) {
            s.referee.revoke(&mut s.sched, worker);
            return false;
        }
        s.identities.insert(
            worker.clone(),
            Joined {
                credential: credential.to_string(),
                name: name.to_string(),
            },
        );
        true
    }

    /// Whether a call made with `credential` (`None`: the operator's token,
    /// or none) may speak for `worker`: only for a worker that joined with
    /// the same.
    pub fn speaks_for(&self, worker: &WorkerId, credential: Option<&str>) -> bool {
        self.lock()
            .identities
            .get(worker)
            .map(|j| j.credential.as_str())
            == credential
    }

    /// The rank identity `name` joins with: trusted if it earned trust
    /// before (kept across restarts), else `rank`.
    pub async fn rank_of_identity(&self, name: &str, rank: Rank) -> Result<Rank> {
        if rank != Rank::Untrusted {
            return Ok(rank);
        }
        let trusted = self
            .store
            .identity_trusted(name)
            .await
            .doing(|| format!("reading whether {name:?} is trusted"))?;
        Ok(if trusted { Rank::Trusted } else { rank })
    }

    /// Keeps the trust the identities in `names` earned.
    pub(super) async fn keep_trust(&self, names: &[String]) -> Result<()> {
        for name in names {
            self.store
                .trust_identity(name)
                .await
                .doing(|| format!("keeping the trust {name:?} earned"))?;
        }
        Ok(())
    }

    /// Clears the quarantine of the workers named `name`: they may join
    /// again (what they reported stays discarded).
    pub async fn clear_quarantine(&self, name: &str) -> Result<u64> {
        let cleared = self
            .store
            .clear_quarantine(name)
            .await
            .doing(|| format!("clearing the quarantine of {name:?}"))?;
        if cleared == 0 {
            return Err(EngineError::NotFound(format!(
                "no quarantined worker named {name:?}"
            )));
        }
        tracing::warn!(
            name,
            workers = cleared,
            "quarantine cleared by the operator"
        );
        Ok(cleared)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn credential_names_are_worker_names_without_a_slash() {
        assert_eq!(credential_name_problem("rack-1"), None);
        assert_eq!(credential_name_problem("k8s pool"), None);
        for (bad, why) in [
            ("", "must not be empty"),
            (" x", "white space"),
            ("a/b", "'/'"),
            ("tab\there", "printable"),
        ] {
            let problem = credential_name_problem(bad).unwrap_or_default();
            assert!(problem.contains(why), "{bad:?}: {problem}");
        }
    }

    #[test]
    fn tokens_are_random_hex_and_only_their_hash_is_looked_up() {
        let (a, b) = (new_token().unwrap(), new_token().unwrap());
        assert_eq!(a.len(), 64);
        assert!(a.bytes().all(|c| c.is_ascii_hexdigit()));
        assert_ne!(a, b);
        let c = Credentials::default();
        let row = store::CredentialRow {
            name: "rack-1".into(),
            pool: false,
            token_hash: token_hash(&a).to_vec(),
            created_at: String::new(),
            rotated_at: None,
        };
        assert!(c.replace(std::slice::from_ref(&row), 1).is_empty());
        assert_eq!(c.of_token(&a).map(|c| c.name), Some("rack-1".into()));
        assert_eq!(c.of_token(&b), None);
        // Revoked: gone from the lookup, and named as gone.
        assert_eq!(c.replace(&[], 2), vec!["rack-1".to_string()]);
        assert_eq!(c.of_token(&a), None);
    }
}
