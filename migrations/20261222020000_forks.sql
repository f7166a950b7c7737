-- A fork (POST /api/runs/{id}/fork): a run started from another run's
-- generation: its population, hall of fame and ancestors, with that run's
-- history before it copied in as the fork's own (inherited). Which run and
-- generation it was forked from is kept with it; a run that is no fork has
-- neither.
ALTER TABLE runs ADD COLUMN forked_from INTEGER;
ALTER TABLE runs ADD COLUMN forked_at INTEGER;
