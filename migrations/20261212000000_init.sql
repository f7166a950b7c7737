-- evoctf's store. The coordinator is the only writer.

CREATE TABLE runs (
    id               INTEGER PRIMARY KEY AUTOINCREMENT,
    name             TEXT    NOT NULL,
    -- The complete run configuration (defaults filled in), JSON.
    config           TEXT    NOT NULL,
    status           TEXT    NOT NULL CHECK (status IN ('running', 'paused', 'finished', 'failed')),
    generations_done INTEGER NOT NULL DEFAULT 0,
    error            TEXT,
    created_at       TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    updated_at       TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);

-- Genomes are immutable and named by the SHA-256 of their canonical JSON.
CREATE TABLE genomes (
    hash       TEXT PRIMARY KEY,
    body       TEXT NOT NULL,
    created_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);

-- Each generation's population, in slot order, and its fitness once known.
CREATE TABLE population (
    run_id     INTEGER NOT NULL REFERENCES runs (id),
    generation INTEGER NOT NULL,
    slot       INTEGER NOT NULL,
    genome     TEXT    NOT NULL REFERENCES genomes (hash),
    fitness    REAL,
    PRIMARY KEY (run_id, generation, slot)
);

-- Every tournament game: who plays, from which seed, and its result.
-- Leases live in the coordinator's memory only: after a restart every game
-- without a result is handed out again, so a stored lease would never be
-- read, and writing one per lease would cost a transaction per batch.
CREATE TABLE games (
    id             INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id         INTEGER NOT NULL REFERENCES runs (id),
    generation     INTEGER NOT NULL,
    slot           INTEGER NOT NULL,
    leg            INTEGER NOT NULL CHECK (leg IN (0, 1)),
    red            TEXT    NOT NULL REFERENCES genomes (hash),
    green          TEXT    NOT NULL REFERENCES genomes (hash),
    -- The u64 game seed, stored as the i64 with the same bits.
    seed           INTEGER NOT NULL,
    -- The outcome (JSON) once a worker reported it; accepted once.
    result         TEXT,
    worker         TEXT,
    finished_at    TEXT,
    UNIQUE (run_id, generation, slot, leg)
);
CREATE INDEX games_by_generation ON games (run_id, generation);

CREATE TABLE generations (
    run_id           INTEGER NOT NULL REFERENCES runs (id),
    generation       INTEGER NOT NULL,
    best             REAL    NOT NULL,
    mean             REAL    NOT NULL,
    poorest          REAL    NOT NULL,
    wins             INTEGER NOT NULL,
    positive         INTEGER NOT NULL,
    champion         TEXT    NOT NULL REFERENCES genomes (hash),
    duration_ms      INTEGER NOT NULL,
    finished_at      TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    PRIMARY KEY (run_id, generation)
);

CREATE TABLE workers (
    id        TEXT PRIMARY KEY,
    name      TEXT    NOT NULL,
    threads   INTEGER NOT NULL,
    joined_at TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    last_seen TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    games     INTEGER NOT NULL DEFAULT 0
);

-- A second result for a game that disagreed with the accepted one.
CREATE TABLE violations (
    id      INTEGER PRIMARY KEY AUTOINCREMENT,
    game_id INTEGER NOT NULL REFERENCES games (id),
    worker  TEXT    NOT NULL,
    detail  TEXT    NOT NULL,
    at      TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
