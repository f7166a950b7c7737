//! Protocol 4: a worker's one stream (`Scheduler::Session`).
//!
//! The worker's first message joins (the unary `Join`'s checks, in
//! `SchedulerService::admit_join`). Then the session pushes, while the
//! worker's credit lasts and never beyond its fair share (the scheduler's
//! lease bound), games with what they need that the worker lacks: each
//! game setup once a session under a small id, each genome once, before
//! the first game that needs it, in chunks (`proto::session`). It keeps a
//! copy of the worker's genome cache (at most the count and bytes the
//! worker declared, [`MAX_CACHED`] genomes at most) and evicts from it: the
//! first chunk of a genome names the genomes the worker drops to make
//! room; a genome of a game in flight is never evicted, so a game is
//! pushed only if the genomes of the games in flight, with its own, fit
//! the cache's bytes (a worker with no game in flight is given one
//! whatever its genomes weigh). Cancellations come
//! on the same stream, in order: a cancelled game that is still waiting to
//! go out is taken out of the queue instead (its credit comes back at
//! once); one that went out is cancelled, and the worker grants its credit
//! again as it drops it.
//!
//! Results come in batches; each batch is judged at once (the engine's
//! one accept path) and acknowledged once what it counts is stored, in
//! order, on the control queue, which goes out before setups, chunks and
//! games, so an acknowledgement never waits behind a large push.
//!
//! What the session holds is bounded: its credit (at most [`MAX_CREDIT`]
//! games), the games in flight (within the credit), its copy of the cache,
//! its setups (a run's worlds) and the acknowledgements of the batches in
//! flight (the worker bounds those). Nothing that owns the coordinator's
//! state waits on a session: the state's lock is taken and let go inside
//! the engine's calls; a worker that reads nothing fills only its own
//! queues, which its credit bounds.
//!
//! A stream that ends is a worker that left: its games go back to their
//! queues at once. The session closes the stream with
//! `PERMISSION_DENIED` within [`TICK`] of the worker's quarantine, and with
//! `UNAUTHENTICATED` within it of its credential's revocation. While the
//! coordinator stops, a session pushes nothing more, acknowledges what
//! comes, and ends the stream once nothing is in flight, or after
//! [`DRAIN`].

use crate::error::ApiError;
use crate::game::{GameId, GenomeId, WorkerId};
use crate::grpc::{Caller, Joined, Joining, SchedulerService};
use crate::service::{Assignment, Coordinator, Reported, Verdict};
use arena::{GameConfig, WorldSpec};
use futures_util::stream::{FuturesOrdered, StreamExt};
use proto::v1;
use std::collections::{HashMap, HashSet, VecDeque};
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Waker};
use std::time::Duration;
use tokio::sync::watch;
use tonic::{Request, Response, Status, Streaming};
use tracing::Instrument;

/// How often a session looks whether its worker was quarantined or its
/// credential revoked.
pub const TICK: Duration = Duration::from_millis(500);

/// How long a stopping coordinator waits for a session's games in flight.
pub const DRAIN: Duration = Duration::from_secs(5);

/// Most genomes of a worker's cache a session keeps a copy of (whatever
/// the worker declares): a session's bound. A worker plays a few games at
/// once, each of two genomes.
pub const MAX_CACHED: usize = 256;

/// Most credit a worker holds at once: more than this is not kept.
pub const MAX_CREDIT: u64 = 4096;

/// Most games one push carries.
const MAX_PUSH: usize = 256;

/// The stream a session answers with (what tonic sends, in order).
pub type SessionStream = OutboxStream;

/// Opens a worker's session: reads its join, admits it, and starts the
/// session's task; the stream it answers with is the session's outbox.
pub(crate) async fn open(
    service: &SchedulerService,
    request: Request<Streaming<v1::WorkerMessage>>,
) -> Result<Response<SessionStream>, Status> {
    let caller = Caller::of(&request);
    let mut inbound = request.into_inner();
    let first = inbound.message().await?;
    let Some(v1::WorkerMessage {
        body: Some(v1::worker_message::Body::Join(join)),
    }) = first
    else {
        return Err(Status::invalid_argument(
            "a session's first message is its join",
        ));
    };
    if join.protocol != 4 {
        return Err(Status::permission_denied(format!(
            "protocol: a session is protocol 4, the worker says {}",
            join.protocol
        )));
    }
    let Joined { id, credential } = service
        .admit_join(
            &caller,
            Joining {
                name: join.name.clone(),
                threads: join.threads,
                version: &join.version,
                protocol: join.protocol,
                engines: &join.engines,
            },
        )
        .await?;
    let outbox = Outbox::default();
    outbox.control(body(v1::coordinator_message::Body::Joined(v1::Joined {
        worker_id: id.to_string(),
        lease_seconds: service.coordinator.lease.as_secs() as u32,
    })));
    let session = Session {
        _open: service.coordinator.stream_opened(),
        coordinator: service.coordinator.clone(),
        worker: id,
        credential,
        credit: u64::from(join.credit).min(MAX_CREDIT),
        cache: Cache::new(join.cache_genomes, join.cache_bytes),
        setups: HashMap::new(),
        recent_setups: Vec::with_capacity(RECENT_SETUPS),
        in_flight: HashMap::new(),
        outbox: outbox.clone(),
    };
    tokio::spawn(session.run(inbound, service.stopping.clone()));
    Ok(Response::new(OutboxStream(outbox)))
}

