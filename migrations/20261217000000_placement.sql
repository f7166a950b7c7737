-- The placement option (docs/MODEL.md §3.4): `game.placement` says where
-- robots start, `anywhere` (the only rule before this release) or `home`.
--
-- Every run stored before this migration was played with robots placed
-- anywhere. Its configuration gets the option filled in with that rule (and
-- the ring's bounds at their defaults, unused by `anywhere`), so that it
-- reads as the game it was played in whatever the defaults of a later
-- release: a stored configuration is always a filled-in one (runs created
-- from now on are stored with every field written out).
UPDATE runs SET config = json_set(config,
    '$.game.placement', 'anywhere',
    '$.game.home_min', 0.4,
    '$.game.home_radius', 1.0)
WHERE json_type(config, '$.game') = 'object'
  AND json_extract(config, '$.game.placement') IS NULL;

-- A configuration without a `game` object (none was ever written by the
-- service, which stores the whole configuration) gets one with the rule.
UPDATE runs SET config = json_set(config,
    '$.game', json_object('placement', 'anywhere', 'home_min', 0.4, 'home_radius', 1.0))
WHERE json_type(config, '$.game') IS NULL;
