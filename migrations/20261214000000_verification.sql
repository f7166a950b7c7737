-- Result verification (issue 11): whether a result rests on two agreeing
-- workers, who played an exhibition game, which workers are quarantined,
-- the rollbacks a liar caused, and the coordinator's own settings (the seed
-- of its verification choices).

-- 1: two workers agreed on this result (it survives the quarantine of
-- either); 0: it rests on one worker's word.
ALTER TABLE games ADD COLUMN verified INTEGER NOT NULL DEFAULT 0 CHECK (verified IN (0, 1));

ALTER TABLE exhibitions ADD COLUMN worker TEXT;

-- A quarantined worker's calls are refused, and so is any worker that joins
-- under its name.
ALTER TABLE workers ADD COLUMN quarantined_at TEXT;
ALTER TABLE workers ADD COLUMN quarantine_reason TEXT;

CREATE TABLE rollbacks (
    id              INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id          INTEGER NOT NULL REFERENCES runs (id),
    -- Generations done before, and the generation the run went back to.
    from_generation INTEGER NOT NULL,
    to_generation   INTEGER NOT NULL,
    worker          TEXT    NOT NULL,
    reason          TEXT    NOT NULL,
    at              TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);

CREATE TABLE settings (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