fn body(b: v1::coordinator_message::Body) -> v1::CoordinatorMessage {
    v1::CoordinatorMessage { body: Some(b) }
}

/// One worker's session.
struct Session {
    /// Counted in the memory budget while the session lives.
    _open: crate::service::OpenStream,
    coordinator: Arc<Coordinator>,
    worker: WorkerId,
    /// The credential it joined with (`None`: the operator's token, or none).
    credential: Option<String>,
    /// Games it may still be pushed.
    credit: u64,
    cache: Cache,
    /// The setups sent, by their description (without an id).
    setups: HashMap<Vec<u8>, u32>,
    /// The last setups used, by the address of their world and game.
    recent_setups: Vec<(Arc<WorldSpec>, Arc<GameConfig>, u32)>,
    /// Games pushed (or queued to be) and not reported or cancelled, with
    /// their genomes (kept in the worker's cache while they are).
    in_flight: HashMap<GameId, [Option<GenomeId>; 2]>,
    outbox: Outbox,
}

/// The acknowledgement of a batch, once what it counts is stored: the
/// batch's report runs as a task of its own. (Polled only by the session's
/// loop, a report that had taken one of the store's few connections kept
/// it while the session waited in `push` for a connection to read genomes:
/// four such sessions held the whole pool, and every session waited out
/// the pool's 30 s timeout. docs/BENCHMARKS.md, "Workers that earn trust".)
type Acking = Pin<Box<dyn Future<Output = Result<v1::Ack, Status>> + Send>>;

impl Session {
    async fn run(
        mut self,
        mut inbound: Streaming<v1::WorkerMessage>,
        mut stopping: watch::Receiver<bool>,
    ) {
        let coordinator = self.coordinator.clone();
        let wake = coordinator.stream_wake(&self.worker);
        let mut acks: FuturesOrdered<Acking> = FuturesOrdered::new();
        let mut tick = tokio::time::interval(TICK);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        // Whether the worker said anything since the last look: only then
        // are its leases renewed (a worker that keeps its connection but
        // falls silent loses its games when they run out, as on protocol
        // 3; an idle worker says `credit 0` every third of a lease).
        let mut heard = false;
        let mut drain: Option<tokio::time::Instant> =
            (*stopping.borrow()).then(|| tokio::time::Instant::now() + DRAIN);
        // Whether to look for games at the top of the loop: after anything
        // but a tick, and at a tick only if games were queued since the
        // last look (`looked_at`: the scheduler's count of games queued,
        // then). Every idle session tried a lease at each of its ticks,
        // 2,048 a second at 1,024 connections, each under the state's
        // lock (with workers that play, a quarter of the coordinator's
        // samples were in its pushes: docs/BENCHMARKS.md, "Three cuts").
        let mut look = true;
        let mut looked_at = 0;
        let end: Option<Status> = loop {
            // Made first: a wake-up while it pushes is not missed.
            let woken = wake.notified();
            if drain.is_none() {
                if look {
                    looked_at = self.coordinator.queued_total();
                    if let Err(status) = self.push().await {
                        break Some(status);
                    }
                }
            } else {
                self.cancel(self.coordinator.take_cancelled(&self.worker));
                if self.in_flight.is_empty() && acks.is_empty() {
                    break None;
                }
            }
            look = true;
            tokio::select! {
                biased;
                message = inbound.message() => match message {
                    Ok(Some(m)) => {
                        heard = true;
                        match self.take(m) {
                            Ok(Some(acking)) => acks.push_back(acking),
                            Ok(None) => {}
                            Err(status) => break Some(status),
                        }
                    }
                    // The worker closed its side, or the stream broke.
                    Ok(None) | Err(_) => break None,
                },
                Some(ack) = acks.next(), if !acks.is_empty() => match ack {
                    Ok(ack) => self.outbox.control(body(v1::coordinator_message::Body::Ack(ack))),
                    // (A worker quarantined by this very batch hears why.)
                    Err(status) => break Some(self.refused().unwrap_or(status)),
                },
                () = woken => {}
                _ = tick.tick() => {
                    if let Some(status) = self.refused() {
                        break Some(status);
                    }
                    if std::mem::take(&mut heard) {
                        self.coordinator.heartbeat(&self.worker);
                    }
                    if drain.is_some_and(|d| tokio::time::Instant::now() >= d) {
                        break None;
                    }
                    look = self.coordinator.queued_total() != looked_at;
                }
                changed = stopping.changed() => {
                    if changed.is_err() || *stopping.borrow() {
                        drain.get_or_insert(tokio::time::Instant::now() + DRAIN);
                    }
                }
            }
        };
        drop(wake);
        // Gone: its games go back to their queues at once.
        self.coordinator.leave(&self.worker);
        self.outbox.close(end);
        tracing::info!(worker = %self.worker, "the worker's session ended");
    }

