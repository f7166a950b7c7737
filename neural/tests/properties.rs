//! Invariants of genomes, mutation and evaluation (proptest). A failing case
//! prints its inputs; the RNG seed of a mutation case is one of them.

mod common;

use common::{genome_strategy, reference_run};
use neural::{
    Engine, Genome, InitConfig, Kind, MutationConfig, Network, Neuron, mutate, random_genome,
};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A config that mutates a lot, so few cases exercise every operator.
fn aggressive() -> MutationConfig {
    MutationConfig {
        weight_rate: 0.5,
        remove_connection_rate: 0.2,
        add_connection_rate: 0.8,
        delete_neuron_rate: 0.5,
        add_neuron_rate: 0.5,
        kind_rate: 0.3,
        delay_rate: 0.3,
        pattern_rate: 0.3,
        pattern_channels: 2,
        ..MutationConfig::default()
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn mutated_genomes_are_valid_and_round_trip(genome in genome_strategy(), seed: u64, generations in 1usize..6) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let config = aggressive();
        let mut g = genome;
        for _ in 0..generations {
            g = mutate(&g, &config, &mut rng);
            // Re-validates every rule: the reader accepts only valid genomes.
            let back = Genome::from_json(&g.to_json());
            prop_assert_eq!(back.as_ref(), Ok(&g));
            prop_assert_eq!(g.inputs(), genome_inputs(&g));
        }
    }

    #[test]
    fn mutation_is_a_function_of_the_rng(genome in genome_strategy(), seed: u64) {
        let config = aggressive();
        let a = mutate(&genome, &config, &mut ChaCha8Rng::seed_from_u64(seed));
        let b = mutate(&genome, &config, &mut ChaCha8Rng::seed_from_u64(seed));
        prop_assert_eq!(a, b);
    }

    #[test]
    fn mutation_keeps_inputs_and_outputs(genome in genome_strategy(), seed: u64) {
        let child = mutate(&genome, &aggressive(), &mut ChaCha8Rng::seed_from_u64(seed));
        prop_assert_eq!(child.inputs(), genome.inputs());
        prop_assert_eq!(child.max_delay(), genome.max_delay());
        prop_assert_eq!(child.outputs().len(), genome.outputs().len());
        for &o in child.outputs() {
            prop_assert!(o >= child.inputs() && o < child.neuron_count());
        }
    }

    #[test]
    fn deleting_a_neuron_keeps_every_other_weight(genome in genome_strategy(), pick: prop::sample::Index) {
        let hidden: Vec<usize> = genome.hidden().collect();
        prop_assume!(!hidden.is_empty());
        let gone = hidden[pick.index(hidden.len())];
        let mut after = genome.clone();
        after.delete_neuron(gone).unwrap();
        prop_assert_eq!(after.neuron_count(), genome.neuron_count() - 1);
        let map = |i: usize| if i > gone { i - 1 } else { i };
        for n in genome.inputs()..genome.neuron_count() {
            if n == gone { continue; }
            prop_assert_eq!(after.neurons()[map(n)], genome.neurons()[n]);
            for m in 0..genome.columns() {
                if m == gone { continue; }
                prop_assert_eq!(after.weight(map(n), map(m)), genome.weight(n, m));
            }
        }
        let outputs: Vec<usize> = genome.outputs().iter().map(|&o| map(o)).collect();
        prop_assert_eq!(after.outputs(), &outputs[..]);
    }

    #[test]
    fn inserting_a_neuron_keeps_every_other_weight(genome in genome_strategy(), pick: prop::sample::Index) {
        let at = genome.inputs() + pick.index(genome.neuron_count() - genome.inputs() + 1);
        let mut after = genome.clone();
        after.insert_neuron(at, Neuron::new(Kind::Sigmoid, 1)).unwrap();
        let map = |i: usize| if i >= at { i + 1 } else { i };
        for n in genome.inputs()..genome.neuron_count() {
            for m in 0..genome.columns() {
                prop_assert_eq!(after.weight(map(n), map(m)), genome.weight(n, m));
            }
        }
        // The new neuron is unconnected both ways.
        prop_assert!(after.dense_row(at).unwrap().iter().all(|w| *w == 0.0));
        for n in after.inputs()..after.neuron_count() {
            prop_assert_eq!(after.weight(n, at), Some(0.0));
        }
        // Deleting it again gives the original back.
        if !genome.outputs().contains(&at) {
            after.delete_neuron(at).unwrap();
            prop_assert_eq!(after, genome);
        }
    }

    #[test]
    fn compiled_network_agrees_with_the_definition(
        genome in genome_strategy(),
        steps in prop::collection::vec(prop::collection::vec(-2.0f64..2.0, 8), 1..12),
    ) {
        let inputs: Vec<Vec<f64>> = steps.iter().map(|x| x[..genome.inputs()].to_vec()).collect();
        let want = reference_run(&genome, &inputs);
        let net = Network::new(&genome);
        let mut state = net.new_state();
        for (t, x) in inputs.iter().enumerate() {
            let got = net.step_vec(&mut state, x).unwrap();
            for (g, w) in got.iter().zip(&want[t]) {
                // docs/MODEL.md §2 asks for 1e-4; we compute in f64 with the same term
                // order up to the grouping of partial sums, so only
                // rounding can differ (relative 1e-9 here).
                prop_assert!((g - w).abs() <= 1e-9 * w.abs().max(1.0), "step {}: {} vs {}", t, g, w);
            }
        }
    }

    #[test]
    fn engine_2_agrees_with_the_definition_within_its_tolerance(
        genome in genome_strategy().prop_filter("no step neuron (a threshold flips on any rounding)",
            |g| g.neurons().iter().all(|n| n.kind != Kind::Step)),
        steps in prop::collection::vec(prop::collection::vec(-2.0f64..2.0, 8), 1..6),
    ) {
        // Engine 2 computes in f32 (docs/MODEL.md §7): its tolerance
        // against the f64 definition is 1e-4 relative, as engine 1's.
        let inputs: Vec<Vec<f64>> = steps
            .iter()
            .map(|x| x[..genome.inputs()].iter().map(|&v| f64::from(v as f32)).collect())
            .collect();
        let want = reference_run(&genome, &inputs);
        let net = Network::new(&genome);
        let mut state = net.new_state();
        let mut got = vec![0.0; genome.outputs().len()];
        for (t, x) in inputs.iter().enumerate() {
            net.step_engine_f64(Engine::V2, &mut state, x, &mut got).unwrap();
            for (g, w) in got.iter().zip(&want[t]) {
                prop_assert!((g - w).abs() <= 1e-4 * w.abs().max(1.0), "step {}: {} vs {}", t, g, w);
            }
        }
    }

    #[test]
    fn engine_3_agrees_with_the_definition_within_its_tolerance(
        genome in genome_strategy().prop_filter("no step neuron (a threshold flips on any rounding)",
            |g| g.neurons().iter().all(|n| n.kind != Kind::Step)),
        steps in prop::collection::vec(prop::collection::vec(
            prop_oneof![Just(0.0f64), -2.0f64..2.0], 8), 1..6),
    ) {
        // Engine 3 sums the input part input-major over nonzero inputs
        // (neural/src/network3.rs): the same tolerance as engine 2's, on
        // inputs half of which are zeros, as a sensor's are.
        let inputs: Vec<Vec<f64>> = steps
            .iter()
            .map(|x| x[..genome.inputs()].iter().map(|&v| f64::from(v as f32)).collect())
            .collect();
        let want = reference_run(&genome, &inputs);
        let net = Network::new(&genome);
        let mut state = net.new_state_for(Engine::V3);
        let mut got = vec![0.0; genome.outputs().len()];
        for (t, x) in inputs.iter().enumerate() {
            net.step_engine_f64(Engine::V3, &mut state, x, &mut got).unwrap();
            for (g, w) in got.iter().zip(&want[t]) {
                prop_assert!((g - w).abs() <= 1e-4 * w.abs().max(1.0), "step {}: {} vs {}", t, g, w);
            }
        }
        // A reset state starts again from the initial condition.
        state.reset();
        let mut fresh = net.new_state_for(Engine::V3);
        let mut again = vec![0.0; genome.outputs().len()];
        net.step_engine_f64(Engine::V3, &mut state, &inputs[0], &mut got).unwrap();
        net.step_engine_f64(Engine::V3, &mut fresh, &inputs[0], &mut again).unwrap();
        prop_assert_eq!(got, again);
    }

    #[test]
    fn evaluation_never_produces_nan(
        genome in genome_strategy(),
        scale in prop::sample::select(vec![1.0, 1e3, 1e6]),
        steps in prop::collection::vec(prop::collection::vec(prop::num::f64::NORMAL | prop::num::f64::ZERO, 8), 1..8),
    ) {
        // Blow the weights up to the limit to provoke overflow.
        let mut g = genome;
        for n in g.inputs()..g.neuron_count() {
            for m in 0..g.columns() {
                let w = g.weight(n, m).unwrap();
                g.set_weight(n, m, (w * scale).clamp(-neural::MAX_WEIGHT, neural::MAX_WEIGHT)).unwrap();
            }
        }
        let net = Network::new(&g);
        let mut state = net.new_state();
        let mut state2 = net.new_state();
        let mut state3 = net.new_state();
        let mut out2 = vec![0.0; g.outputs().len()];
        for x in &steps {
            let out = net.step_vec(&mut state, &x[..g.inputs()]).unwrap();
            prop_assert!(out.iter().all(|v| v.is_finite()), "{:?}", out);
            net.step_engine_f64(Engine::V2, &mut state2, &x[..g.inputs()], &mut out2).unwrap();
            prop_assert!(out2.iter().all(|v| v.is_finite()), "engine 2: {:?}", out2);
            net.step_engine_f64(Engine::V3, &mut state3, &x[..g.inputs()], &mut out2).unwrap();
            prop_assert!(out2.iter().all(|v| v.is_finite()), "engine 3: {:?}", out2);
        }
    }

    #[test]
    fn random_genomes_are_valid(seed: u64, inputs in 1usize..200) {
        let config = InitConfig::default();
        let g = random_genome(inputs, 2, &config, &mut ChaCha8Rng::seed_from_u64(seed)).unwrap();
        prop_assert_eq!(g.outputs().len(), 2);
        let hidden = g.neuron_count() - inputs - 2;
        prop_assert!((config.hidden_min..=config.hidden_max).contains(&hidden));
        prop_assert_eq!(Genome::from_json(&g.to_json()), Ok(g));
    }
}

