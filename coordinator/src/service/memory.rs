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

impl Coordinator {
    /// Sets what the runs' genomes may hold (once: a later budget is
    /// ignored), and pauses every running run whose next close would not
    /// fit it.
    pub async fn set_memory(&self, budget: crate::memory::Budget) -> Result<()> {
        if let Some((genomes, limit, source)) = budget.for_genomes() {
            tracing::info!(
                limit = mb(limit),
                source,
                reserve = mb(budget.reserve),
                genomes = mb(genomes),
                held = mb(self.genome_bytes_held()),
                "memory limit: runs whose next close would not fit are refused or paused"
            );
        }
        let _ = self.memory.set(budget);
        self.pause_over_memory().await
    }

    /// Bytes the current generations' genomes hold (a close holds its
    /// run's twice).
    pub fn genome_bytes_held(&self) -> u64 {
        self.lock().runs.values().map(|r| r.held).sum()
    }

    /// The memory limit now, and where it comes from; `None` if there is
    /// none.
    pub fn memory_limit(&self) -> Option<(u64, String)> {
        self.memory.get().and_then(|b| b.limit.read())
    }

    /// Whether a close of a run holding `run` bytes fits beside `total`
    /// held in all; why not, naming the limit, if not.
    fn close_fits(&self, total: u64, run: u64, whose: &str) -> std::result::Result<(), String> {
        let Some(budget) = self.memory.get() else {
            return Ok(());
        };
        let need = total.saturating_add(run);
        budget.check(need).map_err(|why| {
            format!(
                "a close of {whose} would hold {} of genomes (its generation's {}, as much again for the next one bred from it, and {} of other runs'); {why}",
                mb(need),
                mb(run),
                mb(total.saturating_sub(run))
            )
        })
    }

    /// Refuses a new run whose seeds alone, `bytes` of them read so far,
    /// would not fit its close (so that no more of them is read).
    pub(super) fn check_seeds(&self, bytes: u64) -> Result<()> {
        let total = self.genome_bytes_held() + bytes;
        self.close_fits(total, bytes, "this run")
            .map_err(refuse_new_run)
    }

    /// Refuses a new run whose generation `current` would not fit: its own
    /// close, or another running run's with it.
    pub(super) fn check_new_run(&self, current: &Generation) -> Result<()> {
        let held = held_bytes(current);
        let (total, largest) = {
            let s = self.lock();
            let total: u64 = s.runs.values().map(|r| r.held).sum();
            let largest = s
                .runs
                .iter()
                .filter(|(id, _)| !s.sched.is_paused(**id))
                .max_by_key(|(_, r)| r.held)
                .map(|(id, r)| (*id, r.held));
            (total + held, largest)
        };
        self.close_fits(total, held, "this run")
            .map_err(refuse_new_run)?;
        if let Some((other, bytes)) = largest.filter(|(_, b)| *b > held) {
            self.close_fits(total, bytes, &format!("run {other} beside this one"))
                .map_err(refuse_new_run)?;
        }
        Ok(())
    }

    /// Whether paused run `id` may run again: a conflict naming the limit
    /// if its next close would not fit.
    pub(super) fn check_resume(&self, id: RunId) -> Result<()> {
        let (total, held) = {
            let s = self.lock();
            let Some(run) = s.runs.get(&id) else {
                return Ok(());
            };
            (s.runs.values().map(|r| r.held).sum(), run.held)
        };
        self.close_fits(total, held, &format!("run {id}"))
            .map_err(|why| {
                EngineError::Conflict(format!(
                    "run {id} stays paused: {why}; give the coordinator more memory, or pause or delete other runs"
                ))
            })
    }

    /// Pauses every running run whose next close would not fit, with the
    /// reason stored as its error (after a close, and when the budget is
    /// set).
    pub(super) async fn pause_over_memory(&self) -> Result<()> {
        if self.memory.get().is_none() {
            return Ok(());
        }
        let over: Vec<(RunId, String)> = {
            let s = self.lock();
            let total: u64 = s.runs.values().map(|r| r.held).sum();
            s.runs
                .iter()
                .filter(|(id, _)| !s.sched.is_paused(**id))
                .filter_map(|(id, r)| {
                    self.close_fits(total, r.held, &format!("run {id}"))
                        .err()
                        .map(|why| (*id, why))
                })
                .collect()
        };
        for (id, why) in over {
            let reason = format!(
                "paused: {why}; give the coordinator more memory and resume it, or pause or delete other runs"
            );
            tracing::warn!(run = %id, reason, "run paused: not enough memory for its next close");
            self.store
                .set_status(id, RunStatus::Paused, Some(&reason))
                .await?;
            self.lock().sched.set_paused(id, true);
            let _ = self.events.send(Event::Run {
                run: id,
                status: RunStatus::Paused,
            });
        }
        Ok(())
    }
}

/// A new run refused for `why` (a close that would not fit).
fn refuse_new_run(why: String) -> EngineError {
    EngineError::invalid(
        "population",
        format!("{why}: make it smaller, or give the coordinator more memory"),
    )
}
