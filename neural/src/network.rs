//! Evaluation of a genome: `I(t+1) = Network(I(t), N, W)` (paper Eq. 1–5,
//! docs/MODEL.md §2).
//!
//! Engine 1's values are `f64` throughout, so evaluation is the definition
//! of docs/MODEL.md §2 itself, not an approximation of it. Engine 2
//! (docs/MODEL.md §7, [`Network::step_engine`]) computes the same sums in
//! the same grouping in `f32`.
//!
//! W is the genome's canonical form, but it is mostly zeros: a robot
//! controller has 150 inputs and only a fraction of the possible connections.
//! [`Network`] therefore compiles each row into the list of its non-zero
//! columns once, and every step walks those lists only. The order of the
//! terms in each sum is the column order of W, so the compiled form computes
//! what the dense definition does: zero terms add nothing, and the remaining
//! terms are summed in a fixed grouping (see `sparse_sum`).

use crate::engine::Engine;
use crate::genome::{Genome, Kind};
use crate::math::exp;
use crate::network3::Compiled3;
use alloc::{boxed::Box, vec, vec::Vec};
use once_cell::race::OnceBox;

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
    /// The same network compiled for engine 2 and engine 3, each at its
    /// engine's first step (most networks only ever meet one engine).
    v2: Lazy<Compiled2>,
    v3: Lazy<Compiled3>,
}

/// A compiled form made at its first use, by whichever thread needs it
/// first (two threads racing compile the same value; one is kept).
struct Lazy<T>(OnceBox<T>);

impl<T> Lazy<T> {
    fn new() -> Lazy<T> {
        Lazy(OnceBox::new())
    }

    #[inline(always)]
    fn get_or_init(&self, make: impl FnOnce() -> T) -> &T {
        self.0.get_or_init(|| Box::new(make()))
    }

    fn heap_bytes(&self, of: impl Fn(&T) -> usize) -> usize {
        self.0
            .get()
            .map_or(0, |t| core::mem::size_of::<T>() + of(t))
    }
}

impl<T: Clone> Clone for Lazy<T> {
    fn clone(&self) -> Lazy<T> {
        let copy = OnceBox::new();
        if let Some(t) = self.0.get() {
            // A fresh cell: setting it cannot fail.
            copy.set(Box::new(t.clone())).ok();
        }
        Lazy(copy)
    }
}

impl<T> core::fmt::Debug for Lazy<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(if self.0.get().is_some() {
            "compiled"
        } else {
            "not yet compiled"
        })
    }
}

/// A network compiled for engine 2 (docs/MODEL.md §7): engine 1's rows
/// (each neuron's nonzero columns, summed in four interleaved partial sums)
/// with `f32` weights, over an `f32` state.
#[derive(Debug, Clone, Default)]
struct Compiled2 {
    /// Per non-input neuron, in order.
    neurons: Vec<Neuron2>,
    cols: Vec<u32>,
    weights: Vec<f32>,
}

#[derive(Debug, Clone)]
struct Neuron2 {
    kind: Kind,
    lag: usize,
    /// Its terms are `cols[start..end]`, `weights[start..end]`.
    start: usize,
    end: usize,
    bias: f32,
}

/// `STATE_LIMIT` in `f32` (1e12 rounds to 999,999,995,904).
const STATE_LIMIT_F32: f32 = STATE_LIMIT as f32;

/// Engine 2 keeps each row of I in a slot of this many values (every
/// genome has at most `MAX_NEURONS` neurons): a row is then a fixed-size
/// array, and a column index masked to it needs no bounds check.
const STRIDE: usize = crate::MAX_NEURONS;

/// A step's input value: `f32` (a sensor's readings) or `f64`.
pub(crate) trait Input: Copy + Into<f64> {
    /// Whether every value is finite (for `f32`, from the bits: a pass
    /// over a sensor's readings is a few vector instructions).
    fn all_finite(values: &[Self]) -> bool;
    /// Rounded to `f32` (exactly itself if it is one).
    fn to_f32(self) -> f32;
}

