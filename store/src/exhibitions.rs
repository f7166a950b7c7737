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
    /// The unseen worlds of the run's experiment (an evaluation game's
    /// world 1 is the first): empty for a run of no experiment.
    pub unseen: Vec<arena::WorldSpec>,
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

/// Inserts exhibition games of a run's generation (in pieces: a statement
/// binds at most `EXHIBITIONS_PER_STATEMENT` rows).
pub(crate) async fn insert_exhibitions(
    tx: &mut sqlx::SqliteConnection,
    run: RunId,
    generation: u32,
    exhibitions: &[PlannedExhibition],
) -> Result<()> {
    if exhibitions.is_empty() {
        return Ok(());
    }
    let players: Vec<GenomeId> = exhibitions
        .iter()
        .flat_map(|e| [e.red.genome(), e.green.genome()])
        .flatten()
        .copied()
        .collect();
    let ids = genome_ids(&mut *tx, players).await?;
    // The knowledge-based controller is NULL.
    let mut rows = Vec::with_capacity(exhibitions.len());
    for e in exhibitions {
        let id = |p: &Player| p.genome().map(|h| genome_id(&ids, h)).transpose();
        rows.push((e, id(&e.red)?, id(&e.green)?));
    }
    for chunk in rows.chunks(EXHIBITIONS_PER_STATEMENT) {
        let mut q = sqlx::QueryBuilder::new(
            "INSERT INTO games (id, run_id, generation, purpose, idx, red, green, seed, side, sensor_robot, world) ",
        );
        q.push_values(chunk, |mut b, (e, red, green)| {
            b.push_bind(e.id)
                .push_bind(run)
                .push_bind(generation)
                .push_bind(crate::purpose::code(e.kind))
                .push_bind(e.idx)
                .push_bind(*red)
                .push_bind(*green)
                .push_bind(seed_to_db(e.seed))
                .push_bind(if e.side == arena::Team::Red {
                    "red"
                } else {
                    "green"
                })
                .push_bind(e.sensor_robot)
                .push_bind(e.world as i64);
        });
        q.build().execute(&mut *tx).await?;
    }
    Ok(())
}

/// Exhibition rows a statement inserts at most: 11 bound parameters a row,
/// within SQLite's 32,766.
const EXHIBITIONS_PER_STATEMENT: usize = 2048;

/// One world's tally of a run's §V-C evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, sqlx::FromRow)]
pub struct EvaluationRow {
    /// 0: the run's own world; 1, 2, ...: its experiment's unseen worlds.
    #[sqlx(try_from = "i64")]
    pub world: u32,
    #[sqlx(try_from = "i64")]
    pub games: u32,
    #[sqlx(try_from = "i64")]
    pub wins: u32,
    #[sqlx(try_from = "i64")]
    pub losses: u32,
    #[sqlx(try_from = "i64")]
    pub draws: u32,
}

/// If every evaluation game of `run` is in, stores its tallies (once, a
/// world each) and says so.
pub(crate) async fn close_evaluation(tx: &mut sqlx::SqliteConnection, run: RunId) -> Result<bool> {
    #[derive(sqlx::FromRow)]
    struct Game {
        world: i64,
        side: String,
        #[sqlx(flatten)]
        result: OutcomeRecord,
    }
    let rows: Vec<Game> = sqlx::query_as(concat!(
        "SELECT world, side, ",
        outcome_columns!(),
        " FROM games WHERE run_id = ? AND purpose = ",
        purpose!(evaluation)
    ))
    .bind(run)
    .fetch_all(&mut *tx)
    .await?;
    if rows.is_empty() {
        return Ok(false);
    }
    let mut tallies: std::collections::BTreeMap<i64, arena::evaluation::Tally> = Default::default();
    for Game {
        world,
        side,
        result,
    } in rows
    {
        let Some(outcome) = result.outcome("evaluation result")? else {
            return Ok(false);
        };
        let side = if side == "red" {
            arena::Team::Red
        } else {
            arena::Team::Green
        };
        tallies.entry(world).or_default().add(&outcome, side);
    }
    for (world, t) in tallies {
        sqlx::query(
            "INSERT OR IGNORE INTO evaluations (run_id, world, games, wins, losses, draws)
             VALUES (?, ?, ?, ?, ?, ?)",
        )
        .bind(run)
        .bind(world)
        .bind(t.games())
        .bind(t.wins)
        .bind(t.losses)
        .bind(t.draws)
        .execute(&mut *tx)
        .await?;
    }
    Ok(true)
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
    /// The spec of the run's experiment, if it has one.
    experiment: Option<String>,
}