    /// Why the worker may not go on, if it may not: quarantined, its
    /// credential revoked, or forgotten.
    fn refused(&self) -> Option<Status> {
        let c = &self.coordinator;
        if let Some(reason) = c.quarantined(&self.worker) {
            return Some(crate::grpc::quarantined(self.worker.as_str(), &reason));
        }
        if let Some(name) = &self.credential
            && (!c.credentials().has(name) || !c.knows(&self.worker))
        {
            return Some(Status::unauthenticated(format!(
                "the credential {name:?} was revoked"
            )));
        }
        (!c.knows(&self.worker)).then(|| Status::not_found("unknown worker: join again"))
    }

    /// Takes one message of the worker's: more credit, or a batch of
    /// results (judged now, acknowledged once stored).
    fn take(&mut self, message: v1::WorkerMessage) -> Result<Option<Acking>, Status> {
        use v1::worker_message::Body;
        match message.body {
            Some(Body::Credit(n)) => {
                self.grant(n);
                Ok(None)
            }
            Some(Body::Results(batch)) => {
                if batch.results.len() > 4096 {
                    return Err(Status::invalid_argument(format!(
                        "results: at most 4096 a batch, found {}",
                        batch.results.len()
                    )));
                }
                self.grant(batch.credit);
                let reported: Vec<Reported> =
                    batch.results.into_iter().map(Reported::from).collect();
                for r in &reported {
                    self.in_flight.remove(&r.game);
                }
                let (c, worker, number) =
                    (self.coordinator.clone(), self.worker.clone(), batch.batch);
                // A batch's span: judged, stored, acknowledged.
                let span = tracing::info_span!(
                    target: shell::SPANS,
                    parent: None,
                    "evoctf.v1.Scheduler/Session results",
                    otel.kind = "server",
                    rpc.system = "grpc",
                    rpc.service = "evoctf.v1.Scheduler",
                    rpc.method = "Session",
                    evoctf.worker = %worker,
                    evoctf.batch = number,
                    evoctf.results = reported.len(),
                );
                let report = tokio::spawn(
                    async move {
                        let verdicts = c
                            .report(&worker, &reported)
                            .await
                            .map_err(|e| Status::from(ApiError::from(e)))?;
                        Ok(ack(number, &worker, &reported, verdicts))
                    }
                    .instrument(span),
                );
                Ok(Some(Box::pin(async move {
                    report.await.unwrap_or_else(|e| {
                        Err(Status::internal(format!("storing a batch failed: {e}")))
                    })
                })))
            }
            Some(Body::Join(_)) => Err(Status::invalid_argument(
                "a session joins once, with its first message",
            )),
            None => Err(Status::invalid_argument("an empty message")),
        }
    }

    fn grant(&mut self, n: u32) {
        self.credit = (self.credit + u64::from(n)).min(MAX_CREDIT);
    }

    /// Cancels `games` of this worker's: one still queued to go out is
    /// taken out (its credit back at once), one that went out is cancelled
    /// on the stream.
    fn cancel(&mut self, games: Vec<GameId>) {
        let mut told = Vec::new();
        for game in games {
            if self.in_flight.remove(&game).is_none() {
                continue;
            }
            if self.outbox.unqueue(game.get()) {
                self.credit += 1;
            } else {
                told.push(game.get());
            }
        }
        if !told.is_empty() {
            self.outbox
                .control(body(v1::coordinator_message::Body::Cancel(v1::Cancel {
                    games: told,
                })));
        }
    }

