//! Hand-computed cases for the network equations (paper Eq. 1–5, docs/MODEL.md §2).
//! Each case is a small genome, a sequence of input vectors, and the outputs
//! worked out by hand for every step.

mod common;

use neural::{Genome, Kind, Network, Neuron};

const I: Neuron = Neuron::INPUT;
fn lin(d: u8) -> Neuron {
    Neuron::new(Kind::Linear, d)
}
fn sig(d: u8) -> Neuron {
    Neuron::new(Kind::Sigmoid, d)
}
fn stp(d: u8) -> Neuron {
    Neuron::new(Kind::Step, d)
}
fn gau(d: u8) -> Neuron {
    Neuron::new(Kind::Gaussian, d)
}

struct Case {
    name: &'static str,
    inputs: usize,
    max_delay: u8,
    neurons: Vec<Neuron>,
    outputs: Vec<usize>,
    weights: Vec<Vec<f64>>,
    steps: Vec<(Vec<f64>, Vec<f64>)>,
}

fn check(case: Case) {
    let genome = Genome::new(
        case.inputs,
        case.max_delay,
        case.neurons,
        case.outputs,
        case.weights,
    )
    .unwrap_or_else(|e| panic!("{}: invalid genome: {e}", case.name));
    let net = Network::new(&genome);
    let mut state = net.new_state();
    let inputs: Vec<Vec<f64>> = case.steps.iter().map(|(x, _)| x.clone()).collect();
    let reference = common::reference_run(&genome, &inputs);
    for (t, (x, want)) in case.steps.iter().enumerate() {
        let got = net.step_vec(&mut state, x).unwrap();
        for (k, (g, w)) in got.iter().zip(want).enumerate() {
            assert!(
                (g - w).abs() < 1e-12,
                "{}: step {t}, output {k}: got {g}, want {w}",
                case.name
            );
            assert!(
                (reference[t][k] - w).abs() < 1e-12,
                "{}: the reference disagrees with the hand computation at step {t}",
                case.name
            );
        }
    }
    // Reset returns to the initial state: the first step answers as before.
    state.reset();
    let again = net.step_vec(&mut state, &case.steps[0].0).unwrap();
    assert_eq!(
        again,
        net.step_vec(&mut net.new_state(), &case.steps[0].0)
            .unwrap()
    );
}

#[test]
fn linear_weights_and_bias() {
    // u = 2·x + 0.5 (bias column, input constant 1).
    check(Case {
        name: "linear",
        inputs: 1,
        max_delay: 1,
        neurons: vec![I, lin(1)],
        outputs: vec![1],
        weights: vec![vec![2.0, 0.0, 0.5]],
        steps: vec![(vec![3.0], vec![6.5]), (vec![-1.0], vec![-1.5])],
    });
}

#[test]
fn bias_alone() {
    check(Case {
        name: "bias",
        inputs: 2,
        max_delay: 1,
        neurons: vec![I, I, lin(1)],
        outputs: vec![2],
        weights: vec![vec![0.0, 0.0, 0.0, 0.25]],
        steps: vec![(vec![7.0, -7.0], vec![0.25]), (vec![0.0, 0.0], vec![0.25])],
    });
}

#[test]
fn sigmoid() {
    // 1/(1+e^0) = 0.5; 1/(1+e^(−ln 3)) = 1/(1+1/3) = 0.75.
    check(Case {
        name: "sigmoid",
        inputs: 1,
        max_delay: 1,
        neurons: vec![I, sig(1)],
        outputs: vec![1],
        weights: vec![vec![1.0, 0.0, 0.0]],
        steps: vec![(vec![0.0], vec![0.5]), (vec![3f64.ln()], vec![0.75])],
    });
}

#[test]
fn step_is_strictly_positive() {
    check(Case {
        name: "step",
        inputs: 1,
        max_delay: 1,
        neurons: vec![I, stp(1)],
        outputs: vec![1],
        weights: vec![vec![1.0, 0.0, 0.0]],
        steps: vec![
            (vec![0.1], vec![1.0]),
            (vec![0.0], vec![0.0]),
            (vec![-0.1], vec![0.0]),
        ],
    });
}

