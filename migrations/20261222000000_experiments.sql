-- Experiments (POST /api/experiments, coordinator --experiment FILE): a run
-- configuration with seeds and a sweep, stored as written (`spec`, JSON:
-- evolution::experiment::ExperimentSpec), and the runs it planned, each
-- marked with its experiment and its arm (the sweep's settings, `key=value,…`;
-- '' without a sweep). A run of no experiment has neither.
CREATE TABLE experiments (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    name       TEXT NOT NULL UNIQUE,
    spec       TEXT NOT NULL,
    -- 1 once every run it plans was created: a run deleted afterwards is
    -- not created again.
    complete   INTEGER NOT NULL DEFAULT 0 CHECK (complete IN (0, 1)),
    created_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
ALTER TABLE runs ADD COLUMN experiment_id INTEGER REFERENCES experiments (id);
ALTER TABLE runs ADD COLUMN arm TEXT;
CREATE INDEX runs_by_experiment ON runs (experiment_id) WHERE experiment_id IS NOT NULL;

-- The §V-C evaluation of an experiment's run's final champion against the
-- knowledge-based controller (its games are `games` rows of purpose 3, at
-- the run's last generation): one tally a world, `world` 0 the run's own
-- and 1, 2, ... the experiment's unseen worlds in their order; stored in the
-- transaction that stores the last of its games' results.
CREATE TABLE evaluations (
    run_id INTEGER NOT NULL REFERENCES runs (id),
    world  INTEGER NOT NULL,
    games  INTEGER NOT NULL,
    wins   INTEGER NOT NULL,
    losses INTEGER NOT NULL,
    draws  INTEGER NOT NULL,
    PRIMARY KEY (run_id, world)
);
