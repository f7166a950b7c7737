-- Compact storage (issue 13): about 16 times less database a generation.
--
-- * Genomes get an integer id, and every table names a genome by that id
--   instead of its 64-character hash. The hash is kept once, as 32 bytes.
-- * A genome's body becomes the binary form the wire uses (only the
--   non-zero weights), zstd-compressed; an offspring's is compressed
--   against its parent's (`base`), so it holds little more than the
--   weights its mutation changed. Rows copied here keep their
--   `evoctf-genome/1` JSON text: the coordinator compacts them at start,
--   checking each against its hash before it replaces it
--   (`Store::compact_genomes`).
-- * A result is stored as columns, not as JSON; a time as milliseconds.
-- * A genome imported by a user is marked so (deleting a run keeps it).
-- * The knowledge-based controller of an exhibition game is NULL, not the
--   string 'kb'.
-- * Runs created before keep recording a replay every generation
--   (`replays_every` = 1); new runs record fewer (docs/MODEL.md §5).
--
-- Every value is carried over exactly: coordinator/tests/migrations.rs
-- compares each row of the committed fixture databases before and after.

CREATE TABLE genomes_new (
    id    INTEGER PRIMARY KEY,
    -- SHA-256 of the genome's canonical evoctf-genome/1 JSON.
    hash  BLOB    NOT NULL UNIQUE CHECK (length(hash) = 32),
    -- BLOB: codec byte, then zstd (coordinator/src/store/codec.rs); TEXT:
    -- evoctf-genome/1 JSON of an earlier release, until compacted.
    body  BLOB    NOT NULL,
    -- The genome whose binary form `body` is compressed against.
    base  INTEGER REFERENCES genomes_new (id),
    -- Length of the chain of bases below it (0: none).
    depth INTEGER NOT NULL DEFAULT 0 CHECK (depth >= 0),
    -- A user imported it (POST /api/genomes): deleting runs never deletes
    -- it. Of an earlier release's genomes, those in no population.
    imported INTEGER NOT NULL DEFAULT 0 CHECK (imported IN (0, 1))
);
INSERT INTO genomes_new (hash, body, imported)
SELECT unhex(g.hash), g.body,
    NOT EXISTS (SELECT 1 FROM population p WHERE p.genome = g.hash)
FROM genomes g ORDER BY g.rowid;

CREATE TABLE population_new (
    run_id     INTEGER NOT NULL REFERENCES runs (id),
    generation INTEGER NOT NULL,
    slot       INTEGER NOT NULL,
    genome     INTEGER NOT NULL REFERENCES genomes_new (id),
    fitness    REAL,
    PRIMARY KEY (run_id, generation, slot)
) WITHOUT ROWID;
INSERT INTO population_new (run_id, generation, slot, genome, fitness)
SELECT p.run_id, p.generation, p.slot, g.id, p.fitness
FROM population p JOIN genomes_new g ON g.hash = unhex(p.genome);

-- An outcome (arena::Outcome): winner 0 red, 1 green, 2 draw; NULL until
-- a result is accepted, and then every result column is set.
CREATE TABLE games_new (
    id              INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id          INTEGER NOT NULL REFERENCES runs (id),
    generation      INTEGER NOT NULL,
    slot            INTEGER NOT NULL,
    -- Pair k, colour c: 2k + c; the slot's member is red on even legs.
    leg             INTEGER NOT NULL CHECK (leg >= 0),
    -- Index into the run's training worlds.
    world           INTEGER NOT NULL DEFAULT 0 CHECK (world >= 0),
    red             INTEGER NOT NULL REFERENCES genomes_new (id),
    green           INTEGER NOT NULL REFERENCES genomes_new (id),
    -- The u64 game seed, stored as the i64 with the same bits.
    seed            INTEGER NOT NULL,
    winner          INTEGER CHECK (winner IN (0, 1, 2)),
    ticks           INTEGER,
    red_distance    REAL,
    red_stuck       INTEGER,
    red_saturated   INTEGER,
    green_distance  REAL,
    green_stuck     INTEGER,
    green_saturated INTEGER,
    worker          TEXT,
    -- Milliseconds since 1970 (UTC) when the result was stored.
    finished_ms     INTEGER,
    verified        INTEGER NOT NULL DEFAULT 0 CHECK (verified IN (0, 1)),
    UNIQUE (run_id, generation, slot, leg)
);
INSERT INTO games_new (id, run_id, generation, slot, leg, world, red, green, seed,
    winner, ticks, red_distance, red_stuck, red_saturated, green_distance, green_stuck,
    green_saturated, worker, finished_ms, verified)