#[test]
fn gaussian_ignores_unconnected_columns() {
    // Connected: input 0 (w = 1). Input 1 is unconnected and must not count
    // even though it is far from 0. u² = (1 − 0.5)² = 0.25.
    check(Case {
        name: "gaussian",
        inputs: 2,
        max_delay: 1,
        neurons: vec![I, I, gau(1)],
        outputs: vec![2],
        weights: vec![vec![1.0, 0.0, 0.0, 0.0]],
        steps: vec![
            (vec![0.5, 9.0], vec![(-0.25f64).exp()]),
            (vec![1.0, -9.0], vec![1.0]),
        ],
    });
}

#[test]
fn gaussian_bias_column_compares_with_one() {
    // Bias weight 3 against the constant 1: (3 − 1)² = 4, plus (1 − 0.5)².
    check(Case {
        name: "gaussian bias",
        inputs: 1,
        max_delay: 1,
        neurons: vec![I, gau(1)],
        outputs: vec![1],
        weights: vec![vec![1.0, 0.0, 3.0]],
        steps: vec![(vec![0.5], vec![(-4.25f64).exp()])],
    });
}

#[test]
fn feed_forward_chain_answers_in_one_step() {
    // x → n1 (×2) → n2 (×3) → n3 (×0.5), all τ = 1: 1·2·3·0.5 = 3 at once.
    check(Case {
        name: "chain",
        inputs: 1,
        max_delay: 1,
        neurons: vec![I, lin(1), lin(1), lin(1)],
        outputs: vec![3],
        weights: vec![
            vec![2.0, 0.0, 0.0, 0.0, 0.0],
            vec![0.0, 3.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.5, 0.0, 0.0],
        ],
        steps: vec![(vec![1.0], vec![3.0]), (vec![2.0], vec![6.0])],
    });
}

#[test]
fn feedback_reads_the_previous_step() {
    // n1 reads n2, which comes after it: n1(t) = n2(t−1); n2(t) = x(t).
    check(Case {
        name: "feedback",
        inputs: 1,
        max_delay: 1,
        neurons: vec![I, lin(1), lin(1)],
        outputs: vec![1, 2],
        weights: vec![vec![0.0, 0.0, 1.0, 0.0], vec![1.0, 0.0, 0.0, 0.0]],
        steps: vec![
            (vec![5.0], vec![0.0, 5.0]),
            (vec![7.0], vec![5.0, 7.0]),
            (vec![1.0], vec![7.0, 1.0]),
        ],
    });
}

#[test]
fn self_loop_accumulates() {
    // n1(t) = x(t) + n1(t−1).
    check(Case {
        name: "accumulator",
        inputs: 1,
        max_delay: 1,
        neurons: vec![I, lin(1)],
        outputs: vec![1],
        weights: vec![vec![1.0, 1.0, 0.0]],
        steps: vec![
            (vec![1.0], vec![1.0]),
            (vec![2.0], vec![3.0]),
            (vec![3.0], vec![6.0]),
        ],
    });
}

#[test]
fn delay_two_reads_the_previous_row() {
    // τ = 2: n1(t) = x(t−1); the initial state is zeros.
    check(Case {
        name: "delay 2",
        inputs: 1,
        max_delay: 3,
        neurons: vec![I, lin(2)],
        outputs: vec![1],
        weights: vec![vec![1.0, 0.0, 0.0]],
        steps: vec![
            (vec![1.0], vec![0.0]),
            (vec![2.0], vec![1.0]),
            (vec![3.0], vec![2.0]),
        ],
    });
}

#[test]
fn delay_three_reads_the_oldest_row() {
    // τ = 3: n1(t) = x(t−2).
    check(Case {
        name: "delay 3",
        inputs: 1,
        max_delay: 3,
        neurons: vec![I, lin(3)],
        outputs: vec![1],
        weights: vec![vec![1.0, 0.0, 0.0]],
        steps: vec![
            (vec![1.0], vec![0.0]),
            (vec![2.0], vec![0.0]),
            (vec![3.0], vec![1.0]),
            (vec![4.0], vec![2.0]),
        ],
    });
}

#[test]
fn delayed_neuron_sees_old_values_of_earlier_neurons() {
    // n1 = 10·x (τ = 1); n2 reads n1 with τ = 2, so it sees n1 of the
    // previous step even though n1 was just recomputed; and its own bias.
    check(Case {
        name: "delay of a neuron",
        inputs: 1,
        max_delay: 2,
        neurons: vec![I, lin(1), lin(2)],
        outputs: vec![1, 2],
        weights: vec![vec![10.0, 0.0, 0.0, 0.0], vec![0.0, 1.0, 0.0, 0.5]],
        steps: vec![
            (vec![1.0], vec![10.0, 0.5]),
            (vec![2.0], vec![20.0, 10.5]),
            (vec![3.0], vec![30.0, 20.5]),
        ],
    });
}

