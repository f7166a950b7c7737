//! A protocol-4 client of the tests' own (one stream, as this release's
//! worker speaks it: worker/src/stream.rs): it joins, takes the setups and
//! genomes the coordinator pushes, and gives the tests each pushed batch of
//! games to play and each acknowledgement of the results it sends. Each
//! test binary uses a part of it.
#![allow(dead_code)]

use neural::Network;
use proto::session::{Assembler, Digest, SessionGame};
use proto::v1;
use std::collections::{HashMap, VecDeque};
use v1::coordinator_message::Body as From;
use v1::worker_message::Body as To;

pub struct StreamClient {
    tx: tokio::sync::mpsc::Sender<v1::WorkerMessage>,
    inbound: tonic::Streaming<v1::CoordinatorMessage>,
    pub worker_id: String,
    setups: HashMap<u32, (arena::World, arena::GameConfig)>,
    nets: HashMap<Digest, Network>,
    assembler: Assembler,
    /// Pushed and not handed out yet.
    games: VecDeque<SessionGame>,
    acks: VecDeque<v1::Ack>,
    batch: u64,
}

/// What came: games to play, or an acknowledgement.
pub enum Pushed {
    Games(Vec<SessionGame>),
    Ack(v1::Ack),
}

impl StreamClient {
    /// Joins the coordinator at `url` as `name` (with the bearer `token`,
    /// if any) with `threads` and `credit`; the coordinator's refusal if
    /// it refuses.
    pub async fn open(
        url: &str,
        token: Option<&str>,
        name: &str,
        threads: u32,
        credit: u32,
    ) -> Result<StreamClient, tonic::Status> {
        let channel = tonic::transport::Endpoint::from_shared(url.to_string())
            .expect("a URL")
            .connect()
            .await
            .map_err(|e| tonic::Status::unavailable(e.to_string()))?;
        StreamClient::open_on(channel, token, name, threads, credit).await
    }

    /// [`StreamClient::open`] on a connection made already (streams of many
    /// workers may share one HTTP/2 connection).
    pub async fn open_on(
        channel: tonic::transport::Channel,
        token: Option<&str>,
        name: &str,
        threads: u32,
        credit: u32,
    ) -> Result<StreamClient, tonic::Status> {
        let bearer: Option<tonic::metadata::MetadataValue<tonic::metadata::Ascii>> =
            token.map(|t| format!("Bearer {t}").parse().expect("a header"));
        let mut client =
            proto::SchedulerClient::with_interceptor(channel, move |mut req: tonic::Request<()>| {
                if let Some(b) = &bearer {
                    req.metadata_mut().insert("authorization", b.clone());
                }
                Ok(req)
            })
            .max_decoding_message_size(proto::MAX_MESSAGE_BYTES);
        let (tx, rx) = tokio::sync::mpsc::channel(64);
        tx.send(v1::WorkerMessage {
            body: Some(To::Join(v1::SessionJoin {
                name: name.into(),
                threads,
                version: proto::RELEASE.into(),
                protocol: 4,
                engines: vec![1, 2],
                cache_genomes: 1024,
                cache_bytes: 32 << 20,
                credit,
            })),
        })
        .await
        .expect("the join goes out");
        let mut inbound = client
            .session(tokio_stream::wrappers::ReceiverStream::new(rx))
            .await?
            .into_inner();
        let worker_id = match inbound.message().await? {
            Some(v1::CoordinatorMessage {
                body: Some(From::Joined(j)),
            }) => j.worker_id,
            other => panic!("the first message is not Joined: {other:?}"),
        };
        Ok(StreamClient {
            tx,
            inbound,
            worker_id,
            setups: HashMap::new(),
            nets: HashMap::new(),
            assembler: Assembler::default(),
            games: VecDeque::new(),
            acks: VecDeque::new(),
            batch: 0,
        })
    }

    /// The next games pushed or acknowledgement, whichever comes first
    /// (setups, genomes and cancellations are taken on the way); `None`
    /// when the coordinator ended the stream without an error.
    pub async fn next(&mut self) -> Result<Option<Pushed>, tonic::Status> {
        loop {
            if !self.games.is_empty() {
                return Ok(Some(Pushed::Games(self.games.drain(..).collect())));
            }
            if let Some(ack) = self.acks.pop_front() {
                return Ok(Some(Pushed::Ack(ack)));
            }
            let Some(message) = self.inbound.message().await? else {
                return Ok(None);
            };
            match message.body.expect("a message with a body") {
                From::Setup(setup) => {
                    let (spec, config) = setup.to_domain().expect("a sound setup");
                    let world = arena::World::from_spec(&spec).expect("a world");
                    self.setups.insert(setup.id, (world, config));
                }
                From::Genome(chunk) => {
                    if let Some(done) = self.assembler.add(chunk).expect("a sound chunk") {
                        for gone in &done.evict {
                            self.nets.remove(gone);
                        }
                        self.nets.insert(done.digest, Network::new(&done.genome));
                    }
                }
                From::Games(batch) => self.games.extend(
                    batch
                        .games
                        .iter()
                        .map(|g| g.to_domain().expect("a sound game")),
                ),
                From::Ack(ack) => self.acks.push_back(ack),
                From::Cancel(_) | From::Joined(_) => {}
            }
        }
    }

    /// The next acknowledgement (games pushed meanwhile are kept for
    /// [`StreamClient::next`]).
    pub async fn ack(&mut self) -> Result<v1::Ack, tonic::Status> {
        let mut kept = Vec::new();
        let ack = loop {
            match self.next().await? {
                Some(Pushed::Ack(ack)) => break ack,
                Some(Pushed::Games(games)) => kept.extend(games),
                None => return Err(tonic::Status::aborted("the stream ended")),
            }
        };
        self.games.extend(kept);
        Ok(ack)
    }

    /// Plays `game` honestly, as a worker does: the result it reports
    /// (with the replay, if the game asked for one).
    pub fn play(&self, game: &SessionGame) -> v1::GameResult {
        let (world, config) = &self.setups[&game.setup];
        let side = |d: &Option<Digest>| match d {
            None => arena::Controller::KnowledgeBased,
            Some(d) => arena::Controller::Network(&self.nets[d]),
        };
        let played = arena::Game::new(world, config, side(&game.red), side(&game.green), game.seed)
            .expect("a game");
        match game.replay_of {
            Some(robot) => {
                let (outcome, replay) = played.run_with_replay(Some(robot as usize));
                v1::GameResult::from_outcome(
                    game.id,
                    &outcome,
                    serde_json::to_vec(&replay).expect("a replay"),
                )
            }
            None => v1::GameResult::from_outcome(game.id, &played.run(), Vec::new()),
        }
    }

    /// Sends `results` as the next batch, granting `credit`; its number
    /// (false: the stream is closed).
    pub async fn report(&mut self, results: Vec<v1::GameResult>, credit: u32) -> Option<u64> {
        self.batch += 1;
        self.tx
            .send(v1::WorkerMessage {
                body: Some(To::Results(v1::ResultBatch {
                    batch: self.batch,
                    results,
                    credit,
                })),
            })
            .await
            .ok()
            .map(|()| self.batch)
    }
}
