//! Engine 3's network step (docs/MODEL.md §7): the same equations as
//! engines 1 and 2 (Eq. 1–5), in `f32`, arranged so that a sensor's zeros
//! cost nothing.
//!
//! A robot's 150 inputs are 70–80 % zeros, and a row of W reads most of
//! them. Engine 3 therefore splits each neuron's sum in two:
//!
//! * **the input part**, `P_n = Σ_i w_ni · x_i` over the input columns,
//!   is summed *input-major*: each nonzero input (in ascending column
//!   order) is added into the neurons that read it, so a zero input is
//!   one comparison, whatever its column holds. For a Gaussian neuron the
//!   input part of `Σ (w − x)²` is `Σ w²` (a constant of the genome, over
//!   its connected input columns) plus `Σ x · (x − 2w)` over the nonzero
//!   inputs (each entry adds `a·x + b·x²`: `a = w, b = 0`, or `a = −2w, b = 1`).
//!   The input part depends on one time step's inputs only, so
//!   the state keeps it instead of the inputs: a ring of δ rows of `P`,
//!   and a neuron of delay τ reads the row of τ − 1 steps ago, exactly
//!   where engine 2 reads the inputs of row τ.
//! * **the neuron part**, over the non-input columns, in engine 2's four
//!   interleaved partial sums.
//!
//! A neuron's sum is `(P + neuron part) + bias` (a Gaussian's:
//! `((Σw² + P) + neuron part) + (b − 1)²`). The grouping is fixed, so the
//! result is a function of the genome and the inputs alone, the same bits
//! on every CPU: only `+ − × ÷`, comparisons and [`crate::det::exp`].

use crate::genome::Kind;
use crate::network::{Input, activate_f32};
use alloc::{vec, vec::Vec};

/// Engine 3 keeps each row of its state in a slot of this many values, as
/// engine 2 does: a neuron index masked to it needs no bounds check.
pub(crate) const STRIDE: usize = crate::MAX_NEURONS;
/// One row of engine 3's state.
type Row = [f32; STRIDE];

const STATE_LIMIT: f32 = crate::STATE_LIMIT as f32;

/// A genome compiled for engine 3: a fixed function of the genome.
#[derive(Debug, Clone, Default)]
pub(crate) struct Compiled3 {
    /// Per input column, the range of its entries in `entries`.
    columns: Vec<(u32, u32)>,
    /// Per 32 input columns, a bit for each that has entries.
    used: Vec<u32>,
    /// The entries of the input columns, column by column, in neuron order.
    entries: Vec<Entry>,
    /// Per non-input neuron, in order.
    neurons: Vec<Neuron3>,
    /// The neuron parts' terms: a non-input column (`m − L`) and its
    /// weight.
    terms: Vec<(u32, f32)>,
    /// Non-input neurons (N − L).
    count: usize,
}

/// One nonzero entry of an input column: it adds `a·x + b·x²` into the
/// input part of non-input neuron `n`, where `x` is the input. A linear-sum
/// neuron's entry has `a = w`, `b = 0`; a Gaussian's `a = −2w`, `b = 1`
/// (with `Σ w²` in the neuron's base: `(w − x)² = w² − 2wx + x²`).
#[derive(Debug, Clone, Copy)]
struct Entry {
    n: u32,
    a: f32,
    b: f32,
}

#[derive(Debug, Clone, Copy)]
struct Neuron3 {
    kind: Kind,
    lag: usize,
    start: u32,
    end: u32,
    bias: f32,
    /// A Gaussian neuron's `Σ w²` over its connected input columns (0
    /// for other kinds).
    base: f32,
}

