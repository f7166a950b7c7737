-- Engine versions (docs/MODEL.md §6): `game.engine` names the arithmetic
-- that computes a run's games. Every run stored before this migration was
-- computed by engine 1, the only one there was. Its configuration gets the
-- field filled in, so that it reads as engine 1 whatever a later release
-- gives a configuration that names none (a stored configuration is always
-- a filled-in one).
UPDATE runs SET config = json_set(config, '$.game.engine', 1)
WHERE json_type(config, '$.game') = 'object'
  AND json_extract(config, '$.game.engine') IS NULL;
