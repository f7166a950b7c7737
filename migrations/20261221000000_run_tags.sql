-- What a researcher writes on a run (README, "The API"): its tags (a JSON
-- array of strings, each once) and a markdown note; and an extension of its
-- planned length (`PATCH /api/runs/{id} {"generations": N}`), recorded
-- apart from the configuration, which stays as the run was created.
ALTER TABLE runs ADD COLUMN tags TEXT NOT NULL DEFAULT '[]';
ALTER TABLE runs ADD COLUMN note TEXT NOT NULL DEFAULT '';
ALTER TABLE runs ADD COLUMN extended_to INTEGER;
