//! Evaluation of a genome: `I(t+1) = Network(I(t), N, W)` (paper Eq. 1–5,
//! docs/MODEL.md §2).
//!
//! Values are `f64` throughout, so evaluation is the definition of docs/MODEL.md §2
//! itself, not an approximation of it.
//!
//! W is the genome's canonical form, but it is mostly zeros: a robot
//! controller has 150 inputs and only a fraction of the possible connections.
//! [`Network`] therefore compiles each row into the list of its non-zero
//! columns once, and every step walks those lists only. The order of the
//! terms in each sum is the column order of W, so the compiled form computes
//! what the dense definition does: zero terms add nothing, and the remaining
//! terms are summed in a fixed grouping (see `sparse_sum`).

use crate::genome::{Genome, Kind};
use crate::math::exp;
use alloc::{vec, vec::Vec};

/// Every value written into the state matrix I — inputs and activations —
/// is clamped to `[−STATE_LIMIT, STATE_LIMIT]`.
///
/// Reading: the paper does not say what a linear neuron does with a huge
/// sum. With |I| ≤ 1e12, |w| ≤ [`crate::MAX_WEIGHT`] and at most
/// [`crate::MAX_NEURONS`] + 1 terms, every sum stays below 1e22, far from
/// f64 overflow, so evaluation never produces ±inf or NaN from finite inputs.
/// Sensor values are in [0, 1]; no real controller comes near the limit.
pub const STATE_LIMIT: f64 = 1.0e12;

/// A step was given the wrong inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("expected {expected} inputs, found {found}")]
    InputCount { expected: usize, found: usize },
    #[error("input {index} is {value}, not a finite number")]
    NotFinite { index: usize, value: f64 },
    #[error("the output buffer holds {found} values, the network has {expected} outputs")]
    OutputCount { expected: usize, found: usize },
    #[error(
        "the state was made for another network ({found_neurons} neurons, δ = {found_delay}; this one has {neurons}, δ = {delay})"
    )]
    ForeignState {
        neurons: usize,
        delay: usize,
        found_neurons: usize,
        found_delay: usize,
    },
}

#[derive(Debug, Clone)]
struct Compiled {
    kind: Kind,
    /// τ(n) − 1: how many rows back this neuron reads.
    lag: usize,
    /// This neuron's terms are `cols[start..end]`, `weights[start..end]`.
    start: usize,
    end: usize,
    /// The bias weight (column N), 0 when unconnected.
    bias: f64,
}

/// The compiled, immutable form of a [`Genome`]. One `Network` can drive
/// any number of robots, each with its own [`State`].
#[derive(Debug, Clone)]
pub struct Network {
    inputs: usize,
    neurons: usize,
    delay: usize,
    outputs: Vec<usize>,
    compiled: Vec<Compiled>,
    cols: Vec<u32>,
    weights: Vec<f64>,
}

/// The state matrix I of one robot: δ rows of N values (the constant bias
/// element of every row is implicit). Rows form a ring, so the shift of
/// Eq. 5 moves an index instead of δ·N values.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    neurons: usize,
    delay: usize,
    /// Physical slot of row 1 (the newest); row k is at `(head + k − 1) % δ`.
    head: usize,
    values: Vec<f64>,
}

impl State {
    /// Back to the initial state: all zeros (the bias stays 1).
    pub fn reset(&mut self) {
        self.head = 0;
        self.values.fill(0.0);
    }

    /// Bytes of heap this state holds (δ·N values).
    pub fn heap_bytes(&self) -> usize {
        self.values.capacity() * core::mem::size_of::<f64>()
    }

    /// Row `k` of I (1 = newest), N values, without the bias element.
    pub fn row(&self, k: usize) -> Option<&[f64]> {
        if k == 0 || k > self.delay {
            return None;
        }
        let slot = (self.head + k - 1) % self.delay;
        Some(&self.values[slot * self.neurons..(slot + 1) * self.neurons])
    }
}