    /// Pushes what the worker's credit allows: games, with the setups and
    /// genomes they need that the worker lacks, and the cancellations that
    /// came meanwhile.
    async fn push(&mut self) -> Result<(), Status> {
        let cancelled = self.coordinator.take_cancelled(&self.worker);
        self.cancel(cancelled);
        if self.credit == 0 {
            return Ok(());
        }
        let max = (self.credit as usize).min(MAX_PUSH);
        // The cache's plan (and the genomes of the games in flight, which
        // it keeps) is made when the first game is offered, not before: a
        // session woken when nothing is left for it hashes nothing.
        let in_flight = &self.in_flight;
        let mut cache = Some(&mut self.cache);
        let mut planned: Option<Plan<'_>> = None;
        // A worker that holds games waits for room rather than take one
        // past its cache: the genomes of its games in hand stay alive.
        let first_always = in_flight.is_empty();
        let mut offered = false;
        let leased = self.coordinator.lease_for_stream(
            &self.worker,
            max,
            &mut |a: &Assignment, sizes: [u64; 2]| {
                if planned.is_none() {
                    planned = cache.take().map(|c| c.plan(pinned_of(in_flight)));
                }
                let Some(p) = planned.as_mut() else {
                    return false;
                };
                let first = !offered;
                offered = true;
                if p.admit(genomes_of(a), sizes) {
                    return true;
                }
                if first && first_always {
                    // Taken whatever the plan says (the scheduler's rule):
                    // what it keeps counts for the games after it.
                    p.force(genomes_of(a), sizes);
                }
                false
            },
            first_always,
        );
        let Some((games, cancelled, generations)) = leased else {
            // Forgotten: quarantined or revoked meanwhile (say so), or
            // silent past its lease.
            drop(planned);
            return Err(self
                .refused()
                .unwrap_or_else(|| Status::not_found("unknown worker: join again")));
        };
        if games.is_empty() {
            drop(planned);
            self.cancel(cancelled);
            return Ok(());
        }
        // (Asked of every game taken, the plan is made: made here if not.)
        let mut planned = match (planned, cache) {
            (Some(p), _) => p,
            (None, Some(c)) => c.plan(pinned_of(in_flight)),
            (None, None) => return Err(Status::internal("a push lost its cache's plan")),
        };
        // The first game of a lease is taken whatever the plan said: what
        // it needs that the plan did not add is added now (past the count,
        // if nothing can go: one game's two genomes).
        for a in &games {
            planned.force(genomes_of(a), [0, 0]);
        }
        let (wanted, evictions, pinned) = planned.into_changes();
        self.cancel(cancelled);
        // A push's span for each run's games in it (their generation's
        // child, traced): the play of them on the worker is its child.
        let spans: Vec<tracing::Span> = generations
            .iter()
            .enumerate()
            .map(|(i, (generation, count))| {
                // (The genomes go once, under the first run's push.)
                tracing::info_span!(
                    target: shell::SPANS,
                    parent: generation,
                    "push",
                    otel.kind = "producer",
                    evoctf.worker = %self.worker,
                    evoctf.games = *count,
                    evoctf.genomes = if i == 0 { wanted.len() } else { 0 },
                )
            })
            .collect();
        let first_span = spans.first().cloned().unwrap_or_else(tracing::Span::none);
        // Genomes first, then the setups and games that need them.
        if !wanted.is_empty() {
            let bodies = self
                .coordinator
                .encoded_genomes(&wanted)
                .instrument(first_span)
                .await
                .map_err(|e| Status::from(ApiError::from(e)))?;
            let by_id: HashMap<GenomeId, Arc<[u8]>> = bodies.into_iter().collect();
            let mut evictions = evictions.into_iter();
            for id in &wanted {
                let Some(bytes) = by_id.get(id) else {
                    return Err(Status::internal(format!("genome {id} is missing")));
                };
                if bytes.len() as u64 > self.cache.max_bytes {
                    return Err(Status::failed_precondition(format!(
                        "genome {id} takes {} bytes; the worker's cache holds {} (its cache_bytes): give the worker a larger cache",
                        bytes.len(),
                        self.cache.max_bytes
                    )));
                }
                // Room by bytes too: the least recently used genomes of no
                // game in flight go first.
                let size = bytes.len() as u64;
                let mut evict = evictions.next().unwrap_or_default();
                while self.cache.bytes + size > self.cache.max_bytes {
                    let Some(g) = self.cache.least_used(&pinned) else {
                        break;
                    };
                    self.cache.remove(&g);
                    evict.push(g);
                }
                let evict: Vec<proto::session::Digest> =
                    evict.iter().map(|g| *g.as_bytes()).collect();
                self.cache.insert(*id, size);
                for chunk in proto::session::chunks_of(id.as_bytes(), bytes, &evict) {
                    self.outbox
                        .bulk(Bulk::Message(body(v1::coordinator_message::Body::Genome(
                            chunk,
                        ))));
                }
            }
        }
        let mut batch = Vec::with_capacity(games.len());
        let mut batches = Vec::new();
        let mut group = generations.iter().map(|(_, count)| *count);
        let mut left = group.next().unwrap_or(usize::MAX);
        let mut spans = spans.into_iter();
        for a in &games {
            if left == 0 {
                batches.push((
                    std::mem::take(&mut batch),
                    spans.next().unwrap_or_else(tracing::Span::none),
                ));
                left = group.next().unwrap_or(usize::MAX);
            }
            left -= 1;
            let setup = self.setup_of(a);
            let genomes = genomes_of(a);
            for g in genomes.iter().flatten() {
                self.cache.touch(g);
            }
            self.in_flight.insert(a.id, genomes);
            batch.push(v1::Game::from(&proto::session::SessionGame {
                id: a.id.get(),
                setup,
                red: a.red.genome().map(|g| *g.as_bytes()),
                green: a.green.genome().map(|g| *g.as_bytes()),
                seed: a.seed,
                replay_of: a.replay_of,
            }));
        }
        batches.push((batch, spans.next().unwrap_or_else(tracing::Span::none)));
        for (batch, span) in batches {
            self.credit -= batch.len() as u64;
            self.outbox
                .bulk(Bulk::Games(batch, shell::traceparent(&span)));
        }
        Ok(())
    }

