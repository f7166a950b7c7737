//! The stateless worker loop: join, lease a batch, fetch missing genomes,
//! play the batch on all threads (off the async runtime), report, repeat.
//! Reconnects with backoff when the coordinator is away; on shutdown it
//! finishes and reports the batch in hand, then stops.

use crate::games::GameThreads;
use crate::metrics::{Metrics, Played};
use anyhow::{Context, Result};
use arena::{Arena, Controller, Game, World};
use neural::Network;
use proto::SchedulerClient;
use proto::v1;
use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use tonic::codegen::InterceptedService;
use tonic::service::Interceptor;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};

#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// The coordinator's gRPC address, e.g. `http://127.0.0.1:50051`.
    pub coordinator: String,
    /// Games played at once.
    pub threads: usize,
    pub token: Option<String>,
    /// Shown in the coordinator's logs.
    pub name: String,
    /// For an `https://` coordinator: the CA certificates (PEM) its
    /// certificate must chain to; `None`: the public roots (webpki).
    pub tls_ca: Option<Vec<u8>>,
    /// For an `https://` coordinator: the name its certificate must carry,
    /// when it is not the address's host.
    pub tls_domain: Option<String>,
    /// The coordinator's local key: only its own in-process workers have
    /// it (their results are not checked).
    pub local_key: Option<String>,
    /// What this worker counts (served by the binary's `--metrics`).
    pub metrics: Arc<Metrics>,
    /// The protocol to speak: [`proto::PROTOCOL`] (one stream), or 3 (the
    /// unary calls).
    pub protocol: u32,
}

type Ascii = tonic::metadata::MetadataValue<tonic::metadata::Ascii>;

/// The token (and, for a local worker, the local key) on every call.
#[derive(Clone)]
pub(crate) struct Auth {
    token: Option<Ascii>,
    local_key: Option<Ascii>,
}

impl Interceptor for Auth {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(v) = &self.token {
            req.metadata_mut().insert("authorization", v.clone());
        }
        if let Some(v) = &self.local_key {
            req.metadata_mut()
                .insert(proto::LOCAL_KEY_HEADER, v.clone());
        }
        Ok(req)
    }
}

pub(crate) type Client = SchedulerClient<InterceptedService<Channel, Auth>>;

/// The protocol of the unary calls (a coordinator of the release before
/// speaks only it).
const UNARY_PROTOCOL: u32 = 3;

/// Reports sent and not answered yet, at most; past this the worker waits.
const MAX_REPORTS_IN_FLIGHT: usize = 16;

/// Most genomes kept; the cache is emptied when it grows past this.
const CACHE_LIMIT: usize = 4096;

/// Most bytes of networks the cache keeps between leases: a lease's own
/// genomes are bounded by the coordinator (`proto::MAX_GENOME_BYTES_PER_MESSAGE`
/// on the wire, about twice that as networks), so a worker given the
/// largest genomes stays within a few hundred MB.
pub const CACHE_BYTES: usize = 64 << 20;

