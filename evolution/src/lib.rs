//! The evolutionary cycle of Nelson, Grant and Lee (IRI 2003, §IV) as
//! `docs/MODEL.md` states it, sans I/O: no tokio, no SQL, no gRPC, no
//! clock. The coordinator drives it over the network; [`Run`] drives the
//! same code in this process.
//!
//! * [`config`] — [`RunConfig`]: the paper's experiment by default, every
//!   field validated with an error naming it, and the training options.
//! * [`cycle`] — the tournament, the bimodal fitness (Eq. 6–8, Table 1),
//!   ranking, selection and replacement, ancestor elitism, statistics.
//! * [`exhibition`] — the plan of the games played beside the tournament
//!   (replays, absolute fitness against KB), which never feed evolution.
//! * [`run`] — a whole run in memory on a few threads.

pub mod config;
pub mod cycle;
pub mod exhibition;
pub mod run;

pub use config::{
    AbsoluteFitnessConfig, ChampionChoice, ConfigError, FitnessConfig, HallOfFameConfig, RunConfig,
    TrainingConfig,
};
pub use cycle::{GenerationStats, Origin, PlannedGame, Player};
pub use run::{GenerationRecord, Member, Run, RunError};

use arena::Outcome;
use arena::evaluation::Tally;
use neural::Genome;
use sha2::{Digest, Sha256};
use std::collections::HashMap;

/// The content hash naming a genome: SHA-256 of its canonical
/// `evoctf-genome/1` JSON (without metadata), in hex.
pub fn genome_hash(genome: &Genome) -> String {
    json_hash(&genome.to_json())
}

/// The content hash of a genome's canonical JSON (`Genome::to_json`), for
/// callers that have the JSON already.
pub fn json_hash(canonical: &str) -> String {
    let digest = Sha256::digest(canonical.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Every genome's record over the games that fed its fitness, summed over
/// the generations it was a member of the population (by genome id, so
/// identical genomes share one record). What `training.champion =
/// "lifetime"` chooses by.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Lifetime {
    records: HashMap<String, Tally>,
}

impl Lifetime {
    /// Adds a generation's games: `population[slot]` is the id of the
    /// member in each slot; each game counts for its `slot`, from the side
    /// it played.
    pub fn record<S: AsRef<str>>(
        &mut self,
        population: &[S],
        planned: &[PlannedGame],
        outcomes: &[Outcome],
    ) {
        for (game, outcome) in planned.iter().zip(outcomes) {
            let id = population[game.slot].as_ref();
            self.add(id, outcome, game.side());
        }
    }

    /// Adds one game of `id`'s, played on `side`.
    pub fn add(&mut self, id: &str, outcome: &Outcome, side: arena::Team) {
        match self.records.get_mut(id) {
            Some(t) => t.add(outcome, side),
            None => {
                let mut t = Tally::default();
                t.add(outcome, side);
                self.records.insert(id.to_string(), t);
            }
        }
    }

    pub fn get(&self, id: &str) -> Tally {
        self.records.get(id).copied().unwrap_or_default()
    }

    /// The slot of `population` whose record has the highest Wilson lower
    /// bound; ties go to `prefer`, then to the lower slot.
    pub fn best<S: AsRef<str>>(&self, population: &[S], prefer: usize) -> usize {
        let score = |s: usize| self.get(population[s].as_ref()).ci95().0;
        (0..population.len())
            .max_by(|&a, &b| {
                score(a)
                    .total_cmp(&score(b))
                    .then((a == prefer).cmp(&(b == prefer)))
                    .then(b.cmp(&a))
            })
            .unwrap_or(prefer)
    }

    /// Forgets every genome not in `keep` (the records of genomes gone
    /// from the population can never matter again).
    pub fn retain<S: AsRef<str>>(&mut self, keep: &[S]) {
        self.records
            .retain(|id, _| keep.iter().any(|k| k.as_ref() == id));
    }
}
