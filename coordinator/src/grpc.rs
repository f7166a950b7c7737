//! The gRPC service workers talk to (`evoctf.proto`).

use crate::error::ApiError;
use crate::game::{GameId, GenomeId, WorkerId, wire};
use crate::scheduler::Rank;
use crate::service::credentials::{Credential, Credentials};
use crate::service::{Assignment, Coordinator, Reported, Verdict};
use proto::v1;
use std::sync::Arc;
use std::time::Duration;
use tonic::{Request, Response, Status};

#[derive(Debug, Clone)]
pub struct SchedulerService {
    pub coordinator: Arc<Coordinator>,
    /// Turns true when the coordinator stops: streams drain and end.
    pub stopping: tokio::sync::watch::Receiver<bool>,
}

/// How long a lease call waits for work before answering empty.
const LONG_POLL: Duration = Duration::from_secs(2);

/// Most games one lease may hold.
const MAX_BATCH: u32 = 256;

/// The gRPC service's interceptor: checks `authorization: Bearer TOKEN` on
/// every call. The operator's token passes; so does a worker credential's
/// (issued by `POST /api/workers`), which the call then carries as its
/// [`Identity`]; a revoked one is refused at once. Without an operator
/// token every call passes (a credential still names its worker).
#[derive(Debug, Clone)]
pub struct Auth {
    token: Option<String>,
    credentials: Arc<Credentials>,
}

/// The credential a call was made with (in the request's extensions).
#[derive(Debug, Clone)]
pub struct Identity(pub Credential);

/// A call made with the operator's own token (in the request's
/// extensions): a worker that holds it is the operator's and joins trusted
/// (still spot-checked), as a local worker's word counts.
#[derive(Debug, Clone, Copy)]
pub struct Operator;

impl tonic::service::Interceptor for Auth {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, Status> {
        let given = req
            .metadata()
            .get("authorization")
            .and_then(|v| v.to_str().ok());
        if let Some(token) = &self.token
            && crate::token::bearer_carries(given, token)
        {
            req.extensions_mut().insert(Operator);
            return Ok(req);
        }
        let credential = given
            .and_then(|v| v.strip_prefix("Bearer "))
            .and_then(|t| self.credentials.of_token(t));
        match credential {
            Some(c) => {
                req.extensions_mut().insert(Identity(c));
                Ok(req)
            }
            // Without an operator token a call needs none; one that
            // presents a token no credential has (revoked, rotated, made
            // up) is refused all the same, so that revoking works here too.
            None if self.token.is_none() && given.is_none() => Ok(req),
            None => Err(Status::unauthenticated(
                "a valid token is required: the operator's (--token / EVOCTF_TOKEN) or a worker credential's (POST /api/workers); a revoked credential's is refused",
            )),
        }
    }
}

/// The interceptor that requires `token` or a credential of
/// `credentials` (no token: every call passes).
pub fn auth(token: Option<String>, credentials: Arc<Credentials>) -> Auth {
    Auth { token, credentials }
}

/// Who made a call, from its metadata and what the interceptor found.
#[derive(Debug, Clone)]
pub(crate) struct Caller {
    /// The key the coordinator's own local workers present.
    pub local_key: Option<String>,
    /// The credential the call was made with.
    pub identity: Option<Identity>,
    /// Made with the operator's token.
    pub operator: bool,
}

impl Caller {
    pub(crate) fn of<T>(request: &Request<T>) -> Caller {
        Caller {
            local_key: request
                .metadata()
                .get(proto::LOCAL_KEY_HEADER)
                .and_then(|v| v.to_str().ok())
                .map(str::to_string),
            identity: request.extensions().get::<Identity>().cloned(),
            operator: request.extensions().get::<Operator>().is_some(),
        }
    }
}

/// What a joining worker says of itself.
#[derive(Debug)]
pub(crate) struct Joining<'a> {
    pub name: String,
    pub threads: u32,
    pub version: &'a str,
    pub protocol: u32,
    pub engines: &'a [u32],
}

/// A worker admitted: its id, and the credential it joined with.
#[derive(Debug)]
pub(crate) struct Joined {
    pub id: WorkerId,
    pub credential: Option<String>,
}

fn unknown_worker() -> Status {
    Status::not_found("unknown worker: join again")
}