    /// The id of `a`'s setup in this session, sent first if it is new.
    fn setup_of(&mut self, a: &Assignment) -> u32 {
        // The games of one generation share their world's and game's `Arc`s:
        // most games find their setup here without describing it again.
        if let Some(&(_, _, id)) = self
            .recent_setups
            .iter()
            .find(|(w, g, _)| Arc::ptr_eq(w, &a.world) && Arc::ptr_eq(g, &a.game))
        {
            return id;
        }
        let key = v1::GameSetup::key(&a.world, &a.game);
        let id = match self.setups.get(&key) {
            Some(id) => *id,
            None => {
                let id = self.setups.len() as u32 + 1;
                self.setups.insert(key, id);
                self.outbox
                    .bulk(Bulk::Message(body(v1::coordinator_message::Body::Setup(
                        v1::GameSetup::describe(id, &a.world, &a.game),
                    ))));
                id
            }
        };
        // (Held here, an `Arc` cannot be freed and its address reused.)
        if self.recent_setups.len() == RECENT_SETUPS {
            self.recent_setups.remove(0);
        }
        self.recent_setups
            .push((Arc::clone(&a.world), Arc::clone(&a.game), id));
        id
    }
}

/// How many (world, game) pairs a session remembers by address.
const RECENT_SETUPS: usize = 8;

/// The genomes of the games in flight: a push evicts none of them.
fn pinned_of(in_flight: &HashMap<GameId, [Option<GenomeId>; 2]>) -> HashSet<GenomeId> {
    in_flight.values().flatten().flatten().copied().collect()
}

fn genomes_of(a: &Assignment) -> [Option<GenomeId>; 2] {
    [a.red.genome().copied(), a.green.genome().copied()]
}

/// A batch's acknowledgement from its verdicts.
fn ack(batch: u64, worker: &WorkerId, reported: &[Reported], verdicts: Vec<Verdict>) -> v1::Ack {
    let mut ack = v1::Ack {
        batch,
        ..v1::Ack::default()
    };
    for (r, v) in reported.iter().zip(verdicts) {
        match v {
            Verdict::Committed => ack.committed += 1,
            Verdict::Held => ack.held += 1,
            Verdict::Duplicate => ack.duplicates += 1,
            Verdict::Rejected(reason) => {
                tracing::warn!(worker = %worker, game = r.game.get(), %reason, "result rejected");
                ack.rejected.push(v1::Rejection {
                    game_id: r.game.get(),
                    reason,
                });
            }
        }
    }
    ack
}

/// The session's copy of its worker's genome cache: which genomes the
/// worker holds (the coordinator decides, and says what to drop), in the
/// order they were last used.
struct Cache {
    max_count: usize,
    max_bytes: u64,
    /// Each genome's bytes, and when it was last used.
    held: HashMap<GenomeId, (u64, u64)>,
    bytes: u64,
    clock: u64,
}

impl Cache {
    fn new(count: u32, bytes: u64) -> Cache {
        Cache {
            max_count: (count as usize).clamp(4, MAX_CACHED),
            max_bytes: bytes.max(1),
            held: HashMap::new(),
            bytes: 0,
            clock: 0,
        }
    }

    fn touch(&mut self, id: &GenomeId) {
        self.clock += 1;
        if let Some((_, used)) = self.held.get_mut(id) {
            *used = self.clock;
        }
    }

