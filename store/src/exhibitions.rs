//! Exhibition games (a champion's replays and its absolute-fitness
//! measurement against the knowledge-based controller) and their tallies.

use super::*;

/// A game beside the tournament, inserted when a generation closes.
#[derive(Debug, Clone)]
pub struct PlannedExhibition {
    /// Numbered by the coordinator, like a tournament game.
    pub id: GameId,
    /// [`GameKind::Replay`] or [`GameKind::Absolute`].
    pub kind: GameKind,
    /// Its number among its generation's games of its kind.
    pub idx: u32,
    pub red: Player,
    pub green: Player,
    pub seed: u64,
    /// Index into the run's training worlds.
    pub world: usize,
    /// The champion's side.
    pub side: arena::Team,
    pub sensor_robot: u32,
}

/// An exhibition game waiting for its result, with its run's configuration.
#[derive(Debug, Clone)]
pub struct ExhibitionRow {
    pub run: RunId,
    pub generation: u32,
    pub config: RunConfig,
    pub game: PlannedExhibition,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct AbsoluteRow {
    pub generation: u32,
    pub games: u32,
    pub wins: u32,
    pub losses: u32,
    pub draws: u32,
    pub win_rate: f64,
    pub ci95: [f64; 2],
}

/// If every absolute-fitness game of (run, generation) is in, stores the
/// measurement (once) and returns it.
pub(crate) async fn close_absolute(
    tx: &mut sqlx::SqliteConnection,
    run: RunId,
    generation: u32,
) -> Result<Option<AbsoluteRow>> {
    #[derive(sqlx::FromRow)]
    struct Game {
        side: String,
        #[sqlx(flatten)]
        result: OutcomeRecord,
    }
    let rows: Vec<Game> = sqlx::query_as(concat!(
        "SELECT side, ",
        outcome_columns!(),
        " FROM games WHERE run_id = ? AND generation = ? AND purpose = ",
        purpose!(absolute)
    ))
    .bind(run)
    .bind(generation)
    .fetch_all(&mut *tx)
    .await?;
    let empty = rows.is_empty();
    let mut tally = arena::evaluation::Tally::default();
    for Game { side, result } in rows {
        let Some(outcome) = result.outcome("absolute-fitness result")? else {
            return Ok(None);
        };
        tally.add(
            &outcome,
            if side == "red" {
                arena::Team::Red
            } else {
                arena::Team::Green
            },
        );
    }
    if empty {
        return Ok(None);
    }
    let (lo, hi) = tally.ci95();
    sqlx::query(
        "INSERT OR IGNORE INTO absolute_fitness (run_id, generation, games, wins, losses, draws, win_rate, ci_low, ci_high)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(run)
    .bind(generation)
    .bind(tally.games())
    .bind(tally.wins)
    .bind(tally.losses)
    .bind(tally.draws)
    .bind(tally.win_rate())
    .bind(lo)
    .bind(hi)
    .execute(&mut *tx)
    .await?;
    Ok(Some(AbsoluteRow {
        generation,
        games: tally.games(),
        wins: tally.wins,
        losses: tally.losses,
        draws: tally.draws,
        win_rate: tally.win_rate(),
        ci95: [lo, hi],
    }))
}

/// A waiting exhibition game with its run's configuration, as SQLite
/// holds it.
#[derive(sqlx::FromRow)]
pub(crate) struct ExhibitionRecord {
    id: i64,
    run: RunId,
    generation: i64,
    purpose: i64,
    idx: Option<i64>,
    /// `None`: the knowledge-based controller.
    red: Option<GenomeId>,
    green: Option<GenomeId>,
    seed: i64,
    side: Option<String>,
    sensor_robot: Option<i64>,
    config: String,
    world: i64,
}

impl TryFrom<ExhibitionRecord> for ExhibitionRow {
    type Error = StoreError;

    fn try_from(r: ExhibitionRecord) -> Result<ExhibitionRow> {
        let what = format!("exhibition game {}", r.id);
        let kind = GameKind::from_code(r.purpose)
            .filter(|k| !k.is_tournament())
            .ok_or_else(|| StoreError::corrupt(&what, format!("purpose {}", r.purpose)))?;
        let side = match r.side.as_deref() {
            Some("red") => arena::Team::Red,
            Some("green") => arena::Team::Green,
            other => return Err(StoreError::corrupt(&what, format!("side {other:?}"))),
        };
        let player = |h: Option<GenomeId>| h.map_or(Player::Kb, Player::Genome);
        Ok(ExhibitionRow {
            run: r.run,
            generation: int("games.generation", r.generation)?,
            config: decode("run configuration", &r.config)?,
            game: PlannedExhibition {
                id: GameId::new(r.id),
                kind,
                idx: int("games.idx", r.idx.unwrap_or(-1))?,
                red: player(r.red),
                green: player(r.green),
                seed: seed_from_db(r.seed),
                world: int("games.world", r.world)?,
                side,
                sensor_robot: int("games.sensor_robot", r.sensor_robot.unwrap_or(-1))?,
            },
        })
    }
}

/// A row of `absolute_fitness`.
#[derive(sqlx::FromRow)]
pub(crate) struct AbsoluteRecord {
    #[sqlx(try_from = "i64")]
    generation: u32,
    #[sqlx(try_from = "i64")]
    games: u32,
    #[sqlx(try_from = "i64")]
    wins: u32,
    #[sqlx(try_from = "i64")]
    losses: u32,
    #[sqlx(try_from = "i64")]
    draws: u32,
    win_rate: f64,
    ci_low: f64,
    ci_high: f64,
}

impl Store {
    /// Exhibition games without a result (of one run's generation, or all).
    pub async fn pending_exhibitions(
        &self,
        only: Option<(i64, u32)>,
    ) -> Result<Vec<ExhibitionRow>> {
        let rows: Vec<ExhibitionRecord> = sqlx::query_as(concat!(
            "SELECT e.id, e.run_id AS run, e.generation, e.purpose, e.idx,
                    gr.hash AS red, gg.hash AS green,
                    e.seed, e.side, e.sensor_robot, r.config, e.world
             FROM games e JOIN runs r ON r.id = e.run_id
             LEFT JOIN genomes gr ON gr.id = e.red LEFT JOIN genomes gg ON gg.id = e.green
             WHERE e.winner IS NULL AND e.purpose <> ",
            purpose!(tournament),
            " AND (? IS NULL OR (e.run_id = ? AND e.generation = ?))
             ORDER BY e.id"
        ))
        .bind(only.map(|o| o.0))
        .bind(only.map(|o| o.0))
        .bind(only.map(|o| o.1))
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter().map(ExhibitionRow::try_from).collect()
    }

    /// Stores every absolute-fitness measurement whose games are all in but
    /// which was never stored (a release before 0.2 recorded the last game
    /// and the measurement in two steps, and a kill between them left it
    /// out). Returns how many were stored.
    pub async fn close_absolutes(&self) -> Result<usize> {
        #[derive(sqlx::FromRow)]
        struct Open {
            run_id: RunId,
            generation: u32,
        }
        let open: Vec<Open> = sqlx::query_as(concat!(
            "SELECT e.run_id, e.generation FROM games e
             WHERE e.purpose = ",
            purpose!(absolute),
            " AND NOT EXISTS (
                 SELECT 1 FROM absolute_fitness a
                 WHERE a.run_id = e.run_id AND a.generation = e.generation)
             GROUP BY e.run_id, e.generation
             HAVING COUNT(e.winner) = COUNT(*)"
        ))
        .fetch_all(&self.pool)
        .await?;
        let mut tx = self.write().await?;
        let mut closed = 0;
        for Open { run_id, generation } in open {
            if close_absolute(&mut tx, run_id, generation).await?.is_some() {
                closed += 1;
            }
        }
        tx.commit().await?;
        Ok(closed)
    }

    pub async fn absolute(&self, run: RunId) -> Result<Vec<AbsoluteRow>> {
        let rows: Vec<AbsoluteRecord> = sqlx::query_as(
            "SELECT generation, games, wins, losses, draws, win_rate, ci_low, ci_high
             FROM absolute_fitness WHERE run_id = ? ORDER BY generation",
        )
        .bind(run)
        .fetch_all(&self.pool)
        .await?;
        Ok(rows
            .into_iter()
            .map(|r| AbsoluteRow {
                generation: r.generation,
                games: r.games,
                wins: r.wins,
                losses: r.losses,
                draws: r.draws,
                win_rate: r.win_rate,
                ci95: [r.ci_low, r.ci_high],
            })
            .collect())
    }

    /// A recorded replay's JSON: of `generation` (default: the latest with
    /// one) and game `index` (0 or 1, the champion's two games).
    pub async fn replay(
        &self,
        run: RunId,
        generation: Option<u32>,
        index: u32,
    ) -> Result<Option<(u32, Vec<u8>)>> {
        use std::io::Read;
        #[derive(sqlx::FromRow)]
        struct Recorded {
            generation: i64,
            replay: Vec<u8>,
        }
        let row: Option<Recorded> = sqlx::query_as(concat!(
            "SELECT generation, replay FROM games
             WHERE run_id = ? AND purpose = ",
            purpose!(replay),
            " AND idx = ? AND replay IS NOT NULL AND (? IS NULL OR generation = ?)
             ORDER BY generation DESC LIMIT 1"
        ))
        .bind(run)
        .bind(index)
        .bind(generation)
        .bind(generation)
        .fetch_optional(&self.pool)
        .await?;
        let Some(Recorded {
            generation: g,
            replay: compressed,
        }) = row
        else {
            return Ok(None);
        };
        let mut json = Vec::new();
        // zstd since release 0.3 (its frame's magic number); raw deflate
        // before, which never starts so (a deflate stream's first byte
        // 0x28 would be a stored block with padding bits set).
        if compressed.starts_with(&[0x28, 0xb5, 0x2f, 0xfd]) {
            zstd::stream::read::Decoder::new(&compressed[..])
                .and_then(|mut z| z.read_to_end(&mut json))
                .map_err(|e| StoreError::corrupt("replay", e))?;
        } else {
            flate2::read::DeflateDecoder::new(&compressed[..])
                .read_to_end(&mut json)
                .map_err(|e| StoreError::corrupt("replay", e))?;
        }
        Ok(Some((int("games.generation", g)?, json)))
    }
}