SELECT g.id, g.run_id, g.generation, g.slot, g.leg, g.world, r.id, n.id, g.seed,
    CASE json_extract(g.result, '$.winner') WHEN 'red' THEN 0 WHEN 'green' THEN 1 WHEN 'draw' THEN 2 END,
    json_extract(g.result, '$.ticks'),
    json_extract(g.result, '$.red.best_distance'),
    json_extract(g.result, '$.red.stuck'),
    json_extract(g.result, '$.red.saturated'),
    json_extract(g.result, '$.green.best_distance'),
    json_extract(g.result, '$.green.stuck'),
    json_extract(g.result, '$.green.saturated'),
    g.worker,
    CAST(round((julianday(g.finished_at) - 2440587.5) * 86400000.0) AS INTEGER),
    g.verified
FROM games g
JOIN genomes_new r ON r.hash = unhex(g.red)
JOIN genomes_new n ON n.hash = unhex(g.green)
ORDER BY g.id;
-- AUTOINCREMENT's high-water mark, so no id is ever handed out twice
-- (RENAME carries it over with the table).
INSERT INTO sqlite_sequence (name, seq)
SELECT 'games_new', 0 WHERE NOT EXISTS (SELECT 1 FROM sqlite_sequence WHERE name = 'games_new');
UPDATE sqlite_sequence
SET seq = max(seq, COALESCE((SELECT seq FROM sqlite_sequence WHERE name = 'games'), 0))
WHERE name = 'games_new';

CREATE TABLE generations_new (
    run_id      INTEGER NOT NULL REFERENCES runs (id),
    generation  INTEGER NOT NULL,
    best        REAL    NOT NULL,
    mean        REAL    NOT NULL,
    poorest     REAL    NOT NULL,
    wins        INTEGER NOT NULL,
    positive    INTEGER NOT NULL,
    champion    INTEGER NOT NULL REFERENCES genomes_new (id),
    duration_ms INTEGER NOT NULL,
    finished_at TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')),
    PRIMARY KEY (run_id, generation)
) WITHOUT ROWID;
INSERT INTO generations_new (run_id, generation, best, mean, poorest, wins, positive, champion, duration_ms, finished_at)
SELECT s.run_id, s.generation, s.best, s.mean, s.poorest, s.wins, s.positive, c.id, s.duration_ms, s.finished_at
FROM generations s JOIN genomes_new c ON c.hash = unhex(s.champion);

