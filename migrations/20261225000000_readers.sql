-- Read-only tokens (docs/RELIABILITY.md, "Who may read"): a coordinator
-- served beyond loopback answers reads only to the operator's token or to
-- one of these. A reader is a name and the SHA-256 of its token (the token
-- is shown once, when issued); revoking deletes the row. A change bumps
-- `settings.credentials_version`, as a worker credential's does, so a
-- running coordinator notices one made by `coordinator readers ...`.
CREATE TABLE readers (
    name       TEXT PRIMARY KEY CHECK (length(trim(name)) > 0),
    token_hash BLOB NOT NULL UNIQUE CHECK (length(token_hash) = 32),
    created_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