impl SchedulerService {
    /// Admits a joining worker (the unary `Join` and a stream's first
    /// message): its values checked, its name the credential's if it has
    /// one, refused if quarantined, its rank and whether it is audited
    /// decided, and registered. The one path of every join.
    pub(crate) async fn admit_join(
        &self,
        caller: &Caller,
        r: Joining<'_>,
    ) -> Result<Joined, Status> {
        if r.threads == 0 || r.threads > 4096 {
            return Err(Status::invalid_argument(format!(
                "threads: must be within 1..=4096, found {}",
                r.threads
            )));
        }
        // PermissionDenied: a worker of any release stops on it rather than
        // joining again and again.
        let engines = proto::engines_of(r.protocol, r.engines).map_err(|e| {
            Status::permission_denied(format!(
                "{e} (the worker's version {:?}); run a worker built from the coordinator's release",
                r.version.chars().take(40).collect::<String>()
            ))
        })?;
        if let Some(problem) = proto::worker_name_problem(&r.name) {
            return Err(Status::invalid_argument(problem));
        }
        // A worker with a credential joins under its name (a pool's member
        // under the next number); the name it gave is only its host's.
        let (name, credential) = match &caller.identity {
            Some(Identity(c)) => (
                self.coordinator
                    .identity_name(c)
                    .await
                    .map_err(|e| Status::from(ApiError::from(e)))?,
                Some(c.name.clone()),
            ),
            None => (r.name, None),
        };
        if let Some(reason) = self
            .coordinator
            .quarantined_name(&name)
            .await
            .map_err(|e| Status::from(ApiError::from(e)))?
        {
            return Err(quarantined(&format!("named {name:?}"), &reason));
        }
        let mut rank = self.coordinator.rank_at_join(caller.local_key.as_deref());
        // Trusted by the operator's word (`--trust-after 0`): one of the
        // operator's own, like a worker with its token.
        let trusted_at_join = rank == Rank::Trusted;
        if caller.operator && rank == Rank::Untrusted {
            // The operator's token: the operator's own machine.
            rank = Rank::Trusted;
        }
        if credential.is_some() {
            rank = self
                .coordinator
                .rank_of_identity(&name, rank)
                .await
                .map_err(|e| Status::from(ApiError::from(e)))?;
        }
        let id = self
            .coordinator
            .join(
                &name,
                r.threads,
                rank,
                engines,
                caller.operator || trusted_at_join,
            )
            .await
            .map_err(|e| Status::from(ApiError::from(e)))?;
        if let Some(credential) = &credential {
            // Revoked while it joined: it is cut off at once.
            if !self.coordinator.joined_with(&id, credential, &name) {
                return Err(Status::unauthenticated(format!(
                    "the credential {credential:?} was revoked"
                )));
            }
        }
        tracing::info!(worker = %id, name = %name, threads = r.threads, version = %r.version, protocol = proto::protocol_of(r.protocol), %engines, ?rank, credential = credential.is_some(), "worker joined");
        Ok(Joined { id, credential })
    }

    /// Refuses a quarantined worker's call, and a call for a worker that
    /// joined with another credential than the call's (a worker speaks
    /// only for itself: worker ids are no secret).
    fn admit(&self, worker: &WorkerId, identity: Option<&Identity>) -> Result<(), Status> {
        if let Some(reason) = self.coordinator.quarantined(worker) {
            return Err(quarantined(worker.as_str(), &reason));
        }
        let credential = identity.map(|Identity(c)| c.name.as_str());
        if !self.coordinator.speaks_for(worker, credential) {
            return Err(Status::permission_denied(format!(
                "worker {worker} joined with another credential: a worker may only call for itself"
            )));
        }
        Ok(())
    }

    /// The status for a worker the scheduler does not know: quarantined
    /// (perhaps while its call waited), or else it must join again.
    fn unknown(&self, worker: &WorkerId) -> Status {
        match self.coordinator.quarantined(worker) {
            Some(reason) => quarantined(worker.as_str(), &reason),
            None => unknown_worker(),
        }
    }
}

pub(crate) fn quarantined(worker: &str, reason: &str) -> Status {
    Status::permission_denied(format!(
        "worker {worker} is quarantined: {reason}; its results are discarded (ask the operator)"
    ))
}

#[tonic::async_trait]
impl proto::Scheduler for SchedulerService {
    async fn join(
        &self,
        request: Request<v1::JoinRequest>,
    ) -> Result<Response<v1::JoinReply>, Status> {
        let caller = Caller::of(&request);
        let r = request.into_inner();
        let joined = self
            .admit_join(
                &caller,
                Joining {
                    name: r.name,
                    threads: r.threads,
                    version: &r.version,
                    protocol: r.protocol,
                    engines: &r.engines,
                },
            )
            .await?;
        Ok(Response::new(v1::JoinReply {
            worker_id: joined.id.to_string(),
            lease_seconds: self.coordinator.lease.as_secs() as u32,
        }))
    }

    async fn lease(
        &self,
        request: Request<v1::LeaseRequest>,
    ) -> Result<Response<v1::LeaseReply>, Status> {
        let identity = request.extensions().get::<Identity>().cloned();
        let r = request.into_inner();
        let worker = WorkerId::new(r.worker_id);
        self.admit(&worker, identity.as_ref())?;
        let max = r.max_games.clamp(1, MAX_BATCH) as usize;
        let lease = self
            .coordinator
            .lease_or_wait(&worker, max, LONG_POLL)
            .await
            .ok_or_else(|| self.unknown(&worker))?;
        Ok(Response::new(v1::LeaseReply {
            // Nothing to play and nothing to drop: ask again a little later.
            retry_after_ms: if lease.games.is_empty() && lease.cancelled.is_empty() {
                50
            } else {
                0
            },
            lease_ms: self.coordinator.lease.as_millis() as u32,
            games: lease.games.iter().map(describe).collect(),
            genomes: lease.genomes.iter().map(|(id, g)| body(id, g)).collect(),
            cancelled: lease.cancelled.into_iter().map(GameId::get).collect(),
        }))
    }

