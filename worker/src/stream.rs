//! Protocol 4: the worker's one stream. It joins with its first message,
//! grants credit ([`CREDIT_PER_THREAD`] games a thread to start, then one
//! for each game it finishes or drops), takes what the coordinator pushes — game setups,
//! genomes in chunks (it keeps them, and drops those the coordinator says
//! to), games, cancellations — plays the games on its game threads as they
//! come, and sends their results in batches: a batch closes at
//! [`BATCH_RESULTS`] results or [`BATCH_WAIT`] after its first, and at once
//! when no game is unfinished (the timer never lengthens a generation's
//! end). At most [`MAX_UNACKED`] batches wait for their acknowledgement;
//! past that it grants no credit, so the coordinator pushes no more games
//! until acknowledgements come.

use crate::client::{Client, WorkerOptions, play_out};
use crate::games::{GameThreads, Sink};
use crate::metrics::Played;
use anyhow::{Context, Result};
use arena::{Arena, Controller, Game, GameConfig, World};
use neural::Network;
use proto::session::{Assembler, Digest, SessionGame};
use proto::v1;
use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;

/// The credit a worker joins with, a game thread: games in hand enough
/// that no thread runs dry while a batch waits ([`BATCH_WAIT`]) and its
/// credit comes back with the next push. A strong recipe's game takes
/// about a millisecond: with two games a thread (the first choice), a
/// thread played two, then waited a round trip, and a run through the
/// service took twice its in-process time (docs/BENCHMARKS.md). The
/// coordinator pushes no more than a worker's fair share, so a deep credit
/// does not take a generation's last games from the others.
pub const CREDIT_PER_THREAD: u32 = 32;

/// Most results in one batch.
pub const BATCH_RESULTS: usize = 64;

/// Longest a result waits for others to make a batch with.
pub const BATCH_WAIT: Duration = Duration::from_millis(20);

/// Most batches sent and not acknowledged.
pub const MAX_UNACKED: usize = 8;

/// The genome cache a worker declares: at most this many genomes, of at
/// most this many bytes as the coordinator counts them (the encoded
/// message; the compiled networks take about twice that).
pub const CACHE_GENOMES: u32 = 1024;
pub const CACHE_ENCODED_BYTES: u64 = (crate::client::CACHE_BYTES / 2) as u64;

/// How a stream session ended, when it did without an error.
#[derive(Debug, PartialEq, Eq)]
pub enum Ended {
    /// The worker was asked to stop, and stopped cleanly.
    Shutdown,
    /// The coordinator does not speak protocol 4: the worker speaks 3.
    Unimplemented,
}

/// What a game thread gives back: the game, and its result (`None`: it was
/// cancelled), or why it could not be played.
type Finished = (i64, Result<Option<(arena::Winner, v1::GameResult)>>);

