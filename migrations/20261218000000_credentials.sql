-- Workers with their own identity: a credential names a worker (or, for a
-- pool, every worker that shares it, joining as NAME/1, NAME/2, ...) and is
-- proven by a token of which only the SHA-256 is stored. Revoking deletes
-- the row. `settings.credentials_version` counts changes, so a running
-- coordinator notices one made by `coordinator workers ...` on its file.
CREATE TABLE credentials (
    name       TEXT    PRIMARY KEY CHECK (length(trim(name)) > 0),
    token_hash BLOB    NOT NULL UNIQUE CHECK (length(token_hash) = 32),
    pool       INTEGER NOT NULL DEFAULT 0 CHECK (pool IN (0, 1)),
    -- Members of a pool that joined (the next is members + 1).
    members    INTEGER NOT NULL DEFAULT 0,
    created_at TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    rotated_at TEXT
);

INSERT OR IGNORE INTO settings (key, value) VALUES ('credentials_version', '0');

-- Identities (a credential's name, or a pool member's NAME/N) whose word
-- counts alone: trust earned once (docs/RELIABILITY.md §3a) is kept across
-- restarts. A quarantine is kept on the workers' rows, by name, until an
-- operator clears it.
CREATE TABLE trusted_identities (
    name       TEXT PRIMARY KEY,
    trusted_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