impl Input for f32 {
    #[inline(always)]
    fn all_finite(values: &[f32]) -> bool {
        // An all-ones exponent (∞ or NaN) plus one carries into bit 31.
        let carries = values.iter().fold(0u32, |acc, &v| {
            acc | (v.to_bits() & 0x7f80_0000).wrapping_add(0x0080_0000)
        });
        carries & 0x8000_0000 == 0
    }
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
}

impl Input for f64 {
    #[inline(always)]
    fn all_finite(values: &[f64]) -> bool {
        values.iter().fold(true, |ok, &v| ok & v.is_finite())
    }
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self as f32
    }
}

/// One row of engine 2's state.
type Row = [f32; STRIDE];
const _: () = assert!(STRIDE.is_power_of_two(), "a column is masked to a row");

impl Compiled2 {
    fn new(network: &Network) -> Compiled2 {
        Compiled2 {
            neurons: network
                .compiled
                .iter()
                .map(|c| Neuron2 {
                    kind: c.kind,
                    lag: c.lag,
                    start: c.start,
                    end: c.end,
                    bias: c.bias as f32,
                })
                .collect(),
            cols: network.cols.clone(),
            weights: network.weights.iter().map(|&w| w as f32).collect(),
        }
    }

    fn heap_bytes(&self) -> usize {
        self.neurons.capacity() * core::mem::size_of::<Neuron2>()
            + self.cols.capacity() * 4
            + self.weights.capacity() * 4
    }
}

/// The state matrix I of one robot: δ rows of N values (the constant bias
/// element of every row is implicit). Rows form a ring, so the shift of
/// Eq. 5 moves an index instead of δ·N values.
#[derive(Debug, Clone)]
pub struct State {
    neurons: usize,
    delay: usize,
    /// Physical slot of row 1 (the newest); row k is at `(head + k − 1) % δ`.
    head: usize,
    values: Vec<f64>,
    /// Engine 2's matrix I: δ rows of N `f32` values, in the ring slots
    /// of `values`, each row in a slot of [`STRIDE`] values (a state serves
    /// one engine; allocated at its first engine-2 step).
    values32: Vec<f32>,
    /// Engine 3's rings: δ rows of neuron values, then δ rows of input
    /// parts (see `network3`; allocated at its first engine-3 step).
    values3: Vec<f32>,
}

impl PartialEq for State {
    fn eq(&self, other: &State) -> bool {
        (self.neurons, self.delay, self.head) == (other.neurons, other.delay, other.head)
            && self.values == other.values
            && self.values32 == other.values32
            && self.values3 == other.values3
    }
}

impl State {
    /// Back to the initial state: all zeros (the bias stays 1).
    pub fn reset(&mut self) {
        self.head = 0;
        self.values.fill(0.0);
        self.values32.fill(0.0);
        self.values3.fill(0.0);
    }