/// One protocol-4 session, until shutdown (`Ended::Shutdown`), an older
/// coordinator (`Ended::Unimplemented`), or an error (reconnect, or stop on
/// a refusal: the caller looks at the status).
pub(crate) async fn session(
    options: &WorkerOptions,
    client: &mut Client,
    pool: &GameThreads,
    worlds: &mut HashMap<String, Arc<Arena>>,
    shutdown: &mut watch::Receiver<bool>,
) -> Result<Ended> {
    let threads = options.threads.max(1);
    let (tx, rx) = tokio::sync::mpsc::channel::<v1::WorkerMessage>(64);
    let send = |body| v1::WorkerMessage { body: Some(body) };
    tx.send(send(v1::worker_message::Body::Join(v1::SessionJoin {
        name: options.name.clone(),
        threads: threads as u32,
        version: proto::RELEASE.into(),
        protocol: 4,
        engines: neural::EngineSet::ALL.iter().map(|e| e.number()).collect(),
        cache_genomes: CACHE_GENOMES,
        cache_bytes: CACHE_ENCODED_BYTES,
        credit: CREDIT_PER_THREAD * threads as u32,
    })))
    .await
    .context("the stream closed before the join")?;
    let mut inbound = match client
        .session(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
    {
        Ok(response) => response.into_inner(),
        Err(status) if status.code() == tonic::Code::Unimplemented => {
            return Ok(Ended::Unimplemented);
        }
        Err(status) => return Err(status.into()),
    };
    let (id, lease) = match inbound.message().await? {
        Some(v1::CoordinatorMessage {
            body: Some(v1::coordinator_message::Body::Joined(j)),
        }) => (
            j.worker_id,
            Duration::from_secs(j.lease_seconds.max(1).into()),
        ),
        other => anyhow::bail!("the coordinator's first message is not Joined: {other:?}"),
    };
    options.metrics.joined(4);
    tracing::info!(worker = %id, protocol = 4, "joined {} (one stream)", options.coordinator);

    let mut s = Stream {
        cache: HashMap::new(),
        setups: HashMap::new(),
        assembler: Assembler::default(),
        in_play: Arc::new(Mutex::new(InPlay::default())),
        unfinished: 0,
        pending: Vec::new(),
        owed: 0,
        batch: 0,
        unacked: VecDeque::new(),
    };
    let sink: Arc<Sink<Finished>> = Arc::default();
    let mut draining = *shutdown.borrow();
    let mut deadline: Option<tokio::time::Instant> = None;
    // The coordinator renews this worker's leases only while it hears from
    // it: a worker with nothing else to say says `credit 0` every third of
    // a lease.
    let mut alive = tokio::time::interval(lease / 3);
    alive.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut said = false;
    loop {
        // Send what is due: a batch that is full, or whose wait is over,
        // or the last results of what was in hand; credit beside.
        let due = s.pending.len() >= BATCH_RESULTS
            || (!s.pending.is_empty()
                && (s.unfinished == 0
                    || deadline.is_some_and(|d| tokio::time::Instant::now() >= d)));
        if due {
            s.flush(&tx, draining, options).await?;
            deadline = None;
            said = true;
        } else if s.owed > 0 && s.unacked.len() < MAX_UNACKED && !draining && s.pending.is_empty() {
            let owed = std::mem::take(&mut s.owed);
            tx.send(send(v1::worker_message::Body::Credit(owed)))
                .await
                .context("the stream closed")?;
            said = true;
        }
        if draining && s.unfinished == 0 && s.pending.is_empty() && s.unacked.is_empty() {
            return Ok(Ended::Shutdown);
        }
        tokio::select! {
            biased;
            () = sink.ready() => {
                for (game, played) in sink.take() {
                    s.finished(game, played);
                }
                if !s.pending.is_empty() && deadline.is_none() {
                    deadline = Some(tokio::time::Instant::now() + BATCH_WAIT);
                }
            }
            message = inbound.message() => {
                let Some(m) = message? else {
                    anyhow::bail!("the coordinator ended the stream");
                };
                s.take(m, pool, &sink, worlds, options)?;
            }
            () = async {
                match deadline {
                    Some(d) => tokio::time::sleep_until(d).await,
                    None => std::future::pending().await,
                }
            } => {}
            _ = alive.tick() => {
                if !std::mem::take(&mut said) {
                    tx.send(send(v1::worker_message::Body::Credit(0)))
                        .await
                        .context("the stream closed")?;
                }
            }
            changed = shutdown.changed(), if !draining => {
                if changed.is_err() || *shutdown.borrow() {
                    // No more credit: what was pushed is finished and sent.
                    draining = true;
                }
            }
        }
    }
}

/// One session's state.
struct Stream {
    /// The networks of the genomes the coordinator pushed, by id.
    cache: HashMap<Digest, Arc<Network>>,
    /// The setups it sent: their world's arena and the game configuration.
    setups: HashMap<u32, (Arc<Arena>, Arc<GameConfig>)>,
    assembler: Assembler,
    in_play: Arc<Mutex<InPlay>>,
    /// Games on the game threads, not finished.
    unfinished: usize,
    /// Results not sent yet.
    pending: Vec<v1::GameResult>,
    /// Credit earned (games finished or dropped) and not granted yet.
    owed: u32,
    /// The last batch's number.
    batch: u64,
    /// Batches sent and not acknowledged, in order.
    unacked: VecDeque<u64>,
}

/// The games on the game threads, and those of them cancelled.
#[derive(Debug, Default)]
struct InPlay {
    held: HashSet<i64>,
    cancelled: HashSet<i64>,
}

fn is_cancelled(in_play: &Mutex<InPlay>, game: i64) -> bool {
    in_play
        .lock()
        .expect("a lock is never held across a panic: a panic stops the process")
        .cancelled
        .contains(&game)
}

impl Stream {
    /// Takes one message of the coordinator's.
    fn take(
        &mut self,
        message: v1::CoordinatorMessage,
        pool: &GameThreads,
        sink: &Arc<Sink<Finished>>,
        worlds: &mut HashMap<String, Arc<Arena>>,
        options: &WorkerOptions,
    ) -> Result<()> {
        use v1::coordinator_message::Body;
        match message.body {
            Some(Body::Setup(setup)) => {
                let (spec, config) = setup.to_domain().with_context(|| {
                    format!("the coordinator sent an invalid setup {}", setup.id)
                })?;
                let arena = match worlds.get(&setup.world) {
                    Some(a) => a.clone(),
                    None => {
                        let world = World::from_spec(&spec)
                            .with_context(|| format!("setup {}'s world", setup.id))?;
                        let arena = Arc::new(Arena::new(world));
                        worlds.insert(setup.world.clone(), arena.clone());
                        arena
                    }
                };
                self.setups.insert(setup.id, (arena, Arc::new(config)));
            }
            Some(Body::Genome(chunk)) => {
                if let Some(done) = self
                    .assembler
                    .add(chunk)
                    .context("the coordinator sent an invalid genome")?
                {
                    for gone in &done.evict {
                        self.cache.remove(gone);
                    }
                    options.metrics.fetched(1);
                    self.cache
                        .insert(done.digest, Arc::new(Network::new(&done.genome)));
                }
            }
            Some(Body::Games(batch)) => {
                options.metrics.leased(batch.games.len(), 0);
                // The play of a traced push: a child of the coordinator's
                // span that sent it, from its arrival to its last game's
                // end (each game holds the span; it ends with the last).
                let span = if batch.traceparent.is_empty() {
                    tracing::Span::none()
                } else {
                    let span = tracing::info_span!(
                        target: shell::SPANS,
                        parent: None,
                        "play",
                        otel.kind = "consumer",
                        evoctf.worker = %options.name,
                        evoctf.games = batch.games.len(),
                    );
                    shell::set_remote_parent(&span, &batch.traceparent);
                    span
                };
                for wire in batch.games {
                    let game = wire
                        .to_domain()
                        .context("the coordinator sent an invalid game")?;
                    self.start(game, pool, sink, options, &span)?;
                }
            }
            Some(Body::Cancel(cancel)) => {
                let mut set = self
                    .in_play
                    .lock()
                    .expect("a lock is never held across a panic: a panic stops the process");
                let InPlay { held, cancelled } = &mut *set;
                // Only a game in play: a cancellation names the game pushed
                // before it (one finished already is stale).
                cancelled.extend(cancel.games.iter().filter(|g| held.contains(g)));
            }
            Some(Body::Ack(ack)) => {
                match self.unacked.pop_front() {
                    Some(b) if b == ack.batch => {}
                    other => anyhow::bail!(
                        "the coordinator acknowledged batch {} where {other:?} was the oldest",
                        ack.batch
                    ),
                }
                options.metrics.reported(0, ack.rejected.len());
                for r in ack.rejected {
                    tracing::warn!(game = r.game_id, reason = %r.reason, "result rejected");
                }
            }
            Some(Body::Joined(_)) => anyhow::bail!("the coordinator joined twice"),
            None => anyhow::bail!("the coordinator sent an empty message"),
        }
        Ok(())
    }

    /// Starts a pushed game on the game threads.
    fn start(
        &mut self,
        game: SessionGame,
        pool: &GameThreads,
        sink: &Arc<Sink<Finished>>,
        options: &WorkerOptions,
        span: &tracing::Span,
    ) -> Result<()> {
        let (arena, config) = self
            .setups
            .get(&game.setup)
            .cloned()
            .ok_or_else(|| anyhow::anyhow!("game {}: no setup {}", game.id, game.setup))?;
        let net = |d: &Option<Digest>| -> Result<Option<Arc<Network>>> {
            match d {
                None => Ok(None),
                Some(d) => self.cache.get(d).cloned().map(Some).ok_or_else(|| {
                    anyhow::anyhow!("game {}: a genome the coordinator did not push", game.id)
                }),
            }
        };
        let (red, green) = (net(&game.red)?, net(&game.green)?);
        {
            let mut set = self
                .in_play
                .lock()
                .expect("a lock is never held across a panic: a panic stops the process");
            set.held.insert(game.id);
            // A game pushed again (after a rollback) is played again.
            set.cancelled.remove(&game.id);
        }
        let (in_play, metrics) = (self.in_play.clone(), options.metrics.clone());
        let span = span.clone();
        let task = move || {
            let _traced = span;
            let start = std::time::Instant::now();
            let played = play(
                red.as_deref(),
                green.as_deref(),
                &arena,
                &config,
                &game,
                &in_play,
            );
            let how = match &played {
                Ok(Some((winner, _))) => Played::Won(*winner),
                Ok(None) => Played::Cancelled,
                Err(_) => Played::Failed,
            };
            metrics.game(how, start.elapsed());
            (game.id, played)
        };
        anyhow::ensure!(pool.play(task, sink), "the game threads are gone");
        self.unfinished += 1;
        Ok(())
    }

    /// A game thread finished `game`.
    fn finished(&mut self, game: i64, played: Result<Option<(arena::Winner, v1::GameResult)>>) {
        self.unfinished = self.unfinished.saturating_sub(1);
        {
            let mut set = self
                .in_play
                .lock()
                .expect("a lock is never held across a panic: a panic stops the process");
            set.held.remove(&game);
            set.cancelled.remove(&game);
        }
        self.owed += 1;
        match played {
            Ok(Some((_, result))) => self.pending.push(result),
            Ok(None) => {} // settled by another worker
            Err(e) => {
                tracing::error!(game, error = format!("{e:#}"), "cannot play a pushed game");
            }
        }
    }

    /// Sends the results in hand as a batch, with the credit they earned
    /// (none while too many batches wait, or while stopping).
    async fn flush(
        &mut self,
        tx: &tokio::sync::mpsc::Sender<v1::WorkerMessage>,
        draining: bool,
        options: &WorkerOptions,
    ) -> Result<()> {
        self.batch += 1;
        let credit = if draining || self.unacked.len() >= MAX_UNACKED {
            0
        } else {
            std::mem::take(&mut self.owed)
        };
        let results = std::mem::take(&mut self.pending);
        options.metrics.reported(results.len(), 0);
        tx.send(v1::WorkerMessage {
            body: Some(v1::worker_message::Body::Results(v1::ResultBatch {
                batch: self.batch,
                results,
                credit,
            })),
        })
        .await
        .context("the stream closed")?;
        self.unacked.push_back(self.batch);
        Ok(())
    }
}

/// Plays one pushed game: who won, and the result to report; `None` if it
/// was cancelled before or during play.
fn play(
    red: Option<&Network>,
    green: Option<&Network>,
    arena: &Arena,
    config: &GameConfig,
    game: &SessionGame,
    in_play: &Mutex<InPlay>,
) -> Result<Option<(arena::Winner, v1::GameResult)>> {
    if is_cancelled(in_play, game.id) {
        return Ok(None);
    }
    fn side(n: Option<&Network>) -> Controller<'_> {
        match n {
            Some(n) => Controller::Network(n),
            None => Controller::KnowledgeBased,
        }
    }
    let g = Game::in_arena(arena, config, side(red), side(green), game.seed)?;
    play_out(g, game.id, game.replay_of, || {
        is_cancelled(in_play, game.id)
    })
}
