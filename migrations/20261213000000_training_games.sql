-- Training options (docs/MODEL.md §5): an individual may play several
-- reciprocal pairs a generation (legs 0, 1 against its first opponent, 2, 3
-- against its second, ...), and a pair may be played in any of the run's
-- training worlds. SQLite cannot drop the CHECK that held `leg` to 0 or 1,
-- so the table is rebuilt, inside this migration's transaction. Its one
-- dependent, `violations`, is set aside first and made again after, so no
-- row ever points at a missing game and foreign keys stay on throughout.
CREATE TEMP TABLE violations_kept AS SELECT id, game_id, worker, detail, at FROM violations;
DROP TABLE violations;

CREATE TABLE games_new (
    id             INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id         INTEGER NOT NULL REFERENCES runs (id),
    generation     INTEGER NOT NULL,
    slot           INTEGER NOT NULL,
    -- Pair k, colour c: 2k + c; the slot's member is red on even legs.
    leg            INTEGER NOT NULL CHECK (leg >= 0),
    -- Index into the run's training worlds: 0 is its `world`, i its
    -- `training.worlds[i - 1]`.
    world          INTEGER NOT NULL DEFAULT 0 CHECK (world >= 0),
    red            TEXT    NOT NULL REFERENCES genomes (hash),
    green          TEXT    NOT NULL REFERENCES genomes (hash),
    seed           INTEGER NOT NULL,
    result         TEXT,
    worker         TEXT,
    finished_at    TEXT,
    UNIQUE (run_id, generation, slot, leg)
);

INSERT INTO games_new (id, run_id, generation, slot, leg, world, red, green, seed, result, worker, finished_at)
SELECT id, run_id, generation, slot, leg, 0, red, green, seed, result, worker, finished_at FROM games;

DROP TABLE games;
ALTER TABLE games_new RENAME TO games;

-- The UNIQUE index serves lookups by (run, generation); the old
-- games_by_generation index only repeated it and is not made again.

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

CREATE TRIGGER games_count_for_worker AFTER UPDATE OF result ON games
WHEN OLD.result IS NULL AND NEW.result IS NOT NULL AND NEW.worker IS NOT NULL
BEGIN
    UPDATE workers
    SET games = games + 1, last_seen = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
    WHERE id = NEW.worker;
END;

-- An exhibition replays one of the champion's games, which may have been
-- played in any training world.
ALTER TABLE exhibitions ADD COLUMN world INTEGER NOT NULL DEFAULT 0 CHECK (world >= 0);
