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
    // Streamed into the hash: a large genome's document is never whole
    // in memory (W is written dense: most of it zeros).
    struct Hashing(Sha256);
    impl std::io::Write for Hashing {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0.update(bytes);
            Ok(bytes.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let mut h = Hashing(Sha256::new());
    // Writing into a hash cannot fail, nor can serialising finite floats.
    neural::write_json(genome, &mut h).unwrap_or_else(|e| unreachable!("genome JSON: {e}"));
    GenomeId::from_digest(h.0.finalize().into())
}

/// The id of a genome whose canonical JSON (`Genome::to_json`) is
/// `canonical`, for callers that have the JSON already.
pub fn json_hash(canonical: &str) -> GenomeId {
    GenomeId::from_digest(Sha256::digest(canonical.as_bytes()).into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The streamed hash is the hash of the document as one string.
    #[test]
    fn a_genomes_id_is_the_hash_of_its_document() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut genome =
            neural::random_genome(150, 2, &neural::InitConfig::default(), &mut rng).unwrap();
        let config = neural::MutationConfig {
            add_neuron_rate: 0.5,
            ..neural::MutationConfig::default()
        };
        for _ in 0..50 {
            assert_eq!(genome_hash(&genome), json_hash(&genome.to_json()));
            genome = neural::mutate(&genome, &config, &mut rng);
        }
    }
}