/// Runs until `shutdown` turns true (or the token is refused).
pub async fn run(options: WorkerOptions, mut shutdown: watch::Receiver<bool>) -> Result<()> {
    let auth = Auth {
        token: match &options.token {
            Some(t) => Some(
                format!("Bearer {t}")
                    .parse()
                    .context("the token is not valid ASCII")?,
            ),
            None => None,
        },
        local_key: match &options.local_key {
            Some(k) => Some(k.parse().context("the local key is not valid ASCII")?),
            None => None,
        },
    };
    let pool = GameThreads::start(options.threads).context("cannot start the game threads")?;
    let mut cache: HashMap<String, Arc<Network>> = HashMap::new();
    // Each world once, its walls' shapes built once for all its games.
    let mut worlds: HashMap<String, Arc<Arena>> = HashMap::new();
    let tls = tls_config(&options)?;
    let mut backoff = Duration::from_millis(100);
    // Whether to speak protocol 3 (the unary calls): asked for, or the
    // coordinator speaks only it.
    let mut unary = options.protocol < proto::PROTOCOL;
    if unary {
        tracing::info!("this worker speaks protocol {UNARY_PROTOCOL} (the unary calls), as asked");
    }
    while !*shutdown.borrow() {
        let mut client = match connect(&options.coordinator, tls.clone(), auth.clone()).await {
            Ok(c) => {
                // Reachable again: the next outage starts from a short wait.
                backoff = Duration::from_millis(100);
                c
            }
            Err(e) => {
                if let Some(refused) = certificate_refused(&e) {
                    // A wrong CA or name does not get better by retrying.
                    return Err(anyhow::anyhow!(
                        "the coordinator's TLS certificate is refused: {refused}; it must chain to a CA of --tls-ca{}",
                        match &options.tls_domain {
                            Some(d) => format!(" and name {d}"),
                            None => " and name the address's host (or --tls-domain)".into(),
                        }
                    ));
                }
                tracing::warn!(
                    error = format!("{e:#}"),
                    "coordinator unreachable; retrying in {backoff:?}"
                );
                if sleep_or_shutdown(backoff, &mut shutdown).await {
                    break;
                }
                backoff = (backoff * 2).min(Duration::from_secs(5));
                continue;
            }
        };
        // Protocol 4 (one stream), unless this coordinator is of the
        // release before: then protocol 3's unary calls, on this
        // connection and the next.
        let ended = if unary {
            session(
                &options,
                &mut client,
                &pool,
                &mut cache,
                &mut worlds,
                &mut shutdown,
            )
            .await
        } else {
            match crate::stream::session(&options, &mut client, &pool, &mut worlds, &mut shutdown)
                .await
            {
                Ok(crate::stream::Ended::Shutdown) => Ok(()),
                Ok(crate::stream::Ended::Unimplemented) => {
                    tracing::info!(
                        "the coordinator does not speak protocol 4 (one stream): this worker speaks protocol 3 with it"
                    );
                    unary = true;
                    continue;
                }
                Err(e) => Err(e),
            }
        };
        match ended {
            Ok(()) => break,
            Err(e) => {
                if let Some(status) = e.downcast_ref::<tonic::Status>()
                    && matches!(
                        status.code(),
                        tonic::Code::Unauthenticated | tonic::Code::PermissionDenied
                    )
                {
                    return Err(anyhow::anyhow!(
                        "the coordinator refused this worker: {}",
                        status.message()
                    ));
                }
                tracing::warn!(error = format!("{e:#}"), "connection lost; reconnecting");
                if sleep_or_shutdown(backoff, &mut shutdown).await {
                    break;
                }
                backoff = (backoff * 2).min(Duration::from_secs(5));
            }
        }
    }
    Ok(())
}

/// The client TLS configuration an `https://` address needs (`None` for
/// plain `http://`).
fn tls_config(options: &WorkerOptions) -> Result<Option<ClientTlsConfig>> {
    let address = &options.coordinator;
    if !address.starts_with("https://") {
        if options.tls_ca.is_some() || options.tls_domain.is_some() {
            anyhow::bail!(
                "--tls-ca and --tls-domain are for an https:// coordinator address; {address} is plain text"
            );
        }
        return Ok(None);
    }
    let mut tls = ClientTlsConfig::new();
    tls = match &options.tls_ca {
        Some(pem) => tls.ca_certificate(Certificate::from_pem(pem)),
        None => tls.with_webpki_roots(),
    };
    if let Some(domain) = &options.tls_domain {
        tls = tls.domain_name(domain);
    }
    Ok(Some(tls))
}

