//! The genome `C = [W : N']` (paper Eq. 9, docs/MODEL.md §2) and its invariants.

use alloc::{format, string::String, vec, vec::Vec};
use core::fmt;
use serde::{Deserialize, Serialize};

/// Most neurons (inputs included) a genome may have. A robot controller has
/// 35–150 inputs and a few dozen evolved neurons; 1024 leaves room for long
/// runs while bounding a parsed genome at about 1 M weights (8 MiB).
pub const MAX_NEURONS: usize = 1024;
/// Most inputs a genome may have (the paper's largest sensor has 150).
pub const MAX_INPUTS: usize = 512;
/// Most outputs a genome may have (a robot controller has exactly 2).
pub const MAX_OUTPUTS: usize = 16;
/// Largest maximum delay δ (rows of the state matrix I).
pub const MAX_DELAY: u8 = 16;
/// Largest weight magnitude. Together with [`crate::STATE_LIMIT`] it keeps
/// every sum finite, so evaluation can never overflow to ±inf or NaN.
pub const MAX_WEIGHT: f64 = 1.0e6;

/// The activation kind of a neuron (a field of the paper's N).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// A network input: holds a sensor value, has no weights and no delay.
    Input,
    /// `f(u) = u`.
    Linear,
    /// `f(u) = 1 / (1 + e^(−u))`.
    Sigmoid,
    /// `f(u) = 1 if u > 0 else 0`.
    Step,
    /// Radial basis: `u` is the distance between the weights and the inputs
    /// over the connected columns, `f(u) = e^(−u²)`.
    Gaussian,
}

impl Kind {
    /// The kinds a non-input neuron can have, in a fixed order (mutation draws
    /// from this list, so its order is part of reproducibility).
    pub const EVOLVABLE: [Kind; 4] = [Kind::Linear, Kind::Sigmoid, Kind::Step, Kind::Gaussian];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Input => "input",
            Kind::Linear => "linear",
            Kind::Sigmoid => "sigmoid",
            Kind::Step => "step",
            Kind::Gaussian => "gaussian",
        }
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One field of N: a neuron's kind and delay τ(n). Inputs have delay 0 (they
/// carry none); every other neuron has `1 ≤ delay ≤ δ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Neuron {
    pub kind: Kind,
    pub delay: u8,
}

impl Neuron {
    pub const INPUT: Neuron = Neuron {
        kind: Kind::Input,
        delay: 0,
    };

    pub fn new(kind: Kind, delay: u8) -> Neuron {
        Neuron { kind, delay }
    }
}

/// Why a genome was rejected. Every variant names the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenomeError {
    /// A field has a value that breaks a rule of docs/MODEL.md §2.
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    /// The document is not JSON of the expected shape (syntax error, wrong
    /// type, unknown field or kind). `path` is where the reader stopped.
    #[error("{path}: {message}")]
    Malformed { path: String, message: String },
    /// The document is larger than any valid genome can be.
    #[error("genome document is {bytes} bytes, more than the limit of {limit}")]
    TooLarge { bytes: usize, limit: usize },
}

pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> GenomeError {
    GenomeError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// A validated controller genome (docs/MODEL.md §2).
///
/// `W` is stored row-major: one row per non-input neuron (neuron `n` is row
/// `n − inputs`), `N + 1` columns, column `m < N` the weight from neuron `m`,
/// column `N` the bias. A weight of exactly zero means "no connection".
#[derive(Debug, Clone, PartialEq)]
pub struct Genome {
    inputs: usize,
    max_delay: u8,
    neurons: Vec<Neuron>,
    outputs: Vec<usize>,
    weights: Vec<f64>,
}

impl Genome {
    /// Builds a genome, checking every rule of docs/MODEL.md §2. `weights` has one row
    /// per non-input neuron, each of `N + 1` numbers, bias last.
    pub fn new(
        inputs: usize,
        max_delay: u8,
        neurons: Vec<Neuron>,
        outputs: Vec<usize>,
        weights: Vec<Vec<f64>>,
    ) -> Result<Genome, GenomeError> {
        check_header(inputs, max_delay, &neurons)?;
        let n = neurons.len();
        let rows = n - inputs;
        if weights.len() != rows {
            return Err(invalid(
                "weights",
                format!(
                    "expected {rows} rows (one per non-input neuron: {n} neurons − {inputs} inputs), found {}",
                    weights.len()
                ),
            ));
        }
        let mut flat = Vec::with_capacity(rows * (n + 1));
        for (r, row) in weights.iter().enumerate() {
            if row.len() != n + 1 {
                return Err(invalid(
                    format!("weights[{r}]"),
                    format!(
                        "expected {} numbers (N + 1 with the bias last), found {}",
                        n + 1,
                        row.len()
                    ),
                ));
            }
            for (c, &w) in row.iter().enumerate() {
                check_weight(w).map_err(|reason| invalid(format!("weights[{r}][{c}]"), reason))?;
            }
            flat.extend_from_slice(row);
        }
        check_outputs(inputs, n, &outputs)?;
        Ok(Genome {
            inputs,
            max_delay,
            neurons,
            outputs,
            weights: flat,
        })
    }

    /// A genome with no connections at all: `inputs` inputs followed by the
    /// given non-input neurons; `outputs` index into the whole neuron list.
    pub fn unconnected(
        inputs: usize,
        max_delay: u8,
        non_inputs: &[Neuron],
        outputs: Vec<usize>,
    ) -> Result<Genome, GenomeError> {
        let mut neurons = vec![Neuron::INPUT; inputs];
        neurons.extend_from_slice(non_inputs);
        let n = neurons.len();
        let rows = non_inputs.len();
        Genome::new(
            inputs,
            max_delay,
            neurons,
            outputs,
            vec![vec![0.0; n + 1]; rows],
        )
    }

    /// Number of inputs `L` (neurons `0 … L−1`).
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// The maximum delay δ: the number of rows of the state matrix I.
    pub fn max_delay(&self) -> u8 {
        self.max_delay
    }

    /// Number of neurons `N`, inputs included.
    pub fn neuron_count(&self) -> usize {
        self.neurons.len()
    }

    /// Number of columns of W: `N + 1` (the last is the bias).
    pub fn columns(&self) -> usize {
        self.neurons.len() + 1
    }

    /// Index of the bias column (`N`).
    pub fn bias_column(&self) -> usize {
        self.neurons.len()
    }

    pub fn neurons(&self) -> &[Neuron] {
        &self.neurons
    }

    pub fn outputs(&self) -> &[usize] {
        &self.outputs
    }

    /// Hidden neurons: neither inputs nor outputs.
    pub fn hidden(&self) -> impl Iterator<Item = usize> + '_ {
        (self.inputs..self.neurons.len()).filter(|n| !self.outputs.contains(n))
    }

    /// The row of W of non-input neuron `n` (`N + 1` numbers, bias last), or
    /// `None` for an input or an index out of range.
    pub fn row(&self, n: usize) -> Option<&[f64]> {
        if n < self.inputs || n >= self.neurons.len() {
            return None;
        }
        let cols = self.columns();
        let start = (n - self.inputs) * cols;
        Some(&self.weights[start..start + cols])
    }

    /// All rows of W, in neuron order.
    pub fn rows(&self) -> impl Iterator<Item = &[f64]> + '_ {
        self.weights.chunks_exact(self.columns())
    }

    /// The weight from column `m` into non-input neuron `n` (0 for "no
    /// connection"), or `None` when `(n, m)` is outside W.
    pub fn weight(&self, n: usize, m: usize) -> Option<f64> {
        self.row(n).and_then(|row| row.get(m).copied())
    }

    /// Number of connections: non-zero weights, bias included.
    pub fn connection_count(&self) -> usize {
        self.weights.iter().filter(|w| **w != 0.0).count()
    }

    /// All of W, row-major, for the mutation operators of this crate. Callers
    /// keep every weight finite and within [`MAX_WEIGHT`].
    #[cfg(feature = "std")]
    pub(crate) fn weights_mut(&mut self) -> &mut [f64] {
        &mut self.weights
    }

    /// Sets the weight from column `m` into non-input neuron `n`. Zero removes
    /// the connection.
    pub fn set_weight(&mut self, n: usize, m: usize, w: f64) -> Result<(), GenomeError> {
        let cols = self.columns();
        if n < self.inputs || n >= self.neurons.len() {
            return Err(invalid(
                "neuron",
                format!(
                    "{n} is not a non-input neuron (inputs are 0..{}, neurons 0..{})",
                    self.inputs,
                    self.neurons.len()
                ),
            ));
        }
        if m >= cols {
            return Err(invalid(
                "column",
                format!("{m} is outside W's {cols} columns"),
            ));
        }
        check_weight(w)
            .map_err(|reason| invalid(format!("weights[{}][{m}]", n - self.inputs), reason))?;
        self.weights[(n - self.inputs) * cols + m] = w;
        Ok(())
    }

    /// Changes the kind and delay of non-input neuron `n`.
    pub fn set_neuron(&mut self, n: usize, neuron: Neuron) -> Result<(), GenomeError> {
        if n < self.inputs || n >= self.neurons.len() {
            return Err(invalid("neuron", format!("{n} is not a non-input neuron")));
        }
        check_non_input(&neuron, self.max_delay, &format!("neurons[{n}]"))?;
        self.neurons[n] = neuron;
        Ok(())
    }

    /// Inserts a non-input neuron at index `at` (`inputs ≤ at ≤ N`) with no
    /// connections: a zero row is inserted into W and a zero column at `at`
    /// into every row, so every other connection is unchanged (paper §II).
    /// Output indices at or after `at` move up by one.
    pub fn insert_neuron(&mut self, at: usize, neuron: Neuron) -> Result<(), GenomeError> {
        let n = self.neurons.len();
        if at < self.inputs || at > n {
            return Err(invalid(
                "neuron",
                format!(
                    "cannot insert at {at}: must be within {}..={n}",
                    self.inputs
                ),
            ));
        }
        if n + 1 > MAX_NEURONS {
            return Err(invalid(
                "neurons",
                format!("a genome has at most {MAX_NEURONS} neurons"),
            ));
        }
        check_non_input(&neuron, self.max_delay, &format!("neurons[{at}]"))?;
        let old_cols = n + 1;
        let new_cols = n + 2;
        let old_rows = n - self.inputs;
        let new_row = at - self.inputs;
        let mut w = Vec::with_capacity((old_rows + 1) * new_cols);
        for r in 0..=old_rows {
            if r == new_row {
                w.extend(core::iter::repeat_n(0.0, new_cols));
            }
            if r == old_rows {
                break;
            }
            let row = &self.weights[r * old_cols..(r + 1) * old_cols];
            w.extend_from_slice(&row[..at]);
            w.push(0.0);
            w.extend_from_slice(&row[at..]);
        }
        self.weights = w;
        self.neurons.insert(at, neuron);
        for o in &mut self.outputs {
            if *o >= at {
                *o += 1;
            }
        }
        Ok(())
    }

    /// Deletes hidden neuron `n`: its row and its column of W go, every other
    /// connection is unchanged (paper §II). Inputs and outputs are never
    /// deleted. Output indices after `n` move down by one.
    pub fn delete_neuron(&mut self, n: usize) -> Result<(), GenomeError> {
        let count = self.neurons.len();
        if n < self.inputs || n >= count {
            return Err(invalid(
                "neuron",
                format!("{n} is not a hidden neuron (inputs are 0..{})", self.inputs),
            ));
        }
        if self.outputs.contains(&n) {
            return Err(invalid(
                "neuron",
                format!("{n} is an output; outputs are never deleted"),
            ));
        }
        let old_cols = count + 1;
        let old_rows = count - self.inputs;
        let gone_row = n - self.inputs;
        let mut w = Vec::with_capacity((old_rows - 1) * (old_cols - 1));
        for r in 0..old_rows {
            if r == gone_row {
                continue;
            }
            let row = &self.weights[r * old_cols..(r + 1) * old_cols];
            w.extend_from_slice(&row[..n]);
            w.extend_from_slice(&row[n + 1..]);
        }
        self.weights = w;
        self.neurons.remove(n);
        for o in &mut self.outputs {
            if *o > n {
                *o -= 1;
            }
        }
        Ok(())
    }
}

