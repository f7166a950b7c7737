-- Experiments (POST /api/experiments, coordinator --experiment FILE): a run
-- configuration with seeds and a sweep, stored as written (`spec`, JSON:
-- evolution::experiment::ExperimentSpec), and the runs it planned, each
-- marked with its experiment and its arm (the sweep's settings, `key=value,…`;
-- '' without a sweep). A run of no experiment has neither.
CREATE TABLE experiments (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    name       TEXT NOT NULL UNIQUE,
    spec       TEXT NOT NULL,
    created_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
ALTER TABLE runs ADD COLUMN experiment_id INTEGER REFERENCES experiments (id);
ALTER TABLE runs ADD COLUMN arm TEXT;
CREATE INDEX runs_by_experiment ON runs (experiment_id) WHERE experiment_id IS NOT NULL;
