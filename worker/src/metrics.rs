//! What a worker counts, and its Prometheus text: games played by outcome,
//! the seconds a game takes (a histogram), leases, reconnects, results the
//! coordinator rejected, and what build this is. The counters are kept
//! whether or not anyone reads them (a few atomic additions a game); the
//! `worker` binary serves them at `--metrics ADDR` (`serve`).

use shell::Histogram;
use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::time::Duration;

/// The upper bounds (seconds) of the game-seconds histogram's buckets: a
/// short evolved game takes about a millisecond, a 1,000-tick benchmark
/// game about a second.
const GAME_SECONDS_BUCKETS: [f64; 12] = [
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
];

/// A worker's counters.
#[derive(Debug, Default)]
pub struct Metrics {
    /// Games played to the end, by winner: red, green, draw.
    games: [AtomicU64; 3],
    /// Games dropped because another worker's result settled them.
    cancelled: AtomicU64,
    /// Leased games this worker could not play (an invalid spec).
    failed: AtomicU64,
    game_seconds: GameSeconds,
    /// Lease replies that brought games, and the games they brought.
    leases: AtomicU64,
    games_leased: AtomicU64,
    /// Genomes received (with leases, or fetched by name).
    genomes_received: AtomicU64,
    /// Results reported, and those the coordinator rejected.
    reported: AtomicU64,
    rejected: AtomicU64,
    /// Joins after the first (a lost connection, a restarted coordinator).
    reconnects: AtomicU64,
    joins: AtomicU64,
    threads: AtomicU64,
    /// The protocol of its last join (4, or 3 against an older coordinator).
    protocol: AtomicU64,
}

/// The game-seconds histogram.
#[derive(Debug)]
struct GameSeconds(Histogram);

impl Default for GameSeconds {
    fn default() -> GameSeconds {
        GameSeconds(Histogram::new(&GAME_SECONDS_BUCKETS))
    }
}

/// How a game a worker was leased ended on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Played {
    Won(arena::Winner),
    Cancelled,
    Failed,
}

impl Metrics {
    pub fn new(threads: usize) -> Metrics {
        let m = Metrics::default();
        m.threads.store(threads as u64, Relaxed);
        m
    }

    /// A game ended as `how`, after `took` of play.
    pub fn game(&self, how: Played, took: Duration) {
        match how {
            Played::Won(w) => {
                let i = match w {
                    arena::Winner::Red => 0,
                    arena::Winner::Green => 1,
                    arena::Winner::Draw => 2,
                };
                self.games[i].fetch_add(1, Relaxed);
                self.game_seconds.0.observe(took);
            }
            Played::Cancelled => {
                self.cancelled.fetch_add(1, Relaxed);
            }
            Played::Failed => {
                self.failed.fetch_add(1, Relaxed);
            }
        }
    }

    pub fn leased(&self, games: usize, genomes: usize) {
        self.leases.fetch_add(1, Relaxed);
        self.games_leased.fetch_add(games as u64, Relaxed);
        self.genomes_received.fetch_add(genomes as u64, Relaxed);
    }

    pub fn fetched(&self, genomes: usize) {
        self.genomes_received.fetch_add(genomes as u64, Relaxed);
    }

    pub fn reported(&self, results: usize, rejected: usize) {
        self.reported.fetch_add(results as u64, Relaxed);
        self.rejected.fetch_add(rejected as u64, Relaxed);
    }

    /// A join succeeded (the first, or one after a lost connection), in
    /// `protocol`.
    pub fn joined(&self, protocol: u32) {
        self.protocol.store(u64::from(protocol), Relaxed);
        if self.joins.fetch_add(1, Relaxed) > 0 {
            self.reconnects.fetch_add(1, Relaxed);
        }
    }

    /// Games played to the end, all outcomes.
    pub fn games_played(&self) -> u64 {
        self.games.iter().map(|g| g.load(Relaxed)).sum()
    }

