-- The audit (docs/RELIABILITY.md §3a): whether a worker's results are
-- audited before a run ends. 0: the coordinator's own local workers and
-- workers that joined with the operator's token (their rules are as they
-- were: never checked, or spot-checked at the flat rate); 1: every other
-- worker. NULL: a worker of an earlier release (its rank was not kept),
-- audited like any other.
ALTER TABLE workers ADD COLUMN audited INTEGER CHECK (audited IN (0, 1));
