-- Games played beside the tournament, for people rather than for evolution:
-- the champion's two games of each generation re-played with a replay
-- recorded ('replay'), and every K generations the champion against the
-- knowledge-based controller ('absolute'). They never feed fitness.
CREATE TABLE exhibitions (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id     INTEGER NOT NULL REFERENCES runs (id),
    generation INTEGER NOT NULL,
    kind       TEXT    NOT NULL CHECK (kind IN ('replay', 'absolute')),
    idx        INTEGER NOT NULL,
    -- Genome hashes, or 'kb'.
    red        TEXT    NOT NULL,
    green      TEXT    NOT NULL,
    seed       INTEGER NOT NULL,
    -- Whose side the champion is on in an absolute-fitness game.
    side       TEXT    NOT NULL CHECK (side IN ('red', 'green')),
    -- Robot whose sensor readings the replay records.
    sensor_robot INTEGER NOT NULL DEFAULT 0,
    result     TEXT,
    -- The replay's JSON, deflate-compressed.
    replay     BLOB,
    UNIQUE (run_id, generation, kind, idx)
);

CREATE TABLE absolute_fitness (
    run_id     INTEGER NOT NULL REFERENCES runs (id),
    generation INTEGER NOT NULL,
    games      INTEGER NOT NULL,
    wins       INTEGER NOT NULL,
    losses     INTEGER NOT NULL,
    draws      INTEGER NOT NULL,
    win_rate   REAL    NOT NULL,
    ci_low     REAL    NOT NULL,
    ci_high    REAL    NOT NULL,
    PRIMARY KEY (run_id, generation)
);