fn check_header(inputs: usize, max_delay: u8, neurons: &[Neuron]) -> Result<(), GenomeError> {
    if inputs == 0 || inputs > MAX_INPUTS {
        return Err(invalid(
            "inputs",
            format!("must be within 1..={MAX_INPUTS}, found {inputs}"),
        ));
    }
    if max_delay == 0 || max_delay > MAX_DELAY {
        return Err(invalid(
            "max_delay",
            format!("must be within 1..={MAX_DELAY}, found {max_delay}"),
        ));
    }
    if neurons.len() > MAX_NEURONS {
        return Err(invalid(
            "neurons",
            format!(
                "{} neurons is more than the limit of {MAX_NEURONS}",
                neurons.len()
            ),
        ));
    }
    if neurons.len() <= inputs {
        return Err(invalid(
            "neurons",
            format!(
                "{} neurons with {inputs} inputs leaves no neuron for the outputs",
                neurons.len()
            ),
        ));
    }
    for (i, neuron) in neurons.iter().enumerate() {
        if i < inputs {
            if neuron.kind != Kind::Input {
                return Err(invalid(
                    format!("neurons[{i}].kind"),
                    format!(
                        "the first {inputs} neurons are the inputs and must be \"input\", found \"{}\"",
                        neuron.kind
                    ),
                ));
            }
            if neuron.delay != 0 {
                return Err(invalid(
                    format!("neurons[{i}].delay"),
                    "input neurons carry no delay",
                ));
            }
        } else {
            check_non_input(neuron, max_delay, &format!("neurons[{i}]"))?;
        }
    }
    Ok(())
}

