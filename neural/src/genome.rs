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
/// `W` has one row per non-input neuron (neuron `n` is row `n − inputs`)
/// and `N + 1` columns: column `m < N` the weight from neuron `m`, column
/// `N` the bias. A weight of zero means "no connection". W is held sparse:
/// each row lists the columns that hold a weight, in increasing order, so
/// a genome takes memory for its connections, not for `(N − L)(N + 1)`
/// numbers. A listed weight is never zero: a −0.0 read from a document is
/// no connection either, and is held (and written) as 0.0. (No stored
/// genome can hold one: the wire and the store's compact form never
/// carried it, so such a genome read back as another and was refused.)
#[derive(Debug, Clone, PartialEq)]
pub struct Genome {
    inputs: usize,
    max_delay: u8,
    neurons: Vec<Neuron>,
    outputs: Vec<usize>,
    rows: Vec<Vec<Weight>>,
}

/// One weight of a row of W: `(column, value)`.
pub type Weight = (usize, f64);

/// Whether a weight is held in a sparse row: a connection, not zero.
#[inline]
fn held(w: f64) -> bool {
    w != 0.0
}

/// Sets column `m` of a sparse row to `w` (zero removes it).
pub(crate) fn put(row: &mut Vec<Weight>, m: usize, w: f64) {
    match row.binary_search_by_key(&m, |&(c, _)| c) {
        Ok(i) if held(w) => row[i].1 = w,
        Ok(i) => {
            row.remove(i);
        }
        Err(i) if held(w) => row.insert(i, (m, w)),
        Err(_) => {}
    }
}