fn genome_inputs(g: &Genome) -> usize {
    g.neurons()
        .iter()
        .take_while(|n| n.kind == Kind::Input)
        .count()
}

#[test]
fn invalid_configs_name_the_field() {
    let bad = MutationConfig {
        weight_rate: 1.5,
        ..MutationConfig::default()
    };
    assert_eq!(
        bad.validate().unwrap_err().to_string(),
        "weight_rate: a probability must be within 0..=1, found 1.5"
    );
    let bad = InitConfig {
        hidden_min: 5,
        hidden_max: 2,
        ..InitConfig::default()
    };
    let err = random_genome(10, 2, &bad, &mut ChaCha8Rng::seed_from_u64(1)).unwrap_err();
    assert_eq!(
        err.to_string(),
        "init.hidden_min: 5 is more than hidden_max (2)"
    );
    let json: Result<MutationConfig, _> = serde_json::from_str(r#"{"weight_sigma": 1, "oops": 2}"#);
    assert!(
        json.unwrap_err()
            .to_string()
            .contains("unknown field `oops`")
    );
}

#[test]
fn mutation_with_defaults_changes_something_over_a_lineage() {
    // Not a tautology check: with the default rates, 50 generations of a
    // 150-input controller must have changed weights and (very likely)
    // structure; a no-op mutate would fail this.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let parent = random_genome(150, 2, &InitConfig::default(), &mut rng).unwrap();
    let mut g = parent.clone();
    for _ in 0..50 {
        g = mutate(&g, &MutationConfig::default(), &mut rng);
    }
    assert_ne!(g, parent);
    assert_ne!(g.neuron_count(), parent.neuron_count());
}

/// `M_p` adds `a + b·u + q·(u² − 1/3)` across the sectors of one channel of
/// a row, and nothing else; with its rate 0 it draws nothing, so a mutation
/// is the paper's exactly.
#[test]
fn pattern_mutation_adds_a_smooth_pattern_to_one_channel() {
    let init = InitConfig {
        density: 0.0,
        ..InitConfig::default()
    };
    let parent = random_genome(12, 2, &init, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    let config = MutationConfig {
        pattern_rate: 1.0,
        pattern_channels: 3,
        ..MutationConfig::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut child = parent.clone();
    neural::mutate_patterns(&mut child, &config, &mut rng);
    for n in child.inputs()..child.neuron_count() {
        let row = child.dense_row(n).unwrap();
        // Four sectors of three channels: one channel changed, by a
        // quadratic in u = -0.75, -0.25, 0.25, 0.75.
        let changed: Vec<usize> = (0..3)
            .filter(|c| (0..4).any(|k| row[k * 3 + c] != 0.0))
            .collect();
        assert_eq!(changed.len(), 1, "{row:?}");
        let c = changed[0];
        let w: Vec<f64> = (0..4).map(|k| row[k * 3 + c]).collect();
        // A quadratic has a constant second difference over equal steps…
        let d2a = w[2] - 2.0 * w[1] + w[0];
        let d2b = w[3] - 2.0 * w[2] + w[1];
        assert!((d2a - d2b).abs() < 1e-12, "{w:?}");
        // …and the hidden columns and the bias are untouched.
        assert!(row[12..].iter().all(|x| *x == 0.0), "{row:?}");
    }
    let plain = MutationConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let a = mutate(&parent, &plain, &mut rng);
    let after: u64 = rand::Rng::random(&mut rng);
    let mut paper = ChaCha8Rng::seed_from_u64(5);
    let mut b = parent.clone();
    neural::mutate_weights(&mut b, &plain, &mut paper);
    neural::mutate_connections(&mut b, &plain, &mut paper);
    neural::mutate_structure(&mut b, &plain, &mut paper);
    assert_eq!(a, b, "rate 0: the paper's M_s(M_c(M_w))");
    assert_eq!(
        after,
        rand::Rng::random::<u64>(&mut paper),
        "and not one draw more"
    );
}