    fn insert(&mut self, id: GenomeId, bytes: u64) {
        self.clock += 1;
        if let Some((old, _)) = self.held.insert(id, (bytes, self.clock)) {
            self.bytes -= old;
        }
        self.bytes += bytes;
    }

    fn remove(&mut self, id: &GenomeId) {
        if let Some((bytes, _)) = self.held.remove(id) {
            self.bytes -= bytes;
        }
    }

    /// The least recently used genome not in `pinned`.
    fn least_used(&self, pinned: &HashSet<GenomeId>) -> Option<GenomeId> {
        self.held
            .iter()
            .filter(|(g, _)| !pinned.contains(g))
            .min_by_key(|(_, (_, used))| *used)
            .map(|(g, _)| *g)
    }

    /// A plan for a push: which genomes it adds, and which it evicts to
    /// make room by count (bytes are made room for as the bodies come),
    /// never one in `pinned` (of a game in flight).
    fn plan(&mut self, pinned: HashSet<GenomeId>) -> Plan<'_> {
        let kept_bytes = pinned
            .iter()
            .filter_map(|g| self.held.get(g))
            .map(|(bytes, _)| bytes)
            .sum();
        Plan {
            cache: self,
            pinned,
            kept_bytes,
            wanted: Vec::new(),
            evict: Vec::new(),
        }
    }
}

/// What a push adds to the cache and evicts from it ([`Cache::plan`]).
struct Plan<'a> {
    cache: &'a mut Cache,
    pinned: HashSet<GenomeId>,
    /// The bytes of the genomes held that are pinned, and of those wanted.
    kept_bytes: u64,
    wanted: Vec<GenomeId>,
    /// For each wanted genome, what to evict before it.
    evict: Vec<Vec<GenomeId>>,
}

impl Plan<'_> {
    /// Whether a game of these genomes (of these bytes, 0 if not known)
    /// fits: those the worker lacks can be added, evicting the least
    /// recently used genomes of no game in flight (nor of this push), and
    /// what the games in flight and this push keep, with them, is within
    /// the cache's bytes.
    fn admit(&mut self, genomes: [Option<GenomeId>; 2], sizes: [u64; 2]) -> bool {
        let mut new: Vec<(GenomeId, u64)> = Vec::with_capacity(2);
        let mut kept = 0;
        for (g, size) in genomes.iter().zip(sizes) {
            let Some(g) = g else { continue };
            if self.pinned.contains(g) || new.iter().any(|(n, _)| n == g) {
                continue;
            }
            match self.cache.held.get(g) {
                Some((held, _)) => kept += held,
                None => new.push((*g, size)),
            }
        }
        let added: u64 = new.iter().map(|(_, size)| size).sum();
        // (A game that keeps nothing more fits, even past the bytes: a
        // game taken whatever its size made them so. Counted by genomes,
        // not bytes: a size not known is 0.)
        let nothing_more = new.is_empty() && kept == 0;
        if !nothing_more && self.kept_bytes + kept + added > self.cache.max_bytes {
            return false;
        }
        if !new.is_empty() {
            let free = self
                .cache
                .max_count
                .saturating_sub(self.cache.held.len() + self.wanted.len());
            let evictable = self
                .cache
                .held
                .keys()
                .filter(|g| !self.pinned.contains(g) && !genomes.contains(&Some(**g)))
                .count();
            if free + evictable < new.len() {
                return false;
            }
        }
        self.pin(genomes);
        self.kept_bytes += added;
        for (g, _) in new {
            self.add(g);
        }
        true
    }

    /// Pins `genomes`, counting the bytes of those held.
    fn pin(&mut self, genomes: [Option<GenomeId>; 2]) {
        for g in genomes.into_iter().flatten() {
            if self.pinned.insert(g)
                && let Some((bytes, _)) = self.cache.held.get(&g)
            {
                self.kept_bytes += bytes;
            }
        }
    }

    /// Adds what `genomes` (of these bytes) lack to the push, whether it
    /// fits or not, counting what they keep.
    fn force(&mut self, genomes: [Option<GenomeId>; 2], sizes: [u64; 2]) {
        self.pin(genomes);
        for (g, size) in genomes.into_iter().zip(sizes) {
            let Some(g) = g else { continue };
            if !self.cache.held.contains_key(&g) && !self.wanted.contains(&g) {
                self.kept_bytes += size;
                self.add(g);
            }
        }
    }

    /// `g` joins the push, evicting the least recently used genome of no
    /// game in flight if the cache is full by count.
    fn add(&mut self, g: GenomeId) {
        let mut evict = Vec::new();
        if self.cache.held.len() + self.wanted.len() >= self.cache.max_count {
            evict.extend(self.cache.least_used(&self.pinned));
        }
        for e in &evict {
            self.cache.remove(e);
        }
        self.wanted.push(g);
        self.evict.push(evict);
    }

    /// The genomes to push, for each what the worker drops before it (by
    /// count; by bytes, the least recently used of no game in flight are
    /// added as the bodies' sizes are known), and the genomes no push may
    /// evict.
    fn into_changes(self) -> (Vec<GenomeId>, Vec<Vec<GenomeId>>, HashSet<GenomeId>) {
        (self.wanted, self.evict, self.pinned)
    }
}

