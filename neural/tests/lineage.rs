//! Mutation is part of a run's result: a lineage of mutated genomes, each
//! written as its `evoctf-genome/1` document (whose SHA-256 names it in
//! every store), must stay what every earlier release computed. The
//! fingerprints below were computed by the release before W was held
//! sparse (d8d4ce4, a dense matrix), so a change of storage, of the order
//! in which W is walked or of any draw shows here.

use neural::{Genome, InitConfig, MutationConfig, Network, mutate, random_genome};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// FNV-1a over bytes: a fingerprint, not a security hash.
fn fnv(hash: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *hash ^= u64::from(b);
        *hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
    }
}

/// Mutation settings of a long run's kind, with structure changing often
/// and (for `patterns`) the pattern mutation on.
fn config(patterns: bool) -> MutationConfig {
    MutationConfig {
        add_neuron_rate: 0.3,
        delete_neuron_rate: 0.1,
        add_connection_rate: 0.3,
        remove_connection_rate: 0.02,
        pattern_rate: if patterns { 0.2 } else { 0.0 },
        pattern_channels: 5,
        ..MutationConfig::default()
    }
}

/// The fingerprint of `generations` genomes, each the mutant of the one
/// before, from a random genome of 150 inputs; and the last genome.
fn lineage(seed: u64, generations: usize, patterns: bool) -> (u64, Genome) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let init = InitConfig {
        density: 0.1,
        ..InitConfig::default()
    };
    let mut genome = random_genome(150, 2, &init, &mut rng).expect("a valid genome");
    let config = config(patterns);
    let mut hash = 0xcbf2_9ce4_8422_2325;
    for _ in 0..generations {
        genome = mutate(&genome, &config, &mut rng);
        fnv(&mut hash, genome.to_json().as_bytes());
    }
    (hash, genome)
}

#[test]
fn a_lineage_of_mutants_is_what_the_dense_genome_computed() {
    let got: Vec<(u64, usize, usize)> = [(1, false), (2, true), (3, true)]
        .into_iter()
        .map(|(seed, patterns)| {
            let (hash, last) = lineage(seed, 400, patterns);
            (hash, last.neuron_count(), last.connection_count())
        })
        .collect();
    assert_eq!(got, EXPECTED, "{got:?}");
}

/// (fingerprint, neurons, connections of the last genome) for seeds 1, 2
/// and 3, computed at d8d4ce4.
const EXPECTED: [(u64, usize, usize); 3] = [
    (728160871554171606, 227, 916),
    (1413431522294191948, 232, 8860),
    (3322358090580987631, 215, 6518),
];

#[test]
fn a_mutants_network_steps_as_its_document_read_back_does() {
    let (_, genome) = lineage(4, 200, true);
    let read = Genome::from_json(&genome.to_json()).unwrap();
    assert_eq!(read, genome);
    let (a, b) = (Network::new(&genome), Network::new(&read));
    let (mut sa, mut sb) = (a.new_state(), b.new_state());
    let input: Vec<f64> = (0..150).map(|i| (i % 7) as f64 / 7.0).collect();
    for _ in 0..20 {
        let x = a.step_vec(&mut sa, &input).unwrap();
        let y = b.step_vec(&mut sb, &input).unwrap();
        assert_eq!(x, y);
    }
}

#[test]
fn a_genomes_heap_bytes_count_its_neurons_outputs_rows_and_connections() {
    let (_, grown) = lineage(2, 400, true);
    // Read back from its document, every vector is exactly as long as
    // what it holds.
    let read = Genome::from_json(&grown.to_json()).unwrap();
    let rows = read.neuron_count() - read.inputs();
    let exact = read.neuron_count() * std::mem::size_of::<neural::Neuron>()
        + std::mem::size_of_val(read.outputs())
        + rows * std::mem::size_of::<Vec<neural::Weight>>()
        + read.connection_count() * std::mem::size_of::<neural::Weight>();
    assert_eq!(read.heap_bytes(), exact);
    // 232 neurons, 8,860 connections: 16 bytes a connection dominate.
    assert_eq!(exact, 232 * 2 + 2 * 8 + 82 * 24 + 8860 * 16);
    // A mutant holds no more than it uses either (rows grown by insertion
    // are shrunk).
    assert_eq!(grown.heap_bytes(), exact);
}
