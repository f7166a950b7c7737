//! Keeping the runs' genomes within the memory limit ([`crate::memory`]).
//!
//! A run holds its generation's genomes (population, hall of fame,
//! ancestor); its close holds the next generation beside them. Closes come
//! one at a time, so run `r`'s next close fits if everything held now and
//! `r`'s genomes once more fit the budget. A run that would not fit is
//! refused at creation; one that grows past it is paused after its close,
//! with the reason; a paused one is resumed only if it fits.

use super::*;
use crate::memory::mb;

/// The bytes a generation's genomes hold, each once (survivors, the hall
/// of fame and the ancestor share theirs).
pub(super) fn held_bytes(g: &Generation) -> u64 {
    let mut seen = HashSet::new();
    g.population
        .iter()
        .chain(g.hall.iter().map(|(_, m)| m))
        .chain(g.ancestor.iter())
        .filter(|m| seen.insert(Arc::as_ptr(&m.genome)))
        .map(member_bytes)
        .sum()
}

/// The bytes one member's genome holds.
pub(super) fn member_bytes(m: &Member) -> u64 {
    (m.genome.heap_bytes() + std::mem::size_of::<neural::Genome>()) as u64
}

/// A worker's stream counted in the memory budget while it is open
/// ([`Coordinator::stream_opened`]).
#[derive(Debug)]
pub struct OpenStream(Arc<Coordinator>);

impl Drop for OpenStream {
    fn drop(&mut self) {
        self.0.streams.fetch_sub(1, Ordering::Relaxed);
    }
}

impl Coordinator {
    /// Counts a worker's stream (protocol 4) in the memory budget until
    /// the value returned is dropped: what a stream holds
    /// ([`crate::memory::SESSION_BYTES`]) is not the genomes'.
    pub fn stream_opened(self: &Arc<Self>) -> OpenStream {
        self.streams.fetch_add(1, Ordering::Relaxed);
        OpenStream(Arc::clone(self))
    }

    /// Workers' streams open now.
    pub fn streams_open(&self) -> usize {
        self.streams.load(Ordering::Relaxed)
    }

    /// Sets what the runs' genomes may hold (once: a later budget is
    /// refused), and pauses every running run whose next close would not
    /// fit it.
    pub async fn set_memory(&self, budget: crate::memory::Budget) -> Result<()> {
        let said = budget.for_genomes();
        if self.memory.set(budget).is_err() {
            return Err(EngineError::Conflict(
                "the memory limit is set already".into(),
            ));
        }
        if let Some((genomes, limit, source)) = said {
            tracing::info!(
                limit = mb(limit),
                source,
                genomes = mb(genomes),
                held = mb(self.genome_bytes_held()),
                "memory limit: runs whose next close would not fit are refused or paused"
            );
        }
        self.pause_over_memory().await
    }

    /// Bytes the current generations' genomes hold (a close of a run
    /// counts its genomes twice: the next generation is bred beside them).
    pub fn genome_bytes_held(&self) -> u64 {
        held_total(&self.lock())
    }

    /// The memory limit now, and where it comes from; `None` if there is
    /// none.
    pub fn memory_limit(&self) -> Option<(u64, String)> {
        self.memory.get().and_then(|b| b.limit.read())
    }