impl Compiled3 {
    /// Compiles engine 1's rows: per non-input neuron, its kind, its lag
    /// (τ − 1), its connected columns in ascending order with their
    /// weights (the bias column left out) and its bias weight.
    pub(crate) fn new<'a>(
        l: usize,
        rows: impl ExactSizeIterator<Item = (Kind, usize, &'a [u32], &'a [f64], f64)>,
    ) -> Compiled3 {
        // Column-major lists of the input entries: per input column, the
        // (neuron, weight) pairs in neuron order.
        let mut by_input: Vec<Vec<(u32, f64)>> = vec![Vec::new(); l];
        let mut neurons = Vec::with_capacity(rows.len());
        let mut terms = Vec::new();
        for (i, (kind, lag, row_cols, row_weights, bias)) in rows.enumerate() {
            let start = terms.len() as u32;
            let mut base = 0.0f32;
            for (&m, &w) in row_cols.iter().zip(row_weights) {
                let m = m as usize;
                if m < l {
                    by_input[m].push((i as u32, w));
                    if kind == Kind::Gaussian {
                        let w = w as f32;
                        base += w * w;
                    }
                } else {
                    terms.push(((m - l) as u32, w as f32));
                }
            }
            neurons.push(Neuron3 {
                kind,
                lag,
                start,
                end: terms.len() as u32,
                bias: bias as f32,
                base,
            });
        }
        let count = neurons.len();
        let mut columns = Vec::with_capacity(l);
        let mut entries = Vec::new();
        for column in &by_input {
            let start = entries.len() as u32;
            entries.extend(column.iter().map(|&(n, w)| {
                let w = w as f32;
                if neurons[n as usize].kind == Kind::Gaussian {
                    Entry {
                        n,
                        a: -2.0 * w,
                        b: 1.0,
                    }
                } else {
                    Entry { n, a: w, b: 0.0 }
                }
            }));
            columns.push((start, entries.len() as u32));
        }
        let used = columns
            .chunks(32)
            .map(|chunk| {
                chunk
                    .iter()
                    .enumerate()
                    .fold(0u32, |mask, (j, &(start, end))| {
                        mask | u32::from(end > start) << j
                    })
            })
            .collect();
        Compiled3 {
            used,
            columns,
            entries,
            neurons,
            terms,
            count,
        }
    }

    pub(crate) fn heap_bytes(&self) -> usize {
        self.columns.capacity() * 8
            + self.used.capacity() * 4
            + self.entries.capacity() * core::mem::size_of::<Entry>()
            + self.neurons.capacity() * core::mem::size_of::<Neuron3>()
            + self.terms.capacity() * 8
    }

    /// The state's two rings, δ rows each: the neurons' values and the
    /// input parts.
    pub(crate) fn state_len(delay: usize) -> usize {
        2 * delay * STRIDE
    }

    /// One update of the state (`values`: δ rows of neuron values, then δ
    /// rows of input parts; `head`: the slot of row 1) from checked,
    /// finite inputs.
    pub(crate) fn update<T: Input>(
        &self,
        delay: usize,
        head: &mut usize,
        values: &mut [f32],
        inputs: &[T],
    ) {
        let d = delay;
        let (rows, parts) = values.split_at_mut(d * STRIDE);
        // 1. Shift (Eq. 5): the newest row's neuron values carry into the
        //    new row 1 (neurons not yet updated read their previous
        //    values); its input part is computed afresh.
        if d > 1 {
            let old = *head;
            let new = (old + d - 1) % d;
            rows.copy_within(old * STRIDE..old * STRIDE + self.count, new * STRIDE);
            *head = new;
        }
        let head = *head;
        // 2. The input parts of row 1, input-major over the nonzero inputs.
        let Ok(p) = <&mut Row>::try_from(&mut parts[head * STRIDE..(head + 1) * STRIDE]) else {
            unreachable!("a row slot is STRIDE values long")
        };
        p[..self.count].fill(0.0);
        // The nonzero inputs some neuron reads, 32 at a time: a mask of
        // them first (a pass without branches), then each set bit.
        for ((chunk, columns), &used) in inputs
            .chunks(32)
            .zip(self.columns.chunks(32))
            .zip(&self.used)
        {
            if used == 0 {
                continue;
            }
            let mut mask = used
                & chunk.iter().enumerate().fold(0u32, |mask, (j, &x)| {
                    // (Shifting the sign out: −0 is a zero too.)
                    mask | u32::from(x.to_f32().to_bits() << 1 != 0) << j
                });
            while mask != 0 {
                let j = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let x = chunk[j].to_f32().clamp(-STATE_LIMIT, STATE_LIMIT);
                let x2 = x * x;
                let (start, end) = columns[j];
                for e in &self.entries[start as usize..end as usize] {
                    p[e.n as usize & (STRIDE - 1)] += e.a * x + e.b * x2;
                }
            }
        }
        // 3. Neurons in order, each reading row τ(n) as it stands now.
        for (i, c) in self.neurons.iter().enumerate() {
            // (head + lag) mod δ, both below δ.
            let slot = head + c.lag;
            let slot = if slot >= d { slot - d } else { slot };
            let part = parts[slot * STRIDE + i];
            let Ok(row) = <&Row>::try_from(&rows[slot * STRIDE..(slot + 1) * STRIDE]) else {
                unreachable!("a row slot is STRIDE values long")
            };
            let terms = &self.terms[c.start as usize..c.end as usize];
            let value = match c.kind {
                Kind::Gaussian => {
                    let mut sq = (c.base + part)
                        + sum4(terms, row, |w, x| {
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
                    let u = (part + sum4(terms, row, |w, x| w * x)) + c.bias;
                    activate_f32(kind, u)
                }
            };
            rows[head * STRIDE + i] = value.clamp(-STATE_LIMIT, STATE_LIMIT);
        }
    }

    /// The value of non-input neuron `i` in row 1.
    pub(crate) fn output(head: usize, values: &[f32], i: usize) -> f32 {
        values[head * STRIDE + i]
    }
}

/// `Σ term(w_k, row[col_k])` in four interleaved partial sums, then the
/// tail (engine 2's grouping).
#[inline(always)]
fn sum4(terms: &[(u32, f32)], row: &Row, term: impl Fn(f32, f32) -> f32) -> f32 {
    let t = |&(c, w): &(u32, f32)| term(w, row[c as usize & (STRIDE - 1)]);
    let mut acc = [0.0f32; 4];
    let chunks = terms.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        acc[0] += t(&c[0]);
        acc[1] += t(&c[1]);
        acc[2] += t(&c[2]);
        acc[3] += t(&c[3]);
    }
    let mut tail = 0.0;
    for c in rest {
        tail += t(c);
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}