impl TryFrom<ExhibitionRecord> for ExhibitionRow {
    type Error = StoreError;

    fn try_from(r: ExhibitionRecord) -> Result<ExhibitionRow> {
        let what = format!("exhibition game {}", r.id);
        let kind = crate::purpose::kind(r.purpose)
            .filter(|k| !k.is_tournament())
            .ok_or_else(|| StoreError::corrupt(&what, format!("purpose {}", r.purpose)))?;
        let side = match r.side.as_deref() {
            Some("red") => arena::Team::Red,
            Some("green") => arena::Team::Green,
            other => return Err(StoreError::corrupt(&what, format!("side {other:?}"))),
        };
        let player = |h: Option<GenomeId>| h.map_or(Player::Kb, Player::Genome);
        let unseen = match &r.experiment {
            Some(text) => decode::<evolution::experiment::ExperimentSpec>("experiment spec", text)?
                .unseen_worlds()
                .map_err(|e| StoreError::corrupt("experiment spec", e.to_string()))?,
            None => Vec::new(),
        };
        Ok(ExhibitionRow {
            unseen,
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
    /// Inserts a run's evaluation games (at its last generation).
    pub async fn plan_evaluation(
        &self,
        run: RunId,
        generation: u32,
        games: &[PlannedExhibition],
    ) -> Result<()> {
        let mut durable = self.durable("store plan_evaluation").await?;
        let mut tx = durable.begin().await?;
        insert_exhibitions(&mut tx, run, generation, games).await?;
        tx.commit().await?;
        durable.done().await;
        Ok(())
    }

    /// The finished runs of experiments whose evaluation is not planned
    /// yet (just finished, or a crash came between the finish and the
    /// plan), with their last generation.
    pub async fn runs_awaiting_evaluation(&self) -> Result<Vec<(RunId, u32)>> {
        #[derive(sqlx::FromRow)]
        struct Awaiting {
            id: RunId,
            generations_done: i64,
        }
        let rows: Vec<Awaiting> = sqlx::query_as(concat!(
            "SELECT r.id, r.generations_done FROM runs r
             WHERE r.experiment_id IS NOT NULL AND r.status = 'finished'
               AND NOT EXISTS (SELECT 1 FROM games g WHERE g.run_id = r.id AND g.purpose = ",
            purpose!(evaluation),
            ") ORDER BY r.id"
        ))
        .fetch_all(&self.pool)
        .await?;
        rows.into_iter()
            .map(|r| Ok((r.id, int("runs.generations_done", r.generations_done - 1)?)))
            .collect()
    }

    /// A run's evaluation tallies, by world (none until all its games are
    /// in).
    pub async fn evaluations(&self, run: RunId) -> Result<Vec<EvaluationRow>> {
        Ok(sqlx::query_as(
            "SELECT world, games, wins, losses, draws FROM evaluations WHERE run_id = ? ORDER BY world",
        )
        .bind(run)
        .fetch_all(&self.pool)
        .await?)
    }

    /// Exhibition games without a result (of one run's generation, or all).
    pub async fn pending_exhibitions(
        &self,
        only: Option<(i64, u32)>,
    ) -> Result<Vec<ExhibitionRow>> {
        let rows: Vec<ExhibitionRecord> = sqlx::query_as(concat!(
            "SELECT e.id, e.run_id AS run, e.generation, e.purpose, e.idx,
                    gr.hash AS red, gg.hash AS green,
                    e.seed, e.side, e.sensor_robot, r.config, e.world, x.spec AS experiment
             FROM games e JOIN runs r ON r.id = e.run_id
             LEFT JOIN experiments x ON x.id = r.experiment_id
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
        let (mut tx, _span) = self.write("store close_absolutes").await?;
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