impl Network {
    pub fn new(genome: &Genome) -> Network {
        let n = genome.neuron_count();
        let bias_col = genome.bias_column();
        let mut compiled = Vec::with_capacity(n - genome.inputs());
        let mut cols = Vec::new();
        let mut weights = Vec::new();
        for (row, neuron) in genome.rows().zip(&genome.neurons()[genome.inputs()..]) {
            let start = cols.len();
            for (m, &w) in row[..bias_col].iter().enumerate() {
                if w != 0.0 {
                    cols.push(m as u32);
                    weights.push(w);
                }
            }
            compiled.push(Compiled {
                kind: neuron.kind,
                lag: usize::from(neuron.delay) - 1,
                start,
                end: cols.len(),
                bias: row[bias_col],
            });
        }
        Network {
            inputs: genome.inputs(),
            neurons: n,
            delay: usize::from(genome.max_delay()),
            outputs: genome.outputs().to_vec(),
            compiled,
            cols,
            weights,
        }
    }

    pub fn inputs(&self) -> usize {
        self.inputs
    }

    pub fn outputs(&self) -> usize {
        self.outputs.len()
    }

    /// Number of connections the network evaluates (non-zero weights,
    /// biases included).
    pub fn connections(&self) -> usize {
        self.cols.len() + self.compiled.iter().filter(|c| c.bias != 0.0).count()
    }

    /// Bytes of heap this network holds (its compiled rows, columns and
    /// weights), for sizing a controller on a robot.
    pub fn heap_bytes(&self) -> usize {
        self.outputs.capacity() * core::mem::size_of::<usize>()
            + self.compiled.capacity() * core::mem::size_of::<Compiled>()
            + self.cols.capacity() * core::mem::size_of::<u32>()
            + self.weights.capacity() * core::mem::size_of::<f64>()
    }

    /// A fresh state in the initial condition (all zeros).
    pub fn new_state(&self) -> State {
        State {
            neurons: self.neurons,
            delay: self.delay,
            head: 0,
            values: vec![0.0; self.delay * self.neurons],
        }
    }

    /// One update `I(t+1) = Network(I(t), N, W)` (Eq. 3, 5), then the outputs
    /// (Eq. 4) written into `out`, in the genome's output order.
    ///
    /// `state` must come from this network's [`Network::new_state`] (or one
    /// of identical shape). Non-finite inputs are rejected; finite ones are
    /// clamped to [`STATE_LIMIT`]. On an error nothing is changed.
    pub fn step(
        &self,
        state: &mut State,
        inputs: &[f64],
        out: &mut [f64],
    ) -> Result<(), StepError> {
        self.step_widening(state, inputs, out)
    }

    /// [`Network::step`] with `f32` inputs (a sensor's readings), each
    /// widened to `f64` exactly: the same update as `step` on the widened
    /// values, without a buffer to widen them into.
    pub fn step_f32(
        &self,
        state: &mut State,
        inputs: &[f32],
        out: &mut [f64],
    ) -> Result<(), StepError> {
        self.step_widening(state, inputs, out)
    }

    fn step_widening<T: Copy + Into<f64>>(
        &self,
        state: &mut State,
        inputs: &[T],
        out: &mut [f64],
    ) -> Result<(), StepError> {
        self.check(state, inputs, out)?;
        self.update(state, inputs);
        self.write_outputs(state, out);
        Ok(())
    }

    /// The checks of a step, in this order: input count, finite inputs,
    /// output count, the state's shape.
    fn check<T: Copy + Into<f64>>(
        &self,
        state: &State,
        inputs: &[T],
        out: &[f64],
    ) -> Result<(), StepError> {
        if inputs.len() != self.inputs {
            return Err(StepError::InputCount {
                expected: self.inputs,
                found: inputs.len(),
            });
        }
        // A branch-free pass (it vectorises); find the culprit only on failure.
        if !inputs
            .iter()
            .fold(true, |ok, &v| ok & Into::<f64>::into(v).is_finite())
        {
            if let Some((index, value)) = inputs
                .iter()
                .map(|&v| Into::<f64>::into(v))
                .enumerate()
                .find(|(_, v)| !v.is_finite())
            {
                return Err(StepError::NotFinite { index, value });
            }
        }
        if out.len() != self.outputs.len() {
            return Err(StepError::OutputCount {
                expected: self.outputs.len(),
                found: out.len(),
            });
        }
        if (state.neurons, state.delay) != (self.neurons, self.delay) {
            return Err(StepError::ForeignState {
                neurons: self.neurons,
                delay: self.delay,
                found_neurons: state.neurons,
                found_delay: state.delay,
            });
        }
        Ok(())
    }

