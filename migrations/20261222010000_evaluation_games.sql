-- Evaluation games (purpose 3: experiments' §V-C evaluations, beside the
-- tournament, replay and absolute-fitness games). SQLite cannot change a
-- CHECK constraint in place, so the games table is built again as SQLite's
-- "other kinds of table schema changes" has it: the same columns, the
-- wider CHECK, every row and id carried over exactly (the AUTOINCREMENT
-- high-water mark too), the violations that refer to games kept, the
-- indexes made again. store/tests/migrations.rs compares each row of the
-- committed fixtures before and after.

CREATE TABLE games_new (
    id              INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id          INTEGER NOT NULL REFERENCES runs (id),
    generation      INTEGER NOT NULL,
    -- 0, tournament: counts towards its generation's fitness. 1, replay: one
    -- of the champion's games, recorded for the dashboard. 2, absolute: the
    -- champion against the knowledge-based controller (docs/MODEL.md §4.6).
    -- 3, evaluation: an experiment's run's final champion against it, §V-C,
    -- `world` 0 its own and 1, 2, ... its experiment's unseen worlds.
    -- (`dispatch::GameKind::code`; a 0 costs a row no byte beside its header.)
    purpose         INTEGER NOT NULL CHECK (purpose IN (0, 1, 2, 3)),
    -- A tournament game's slot, and its leg: pair k, colour c: 2k + c; the
    -- slot's member is red on even legs.
    slot            INTEGER,
    leg             INTEGER CHECK (leg >= 0),
    -- An exhibition game's index among its generation's games of its purpose.
    idx             INTEGER CHECK (idx >= 0),
    -- Index into the run's training worlds.
    world           INTEGER NOT NULL DEFAULT 0 CHECK (world >= 0),
    -- NULL: the knowledge-based controller (never in a tournament).
    red             INTEGER REFERENCES genomes (id),
    green           INTEGER REFERENCES genomes (id),
    -- The u64 game seed, stored as the i64 with the same bits.
    seed            INTEGER NOT NULL,
    -- An exhibition game's champion side.
    side            TEXT    CHECK (side IN ('red', 'green')),
    -- The robot whose sensor readings a replay records.
    sensor_robot    INTEGER,
    winner          INTEGER CHECK (winner IN (0, 1, 2)),
    ticks           INTEGER,
    red_distance    REAL,
    red_stuck       INTEGER,
    red_saturated   INTEGER,
    green_distance  REAL,
    green_stuck     INTEGER,
    green_saturated INTEGER,
    worker          TEXT,
    -- Milliseconds since 1970 (UTC) when the result was stored (exhibition
    -- results of earlier releases: NULL, they kept no time).
    finished_ms     INTEGER,
    verified        INTEGER NOT NULL DEFAULT 0 CHECK (verified IN (0, 1)),
    -- A replay's JSON, zstd-compressed (deflate before release 0.3).
    replay          BLOB,
    CHECK (CASE purpose
        WHEN 0 THEN slot IS NOT NULL AND leg IS NOT NULL AND idx IS NULL
            AND red IS NOT NULL AND green IS NOT NULL AND side IS NULL
            AND sensor_robot IS NULL AND replay IS NULL
        ELSE slot IS NULL AND leg IS NULL AND idx IS NOT NULL AND side IS NOT NULL
            AND sensor_robot IS NOT NULL
    END)
);

INSERT INTO games_new (id, run_id, generation, purpose, slot, leg, idx, world, red, green, seed, side, sensor_robot, winner, ticks, red_distance, red_stuck, red_saturated, green_distance, green_stuck, green_saturated, worker, finished_ms, verified, replay)
SELECT id, run_id, generation, purpose, slot, leg, idx, world, red, green, seed, side, sensor_robot, winner, ticks, red_distance, red_stuck, red_saturated, green_distance, green_stuck, green_saturated, worker, finished_ms, verified, replay FROM games ORDER BY id;

INSERT INTO sqlite_sequence (name, seq)
SELECT 'games_new', 0 WHERE NOT EXISTS (SELECT 1 FROM sqlite_sequence WHERE name = 'games_new');
UPDATE sqlite_sequence
SET seq = max(seq, COALESCE((SELECT seq FROM sqlite_sequence WHERE name = 'games'), 0),
              COALESCE((SELECT MAX(id) FROM games_new), 0))
WHERE name = 'games_new';

CREATE TEMP TABLE violations_kept AS SELECT id, game_id, worker, detail, at FROM violations;
CREATE TEMP TABLE violations_seq AS
SELECT COALESCE((SELECT seq FROM sqlite_sequence WHERE name = 'violations'), 0) AS n;
DROP TABLE violations;
DROP TABLE games;
ALTER TABLE games_new RENAME TO games;

CREATE TABLE violations (
    id      INTEGER PRIMARY KEY AUTOINCREMENT,
    game_id INTEGER NOT NULL REFERENCES games (id),
    worker  TEXT    NOT NULL,
    detail  TEXT    NOT NULL,
    at      TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
INSERT INTO violations (id, game_id, worker, detail, at)
SELECT id, game_id, worker, detail, at FROM violations_kept;
INSERT INTO sqlite_sequence (name, seq)
SELECT 'violations', 0 WHERE NOT EXISTS (SELECT 1 FROM sqlite_sequence WHERE name = 'violations');
UPDATE sqlite_sequence SET seq = max(seq, (SELECT n FROM violations_seq)) WHERE name = 'violations';
DROP TABLE violations_kept;
DROP TABLE violations_seq;

CREATE UNIQUE INDEX games_tournament ON games (run_id, generation, slot, leg)
WHERE purpose = 0;
CREATE UNIQUE INDEX games_exhibition ON games (run_id, generation, purpose, idx)
WHERE purpose <> 0;
CREATE INDEX games_waiting_exhibitions ON games (run_id)
WHERE winner IS NULL AND purpose <> 0;
