//! What a worker's stream (protocol 4) asks of the engine beside what the
//! unary calls do: games leased under the session's own bound (its copy of
//! the worker's genome cache decides what fits), cancellations taken as
//! they come, genomes as the stream carries them (encoded once, shared by
//! every session), and a worker that left forgotten at once.

use super::*;

/// A worker's stream, as the engine keeps track of it: woken when it may
/// find games (its own results freed its share, a copy it held was
/// settled) as a long poll is; its place is given up when it is dropped.
pub struct StreamWake<'a>(Waiting<'a>);

impl std::fmt::Debug for StreamWake<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("StreamWake")
    }
}

impl StreamWake<'_> {
    /// Resolves when games may have become available to this worker:
    /// queued for anyone, or freed for it, or a copy it holds settled (its
    /// cancellations are then to be taken). Made at once, so that a wake-up
    /// after this call is not missed.
    pub fn notified(&self) -> impl Future<Output = ()> + '_ {
        let mine = self.0.notified();
        let any = self.0.coordinator.available.notified();
        async move {
            tokio::select! {
                () = any => {}
                () = async {
                    match mine {
                        Some(own) => own.await,
                        None => std::future::pending().await,
                    }
                } => {}
            }
        }
    }
}

/// What [`Coordinator::lease_for_stream`] leased: the games, the games
/// cancelled, and (with traces on) the span of each run of one run's games
/// with its length.
pub type Leased = (Vec<Assignment>, Vec<GameId>, Vec<(tracing::Span, usize)>);

impl Coordinator {
    /// Games put in a queue since the start (the scheduler's count): while
    /// it stays the same, a worker finds no game it did not find before
    /// except by reporting (a stream looks again at its tick only once it
    /// has moved).
    pub fn queued_total(&self) -> u64 {
        self.lock().sched.queued_total()
    }

    /// The stream of `worker` starts waiting for work.
    pub fn stream_wake(&self, worker: &WorkerId) -> StreamWake<'_> {
        StreamWake(Waiting::new(self, worker))
    }

    /// Leases up to `max` games to `worker` for its stream, taking each
    /// only while `fits` says it does (asked a game at a time, in order,
    /// with the bytes of its red and green genomes as a stream carries
    /// them, 0 for a controller without one, or one whose size is not
    /// known), and the games of its earlier pushes it need not play any
    /// more. The first game is taken whatever `fits` says if
    /// `first_always` (a worker that holds no game must be given one it
    /// can play). The genomes travel as the stream decides
    /// ([`Coordinator::encoded_genomes`]). With traces on, the games come
    /// in runs of one run's games, each run's with the span of its
    /// generation and its count: a push of them is traced under it (none
    /// with traces off). `None` if the worker is unknown.
    pub fn lease_for_stream(
        &self,
        worker: &WorkerId,
        max: usize,
        fits: &mut dyn FnMut(&Assignment, [u64; 2]) -> bool,
        first_always: bool,
    ) -> Option<Leased> {
        let mut s = self.lock();
        let State {
            sched,
            genome_bytes,
            runs,
            ..
        } = &mut *s;
        let size = |p: &Player| {
            p.genome()
                .and_then(|id| genome_bytes.get(id))
                .map_or(0, |b| *b as u64)
        };
        let leased = self.lease_games(
            sched,
            worker,
            max,
            &mut |a: &Assignment| fits(a, [size(&a.red), size(&a.green)]),
            first_always,
        )?;
        trace_last_games(runs, sched);
        let (mut games, cancelled) = leased;
        let mut generations = Vec::new();
        if shell::traces_on() {
            // In runs, in order (a stable sort): a push traced in each.
            let run = |a: &Assignment| sched.run_of(a.id);
            games.sort_by_key(run);
            for a in &games {
                let id = run(a);
                match generations.last_mut() {
                    Some((last, count)) if *last == id => *count += 1,
                    _ => generations.push((id, 1)),
                }
            }
        }
        let generations = generations
            .into_iter()
            .map(|(id, count)| {
                let span = id
                    .and_then(|run| runs.get(&run))
                    .map_or_else(tracing::Span::none, |r| r.trace.generation.clone());
                (span, count)
            })
            .collect();
        Some((games, cancelled, generations))
    }

    /// The games `worker` holds that another worker's result settled since
    /// it was last told.
    pub fn take_cancelled(&self, worker: &WorkerId) -> Vec<GameId> {
        self.lock().sched.take_cancelled(worker)
    }

    /// `worker`'s stream ended: it left. Its games go back to their queues
    /// at once (not when their leases run out), and it is forgotten; a
    /// result of it that waits for another worker's word stays.
    pub fn leave(&self, worker: &WorkerId) {
        {
            let mut s = self.lock();
            let State { sched, referee, .. } = &mut *s;
            referee.leave(sched, worker);
            s.sent.remove(worker);
            s.identities.remove(worker);
        }
        self.available.notify_waiters();
    }

    /// The genomes named, encoded as a stream carries them
    /// (`proto::session::encode_genome`), with their bytes as a worker's
    /// cache counts them: from the current populations (encoded once, for
    /// every stream) or else the store. Ids that name no genome are left
    /// out.
    pub async fn encoded_genomes(&self, ids: &[GenomeId]) -> Result<Vec<(GenomeId, Arc<[u8]>)>> {
        let mut found = Vec::with_capacity(ids.len());
        let mut rest = Vec::new();
        {
            let mut s = self.lock();
            let State {
                genomes, encoded, ..
            } = &mut *s;
            for id in ids {
                if let Some(bytes) = encoded.get(id) {
                    found.push((*id, Arc::clone(bytes)));
                } else if let Some(genome) = genomes.get(id) {
                    let bytes: Arc<[u8]> = proto::session::encode_genome(genome).into();
                    encoded.insert(*id, Arc::clone(&bytes));
                    found.push((*id, bytes));
                } else {
                    rest.push(*id);
                }
            }
        }
        if !rest.is_empty() {
            let stored = self
                .store
                .genomes(&rest)
                .await
                .doing(|| format!("reading {} genomes", rest.len()))?;
            found.extend(
                stored
                    .into_iter()
                    .map(|(id, g)| (id, proto::session::encode_genome(&g).into())),
            );
        }
        Ok(found)
    }
}
