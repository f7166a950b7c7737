//! The wall-clock times the store writes (a generation's `finished_at`, a
//! game's `finished_ms`, a worker's `last_seen`, a run's `updated_at`):
//! never earlier than one it wrote before, in this process or an earlier
//! one on the same file.
//!
//! Nothing the service decides reads these: leases, flushes and long polls
//! run on the monotonic clock (`coordinator::service::clock`). They are
//! what the API and the dashboard show, and a time that jumps back (an NTP
//! step, a clock set by hand, a VM restored) would otherwise show a
//! generation finished before the one it followed. When the clock is set
//! back, the times written stand still at the latest one until the clock
//! catches up; when it jumps forward they follow it.

use std::sync::atomic::{AtomicI64, Ordering};

/// The latest time written, in milliseconds since the Unix epoch.
#[derive(Debug, Default)]
pub(crate) struct Wall {
    last_ms: AtomicI64,
}

/// The machine's wall clock, in milliseconds since the Unix epoch (0 for a
/// clock set before 1970).
fn system_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
}

impl Wall {
    /// Starts at `floor`, the latest time the database holds.
    pub(crate) fn starting_at(floor: i64) -> Wall {
        Wall {
            last_ms: AtomicI64::new(floor),
        }
    }

    /// Now, or the latest time given out if that is later.
    pub(crate) fn now_ms(&self) -> i64 {
        self.at(system_ms())
    }

    /// `sys`, or the latest time given out if that is later; `sys` is then
    /// the latest.
    fn at(&self, sys: i64) -> i64 {
        let before = self.last_ms.fetch_max(sys, Ordering::Relaxed);
        before.max(sys)
    }
}

/// SQL that reads a bound time in milliseconds as the store's text form of
/// a time (`2026-12-18T04:08:26.123Z`, as `strftime(…, 'now')` wrote).
/// `stamp!(N)` reads parameter `?N`.
macro_rules! stamp {
    () => {
        "strftime('%Y-%m-%dT%H:%M:%fZ', ? / 1000.0, 'unixepoch')"
    };
    ($n:literal) => {
        concat!(
            "strftime('%Y-%m-%dT%H:%M:%fZ', ?",
            $n,
            " / 1000.0, 'unixepoch')"
        )
    };
}
pub(crate) use stamp;

/// `UNION ALL` the latest `column` of `table` in milliseconds.
macro_rules! latest {
    ($column:ident, $table:ident) => {
        concat!(
            " UNION ALL SELECT CAST(round((julianday(MAX(",
            stringify!($column),
            ")) - 2440587.5) * 86400000.0) AS INTEGER) FROM ",
            stringify!($table)
        )
    };
}

/// The latest time the database holds, in milliseconds: the one recorded
/// in `settings` (`wall_ms`, written with every batch of results and every
/// generation close) and the latest of every other table's times (each
/// read once, at open).
pub(crate) const LATEST_SQL: &str = concat!(
    "SELECT MAX(v) FROM (
        SELECT CAST(value AS INTEGER) AS v FROM settings WHERE key = 'wall_ms'",
    latest!(finished_at, generations),
    latest!(updated_at, runs),
    latest!(last_seen, workers),
    latest!(quarantined_at, workers),
    latest!(at, rollbacks),
    latest!(at, violations),
    latest!(created_at, credentials),
    latest!(rotated_at, credentials),
    latest!(trusted_at, trusted_identities),
    latest!(created_at, experiments),
    ")"
);

/// Records `ms` as the latest time written, unless a later one is.
pub(crate) const RECORD_SQL: &str = "
    INSERT INTO settings (key, value) VALUES ('wall_ms', CAST(? AS TEXT))
    ON CONFLICT (key) DO UPDATE
    SET value = CAST(MAX(CAST(value AS INTEGER), CAST(excluded.value AS INTEGER)) AS TEXT)";

#[cfg(test)]
mod tests {
    use super::Wall;

    #[test]
    fn a_clock_set_back_stands_still_until_it_catches_up() {
        let wall = Wall::starting_at(1_000);
        assert_eq!(wall.at(900), 1_000, "below the floor");
        assert_eq!(wall.at(2_000), 2_000);
        assert_eq!(wall.at(2_000 - 3_600_000), 2_000, "an hour back");
        assert_eq!(wall.at(1_999), 2_000);
        assert_eq!(wall.at(2_001), 2_001, "caught up");
        assert_eq!(wall.at(2_001 + 3_600_000), 3_602_001, "an hour on");
    }

    #[test]
    fn times_given_out_from_many_threads_never_go_back() {
        let wall = std::sync::Arc::new(Wall::starting_at(0));
        let threads: Vec<_> = (0..4)
            .map(|t| {
                let wall = wall.clone();
                std::thread::spawn(move || {
                    let mut last = 0;
                    // Each thread's clock goes back now and then.
                    for i in 0..10_000i64 {
                        let got = wall.at(i * 10 - (i % 7) * 25 + t);
                        assert!(got >= last, "{got} after {last}");
                        last = got;
                    }
                })
            })
            .collect();
        for t in threads {
            t.join().unwrap();
        }
    }
}