/// The TLS error in `e`'s chain if the coordinator's certificate was
/// refused (untrusted issuer, wrong name, expired, ...).
fn certificate_refused(e: &anyhow::Error) -> Option<String> {
    for cause in e.chain() {
        let inner: Option<&(dyn std::error::Error + 'static)> =
            match cause.downcast_ref::<std::io::Error>() {
                Some(io) => io.get_ref().map(|i| i as _),
                None => Some(cause),
            };
        if let Some(tls) = inner.and_then(|i| i.downcast_ref::<rustls::Error>())
            && matches!(
                tls,
                rustls::Error::InvalidCertificate(_) | rustls::Error::NoCertificatesPresented
            )
        {
            return Some(tls.to_string());
        }
    }
    None
}

async fn connect(address: &str, tls: Option<ClientTlsConfig>, auth: Auth) -> Result<Client> {
    let mut endpoint = Endpoint::from_shared(address.to_string())
        .with_context(|| format!("invalid coordinator address {address:?}"))?;
    if let Some(tls) = tls {
        endpoint = endpoint
            .tls_config(tls)
            .context("invalid TLS configuration (--tls-ca)")?;
    }
    let channel = endpoint
        .connect_timeout(Duration::from_secs(5))
        // A lease call long-polls for up to 2 s; anything far slower means
        // the network is gone: fail, reconnect, join again.
        .timeout(Duration::from_secs(15))
        .http2_keep_alive_interval(Duration::from_secs(5))
        .keep_alive_timeout(Duration::from_secs(5))
        .keep_alive_while_idle(true)
        .tcp_nodelay(true)
        .connect()
        .await
        .with_context(|| format!("cannot connect to {address}"))?;
    Ok(SchedulerClient::with_interceptor(channel, auth)
        .max_decoding_message_size(proto::MAX_MESSAGE_BYTES)
        .max_encoding_message_size(proto::MAX_MESSAGE_BYTES))
}

/// Returns true when shutdown was asked for during the sleep.
async fn sleep_or_shutdown(d: Duration, shutdown: &mut watch::Receiver<bool>) -> bool {
    tokio::select! {
        _ = tokio::time::sleep(d) => *shutdown.borrow(),
        _ = shutdown.changed() => true,
    }
}

/// One connection's life: join, then lease and play until shutdown (Ok) or
/// a transport error (Err: reconnect).
async fn session(
    options: &WorkerOptions,
    client: &mut Client,
    pool: &GameThreads,
    cache: &mut HashMap<String, Arc<Network>>,
    worlds: &mut HashMap<String, Arc<Arena>>,
    shutdown: &mut watch::Receiver<bool>,
) -> Result<()> {
    let joined = client
        .join(v1::JoinRequest {
            name: options.name.clone(),
            threads: options.threads.max(1) as u32,
            version: proto::RELEASE.into(),
            protocol: UNARY_PROTOCOL,
            engines: neural::EngineSet::ALL.iter().map(|e| e.number()).collect(),
        })
        .await?
        .into_inner();
    let id = joined.worker_id;
    options.metrics.joined(UNARY_PROTOCOL);
    tracing::info!(worker = %id, "joined {}", options.coordinator);
    // Heartbeats keep our leases alive while a batch is being played.
    let beat = {
        let mut c = client.clone();
        let id = id.clone();
        let every = Duration::from_secs(u64::from(joined.lease_seconds.max(3)) / 3);
        tokio::spawn(async move {
            loop {
                tokio::time::sleep(every).await;
                if c.heartbeat(v1::HeartbeatRequest {
                    worker_id: id.clone(),
                })
                .await
                .is_err()
                {
                    return;
                }
            }
        })
    };
    let result = lease_loop(options, client, &id, pool, cache, worlds, shutdown).await;
    beat.abort();
    result
}

async fn lease_loop(
    options: &WorkerOptions,
    client: &mut Client,
    id: &str,
    pool: &GameThreads,
    cache: &mut HashMap<String, Arc<Network>>,
    worlds: &mut HashMap<String, Arc<Arena>>,
    shutdown: &mut watch::Receiver<bool>,
) -> Result<()> {
    let request = || v1::LeaseRequest {
        worker_id: id.to_string(),
        // Up to 64 games a thread per round trip; the coordinator makes
        // batches smaller as a generation runs out, so big ones early cost
        // no idling at its end.
        max_games: (MAX_GAMES_PER_THREAD * options.threads.max(1)) as u32,
    };
    // The next lease is asked for while the current batch plays, so the
    // round trip (and the wait for the next generation) overlaps the work.
    let mut prefetched: Option<tokio::task::JoinHandle<Result<v1::LeaseReply, tonic::Status>>> =
        None;
    // Games another worker's result settled: not started, or dropped in play.
    let cancelled: Cancelled = Arc::default();
    // Reports travel while the next batch plays; the coordinator answers
    // one once its results are stored, which may take a moment, so several
    // may be in flight. Replies are read as they come.
    let mut reporting: VecDeque<Reporting> = VecDeque::new();
    loop {
        if *shutdown.borrow() {
            if let Some(p) = prefetched.take() {
                p.abort(); // its games go back to the queue when the lease expires
            }
            // What was finished is reported before stopping.
            for r in reporting.drain(..) {
                settle(r, &options.metrics).await?;
            }
            return Ok(());
        }
        let asked = std::time::Instant::now();
        let lease = match prefetched.take() {
            Some(p) => p.await.context("the lease task failed")??,
            None => {
                let lease = client.lease(request()).await?.into_inner();
                cancel(&cancelled, &lease.cancelled);
                lease
            }
        };
        if lease.games.is_empty() && lease.retry_after_ms == 0 {
            continue; // it only told of cancelled games: ask again
        }
        // The batch before is done: its cancellations with it.
        hold(&cancelled, lease.games.iter().map(|g| g.game_id));
        if lease.games.is_empty() {
            let _ = sleep_or_shutdown(
                Duration::from_millis(u64::from(lease.retry_after_ms.max(50))),
                shutdown,
            )
            .await;
            continue; // the top of the loop reports and stops on shutdown
        }
        let leased = std::time::Instant::now();
        options
            .metrics
            .leased(lease.games.len(), lease.genomes.len());
        // Genomes travel once: the lease brings those this worker was not
        // sent before; any other not cached (say, after the cache was
        // emptied) is fetched.
        if cache.len() + lease.genomes.len() > CACHE_LIMIT
            || cache.values().map(|n| n.heap_bytes()).sum::<usize>() > CACHE_BYTES
        {
            cache.clear();
        }
        for body in lease.genomes {
            add_genome(cache, body)?;
        }
        let mut missing: Vec<String> = lease
            .games
            .iter()
            .flat_map(|g| [g.red.clone(), g.green.clone()])
            .filter(|h| h != proto::KB && !cache.contains_key(h))
            .collect();
        missing.sort();
        missing.dedup();
        // A reply holds as many as fit one message: ask again for the rest.
        while !missing.is_empty() {
            let bodies = client
                .fetch_genomes(v1::FetchGenomesRequest {
                    hashes: missing.clone(),
                })
                .await?
                .into_inner();
            options.metrics.fetched(bodies.genomes.len());
            for body in bodies.genomes {
                add_genome(cache, body)?;
            }
            let asked = missing.len();
            missing.retain(|h| !cache.contains_key(h));
            anyhow::ensure!(
                missing.len() < asked,
                "the coordinator sent none of the {asked} genomes asked for"
            );
        }
        let mut jobs = Vec::with_capacity(lease.games.len());
        for spec in lease.games {
            let world = match worlds.get(&spec.world) {
                Some(w) => w.clone(),
                None => {
                    let world = spec
                        .world_spec()
                        .map_err(anyhow::Error::from)
                        .and_then(|s| World::from_spec(&s).map_err(anyhow::Error::from))
                        .with_context(|| format!("game {}", spec.game_id))?;
                    let world = Arc::new(Arena::new(world));
                    worlds.insert(spec.world.clone(), world.clone());
                    world
                }
            };
            let net = |h: &str| {
                if h == proto::KB {
                    None
                } else {
                    cache.get(h).cloned()
                }
            };
            jobs.push((net(&spec.red), net(&spec.green), world, spec));
        }
        let ready = std::time::Instant::now();
        // The CPU work runs on the game threads, off the async runtime.
        let tasks: Vec<_> = jobs
            .into_iter()
            .map(|(r, g, w, s)| {
                let (cancelled, metrics) = (cancelled.clone(), options.metrics.clone());
                move || {
                    let start = std::time::Instant::now();
                    let played = play(r.as_deref(), g.as_deref(), &w, &s, &cancelled);
                    let how = match &played {
                        Ok(Some((winner, _))) => Played::Won(*winner),
                        Ok(None) => Played::Cancelled,
                        Err(_) => Played::Failed,
                    };
                    metrics.game(how, start.elapsed());
                    played.map(|p| p.map(|(_, result)| result))
                }
            })
            .collect();
        let playing = pool.run(tasks);
        if !*shutdown.borrow() {
            let mut c = client.clone();
            let next = request();
            let cancelled = cancelled.clone();
            prefetched = Some(tokio::spawn(async move {
                let lease = c.lease(next).await?.into_inner();
                // At once, so a game thread can drop a copy in play.
                cancel(&cancelled, &lease.cancelled);
                Ok(lease)
            }));
        }
        let results = playing.await.context("a game thread failed")?;
        tracing::debug!(
            games = results.len(),
            waited_ms = (leased - asked).as_secs_f64() * 1e3,
            fetch_ms = (ready - leased).as_secs_f64() * 1e3,
            played_ms = ready.elapsed().as_secs_f64() * 1e3,
            "batch played"
        );
        let mut batch = Vec::with_capacity(results.len());
        for r in results {
            match r {
                Ok(Some(result)) => batch.push(result),
                Ok(None) => {} // settled by another worker
                Err(e) => tracing::error!(error = format!("{e:#}"), "cannot play a leased game"),
            }
        }
        while reporting
            .front()
            .is_some_and(|r| r.is_finished() || reporting.len() >= MAX_REPORTS_IN_FLIGHT)
        {
            if let Some(r) = reporting.pop_front() {
                settle(r, &options.metrics).await?;
            }
        }
        options.metrics.reported(batch.len(), 0);
        let mut c = client.clone();
        let request = v1::ReportRequest {
            worker_id: id.to_string(),
            results: batch,
        };
        reporting.push_back(tokio::spawn(async move { c.report(request).await }));
    }
}

/// Reads a genome the coordinator sent and caches its compiled network.
fn add_genome(cache: &mut HashMap<String, Arc<Network>>, body: v1::GenomeBody) -> Result<()> {
    let genome = body
        .genome
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("genome: missing"))
        .and_then(|g| g.to_genome().map_err(anyhow::Error::from))
        .with_context(|| format!("the coordinator sent an invalid genome {}", body.hash))?;
    cache.insert(body.hash, Arc::new(Network::new(&genome)));
    Ok(())
}