    /// The budget as it is now (the cgroup's files read once, outside the
    /// state's lock); `None` without a limit.
    fn budget_now(&self) -> Option<Budget<'_>> {
        let budget = self.memory.get()?;
        let (genomes, limit, source) = budget.for_genomes()?;
        let streams = self.streams_open();
        Some(Budget {
            of: budget,
            genomes: genomes.saturating_sub(streams as u64 * crate::memory::SESSION_BYTES),
            limit,
            source,
            streams,
        })
    }

    /// Refuses a new run whose seeds alone, `bytes` of them read so far,
    /// would not fit its close (so that no more of them is read).
    pub(super) fn check_seeds(&self, bytes: u64, breeds: bool) -> Result<()> {
        let Some(budget) = self.budget_now() else {
            return Ok(());
        };
        budget
            .fits(bytes, breeds.then_some(bytes), "this run")
            .map_err(refuse_own)?;
        let others = self.genome_bytes_held();
        budget
            .fits(others + bytes, breeds.then_some(bytes), "this run")
            .map_err(refuse_beside)
    }

    /// Refuses a new run (its generation `current`, of `config`) that would
    /// not fit: its own close, or another running run's with it.
    pub(super) fn check_new_run(&self, config: &RunConfig, current: &Generation) -> Result<()> {
        let Some(budget) = self.budget_now() else {
            return Ok(());
        };
        let held = held_bytes(current);
        let breeds = config.generations > 1;
        budget
            .fits(held, breeds.then_some(held), "this run")
            .map_err(refuse_own)?;
        let (total, largest) = {
            let s = self.lock();
            (held_total(&s) + held, largest_close(&s, None))
        };
        budget
            .fits(total, breeds.then_some(held), "this run")
            .map_err(refuse_beside)?;
        if let Some((other, bytes)) = largest.filter(|(_, b)| *b > held) {
            budget
                .fits(total, Some(bytes), &format!("run {other} beside this one"))
                .map_err(refuse_beside)?;
        }
        Ok(())
    }

    /// Whether paused run `id` may run again: a conflict naming the limit
    /// if its next close, or another running run's beside it, would not
    /// fit.
    pub(super) fn check_resume(&self, id: RunId) -> Result<()> {
        let Some(budget) = self.budget_now() else {
            return Ok(());
        };
        let (total, own, largest) = {
            let s = self.lock();
            let Some(run) = s.runs.get(&id) else {
                return Ok(());
            };
            (
                held_total(&s),
                breeds(run).then_some(run.held),
                largest_close(&s, Some(id)),
            )
        };
        let stays = |why: String| {
            EngineError::Conflict(format!(
                "run {id} stays paused: {why}; give the coordinator more memory, or pause or delete other runs"
            ))
        };
        budget
            .fits(total, own, &format!("run {id}"))
            .map_err(stays)?;
        if let Some((other, bytes)) = largest.filter(|(_, b)| Some(*b) > own) {
            budget
                .fits(total, Some(bytes), &format!("run {other} beside it"))
                .map_err(stays)?;
        }
        Ok(())
    }

    /// Pauses every running run whose next close would not fit, with the
    /// reason stored as its error (after a close, when a run is read again
    /// from the store, and when the budget is set).
    pub(super) async fn pause_over_memory(&self) -> Result<()> {
        let Some(budget) = self.budget_now() else {
            return Ok(());
        };
        let over: Vec<(RunId, String)> = {
            let mut s = self.lock();
            let total: u64 = held_total(&s);
            let over: Vec<(RunId, String)> = s
                .runs
                .iter()
                .filter(|(id, _)| !s.sched.is_paused(**id))
                .filter_map(|(id, r)| {
                    budget
                        .fits(total, breeds(r).then_some(r.held), &format!("run {id}"))
                        .err()
                        .map(|why| (*id, why))
                })
                .collect();
            // Nothing of them is leased from here on.
            for (id, _) in &over {
                s.sched.set_paused(*id, true);
            }
            over
        };
        for (id, why) in over {
            let reason = format!(
                "paused: {why}; give the coordinator more memory and resume it, or pause or delete other runs"
            );
            tracing::warn!(run = %id, reason, "run paused: not enough memory for its next close");
            self.store
                .set_status(id, RunStatus::Paused, Some(&reason))
                .await?;
            let _ = self.events.send(Event::Run {
                run: id,
                status: RunStatus::Paused,
            });
        }
        Ok(())
    }
}

/// A budget read once, with what it leaves for genomes.
struct Budget<'a> {
    of: &'a crate::memory::Budget,
    /// What genomes may hold now: the budget's, less what the open
    /// streams hold.
    genomes: u64,
    limit: u64,
    source: String,
    streams: usize,
}

impl Budget<'_> {
    /// Whether `total` held in all fits with a close of `whose`, which
    /// breeds a generation beside its `run` bytes (`None`: its next close
    /// breeds none, its run's last); why not, naming the limit, if not.
    fn fits(&self, total: u64, run: Option<u64>, whose: &str) -> std::result::Result<(), String> {
        let need = total.saturating_add(run.unwrap_or(0));
        self.of
            .check_against(need, self.genomes, self.limit, &self.source, self.streams)
            .map_err(|why| match run {
                Some(run) => format!(
                    "a close of {whose} would hold {} of genomes (its generation's {}, as much again counted for the next one bred from it, and {} of other runs'); {why}",
                    mb(need),
                    mb(run),
                    mb(total.saturating_sub(run))
                ),
                None => format!("{whose} would hold {} of genomes with the other runs'; {why}", mb(need)),
            })
    }
}

/// The bytes every current generation's genomes hold.
fn held_total(s: &State) -> u64 {
    s.runs.values().map(|r| r.held).sum()
}

/// Whether `run`'s next close breeds a generation (its last breeds none).
fn breeds(run: &RunState) -> bool {
    run.generation + 1 < run.config.generations
}

/// The running run (other than `except`) whose next close needs the most
/// beside what is held: its genomes, if it breeds.
fn largest_close(s: &State, except: Option<RunId>) -> Option<(RunId, u64)> {
    s.runs
        .iter()
        .filter(|(id, r)| Some(**id) != except && !s.sched.is_paused(**id) && breeds(r))
        .max_by_key(|(_, r)| r.held)
        .map(|(id, r)| (*id, r.held))
}

/// A new run refused because it is too big for the limit by itself.
fn refuse_own(why: String) -> EngineError {
    EngineError::invalid(
        "population",
        format!("{why}: make it smaller, or give the coordinator more memory"),
    )
}

/// A new run refused because of what other runs hold now.
fn refuse_beside(why: String) -> EngineError {
    EngineError::Conflict(format!(
        "{why}: pause or delete other runs, or give the coordinator more memory"
    ))
}
