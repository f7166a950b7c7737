//! Engines 2 and 3 give the same bits everywhere (docs/MODEL.md §7): a fixed
//! corpus of games — random and evolved controllers and KB, every kind of
//! world, both placements — each played with a replay of robot 0's sensor,
//! and a hash of every outcome and replay compared with
//! `tests/golden/engine2.txt` (engine 3: `engine3.txt`).
//!
//! The file was written once and is checked unchanged on every build that
//! runs this test: debug (`cargo test`) and release, baseline x86-64 and
//! `-C target-cpu=x86-64-v3` (AVX2 and FMA), and with glibc's FMA and AVX2
//! variants masked (`GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA`): `.ci/run`
//! runs all of them. A change to what engine 2 or 3 computes fails it;
//! such a change is a new engine, not an edit of an old one. `EVOCTF_BLESS=1`
//! rewrites the file (for a new corpus only).
//!
//! `EVOCTF_ENGINE_CORPUS=1` plays the corpus on engine 1 instead and only
//! prints its hashes (engine 1 takes `exp`, `sin` and `cos` from the
//! platform, so its bits may differ between CPUs: see MODEL.md §7).

use arena::{Controller, Engine, Game, GameConfig, PlacementRule, World};
use neural::{Genome, GenomeDocument, InitConfig, Network, random_genome};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::fmt::Write;

/// FNV-1a, 64 bits: a stable hash of bytes (no dependency, same everywhere).
fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn genome(path: &str) -> Genome {
    let text = std::fs::read_to_string(format!("{}/{path}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    GenomeDocument::from_json(&text).unwrap().genome
}

/// A random controller of the paper's shape (150 inputs, 2 outputs).
fn random(seed: u64, density: f64) -> Genome {
    let init = InitConfig {
        hidden_min: 4,
        hidden_max: 12,
        density,
        ..InitConfig::default()
    };
    random_genome(150, 2, &init, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap()
}

/// The corpus's lines: `world placement pair seed outcome-and-replay-hash`.
fn corpus(engine: Engine) -> String {
    let paper = Network::new(&genome("../runtime/examples/champion.json"));
    let strong = Network::new(&genome("tests/data/strong-home-seed-1.json"));
    let sparse = Network::new(&random(1, 0.05));
    let dense = Network::new(&random(2, 0.3));
    let pairs: [(&str, Controller, Controller); 5] = [
        (
            "kb-kb",
            Controller::KnowledgeBased,
            Controller::KnowledgeBased,
        ),
        (
            "paper-kb",
            Controller::Network(&paper),
            Controller::KnowledgeBased,
        ),
        (
            "kb-strong",
            Controller::KnowledgeBased,
            Controller::Network(&strong),
        ),
        (
            "strong-paper",
            Controller::Network(&strong),
            Controller::Network(&paper),
        ),
        (
            "sparse-dense",
            Controller::Network(&sparse),
            Controller::Network(&dense),
        ),
    ];
    let worlds = [
        World::builtin("fig6").unwrap(),
        World::builtin("open").unwrap(),
        World::random(1),
        World::random(2),
    ];
    let mut lines = String::new();
    for world in &worlds {
        for placement in [PlacementRule::Anywhere, PlacementRule::Home] {
            let config = GameConfig {
                engine,
                placement,
                max_ticks: 300,
                ..GameConfig::default()
            };
            for (name, red, green) in pairs {
                for seed in [3, 4] {
                    let (outcome, replay) = Game::new(world, &config, red, green, seed)
                        .unwrap()
                        .run_with_replay(Some(0));
                    let bytes = serde_json::to_vec(&(outcome, replay)).unwrap();
                    writeln!(
                        lines,
                        "{} {placement} {name} {seed} {:016x}",
                        world.name,
                        fnv(&bytes)
                    )
                    .unwrap();
                }
            }
        }
    }
    lines
}

/// The corpus played on `engine`, compared with (or, with `EVOCTF_BLESS`,
/// written to) `tests/golden/{file}`.
fn golden(engine: Engine, file: &str) {
    let path = format!("{}/tests/golden/{file}", env!("CARGO_MANIFEST_DIR"));
    let got = corpus(engine);
    if std::env::var_os("EVOCTF_BLESS").is_some() {
        std::fs::write(&path, &got).unwrap();
    }
    let want = std::fs::read_to_string(&path).unwrap();
    let differ: Vec<(&str, &str)> = want
        .lines()
        .zip(got.lines())
        .filter(|(w, g)| w != g)
        .collect();
    assert!(
        differ.is_empty() && want.lines().count() == got.lines().count(),
        "engine {engine}: {} of {} games differ from the golden file (want, got): {differ:#?}",
        differ.len(),
        want.lines().count()
    );
}

#[test]
fn engine_2_plays_the_golden_corpus_bit_for_bit() {
    if std::env::var_os("EVOCTF_ENGINE_CORPUS").is_some() {
        print!("{}", corpus(Engine::V1));
        return;
    }
    golden(Engine::V2, "engine2.txt");
}

/// Engine 3 is held the same way, by its own file (written once, when
/// engine 3 was made).
#[test]
fn engine_3_plays_the_golden_corpus_bit_for_bit() {
    golden(Engine::V3, "engine3.txt");
}
