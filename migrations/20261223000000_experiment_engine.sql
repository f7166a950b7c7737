-- Engine 2 for new runs (docs/MODEL.md §7): a run configuration that names
-- no engine now gets engine 2. Every experiment stored before this
-- migration created its runs on engine 1 (the engine for new runs then), so
-- its spec, stored as written, gets `config.game.engine = 1` where it says
-- none: the runs it has yet to create (after a crash) are engine 1 like
-- the ones it made, and its file, read again at start, is compared with
-- what the experiment was.
UPDATE experiments SET spec = json_set(spec, '$.config.game.engine', 1)
WHERE json_extract(spec, '$.config.game.engine') IS NULL;