/// The value of column `m` of a sparse row.
#[inline]
pub(crate) fn get(row: &[Weight], m: usize) -> f64 {
    row.binary_search_by_key(&m, |&(c, _)| c)
        .map_or(0.0, |i| row[i].1)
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
        // In the order a reader of the document meets them: the number of
        // rows, then row by row its length and its weights.
        let n = neurons.len();
        check_row_count(inputs, n, weights.len())?;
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
        }
        let sparse = weights
            .iter()
            .map(|row| {
                row.iter()
                    .enumerate()
                    .filter(|(_, w)| held(**w))
                    .map(|(c, &w)| (c, w))
                    .collect()
            })
            .collect();
        Genome::from_rows(inputs, max_delay, neurons, outputs, sparse)
    }

    /// Builds a genome from sparse rows of W, checking every rule of
    /// docs/MODEL.md §2: one row per non-input neuron, each listing
    /// `(column, weight)` in strictly increasing columns below `N + 1`. A
    /// listed zero is no connection and is dropped.
    pub fn from_rows(
        inputs: usize,
        max_delay: u8,
        neurons: Vec<Neuron>,
        outputs: Vec<usize>,
        mut rows: Vec<Vec<Weight>>,
    ) -> Result<Genome, GenomeError> {
        check_header(inputs, max_delay, &neurons)?;
        let n = neurons.len();
        check_row_count(inputs, n, rows.len())?;
        for (r, row) in rows.iter_mut().enumerate() {
            let mut last = None;
            for &(c, w) in row.iter() {
                if c > n || last.is_some_and(|l| c <= l) {
                    return Err(invalid(
                        format!("weights[{r}]"),
                        format!("column {c} is not increasing within 0..{}", n + 1),
                    ));
                }
                last = Some(c);
                check_weight(w).map_err(|reason| invalid(format!("weights[{r}][{c}]"), reason))?;
            }
            row.retain(|&(_, w)| held(w));
        }
        check_outputs(inputs, n, &outputs)?;
        let mut genome = Genome {
            inputs,
            max_delay,
            neurons,
            outputs,
            rows,
        };
        // As long as it holds, no more: a coordinator holds thousands.
        genome.shrink_to_fit();
        Ok(genome)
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
        Genome::from_rows(
            inputs,
            max_delay,
            neurons,
            outputs,
            vec![Vec::new(); non_inputs.len()],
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

    /// The row of W of non-input neuron `n`, sparse (the columns that hold
    /// a weight, in order, with it), or `None` for an input or an index out
    /// of range.
    pub fn row(&self, n: usize) -> Option<&[Weight]> {
        if n < self.inputs || n >= self.neurons.len() {
            return None;
        }
        Some(&self.rows[n - self.inputs])
    }

    /// All rows of W, sparse, in neuron order.
    pub fn rows(&self) -> impl ExactSizeIterator<Item = &[Weight]> + '_ {
        self.rows.iter().map(Vec::as_slice)
    }

    /// The row of W of non-input neuron `n` as `N + 1` numbers, bias last.
    pub fn dense_row(&self, n: usize) -> Option<Vec<f64>> {
        let row = self.row(n)?;
        let mut dense = vec![0.0; self.columns()];
        for &(c, w) in row {
            dense[c] = w;
        }
        Some(dense)
    }

    /// The weight from column `m` into non-input neuron `n` (0 for "no
    /// connection"), or `None` when `(n, m)` is outside W.
    pub fn weight(&self, n: usize, m: usize) -> Option<f64> {
        if m >= self.columns() {
            return None;
        }
        self.row(n).map(|row| get(row, m))
    }

    /// Number of connections: non-zero weights, bias included.
    pub fn connection_count(&self) -> usize {
        self.rows.iter().map(Vec::len).sum()
    }

    /// Bytes this genome holds on the heap: its vectors' capacities (what
    /// keeping it in memory costs beside the struct itself). A coordinator
    /// sums it over its populations to keep within a memory limit.
    pub fn heap_bytes(&self) -> usize {
        use core::mem::size_of;
        self.neurons.capacity() * size_of::<Neuron>()
            + self.outputs.capacity() * size_of::<usize>()
            + self.rows.capacity() * size_of::<Vec<Weight>>()
            + self
                .rows
                .iter()
                .map(|r| r.capacity() * size_of::<Weight>())
                .sum::<usize>()
    }

    /// Gives back what its vectors hold beyond their lengths.
    pub(crate) fn shrink_to_fit(&mut self) {
        self.neurons.shrink_to_fit();
        self.outputs.shrink_to_fit();
        self.rows.shrink_to_fit();
        for row in &mut self.rows {
            row.shrink_to_fit();
        }
    }

    /// The sparse rows of W, for the mutation operators of this crate.
    /// Callers keep every row's columns increasing and below `N + 1`, every
    /// weight finite and within [`MAX_WEIGHT`], and no zero listed (see
    /// [`put`]).
    #[cfg(feature = "std")]
    pub(crate) fn rows_mut(&mut self) -> &mut [Vec<Weight>] {
        &mut self.rows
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
        put(&mut self.rows[n - self.inputs], m, w);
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
        // Columns at or after `at` (the bias too) move right by one.
        for row in &mut self.rows {
            for (c, _) in row.iter_mut().rev() {
                if *c < at {
                    break;
                }
                *c += 1;
            }
        }
        self.rows.insert(at - self.inputs, Vec::new());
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
        self.rows.remove(n - self.inputs);
        for row in &mut self.rows {
            row.retain(|&(c, _)| c != n);
            for (c, _) in row.iter_mut().rev() {
                if *c < n {
                    break;
                }
                *c -= 1;
            }
        }
        self.neurons.remove(n);
        for o in &mut self.outputs {
            if *o > n {
                *o -= 1;
            }
        }
        Ok(())
    }
}

/// W has one row per non-input neuron.
fn check_row_count(inputs: usize, n: usize, rows: usize) -> Result<(), GenomeError> {
    if rows != n - inputs {
        return Err(invalid(
            "weights",
            format!(
                "expected {} rows (one per non-input neuron: {n} neurons − {inputs} inputs), found {rows}",
                n - inputs
            ),
        ));
    }
    Ok(())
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