/// What goes out on a session's stream, in order: acknowledgements and
/// cancellations first, then setups, genome chunks and games.
#[derive(Clone, Default)]
struct Outbox(Arc<Mutex<Queues>>);

#[derive(Default)]
struct Queues {
    control: VecDeque<v1::CoordinatorMessage>,
    bulk: VecDeque<Bulk>,
    /// The stream ends (with this status, if any) once the queues are out.
    end: Option<Option<Status>>,
    waker: Option<Waker>,
}

enum Bulk {
    Message(v1::CoordinatorMessage),
    /// Games, kept apart so that a cancelled one can be taken out, with
    /// the `traceparent` of the push that sent them (empty: not traced).
    Games(Vec<v1::Game>, String),
}

impl Outbox {
    fn queues(&self) -> std::sync::MutexGuard<'_, Queues> {
        self.0
            .lock()
            .expect("a lock is never held across a panic: a panic stops the process")
    }

    fn control(&self, m: v1::CoordinatorMessage) {
        let mut q = self.queues();
        q.control.push_back(m);
        if let Some(w) = q.waker.take() {
            w.wake();
        }
    }

    fn bulk(&self, b: Bulk) {
        let mut q = self.queues();
        q.bulk.push_back(b);
        if let Some(w) = q.waker.take() {
            w.wake();
        }
    }

    /// Takes game `id` out of the queue if it has not gone out yet.
    fn unqueue(&self, id: i64) -> bool {
        let mut q = self.queues();
        for b in q.bulk.iter_mut() {
            if let Bulk::Games(games, _) = b
                && let Some(i) = games.iter().position(|g| g.id == id)
            {
                games.remove(i);
                return true;
            }
        }
        false
    }

    /// Ends the stream once what is queued is out (with `status`, if any).
    fn close(&self, status: Option<Status>) {
        let mut q = self.queues();
        q.end = Some(status);
        if let Some(w) = q.waker.take() {
            w.wake();
        }
    }
}

/// The stream tonic sends a session's messages from.
pub struct OutboxStream(Outbox);

impl std::fmt::Debug for OutboxStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("OutboxStream")
    }
}

impl futures_util::Stream for OutboxStream {
    type Item = Result<v1::CoordinatorMessage, Status>;

