//! The `no_std` build computes what the `std` build does.
//!
//! The same genomes run through the same frames in this (std) build and in
//! `neural-nostd-check`, built on its own so that neural is `#![no_std]`
//! there (it reports `neural::STD == false`). The only code that differs is
//! `exp` (libm's instead of the platform's): networks without sigmoid or
//! Gaussian neurons agree bit for bit, the others within the bound below.

use neural::{Genome, InitConfig, Kind, MutationConfig, Network, mutate, random_genome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::process::{Command, Stdio};

/// Largest difference allowed between the builds' outputs: libm's exp is
/// within one ulp of glibc's, and a controller's outputs move by far less
/// than the 1e-4 docs/MODEL.md §2 allows an implementation.
const BOUND: f64 = 1e-9;

fn genomes() -> Vec<(Genome, bool)> {
    let mut rng = ChaCha8Rng::seed_from_u64(2003);
    let init = InitConfig {
        hidden_min: 5,
        hidden_max: 25,
        density: 0.3,
        ..InitConfig::default()
    };
    (0..24)
        .map(|i| {
            let mut g = random_genome(150, 2, &init, &mut rng).unwrap();
            for _ in 0..(i * 3) {
                g = mutate(&g, &MutationConfig::default(), &mut rng);
            }
            let uses_exp = g.neurons()[g.inputs()..]
                .iter()
                .any(|n| matches!(n.kind, Kind::Sigmoid | Kind::Gaussian));
            (g, uses_exp)
        })
        .collect()
}

fn no_exp_genome() -> Genome {
    // Linear and step neurons only: nothing for the builds to differ on.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let inputs = 150;
    let kinds = [Kind::Linear, Kind::Step, Kind::Linear, Kind::Linear];
    let mut neurons = vec![neural::Neuron::INPUT; inputs];
    neurons.extend(
        kinds
            .iter()
            .map(|&k| neural::Neuron::new(k, rng.random_range(1..=3))),
    );
    let n = neurons.len();
    let weights = (0..kinds.len())
        .map(|_| {
            (0..=n)
                .map(|_| {
                    if rng.random_bool(0.3) {
                        rng.random_range(-2.0..2.0)
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    Genome::new(inputs, 3, neurons, vec![n - 2, n - 1], weights).unwrap()
}

#[test]
fn the_no_std_build_computes_what_the_std_build_does() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let frames: Vec<Vec<f64>> = (0..300)
        .map(|_| (0..150).map(|_| rng.random_range(0.0..1.0)).collect())
        .collect();
    let mut all = genomes();
    all.push((no_exp_genome(), false));
    let input = serde_json::json!({
        "genomes": all.iter().map(|(g, _)| g.to_json()).collect::<Vec<_>>(),
        "frames": frames,
    });

    let target = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("nostd-check");
    let mut child = Command::new(env!("CARGO"))
        .args(["run", "--quiet", "-p", "neural-nostd-check", "--target-dir"])
        .arg(&target)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cargo runs");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.to_string().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "neural-nostd-check failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reply: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(reply["std"], false, "the check was not the no_std build");
    const { assert!(neural::STD, "this test is the std side") };

    let (mut same, mut total, mut worst) = (0usize, 0usize, 0.0f64);
    for (gi, (g, uses_exp)) in all.iter().enumerate() {
        let net = Network::new(g);
        let mut state = net.new_state();
        for (t, f) in frames.iter().enumerate() {
            let ours = net.step_vec(&mut state, f).unwrap();
            let theirs: Vec<f64> = reply["outputs"][gi][t]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| f64::from_bits(v.as_u64().unwrap()))
                .collect();
            for (a, b) in ours.iter().zip(&theirs) {
                total += 1;
                if a.to_bits() == b.to_bits() {
                    same += 1;
                } else {
                    assert!(
                        *uses_exp,
                        "genome {gi} has no exp, yet frame {t} differs: {a} vs {b}"
                    );
                    worst = worst.max((a - b).abs());
                }
            }
        }
    }
    println!(
        "{same} of {total} outputs bit-identical; largest difference {worst:e} (bound {BOUND:e})"
    );
    assert!(worst <= BOUND, "largest difference {worst:e} > {BOUND:e}");
    assert!(same > 0);
}