type Reporting = tokio::task::JoinHandle<Result<tonic::Response<v1::ReportReply>, tonic::Status>>;

/// Waits for a report's reply and logs what the coordinator rejected.
async fn settle(report: Reporting, metrics: &Metrics) -> Result<()> {
    let reply = report
        .await
        .context("the report task failed")??
        .into_inner();
    metrics.reported(0, reply.rejected.len());
    for r in reply.rejected {
        tracing::warn!(game = r.game_id, reason = %r.reason, "result rejected");
    }
    Ok(())
}

fn controller<'a>(n: Option<&'a Network>, name: &str) -> Result<Controller<'a>> {
    match n {
        Some(n) => Ok(Controller::Network(n)),
        None if name == proto::KB => Ok(Controller::KnowledgeBased),
        None => anyhow::bail!("genome {name} was not sent"),
    }
}

/// The games of the batch in play, and those of them that another
/// worker's result settled (the worker need not finish them).
#[derive(Debug, Default)]
struct InPlay {
    held: HashSet<i64>,
    cancelled: HashSet<i64>,
}

type Cancelled = Arc<std::sync::Mutex<InPlay>>;

/// Marks the games of the batch in play among `games` as cancelled. A
/// cancellation of any other game is stale and dropped: the copy it named
/// was finished already (a backup copy reported just before another
/// worker's result settled the game), and a game may come back under the
/// same id (played again after a rollback) — remembered, it would be
/// dropped unplayed while the lease, kept alive by heartbeats, never ran
/// out.
fn cancel(cancelled: &Cancelled, games: &[i64]) {
    if games.is_empty() {
        return;
    }
    let mut set = cancelled.lock().expect(
        "a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)",
    );
    let InPlay { held, cancelled } = &mut *set;
    cancelled.extend(games.iter().filter(|g| held.contains(g)));
}

