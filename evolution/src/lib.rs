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
//! * [`experiment`] — an experiment's runs: a configuration, seeds, and
//!   the arms of a sweep over its keys.
//! * [`run`] — a whole run in memory on a few threads.

pub mod config;
pub mod cycle;
pub mod exhibition;
pub mod experiment;
pub mod run;

pub use config::{
    AbsoluteFitnessConfig, ConfigError, FitnessConfig, HallOfFameConfig, RunConfig, TrainingConfig,
};
pub use cycle::{GenerationStats, Landmarks, Origin, PlannedGame, Seat};
pub use run::{GenerationRecord, Member, Run, RunError};

use ids::GenomeId;
use neural::Genome;
use sha2::{Digest, Sha256};

/// A genome's id, the content hash naming it: the SHA-256 of its
/// canonical `evoctf-genome/1` JSON (without metadata).
pub fn genome_hash(genome: &Genome) -> GenomeId {
    json_hash(&genome.to_json())
}

/// The id of a genome whose canonical JSON (`Genome::to_json`) is
/// `canonical`, for callers that have the JSON already.
pub fn json_hash(canonical: &str) -> GenomeId {
    GenomeId::from_digest(Sha256::digest(canonical.as_bytes()).into())
}