    async fn fetch_genomes(
        &self,
        request: Request<v1::FetchGenomesRequest>,
    ) -> Result<Response<v1::FetchGenomesReply>, Status> {
        let r = request.into_inner();
        if r.hashes.len() > 4096 {
            return Err(Status::invalid_argument("hashes: at most 4096 per call"));
        }
        // A name that is no genome id names no genome: it is missing like
        // any other, and the first missing name (in the request's order)
        // is the one reported.
        let ids: Vec<GenomeId> = r.hashes.iter().filter_map(|h| GenomeId::parse(h)).collect();
        let genomes = self
            .coordinator
            .genomes(&ids)
            .await
            .map_err(|e| Status::from(ApiError::from(e)))?;
        let found: std::collections::HashSet<&GenomeId> =
            genomes.iter().map(|(id, _)| id).collect();
        let known = |h: &str| GenomeId::parse(h).is_some_and(|id| found.contains(&id));
        if let Some(missing) = r.hashes.iter().find(|h| !known(h)) {
            return Err(Status::not_found(format!("no genome {missing}")));
        }
        // As many as fit one message (at least one): the worker asks again
        // for the rest.
        let mut bodies = Vec::with_capacity(genomes.len());
        let mut bytes = 0;
        for (id, g) in &genomes {
            let body = body(id, g);
            let size = proto::body_wire_bytes(&body);
            if !bodies.is_empty() && bytes + size > proto::MAX_GENOME_BYTES_PER_MESSAGE {
                break;
            }
            bytes += size;
            bodies.push(body);
        }
        Ok(Response::new(v1::FetchGenomesReply { genomes: bodies }))
    }

    async fn report(
        &self,
        request: Request<v1::ReportRequest>,
    ) -> Result<Response<v1::ReportReply>, Status> {
        let identity = request.extensions().get::<Identity>().cloned();
        let r = request.into_inner();
        let worker = WorkerId::new(r.worker_id.clone());
        self.admit(&worker, identity.as_ref())?;
        if !self.coordinator.knows(&worker) {
            // Its leases died with the coordinator that gave them (or it
            // never joined): nothing it holds can count. It joins again.
            return Err(self.unknown(&worker));
        }
        if r.results.len() > 4096 {
            return Err(Status::invalid_argument(format!(
                "results: at most 4096 per report, found {}",
                r.results.len()
            )));
        }
        // The replays move into the engine's terms: no copy.
        let reported: Vec<Reported> = r.results.into_iter().map(Reported::from).collect();
        let verdicts = self
            .coordinator
            .report(&worker, &reported)
            .await
            .map_err(|e| Status::from(ApiError::from(e)))?;
        let mut reply = v1::ReportReply::default();
        for (result, verdict) in reported.iter().zip(verdicts) {
            match verdict {
                // The wire counts every result the worker need not send
                // again (`accepted`); the kinds differ for the engine.
                Verdict::Committed | Verdict::Held | Verdict::Duplicate => reply.accepted += 1,
                Verdict::Rejected(reason) => {
                    tracing::warn!(worker = %worker, game = result.game.get(), %reason, "result rejected");
                    reply.rejected.push(v1::Rejection {
                        game_id: result.game.get(),
                        reason,
                    });
                }
            }
        }
        Ok(Response::new(reply))
    }

    type SessionStream = crate::session::SessionStream;

    async fn session(
        &self,
        request: Request<tonic::Streaming<v1::WorkerMessage>>,
    ) -> Result<Response<Self::SessionStream>, Status> {
        crate::session::open(self, request).await
    }

    async fn heartbeat(
        &self,
        request: Request<v1::HeartbeatRequest>,
    ) -> Result<Response<v1::HeartbeatReply>, Status> {
        let identity = request.extensions().get::<Identity>().cloned();
        let worker = WorkerId::new(request.into_inner().worker_id);
        self.admit(&worker, identity.as_ref())?;
        let known = self.coordinator.heartbeat(&worker);
        Ok(Response::new(v1::HeartbeatReply { known }))
    }
}

/// The one conversion of a reported result from the wire.
impl From<v1::GameResult> for Reported {
    fn from(r: v1::GameResult) -> Reported {
        Reported {
            game: crate::game::GameId::new(r.game_id),
            outcome: r.claimed_outcome().map_err(|e| e.to_string()),
            replay: r.replay,
        }
    }
}

/// A leased game as the wire describes it (the one place it is).
fn describe(a: &Assignment) -> v1::GameSpec {
    v1::GameSpec::describe(&proto::PlannedGame {
        game_id: a.id.get(),
        world: &a.world,
        config: &a.game,
        red: &wire(&a.red),
        green: &wire(&a.green),
        seed: a.seed,
        replay_of: a.replay_of,
    })
}

/// A genome as the wire carries it.
fn body(id: &GenomeId, genome: &neural::Genome) -> v1::GenomeBody {
    v1::GenomeBody {
        hash: id.to_string(),
        genome: Some(v1::Genome::from(genome)),
    }
}
