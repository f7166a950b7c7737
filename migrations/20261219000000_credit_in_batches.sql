-- Capacity (issue 22): a worker's count of tournament results is kept by
-- the store's write of a batch of results (one statement per batch,
-- store::games::credit_workers) instead of a trigger that ran for every
-- game row written, at about three times the cost of the row's own update.
-- What is counted is unchanged: a tournament result written into a game
-- that had none, credited to the worker that reported it, which is marked
-- seen.
DROP TRIGGER IF EXISTS games_count_for_worker;