/// The next batch is in play: `games`, none of them cancelled.
fn hold(cancelled: &Cancelled, games: impl IntoIterator<Item = i64>) {
    let mut set = cancelled.lock().expect(
        "a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)",
    );
    set.held = games.into_iter().collect();
    set.cancelled.clear();
}

/// Whether `game` of the batch in play was cancelled.
fn is_cancelled(cancelled: &Cancelled, game: i64) -> bool {
    let set = cancelled.lock().expect(
        "a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)",
    );
    set.cancelled.contains(&game)
}

/// Most games a lease asks for per game thread. Large generations (a
/// population of 60 with eight opponents is 960 games) would otherwise pay
/// a lease and a report round trip every few milliseconds of play; the
/// coordinator's guided batches keep the end of a generation fine-grained.
const MAX_GAMES_PER_THREAD: usize = 64;

/// How often (in ticks) a game in play looks whether it was cancelled.
pub(crate) const CANCEL_CHECK_TICKS: u32 = 32;

/// Plays one leased game: who won, and the result to report; `None` if it
/// was cancelled before or during play.
fn play(
    red: Option<&Network>,
    green: Option<&Network>,
    arena: &Arena,
    spec: &v1::GameSpec,
    cancelled: &Cancelled,
) -> Result<Option<(arena::Winner, v1::GameResult)>> {
    if is_cancelled(cancelled, spec.game_id) {
        return Ok(None);
    }
    let config = spec.game_config()?;
    let game = Game::in_arena(
        arena,
        &config,
        controller(red, &spec.red)?,
        controller(green, &spec.green)?,
        spec.seed,
    )?;
    play_out(
        game,
        spec.game_id,
        spec.record_replay.then_some(spec.sensor_robot),
        || is_cancelled(cancelled, spec.game_id),
    )
}