    fn write_outputs(&self, state: &State, out: &mut [f64]) {
        let row1 = state.head * self.neurons;
        for (o, &n) in out.iter_mut().zip(&self.outputs) {
            *o = state.values[row1 + n];
        }
    }

    /// Convenience form of [`Network::step`] that returns the outputs.
    pub fn step_vec(&self, state: &mut State, inputs: &[f64]) -> Result<Vec<f64>, StepError> {
        let mut out = vec![0.0; self.outputs.len()];
        self.step(state, inputs, &mut out)?;
        Ok(out)
    }

    #[inline(always)]
    fn update<T: Copy + Into<f64>>(&self, state: &mut State, inputs: &[T]) {
        let n = self.neurons;
        let d = self.delay;
        // 1. Shift (Eq. 5): row k+1 ← row k. In the ring, the slot of the
        //    oldest row becomes row 1, and row 1 keeps its old values: copy
        //    them (inputs are overwritten next, so only neurons L..N).
        if d > 1 {
            let old = state.head;
            let new = (old + d - 1) % d;
            state
                .values
                .copy_within(old * n + self.inputs..(old + 1) * n, new * n + self.inputs);
            state.head = new;
        }
        let head = state.head;
        // 2. The inputs go into row 1, elements 0..L.
        let row1 = head * n;
        for (slot, &x) in state.values[row1..row1 + self.inputs]
            .iter_mut()
            .zip(inputs)
        {
            *slot = x.into().clamp(-STATE_LIMIT, STATE_LIMIT);
        }
        // 3. Neurons L..N in order, each reading row τ(n) as it stands now:
        //    for τ = 1 that is row 1, where neurons before n already hold
        //    their new values (a feed-forward chain answers in one step) and
        //    neurons from n on still hold the previous step's (feedback).
        for (i, c) in self.compiled.iter().enumerate() {
            let slot = (head + c.lag) % d;
            let row = &state.values[slot * n..(slot + 1) * n];
            let cols = &self.cols[c.start..c.end];
            let ws = &self.weights[c.start..c.end];
            let value = match c.kind {
                Kind::Gaussian => {
                    // Radial basis (Reading): u = ‖w − i‖ over the connected
                    // columns only, so f = e^(−u²) = e^(−Σ (w − i)²). The bias
                    // column's input is the constant 1.
                    let mut sq = sparse_sum(cols, ws, row, |w, x| {
                        let e = w - x;
                        e * e
                    });
                    if c.bias != 0.0 {
                        let e = c.bias - 1.0;
                        sq += e * e;
                    }
                    exp(-sq)
                }
                kind => {
                    let u = sparse_sum(cols, ws, row, |w, x| w * x) + c.bias;
                    match kind {
                        // 1/(1+e^(−u)) saturates to 0 or 1; it never overflows to NaN.
                        Kind::Sigmoid => 1.0 / (1.0 + exp(-u)),
                        Kind::Step => {
                            if u > 0.0 {
                                1.0
                            } else {
                                0.0
                            }
                        }
                        _ => u,
                    }
                }
            };
            state.values[row1 + self.inputs + i] = value.clamp(-STATE_LIMIT, STATE_LIMIT);
        }
    }
}

/// `Σ term(w_k, row[col_k])` over a neuron's connections, in four
/// interleaved partial sums: a single running sum waits on every addition's
/// latency, four keep the FPU busy (2–3× faster on the benchmark
/// controller). The grouping is fixed, so the result is deterministic; it
/// differs from the left-to-right sum of docs/MODEL.md §2 only by rounding (far below
/// the 1e-4 docs/MODEL.md allows).
#[inline(always)]
fn sparse_sum(cols: &[u32], ws: &[f64], row: &[f64], term: impl Fn(f64, f64) -> f64) -> f64 {
    let mut acc = [0.0f64; 4];
    let cc = cols.chunks_exact(4);
    let wc = ws.chunks_exact(4);
    let (c_tail, w_tail) = (cc.remainder(), wc.remainder());
    for (c, w) in cc.zip(wc) {
        acc[0] += term(w[0], row[c[0] as usize]);
        acc[1] += term(w[1], row[c[1] as usize]);
        acc[2] += term(w[2], row[c[2] as usize]);
        acc[3] += term(w[3], row[c[3] as usize]);
    }
    let mut tail = 0.0;
    for (&c, &w) in c_tail.iter().zip(w_tail) {
        tail += term(w, row[c as usize]);
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}