fn check_non_input(neuron: &Neuron, max_delay: u8, field: &str) -> Result<(), GenomeError> {
    if neuron.kind == Kind::Input {
        return Err(invalid(
            format!("{field}.kind"),
            "only the first `inputs` neurons may be \"input\"",
        ));
    }
    if neuron.delay == 0 || neuron.delay > max_delay {
        return Err(invalid(
            format!("{field}.delay"),
            format!(
                "must be within 1..={max_delay} (max_delay), found {}",
                neuron.delay
            ),
        ));
    }
    Ok(())
}

pub(crate) fn check_weight(w: f64) -> Result<(), String> {
    if !w.is_finite() {
        return Err(format!("weight must be a finite number, found {w}"));
    }
    if w.abs() > MAX_WEIGHT {
        return Err(format!(
            "weight {w} is larger in magnitude than the limit of {MAX_WEIGHT}"
        ));
    }
    Ok(())
}

fn check_outputs(inputs: usize, n: usize, outputs: &[usize]) -> Result<(), GenomeError> {
    if outputs.is_empty() || outputs.len() > MAX_OUTPUTS {
        return Err(invalid(
            "outputs",
            format!(
                "must list 1..={MAX_OUTPUTS} neurons, found {}",
                outputs.len()
            ),
        ));
    }
    for (i, &o) in outputs.iter().enumerate() {
        if o >= n {
            return Err(invalid(
                format!("outputs[{i}]"),
                format!("neuron {o} does not exist (there are {n} neurons)"),
            ));
        }
        if o < inputs {
            return Err(invalid(
                format!("outputs[{i}]"),
                format!("neuron {o} is an input (inputs are 0..{inputs})"),
            ));
        }
        if let Some(j) = outputs[..i].iter().position(|&p| p == o) {
            return Err(invalid(
                format!("outputs[{i}]"),
                format!("neuron {o} is already outputs[{j}]"),
            ));
        }
    }
    Ok(())
}