    /// The text exposition format (version 0.0.4).
    pub fn render(&self) -> String {
        let mut out = String::new();
        let mut family = |name: &str, kind: &str, help: &str| {
            let _ = write!(out, "# HELP {name} {help}\n# TYPE {name} {kind}\n");
        };
        family(
            "evoctf_worker_games_total",
            "counter",
            "Games played to the end, by winner.",
        );
        let mut samples = String::new();
        for (i, winner) in ["red", "green", "draw"].into_iter().enumerate() {
            let _ = writeln!(
                samples,
                "evoctf_worker_games_total{{winner=\"{winner}\"}} {}",
                self.games[i].load(Relaxed)
            );
        }
        out.push_str(&samples);
        let counters: [(&str, &str, &AtomicU64); 9] = [
            (
                "evoctf_worker_games_cancelled_total",
                "Leased games dropped because another worker's result settled them.",
                &self.cancelled,
            ),
            (
                "evoctf_worker_games_failed_total",
                "Leased games this worker could not play.",
                &self.failed,
            ),
            (
                "evoctf_worker_leases_total",
                "Lease replies that brought games.",
                &self.leases,
            ),
            (
                "evoctf_worker_games_leased_total",
                "Games leased.",
                &self.games_leased,
            ),
            (
                "evoctf_worker_genomes_received_total",
                "Genomes received, with leases or fetched by name.",
                &self.genomes_received,
            ),
            (
                "evoctf_worker_results_reported_total",
                "Results reported to the coordinator.",
                &self.reported,
            ),
            (
                "evoctf_worker_results_rejected_total",
                "Reported results the coordinator rejected.",
                &self.rejected,
            ),
            (
                "evoctf_worker_joins_total",
                "Joins to the coordinator.",
                &self.joins,
            ),
            (
                "evoctf_worker_reconnects_total",
                "Joins after the first: a lost connection or a restarted coordinator.",
                &self.reconnects,
            ),
        ];
        for (name, help, value) in counters {
            let _ = write!(
                out,
                "# HELP {name} {help}\n# TYPE {name} counter\n{name} {}\n",
                value.load(Relaxed)
            );
        }
        self.game_seconds.0.render(
            "evoctf_worker_game_seconds",
            "Seconds a game took to play, played to the end.",
            &mut out,
        );
        let _ = write!(
            out,
            "# HELP evoctf_worker_threads Games played at once.\n# TYPE evoctf_worker_threads gauge\nevoctf_worker_threads {}\n",
            self.threads.load(Relaxed)
        );
        let _ = write!(
            out,
            "# HELP evoctf_worker_build_info The worker's release, and the protocol it speaks with the coordinator (4, or 3 with a coordinator of the release before; the newest it has before it joined).\n# TYPE evoctf_worker_build_info gauge\nevoctf_worker_build_info{{version=\"{}\",protocol=\"{}\"}} 1\n",
            proto::RELEASE,
            match self.protocol.load(Relaxed) {
                0 => u64::from(proto::PROTOCOL),
                p => p,
            }
        );
        out
    }
}

/// Serves `metrics` at `GET /metrics` on `listener` until `shutdown`
/// turns true.
pub async fn serve(
    listener: tokio::net::TcpListener,
    metrics: std::sync::Arc<Metrics>,
    mut shutdown: tokio::sync::watch::Receiver<bool>,
) -> std::io::Result<()> {
    use axum::routing::get;
    let app = axum::Router::new().route(
        "/metrics",
        get(move || {
            let metrics = metrics.clone();
            async move {
                (
                    [(
                        axum::http::header::CONTENT_TYPE,
                        "text/plain; version=0.0.4; charset=utf-8",
                    )],
                    metrics.render(),
                )
            }
        }),
    );
    axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            let _ = shutdown.wait_for(|stop| *stop).await;
        })
        .await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_text_counts_what_was_played_in_cumulative_buckets() {
        let m = Metrics::new(4);
        m.joined(4);
        m.joined(4);
        m.leased(3, 2);
        m.game(Played::Won(arena::Winner::Red), Duration::from_micros(800));
        m.game(Played::Won(arena::Winner::Draw), Duration::from_millis(40));
        m.game(Played::Cancelled, Duration::ZERO);
        m.reported(2, 1);
        let text = m.render();
        for line in [
            "evoctf_worker_games_total{winner=\"red\"} 1",
            "evoctf_worker_games_total{winner=\"green\"} 0",
            "evoctf_worker_games_total{winner=\"draw\"} 1",
            "evoctf_worker_games_cancelled_total 1",
            "evoctf_worker_leases_total 1",
            "evoctf_worker_games_leased_total 3",
            "evoctf_worker_genomes_received_total 2",
            "evoctf_worker_results_rejected_total 1",
            "evoctf_worker_joins_total 2",
            "evoctf_worker_reconnects_total 1",
            "evoctf_worker_game_seconds_bucket{le=\"0.0005\"} 0",
            "evoctf_worker_game_seconds_bucket{le=\"0.001\"} 1",
            "evoctf_worker_game_seconds_bucket{le=\"0.025\"} 1",
            "evoctf_worker_game_seconds_bucket{le=\"0.05\"} 2",
            "evoctf_worker_game_seconds_bucket{le=\"+Inf\"} 2",
            "evoctf_worker_game_seconds_sum 0.0408",
            "evoctf_worker_game_seconds_count 2",
            "evoctf_worker_threads 4",
        ] {
            assert!(text.lines().any(|l| l == line), "{line:?} in\n{text}");
        }
        assert!(text.contains(&format!(
            "evoctf_worker_build_info{{version=\"{}\",protocol=\"{}\"}} 1",
            proto::RELEASE,
            proto::PROTOCOL
        )));
        assert_eq!(m.games_played(), 2);
    }
}