CREATE TABLE exhibitions_new (
    id              INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id          INTEGER NOT NULL REFERENCES runs (id),
    generation      INTEGER NOT NULL,
    kind            TEXT    NOT NULL CHECK (kind IN ('replay', 'absolute')),
    idx             INTEGER NOT NULL,
    -- NULL: the knowledge-based controller.
    red             INTEGER REFERENCES genomes_new (id),
    green           INTEGER REFERENCES genomes_new (id),
    seed            INTEGER NOT NULL,
    -- Whose side the champion is on.
    side            TEXT    NOT NULL CHECK (side IN ('red', 'green')),
    -- Robot whose sensor readings the replay records.
    sensor_robot    INTEGER NOT NULL DEFAULT 0,
    world           INTEGER NOT NULL DEFAULT 0 CHECK (world >= 0),
    winner          INTEGER CHECK (winner IN (0, 1, 2)),
    ticks           INTEGER,
    red_distance    REAL,
    red_stuck       INTEGER,
    red_saturated   INTEGER,
    green_distance  REAL,
    green_stuck     INTEGER,
    green_saturated INTEGER,
    -- The replay's JSON, zstd-compressed (deflate before release 0.3).
    replay          BLOB,
    worker          TEXT,
    UNIQUE (run_id, generation, kind, idx)
);
INSERT INTO exhibitions_new (id, run_id, generation, kind, idx, red, green, seed, side,
    sensor_robot, world, winner, ticks, red_distance, red_stuck, red_saturated,
    green_distance, green_stuck, green_saturated, replay, worker)
SELECT e.id, e.run_id, e.generation, e.kind, e.idx,
    (SELECT id FROM genomes_new WHERE e.red <> 'kb' AND hash = unhex(e.red)),
    (SELECT id FROM genomes_new WHERE e.green <> 'kb' AND hash = unhex(e.green)),
    e.seed, e.side, e.sensor_robot, e.world,
    CASE json_extract(e.result, '$.winner') WHEN 'red' THEN 0 WHEN 'green' THEN 1 WHEN 'draw' THEN 2 END,
    json_extract(e.result, '$.ticks'),
    json_extract(e.result, '$.red.best_distance'),
    json_extract(e.result, '$.red.stuck'),
    json_extract(e.result, '$.red.saturated'),
    json_extract(e.result, '$.green.best_distance'),
    json_extract(e.result, '$.green.stuck'),
    json_extract(e.result, '$.green.saturated'),
    e.replay, e.worker
FROM exhibitions e ORDER BY e.id;
INSERT INTO sqlite_sequence (name, seq)
SELECT 'exhibitions_new', 0 WHERE NOT EXISTS (SELECT 1 FROM sqlite_sequence WHERE name = 'exhibitions_new');
UPDATE sqlite_sequence
SET seq = max(seq, COALESCE((SELECT seq FROM sqlite_sequence WHERE name = 'exhibitions'), 0))
WHERE name = 'exhibitions_new';

CREATE TEMP TABLE violations_kept AS SELECT id, game_id, worker, detail, at FROM violations;

-- Children first: a table is dropped only once nothing refers to it.
DROP TABLE violations;
DROP TABLE games;
DROP TABLE population;
DROP TABLE generations;
DROP TABLE exhibitions;
DROP TABLE genomes;

ALTER TABLE genomes_new RENAME TO genomes;
ALTER TABLE population_new RENAME TO population;
ALTER TABLE games_new RENAME TO games;
ALTER TABLE generations_new RENAME TO generations;
ALTER TABLE exhibitions_new RENAME TO exhibitions;

CREATE TABLE violations (
    id      INTEGER PRIMARY KEY AUTOINCREMENT,
    game_id INTEGER NOT NULL REFERENCES games (id),
    worker  TEXT    NOT NULL,
    detail  TEXT    NOT NULL,
    at      TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
INSERT INTO violations (id, game_id, worker, detail, at)
SELECT id, game_id, worker, detail, at FROM violations_kept;
DROP TABLE violations_kept;

CREATE INDEX exhibitions_waiting ON exhibitions (run_id) WHERE winner IS NULL;

CREATE TRIGGER games_count_for_worker AFTER UPDATE OF winner ON games
WHEN OLD.winner IS NULL AND NEW.winner IS NOT NULL AND NEW.worker IS NOT NULL
BEGIN
    UPDATE workers
    SET games = games + 1, last_seen = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
    WHERE id = NEW.worker;
END;

UPDATE runs SET config = json_set(config, '$.replays_every', 1)
WHERE json_extract(config, '$.replays_every') IS NULL;