    /// Bytes of heap this state holds (δ·N values; an engine-2 state also
    /// δ rows of 1,024 `f32`s, an engine-3 state 2δ such rows).
    pub fn heap_bytes(&self) -> usize {
        self.values.capacity() * core::mem::size_of::<f64>()
            + self.values32.capacity() * core::mem::size_of::<f32>()
            + self.values3.capacity() * core::mem::size_of::<f32>()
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
            let mut bias = 0.0;
            for &(m, w) in row {
                // A sparse row lists connections only.
                if m == bias_col {
                    bias = w;
                } else {
                    cols.push(m as u32);
                    weights.push(w);
                }
            }
            compiled.push(Compiled {
                kind: neuron.kind,
                lag: usize::from(neuron.delay) - 1,
                start,
                end: cols.len(),
                bias,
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
            v2: Lazy::new(),
            v3: Lazy::new(),
        }
    }

    #[inline(always)]
    fn v2(&self) -> &Compiled2 {
        self.v2.get_or_init(|| Compiled2::new(self))
    }

    #[inline(always)]
    fn v3(&self) -> &Compiled3 {
        self.v3.get_or_init(|| {
            Compiled3::new(
                self.inputs,
                self.compiled.iter().map(|c| {
                    (
                        c.kind,
                        c.lag,
                        &self.cols[c.start..c.end],
                        &self.weights[c.start..c.end],
                        c.bias,
                    )
                }),
            )
        })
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
    /// weights, and the forms compiled for engines 2 and 3 once a step has
    /// needed them), for sizing a controller on a robot.
    pub fn heap_bytes(&self) -> usize {
        self.outputs.capacity() * core::mem::size_of::<usize>()
            + self.compiled.capacity() * core::mem::size_of::<Compiled>()
            + self.cols.capacity() * core::mem::size_of::<u32>()
            + self.weights.capacity() * core::mem::size_of::<f64>()
            + self.v2.heap_bytes(Compiled2::heap_bytes)
            + self.v3.heap_bytes(Compiled3::heap_bytes)
    }

    /// A fresh state in the initial condition (all zeros).
    pub fn new_state(&self) -> State {
        State {
            neurons: self.neurons,
            delay: self.delay,
            head: 0,
            values: vec![0.0; self.delay * self.neurons],
            values32: Vec::new(),
            values3: Vec::new(),
        }
    }

    /// A fresh state for `engine`: engine 2's or 3's rows are allocated
    /// now, so that no step allocates (a state from [`Network::new_state`]
    /// gets them at its first step on that engine).
    pub fn new_state_for(&self, engine: Engine) -> State {
        let mut state = self.new_state();
        match engine {
            Engine::V1 => {}
            Engine::V2 => state.values32 = vec![0.0; self.delay * STRIDE],
            Engine::V3 => state.values3 = vec![0.0; Compiled3::state_len(self.delay)],
        }
        state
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

    /// One step computed by `engine` (docs/MODEL.md §7): engine 1 is
    /// [`Network::step_f32`]; engines 2 and 3 compute in `f32` (over the
    /// state's own `f32` rows) and give the same bits on every CPU. A state serves
    /// one engine for its whole life (make it with
    /// [`Network::new_state_for`]): the engines round differently.
    pub fn step_engine(
        &self,
        engine: Engine,
        state: &mut State,
        inputs: &[f32],
        out: &mut [f64],
    ) -> Result<(), StepError> {
        self.step_on(engine, state, inputs, out)
    }

    /// [`Network::step_engine`] with `f64` inputs; engines 2 and 3 round
    /// each to `f32` first. Allocates nothing (on a state from
    /// [`Network::new_state_for`] the engine).
    pub fn step_engine_f64(
        &self,
        engine: Engine,
        state: &mut State,
        inputs: &[f64],
        out: &mut [f64],
    ) -> Result<(), StepError> {
        self.step_on(engine, state, inputs, out)
    }

    fn step_on<T: Input>(
        &self,
        engine: Engine,
        state: &mut State,
        inputs: &[T],
        out: &mut [f64],
    ) -> Result<(), StepError> {
        match engine {
            Engine::V1 => self.step_widening(state, inputs, out),
            Engine::V2 => {
                self.check(state, inputs, out)?;
                self.update2(state, inputs);
                self.write_outputs2(state, out);
                Ok(())
            }
            Engine::V3 => {
                self.check(state, inputs, out)?;
                let v3 = self.v3();
                let len = Compiled3::state_len(self.delay);
                if state.values3.len() != len {
                    state.values3 = vec![0.0; len];
                }
                v3.update(self.delay, &mut state.head, &mut state.values3, inputs);
                for (o, &n) in out.iter_mut().zip(&self.outputs) {
                    *o = f64::from(Compiled3::output(
                        state.head,
                        &state.values3,
                        n - self.inputs,
                    ));
                }
                Ok(())
            }
        }
    }

    fn step_widening<T: Input>(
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
    fn check<T: Input>(&self, state: &State, inputs: &[T], out: &[f64]) -> Result<(), StepError> {
        if inputs.len() != self.inputs {
            return Err(StepError::InputCount {
                expected: self.inputs,
                found: inputs.len(),
            });
        }
        // A branch-free pass (it vectorises); find the culprit only on failure.
        if !T::all_finite(inputs)
            && let Some((index, value)) = inputs
                .iter()
                .map(|&v| Into::<f64>::into(v))
                .enumerate()
                .find(|(_, v)| !v.is_finite())
        {
            return Err(StepError::NotFinite { index, value });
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
    fn update<T: Input>(&self, state: &mut State, inputs: &[T]) {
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

impl Network {
    /// Engine 2's update: the same equations as [`Network::update`], in
    /// `f32` over the state's `f32` rows (see [`Compiled2`]); each input is
    /// rounded to `f32` (exactly itself if it is one).
    fn update2<T: Input>(&self, state: &mut State, inputs: &[T]) {
        let n = self.neurons;
        let d = self.delay;
        let l = self.inputs;
        if state.values32.len() != d * STRIDE {
            state.values32 = vec![0.0; d * STRIDE];
        }
        let State {
            head,
            values32: values,
            ..
        } = state;
        // 1. Shift (Eq. 5), as engine 1 does.
        if d > 1 {
            let old = *head;
            let new = (old + d - 1) % d;
            values.copy_within(old * STRIDE + l..old * STRIDE + n, new * STRIDE + l);
            *head = new;
        }
        let head = *head;
        let row1 = head * STRIDE;
        // 2. The inputs go into row 1.
        for (slot, &x) in values[row1..row1 + l].iter_mut().zip(inputs) {
            *slot = (x.into() as f32).clamp(-STATE_LIMIT_F32, STATE_LIMIT_F32);
        }
        // 3. Neurons in order, each reading row τ(n) as it stands now (see
        //    `update`).
        let v2 = self.v2();
        for (i, c) in v2.neurons.iter().enumerate() {
            let slot = if c.lag == 0 { head } else { (head + c.lag) % d };
            // (A slice of STRIDE values is a Row: the conversion cannot fail.)
            let Ok(row) = <&Row>::try_from(&values[slot * STRIDE..(slot + 1) * STRIDE]) else {
                unreachable!("a row slot is STRIDE values long")
            };
            let cols = &v2.cols[c.start..c.end];
            let ws = &v2.weights[c.start..c.end];
            let value = match c.kind {
                Kind::Gaussian => {
                    let mut sq = sparse_sum_f32(cols, ws, row, |w, x| {
                        let e = w - x;
                        e * e
                    });
                    if c.bias != 0.0 {
                        let e = c.bias - 1.0;
                        sq += e * e;
                    }
                    crate::det::exp(-sq)
                }
                kind => {
                    let u = sparse_sum_f32(cols, ws, row, |w, x| w * x) + c.bias;
                    activate_f32(kind, u)
                }
            };
            values[row1 + l + i] = value.clamp(-STATE_LIMIT_F32, STATE_LIMIT_F32);
        }
    }

    fn write_outputs2(&self, state: &State, out: &mut [f64]) {
        let row1 = state.head * STRIDE;
        for (o, &n) in out.iter_mut().zip(&self.outputs) {
            *o = f64::from(state.values32[row1 + n]);
        }
    }
}

/// Engines 2 and 3: the activation of a linear-sum neuron (sigmoid, step,
/// linear) whose sum is `u`.
#[inline(always)]
pub(crate) fn activate_f32(kind: Kind, u: f32) -> f32 {
    match kind {
        Kind::Sigmoid => 1.0 / (1.0 + crate::det::exp(-u)),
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

/// [`sparse_sum`] in `f32`: the same grouping (four interleaved partial
/// sums, then the tail), over a row of engine 2's `f32` state.
#[inline(always)]
fn sparse_sum_f32(cols: &[u32], ws: &[f32], row: &Row, term: impl Fn(f32, f32) -> f32) -> f32 {
    // Columns are below N ≤ STRIDE: the mask changes none, and proves it.
    let x = |c: u32| row[c as usize & (STRIDE - 1)];
    let mut acc = [0.0f32; 4];
    let cc = cols.chunks_exact(4);
    let wc = ws.chunks_exact(4);
    let (c_tail, w_tail) = (cc.remainder(), wc.remainder());
    for (c, w) in cc.zip(wc) {
        acc[0] += term(w[0], x(c[0]));
        acc[1] += term(w[1], x(c[1]));
        acc[2] += term(w[2], x(c[2]));
        acc[3] += term(w[3], x(c[3]));
    }
    let mut tail = 0.0;
    for (&c, &w) in c_tail.iter().zip(w_tail) {
        tail += term(w, x(c));
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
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