/// Plays `game` (game `id`) to its end, with a replay of robot
/// `replay_of`'s sensor readings if asked: who won, and the result to
/// report; `None` if `cancelled` says so at a look now and then.
pub(crate) fn play_out(
    mut game: Game<'_>,
    id: i64,
    replay_of: Option<u32>,
    cancelled: impl Fn() -> bool,
) -> Result<Option<(arena::Winner, v1::GameResult)>> {
    if let Some(robot) = replay_of {
        let (outcome, replay) = game.run_with_replay(Some(robot as usize));
        return Ok(Some((
            outcome.winner,
            v1::GameResult::from_outcome(id, &outcome, serde_json::to_vec(&replay)?),
        )));
    }
    // `Game::run`, with a look at the cancelled games now and then.
    loop {
        if let Some(outcome) = game.step() {
            return Ok(Some((
                outcome.winner,
                v1::GameResult::from_outcome(id, &outcome, Vec::new()),
            )));
        }
        if game.tick() % CANCEL_CHECK_TICKS == 0 && cancelled() {
            return Ok(None);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cancellation_reaches_only_the_batch_in_play() {
        let c = Cancelled::default();
        hold(&c, [1, 2]);
        // 2 is in play; 7 was this worker's once (a backup copy it finished
        // before another worker's result settled it): stale.
        cancel(&c, &[2, 7]);
        assert!(is_cancelled(&c, 2));
        assert!(!is_cancelled(&c, 7));
        // Asked again, still cancelled (a game thread looks now and then).
        assert!(is_cancelled(&c, 2));
        // The next batch: 7 again (played again after a rollback, under
        // its id) and 2 again, leased anew: both are played.
        hold(&c, [7, 2]);
        assert!(!is_cancelled(&c, 7) && !is_cancelled(&c, 2));
        // A cancellation while this batch plays reaches it.
        cancel(&c, &[7]);
        assert!(is_cancelled(&c, 7) && !is_cancelled(&c, 2));
    }
}
