//! Shared helpers of the `neural` integration tests.
#![allow(dead_code)]

use neural::{Genome, Kind, Neuron};
use proptest::prelude::*;

/// docs/MODEL.md §2 evaluation, written as literally as possible: dense W, a δ × (N+1)
/// matrix I with the bias element, an explicit row shift, `f64` throughout.
/// It is the yardstick the compiled `Network` is measured against.
pub fn reference_run(g: &Genome, inputs: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = g.neuron_count();
    let d = usize::from(g.max_delay());
    let l = g.inputs();
    let mut i = vec![vec![0.0; n + 1]; d];
    for row in &mut i {
        row[n] = 1.0;
    }
    let mut outs = Vec::new();
    for x in inputs {
        // 1. Shift: row k+1 ← row k for k = δ−1 … 1 (0-based: i[k] ← i[k−1]).
        for k in (1..d).rev() {
            i[k] = i[k - 1].clone();
        }
        // 2. Inputs into row 1.
        i[0][..l].copy_from_slice(&x[..l]);
        // 3. Neurons in order, reading row τ(n) as it stands now.
        for nn in l..n {
            let neuron = g.neurons()[nn];
            let r = usize::from(neuron.delay) - 1;
            let w = g.dense_row(nn).unwrap();
            let value = match neuron.kind {
                Kind::Gaussian => {
                    let u = (0..=n)
                        .filter(|&m| w[m] != 0.0)
                        .map(|m| (w[m] - i[r][m]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    (-u * u).exp()
                }
                kind => {
                    let u: f64 = (0..=n).map(|m| w[m] * i[r][m]).sum();
                    match kind {
                        Kind::Linear => u,
                        Kind::Sigmoid => 1.0 / (1.0 + (-u).exp()),
                        Kind::Step => {
                            if u > 0.0 {
                                1.0
                            } else {
                                0.0
                            }
                        }
                        _ => unreachable!(),
                    }
                }
            };
            i[0][nn] = value;
        }
        outs.push(g.outputs().iter().map(|&o| i[0][o]).collect());
    }
    outs
}

pub fn kind_strategy() -> impl Strategy<Value = Kind> {
    prop::sample::select(Kind::EVOLVABLE.to_vec())
}

/// Arbitrary valid genomes: small, of every shape, sparse or dense.
pub fn genome_strategy() -> impl Strategy<Value = Genome> {
    (1usize..8, 0usize..6, 1usize..4, 1u8..5).prop_flat_map(|(inputs, hidden, outputs, delay)| {
        let non_inputs = hidden + outputs;
        let n = inputs + non_inputs;
        let neurons = prop::collection::vec((kind_strategy(), 1..=delay), non_inputs);
        let weight = prop_oneof![
            3 => Just(0.0),
            2 => -3.0f64..3.0,
        ];
        let weights = prop::collection::vec(prop::collection::vec(weight, n + 1), non_inputs);
        let outs =
            prop::sample::subsequence((inputs..n).collect::<Vec<_>>(), outputs).prop_shuffle();
        (neurons, weights, outs).prop_map(move |(kinds, weights, outputs)| {
            let mut all = vec![Neuron::INPUT; inputs];
            all.extend(kinds.into_iter().map(|(k, d)| Neuron::new(k, d)));
            Genome::new(inputs, delay, all, outputs, weights)
                .expect("strategy builds valid genomes")
        })
    })
}
