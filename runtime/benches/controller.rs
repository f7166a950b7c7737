//! `cargo bench -p evoctf-runtime --bench controller`
//!
//! What a robot pays for its controller: one step of the committed paper
//! champion (`examples/champion.json`, 150 inputs) through the Rust API and
//! through the C interface, fed the frames of one of its games. The memory
//! it holds is printed once. Figures go to docs/BENCHMARKS.md and
//! docs/ROBOT.md.

// The bench calls the C interface as C would.
#![allow(unsafe_code)]

use arena::{Controller as Side, Game, GameConfig, World};
use criterion::{Criterion, criterion_group, criterion_main};
use evoctf::Controller;
use evoctf::ffi::{EvoctfStatus, evoctf_controller_from_json, evoctf_controller_step_f32};
use std::hint::black_box;

fn champion() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/champion.json"
    ))
    .expect("examples/champion.json")
}

fn frames(text: &str) -> Vec<Vec<f32>> {
    let genome = neural::GenomeDocument::from_json(text).unwrap().genome;
    let net = neural::Network::new(&genome);
    let world = World::builtin("fig6").unwrap();
    let config = GameConfig::default();
    let game = Game::new(
        &world,
        &config,
        Side::Network(&net),
        Side::KnowledgeBased,
        1,
    )
    .unwrap();
    let (_, replay) = game.run_with_replay(Some(0));
    replay
        .sensor
        .unwrap()
        .readings
        .iter()
        .map(|f| f.iter().map(|&r| f32::from(r) / 255.0).collect())
        .collect()
}

fn step(c: &mut Criterion) {
    let text = champion();
    let frames = frames(&text);
    let mut controller = Controller::from_json(&text).unwrap();
    let genome = neural::Genome::from_json(&text).unwrap();
    eprintln!(
        "paper champion: {} neurons, {} connections; controller memory {} bytes; {} frames",
        genome.neuron_count(),
        genome.connection_count(),
        controller.memory_bytes(),
        frames.len()
    );
    // On each engine, after a step (engines 2 and 3 compile their own form
    // of the network at the first step that needs it).
    for engine in neural::Engine::ALL {
        let mut c = Controller::with_engine(&genome, engine);
        let mut out = [0.0; 2];
        c.step_f32(&frames[0], &mut out).unwrap();
        eprintln!(
            "engine {engine}: controller memory {} bytes after a step",
            c.memory_bytes()
        );
    }
    let mut group = c.benchmark_group("controller_step");
    let mut t = 0;
    let mut out = [0.0; 2];
    group.bench_function("rust", |b| {
        b.iter(|| {
            t = (t + 1) % frames.len();
            controller
                .step_f32(black_box(&frames[t]), &mut out)
                .unwrap();
            black_box(out)
        })
    });
    let mut raw = std::ptr::null_mut();
    // SAFETY: valid text and out pointer.
    let s = unsafe { evoctf_controller_from_json(text.as_ptr().cast(), text.len(), &mut raw) };
    assert_eq!(s, EvoctfStatus::EVOCTF_STATUS_OK);
    group.bench_function("c_interface", |b| {
        b.iter(|| {
            t = (t + 1) % frames.len();
            let f = black_box(&frames[t]);
            // SAFETY: a live controller, buffers of the right lengths.
            let s = unsafe {
                evoctf_controller_step_f32(raw, f.as_ptr(), f.len(), out.as_mut_ptr(), 2)
            };
            black_box((s, out))
        })
    });
    group.finish();
    // SAFETY: created above, freed once.
    unsafe { evoctf::ffi::evoctf_controller_free(raw) };
}

criterion_group!(benches, step);
criterion_main!(benches);