    fn poll_next(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        let mut q = self.0.queues();
        if let Some(m) = q.control.pop_front() {
            return Poll::Ready(Some(Ok(m)));
        }
        while let Some(b) = q.bulk.pop_front() {
            match b {
                Bulk::Message(m) => return Poll::Ready(Some(Ok(m))),
                Bulk::Games(games, _) if games.is_empty() => continue,
                Bulk::Games(games, traceparent) => {
                    return Poll::Ready(Some(Ok(body(v1::coordinator_message::Body::Games(
                        v1::GameBatch { games, traceparent },
                    )))));
                }
            }
        }
        match q.end.take() {
            Some(Some(status)) => {
                q.end = Some(None);
                Poll::Ready(Some(Err(status)))
            }
            Some(None) => {
                q.end = Some(None);
                Poll::Ready(None)
            }
            None => {
                q.waker = Some(cx.waker().clone());
                Poll::Pending
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use futures_util::StreamExt;

    fn genome(n: u8) -> GenomeId {
        GenomeId::from_digest([n; 32])
    }

    fn held(cache: &Cache) -> Vec<u8> {
        let mut v: Vec<u8> = cache.held.keys().map(|g| g.as_bytes()[0]).collect();
        v.sort_unstable();
        v
    }

    #[test]
    fn a_full_cache_evicts_the_least_used_genome_of_no_game_in_flight() {
        let mut cache = Cache::new(4, 1 << 20);
        for n in 1..=4 {
            cache.insert(genome(n), 10);
        }
        cache.touch(&genome(1));
        // Genome 2 is the least used, but a game in flight holds it: 3 goes.
        let mut plan = cache.plan(HashSet::from([genome(2)]));
        assert!(plan.admit([Some(genome(5)), None], [10, 0]));
        let (wanted, evict, _) = plan.into_changes();
        assert_eq!(wanted, [genome(5)]);
        assert_eq!(evict, [vec![genome(3)]]);
        assert_eq!(held(&cache), [1, 2, 4]);
    }

    #[test]
    fn a_game_whose_genomes_cannot_fit_is_not_admitted() {
        let mut cache = Cache::new(4, 1 << 20);
        for n in 1..=4 {
            cache.insert(genome(n), 10);
        }
        // Every genome held is of a game in flight: nothing can go.
        let pinned: HashSet<GenomeId> = (1..=4).map(genome).collect();
        let mut plan = cache.plan(pinned);
        assert!(!plan.admit([Some(genome(5)), Some(genome(6))], [10, 10]));
        // A game of genomes held fits without a change.
        assert!(plan.admit([Some(genome(1)), Some(genome(2))], [10, 10]));
        let (wanted, _, _) = plan.into_changes();
        assert!(wanted.is_empty());
        assert_eq!(held(&cache), [1, 2, 3, 4]);
    }

    #[test]
    fn a_game_is_admitted_only_while_what_the_worker_keeps_fits_its_bytes() {
        // Room for 30 bytes: genomes 1 and 2 (10 each) are of a game in
        // flight, genome 3 of none.
        let mut cache = Cache::new(64, 30);
        for n in 1..=3 {
            cache.insert(genome(n), 10);
        }
        let mut plan = cache.plan(HashSet::from([genome(1), genome(2)]));
        // Two new genomes would keep 40: not admitted, even by evicting 3.
        assert!(!plan.admit([Some(genome(4)), Some(genome(5))], [10, 10]));
        // One new genome keeps 30: admitted (3 goes as its bytes come).
        assert!(plan.admit([Some(genome(1)), Some(genome(4))], [10, 10]));
        // Genome 3 now would keep 40.
        assert!(!plan.admit([Some(genome(3)), None], [10, 0]));
        // A game of genomes kept already fits, and KB's side weighs nothing.
        assert!(plan.admit([Some(genome(4)), None], [10, 0]));
        let (wanted, _, pinned) = plan.into_changes();
        assert_eq!(wanted, [genome(4)]);
        assert_eq!(pinned, HashSet::from([genome(1), genome(2), genome(4)]));
    }

    #[test]
    fn a_game_taken_past_the_bytes_counts_for_the_games_after_it() {
        let mut cache = Cache::new(64, 30);
        let mut plan = cache.plan(HashSet::new());
        // Two genomes of 20: past the bytes, forced (a worker that holds
        // nothing is given a game).
        assert!(!plan.admit([Some(genome(1)), Some(genome(2))], [20, 20]));
        plan.force([Some(genome(1)), Some(genome(2))], [20, 20]);
        // What it keeps (40) leaves no room for another new genome.
        assert!(!plan.admit([Some(genome(3)), None], [5, 0]));
        // Its own genomes cost nothing more.
        assert!(plan.admit([Some(genome(2)), Some(genome(1))], [20, 20]));
        let (wanted, _, _) = plan.into_changes();
        assert_eq!(wanted, [genome(1), genome(2)]);
    }

    fn game(id: i64) -> v1::Game {
        v1::Game {
            id,
            ..v1::Game::default()
        }
    }

    #[tokio::test]
    async fn acknowledgements_overtake_what_is_queued_and_a_cancelled_game_never_goes_out() {
        let outbox = Outbox::default();
        outbox.bulk(Bulk::Games(vec![game(1), game(2)], String::new()));
        outbox.bulk(Bulk::Games(vec![game(3)], String::new()));
        outbox.control(body(v1::coordinator_message::Body::Ack(v1::Ack {
            batch: 7,
            ..v1::Ack::default()
        })));
        assert!(outbox.unqueue(2), "game 2 had not gone out");
        assert!(outbox.unqueue(3));
        assert!(!outbox.unqueue(3), "nor twice");
        outbox.close(Some(Status::permission_denied("quarantined")));
        let out: Vec<Result<v1::CoordinatorMessage, Status>> =
            OutboxStream(outbox.clone()).collect().await;
        use v1::coordinator_message::Body;
        assert!(
            matches!(&out[0], Ok(v1::CoordinatorMessage { body: Some(Body::Ack(a)) }) if a.batch == 7)
        );
        match &out[1] {
            Ok(v1::CoordinatorMessage {
                body: Some(Body::Games(b)),
            }) => assert_eq!(b.games.iter().map(|g| g.id).collect::<Vec<_>>(), [1]),
            other => panic!("{other:?}"),
        }
        // The emptied batch is skipped; the stream ends with the status.
        assert_eq!(out.len(), 3, "{out:?}");
        assert_eq!(
            out[2].as_ref().unwrap_err().code(),
            tonic::Code::PermissionDenied
        );
    }
}
