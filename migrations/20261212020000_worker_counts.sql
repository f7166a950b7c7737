-- A worker's count of accepted games follows from the results themselves:
-- the statement that stores a report's results also counts them, so a
-- report is one statement and one commit (no transaction around several).
CREATE TRIGGER games_count_for_worker AFTER UPDATE OF result ON games
WHEN OLD.result IS NULL AND NEW.result IS NOT NULL AND NEW.worker IS NOT NULL
BEGIN
    UPDATE workers
    SET games = games + 1, last_seen = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
    WHERE id = NEW.worker;
END;