#[test]
fn output_order_is_the_genome_order() {
    check(Case {
        name: "output order",
        inputs: 1,
        max_delay: 1,
        neurons: vec![I, lin(1), lin(1)],
        outputs: vec![2, 1],
        weights: vec![vec![1.0, 0.0, 0.0, 0.0], vec![-1.0, 0.0, 0.0, 0.0]],
        steps: vec![(vec![4.0], vec![-4.0, 4.0])],
    });
}

#[test]
fn huge_inputs_saturate_instead_of_overflowing() {
    // A linear chain with large weights would overflow to inf and then NaN
    // (inf − inf); values are clamped to STATE_LIMIT instead.
    let genome = Genome::new(
        1,
        1,
        vec![I, lin(1), lin(1), lin(1), sig(1), gau(1)],
        vec![3, 4, 5],
        vec![
            vec![1e6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            vec![0.0, 1e6, 0.0, 0.0, 0.0, 0.0, 0.0],
            vec![0.0, 1e6, -1e6, 0.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, -1e6, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, 1e6, 0.0, 0.0, 0.0],
        ],
    )
    .unwrap();
    let net = Network::new(&genome);
    let mut state = net.new_state();
    for x in [1e300, -1e300, f64::MAX, f64::MIN, 0.0] {
        let out = net.step_vec(&mut state, &[x]).unwrap();
        assert!(out.iter().all(|v| v.is_finite()), "{x}: {out:?}");
    }
}

#[test]
fn bad_step_arguments_are_errors() {
    let genome = Genome::unconnected(2, 1, &[lin(1)], vec![2]).unwrap();
    let net = Network::new(&genome);
    let mut state = net.new_state();
    assert_eq!(
        net.step_vec(&mut state, &[1.0]).unwrap_err().to_string(),
        "expected 2 inputs, found 1"
    );
    assert_eq!(
        net.step_vec(&mut state, &[1.0, f64::NAN])
            .unwrap_err()
            .to_string(),
        "input 1 is NaN, not a finite number"
    );
    let other = Network::new(&Genome::unconnected(2, 2, &[lin(1)], vec![2]).unwrap());
    assert!(other.step_vec(&mut state, &[1.0, 1.0]).is_err());
}

#[test]
fn f32_inputs_step_exactly_as_their_f64_widening() {
    let genome = Genome::new(
        3,
        2,
        vec![
            Neuron::INPUT,
            Neuron::INPUT,
            Neuron::INPUT,
            sig(1),
            gau(2),
            lin(1),
        ],
        vec![5, 4],
        vec![
            vec![0.3, -1.7, 0.9, 0.0, 0.5, 0.0, 0.1],
            vec![1.1, 0.0, -0.4, 0.8, 0.0, 0.0, 0.2],
            vec![0.0, 0.6, 0.0, 1.3, -0.9, 0.7, 0.0],
        ],
    )
    .unwrap();
    let net = Network::new(&genome);
    let (mut a, mut b) = (net.new_state(), net.new_state());
    let frames: [[f32; 3]; 4] = [
        [0.1, 0.7, 0.33],
        [1.0, 0.0, 0.25],
        [3e38, -3e38, 0.5],
        [0.9; 3],
    ];
    for f in frames {
        let wide = f.map(f64::from);
        let (mut oa, mut ob) = ([0.0; 2], [0.0; 2]);
        net.step_f32(&mut a, &f, &mut oa).unwrap();
        net.step(&mut b, &wide, &mut ob).unwrap();
        assert_eq!(oa.map(f64::to_bits), ob.map(f64::to_bits));
        assert_eq!(a, b);
    }
    let before = a.clone();
    let e = net
        .step_f32(&mut a, &[0.0, f32::INFINITY, 0.0], &mut [0.0; 2])
        .unwrap_err();
    assert_eq!(e.to_string(), "input 1 is inf, not a finite number");
    let e = net.step_f32(&mut a, &[0.0; 2], &mut [0.0; 2]).unwrap_err();
    assert_eq!(e.to_string(), "expected 3 inputs, found 2");
    assert_eq!(a, before, "a refused step changes nothing");
}
