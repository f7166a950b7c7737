-- One games table (issue 12): a game is a game, whatever it is played for.
--
-- Tournament games and the games played beside them for watchers (a
-- champion's replayed games, its absolute-fitness games against the
-- knowledge-based controller) were two tables, told apart on the wire by
-- the sign of an id. They are now one table with a `purpose` column and
-- one id space: what identifies a tournament game (its slot and leg) and
-- what only an exhibition has (its index among the generation's games of
-- that purpose, the champion's side, the robot whose sensor a replay
-- records, the replay itself) are NULL where they do not apply, which a
-- CHECK enforces.
--
-- Tournament games keep their ids. Exhibition games are numbered after
-- every id the games table ever handed out, in their old order; nothing
-- stored refers to an exhibition's id (the API names a replay by its run,
-- generation and index).
--
-- Every value is carried over exactly: coordinator/tests/migrations.rs
-- compares each row of the committed fixture databases before and after.

CREATE TABLE games_new (
    id              INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id          INTEGER NOT NULL REFERENCES runs (id),
    generation      INTEGER NOT NULL,
    -- 0, tournament: counts towards its generation's fitness. 1, replay: one
    -- of the champion's games, recorded for the dashboard. 2, absolute: the
    -- champion against the knowledge-based controller (docs/MODEL.md §4.6).
    -- (`game::GameKind::code`; a 0 costs a row no byte beside its header.)
    purpose         INTEGER NOT NULL CHECK (purpose IN (0, 1, 2)),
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

INSERT INTO games_new (id, run_id, generation, purpose, slot, leg, world, red, green, seed,
    winner, ticks, red_distance, red_stuck, red_saturated, green_distance, green_stuck,
    green_saturated, worker, finished_ms, verified)
SELECT id, run_id, generation, 0, slot, leg, world, red, green, seed,
    winner, ticks, red_distance, red_stuck, red_saturated, green_distance, green_stuck,
    green_saturated, worker, finished_ms, verified
FROM games ORDER BY id;

-- After every id handed out so far (a deleted run's too).
CREATE TEMP TABLE exhibition_offset AS
SELECT max(COALESCE((SELECT MAX(id) FROM games), 0),
           COALESCE((SELECT seq FROM sqlite_sequence WHERE name = 'games'), 0)) AS n;

INSERT INTO games_new (id, run_id, generation, purpose, idx, world, red, green, seed, side,
    sensor_robot, winner, ticks, red_distance, red_stuck, red_saturated, green_distance,
    green_stuck, green_saturated, worker, replay)
SELECT (SELECT n FROM exhibition_offset) + ROW_NUMBER() OVER (ORDER BY e.id),
    e.run_id, e.generation, CASE e.kind WHEN 'replay' THEN 1 WHEN 'absolute' THEN 2 END,
    e.idx, e.world, e.red, e.green, e.seed, e.side,
    e.sensor_robot, e.winner, e.ticks, e.red_distance, e.red_stuck, e.red_saturated,
    e.green_distance, e.green_stuck, e.green_saturated, e.worker, e.replay
FROM exhibitions e ORDER BY e.id;

-- AUTOINCREMENT's high-water mark, so no id is ever handed out twice
-- (RENAME carries it over with the table).
INSERT INTO sqlite_sequence (name, seq)
SELECT 'games_new', 0 WHERE NOT EXISTS (SELECT 1 FROM sqlite_sequence WHERE name = 'games_new');
UPDATE sqlite_sequence
SET seq = max(seq, (SELECT n FROM exhibition_offset), COALESCE((SELECT MAX(id) FROM games_new), 0))
WHERE name = 'games_new';
DROP TABLE exhibition_offset;

CREATE TEMP TABLE violations_kept AS SELECT id, game_id, worker, detail, at FROM violations;
DROP TABLE violations;
DROP TABLE games;
DROP TABLE exhibitions;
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
DROP TABLE violations_kept;

CREATE UNIQUE INDEX games_tournament ON games (run_id, generation, slot, leg)
WHERE purpose = 0;
CREATE UNIQUE INDEX games_exhibition ON games (run_id, generation, purpose, idx)
WHERE purpose <> 0;
CREATE INDEX games_waiting_exhibitions ON games (run_id)
WHERE winner IS NULL AND purpose <> 0;

-- A worker is credited with the tournament games it played, as before.
CREATE TRIGGER games_count_for_worker AFTER UPDATE OF winner ON games
WHEN OLD.winner IS NULL AND NEW.winner IS NOT NULL AND NEW.worker IS NOT NULL
    AND NEW.purpose = 0
BEGIN
    UPDATE workers
    SET games = games + 1, last_seen = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
    WHERE id = NEW.worker;
END;
