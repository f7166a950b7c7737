//! Mutation `C' = M_s(M_c(M_w(C)))` (paper §IV-B, Eq. 9–10) and the random
//! "sub-minimally competent" initial genomes (docs/MODEL.md §2).
//!
//! Every operator takes its randomness from the RNG passed in and draws in a
//! fixed order (rows, then columns, then neurons), so the same parent, config
//! and RNG state always give the same offspring. Every operator keeps the
//! genome valid: weights stay finite and within `MAX_WEIGHT`, delays within
//! `1..=δ`, inputs and outputs are never deleted.

use crate::genome::{Genome, Kind, MAX_NEURONS, MAX_WEIGHT, Neuron};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// A configuration value is out of range. Names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ConfigError {
    pub field: String,
    pub reason: String,
}

fn config_error(field: &str, reason: String) -> ConfigError {
    ConfigError {
        field: field.into(),
        reason,
    }
}

fn check_probability(field: &str, p: f64) -> Result<(), ConfigError> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(config_error(
            field,
            format!("a probability must be within 0..=1, found {p}"),
        ))
    }
}

fn check_sigma(field: &str, sigma: f64) -> Result<(), ConfigError> {
    if sigma.is_finite() && sigma > 0.0 && sigma <= MAX_WEIGHT {
        Ok(())
    } else {
        Err(config_error(
            field,
            format!("a standard deviation must be within (0, {MAX_WEIGHT}], found {sigma}"),
        ))
    }
}

/// Rates and scales of the three mutation operators. Every field is
/// optional in JSON; the defaults are below.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MutationConfig {
    /// `M_w`: probability that each existing weight is perturbed. Default 0.1.
    pub weight_rate: f64,
    /// `M_w`: standard deviation of the Gaussian perturbation. Default 0.4.
    pub weight_sigma: f64,
    /// `M_c`: probability that each existing connection is removed. Default 0.01.
    pub remove_connection_rate: f64,
    /// `M_c`: probability, for each non-input neuron, of gaining one new
    /// connection from a random unconnected column. Default 0.15.
    pub add_connection_rate: f64,
    /// `M_c` and `M_s`: standard deviation of a new connection's weight.
    /// Default 1.0.
    pub new_weight_sigma: f64,
    /// `M_s`: probability of deleting one random hidden neuron. Default 0.02.
    pub delete_neuron_rate: f64,
    /// `M_s`: probability of inserting one hidden neuron. Default 0.04.
    pub add_neuron_rate: f64,
    /// `M_s`: incoming connections a new neuron gets (from random columns);
    /// it also gets one outgoing connection into a random non-input neuron.
    /// Default 3.
    pub new_neuron_connections: usize,
    /// `M_s`: probability that each non-input neuron changes kind. Default 0.01.
    pub kind_rate: f64,
    /// `M_s`: probability that each non-input neuron changes delay. Default 0.01.
    pub delay_rate: f64,
    /// `M_s` adds no neuron to a genome that already has this many (inputs
    /// included). Default 400, at most `MAX_NEURONS`.
    pub max_neurons: usize,
    /// `M_p` (beyond the paper; 0 = off, the default): probability, for each
    /// non-input neuron, of adding a smooth pattern across the sensor's
    /// sectors to its weights from one input channel (docs/MODEL.md §2.3).
    pub pattern_rate: f64,
    /// `M_p`: standard deviation of each of a pattern's three coefficients
    /// (level, slope, curvature). Default 1.0.
    pub pattern_sigma: f64,
    /// `M_p`: input channels per sector (inputs are sector-major: channel
    /// `c` of sector `k` is input `k · channels + c`). Default 5, the
    /// sensor's classes.
    pub pattern_channels: usize,
}

impl Default for MutationConfig {
    fn default() -> Self {
        MutationConfig {
            weight_rate: 0.1,
            weight_sigma: 0.4,
            remove_connection_rate: 0.01,
            add_connection_rate: 0.15,
            new_weight_sigma: 1.0,
            delete_neuron_rate: 0.02,
            add_neuron_rate: 0.04,
            new_neuron_connections: 3,
            kind_rate: 0.01,
            delay_rate: 0.01,
            max_neurons: 400,
            pattern_rate: 0.0,
            pattern_sigma: 1.0,
            pattern_channels: 5,
        }
    }
}

impl MutationConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_probability("weight_rate", self.weight_rate)?;
        check_sigma("weight_sigma", self.weight_sigma)?;
        check_probability("remove_connection_rate", self.remove_connection_rate)?;
        check_probability("add_connection_rate", self.add_connection_rate)?;
        check_sigma("new_weight_sigma", self.new_weight_sigma)?;
        check_probability("delete_neuron_rate", self.delete_neuron_rate)?;
        check_probability("add_neuron_rate", self.add_neuron_rate)?;
        if self.new_neuron_connections > 64 {
            return Err(config_error(
                "new_neuron_connections",
                format!(
                    "must be within 0..=64, found {}",
                    self.new_neuron_connections
                ),
            ));
        }
        check_probability("kind_rate", self.kind_rate)?;
        check_probability("delay_rate", self.delay_rate)?;
        if self.max_neurons > MAX_NEURONS {
            return Err(config_error(
                "max_neurons",
                format!("must be at most {MAX_NEURONS}, found {}", self.max_neurons),
            ));
        }
        check_probability("pattern_rate", self.pattern_rate)?;
        check_sigma("pattern_sigma", self.pattern_sigma)?;
        if !(1..=crate::MAX_INPUTS).contains(&self.pattern_channels) {
            return Err(config_error(
                "pattern_channels",
                format!(
                    "must be within 1..={}, found {}",
                    crate::MAX_INPUTS,
                    self.pattern_channels
                ),
            ));
        }
        Ok(())
    }
}

/// The shape of the random initial genomes. Every field is optional in
/// JSON; the defaults are below.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitConfig {
    /// Fewest hidden neurons. Default 1.
    pub hidden_min: usize,
    /// Most hidden neurons. Default 4.
    pub hidden_max: usize,
    /// Probability that each entry of W (bias included) is a connection.
    /// Default 0.05: sparse, so the first generation is "sub-minimally
    /// competent" — it moves, but rarely with purpose.
    pub density: f64,
    /// Standard deviation of the initial weights. Default 1.0.
    pub weight_sigma: f64,
    /// The maximum delay δ. Default 3.
    pub max_delay: u8,
}

impl Default for InitConfig {
    fn default() -> Self {
        InitConfig {
            hidden_min: 1,
            hidden_max: 4,
            density: 0.05,
            weight_sigma: 1.0,
            max_delay: 3,
        }
    }
}

impl InitConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.hidden_max > 256 {
            return Err(config_error(
                "hidden_max",
                format!("must be at most 256, found {}", self.hidden_max),
            ));
        }
        if self.hidden_min > self.hidden_max {
            return Err(config_error(
                "hidden_min",
                format!(
                    "{} is more than hidden_max ({})",
                    self.hidden_min, self.hidden_max
                ),
            ));
        }
        check_probability("density", self.density)?;
        check_sigma("weight_sigma", self.weight_sigma)?;
        if self.max_delay == 0 || self.max_delay > crate::MAX_DELAY {
            return Err(config_error(
                "max_delay",
                format!(
                    "must be within 1..={}, found {}",
                    crate::MAX_DELAY,
                    self.max_delay
                ),
            ));
        }
        Ok(())
    }
}

/// N(0, σ²). An unvalidated σ (not finite, or ≤ 0) falls back to 1.
fn normal(sigma: f64) -> Normal<f64> {
    let sigma = if sigma.is_finite() && sigma > 0.0 {
        sigma
    } else {
        1.0
    };
    Normal::new(0.0, sigma).expect("σ is finite and positive")
}

/// A probability made safe for `random_bool` (which rejects values outside
/// 0..=1): an unvalidated NaN counts as 0.
fn prob(p: f64) -> f64 {
    if p.is_nan() { 0.0 } else { p.clamp(0.0, 1.0) }
}

/// A non-zero weight drawn from N(0, σ²), clamped to `MAX_WEIGHT`.
fn new_weight<R: Rng + ?Sized>(dist: &Normal<f64>, rng: &mut R) -> f64 {
    let w = dist.sample(rng).clamp(-MAX_WEIGHT, MAX_WEIGHT);
    if w == 0.0 { f64::MIN_POSITIVE } else { w }
}

/// The `k`-th column (from 0) of a sparse row of `cols` columns that holds
/// no connection: not listed.
fn nth_free(row: &[crate::Weight], cols: usize, mut k: usize) -> Option<usize> {
    let mut next = 0;
    for &(c, _) in row {
        // Columns next..c are free.
        let gap = c - next;
        if k < gap {
            return Some(next + k);
        }
        k -= gap;
        next = c + 1;
    }
    (next + k < cols).then_some(next + k)
}

fn random_kind<R: Rng + ?Sized>(rng: &mut R) -> Kind {
    Kind::EVOLVABLE[rng.random_range(0..Kind::EVOLVABLE.len())]
}

/// A random initial genome with `inputs` inputs and `outputs` outputs (the
/// last `outputs` neurons), a few hidden neurons between them, and sparse
/// random connections (docs/MODEL.md §2: "sub-minimally competent").
pub fn random_genome<R: Rng + ?Sized>(
    inputs: usize,
    outputs: usize,
    config: &InitConfig,
    rng: &mut R,
) -> Result<Genome, crate::GenomeError> {
    config
        .validate()
        .map_err(|e| crate::genome::invalid(format!("init.{}", e.field), e.reason))?;
    let hidden = rng.random_range(config.hidden_min..=config.hidden_max);
    let delay = config.max_delay;
    let non_inputs: Vec<Neuron> = (0..hidden + outputs)
        .map(|_| Neuron::new(random_kind(rng), rng.random_range(1..=delay)))
        .collect();
    let n = inputs + non_inputs.len();
    let mut genome = Genome::unconnected(inputs, delay, &non_inputs, (n - outputs..n).collect())?;
    let dist = normal(config.weight_sigma);
    let density = config.density;
    // Every entry of W in row-major order draws whether it is connected.
    let cols = genome.columns();
    for row in genome.rows_mut() {
        for m in 0..cols {
            if rng.random_bool(density) {
                // new_weight is never +0.0: the row stays increasing.
                row.push((m, new_weight(&dist, rng)));
            }
        }
    }
    Ok(genome)
}

/// `C' = M_s(M_c(M_w(C)))` (Eq. 10) on a copy of `parent`, then `M_p`
/// when `pattern_rate` is above 0 (with it 0, no draw is made: the paper's
/// mutation, exactly).
pub fn mutate<R: Rng + ?Sized>(parent: &Genome, config: &MutationConfig, rng: &mut R) -> Genome {
    let mut child = parent.clone();
    mutate_weights(&mut child, config, rng);
    mutate_connections(&mut child, config, rng);
    mutate_structure(&mut child, config, rng);
    if config.pattern_rate > 0.0 {
        mutate_patterns(&mut child, config, rng);
    }
    // Rows grown by insertion hold no more than they list: a coordinator
    // holds populations of thousands.
    child.shrink_to_fit();
    child
}

/// `M_p`: each non-input neuron, with probability `pattern_rate`, gets a
/// smooth pattern added to its weights from one input channel `c` (drawn
/// uniformly) across all `S = inputs / channels` sectors: sector `k`, at
/// `u = (2k + 1) / S − 1` (−1 the rightmost, +1 the leftmost), gains
/// `a + b·u + q·(u² − 1/3)` with `a`, `b`, `q` ~ N(0, `pattern_sigma`²) —
/// a response to the channel anywhere (`a`), a turn towards or away from it
/// (`b`), ahead against aside (`q`). Weights that were 0 become
/// connections. Nothing happens to a genome whose inputs are not a whole
/// number of sectors.
pub fn mutate_patterns<R: Rng + ?Sized>(genome: &mut Genome, config: &MutationConfig, rng: &mut R) {
    let channels = config.pattern_channels;
    let inputs = genome.inputs();
    if channels == 0 || inputs == 0 || !inputs.is_multiple_of(channels) {
        return;
    }
    let sectors = inputs / channels;
    let rate = prob(config.pattern_rate);
    let dist = normal(config.pattern_sigma);
    for row in genome.rows_mut() {
        if !rng.random_bool(rate) {
            continue;
        }
        let c = rng.random_range(0..channels);
        let (a, b, q) = (dist.sample(rng), dist.sample(rng), dist.sample(rng));
        for k in 0..sectors {
            let u = (2 * k + 1) as f64 / sectors as f64 - 1.0;
            let m = k * channels + c;
            let w = crate::genome::get(row, m);
            let w = (w + a + b * u + q * (u * u - 1.0 / 3.0)).clamp(-MAX_WEIGHT, MAX_WEIGHT);
            crate::genome::put(row, m, w);
        }
    }
}

/// `M_w`: each existing weight is perturbed with probability `weight_rate`
/// by Gaussian noise of deviation `weight_sigma`. A weight that lands on
/// exactly zero is thereby disconnected.
pub fn mutate_weights<R: Rng + ?Sized>(genome: &mut Genome, config: &MutationConfig, rng: &mut R) {
    let dist = normal(config.weight_sigma);
    let rate = prob(config.weight_rate);
    for row in genome.rows_mut() {
        // In column order, as the dense matrix was walked (every listed
        // weight is a connection); a weight that lands on zero leaves the
        // row.
        row.retain_mut(|(_, w)| {
            if rng.random_bool(rate) {
                *w = (*w + dist.sample(rng)).clamp(-MAX_WEIGHT, MAX_WEIGHT);
            }
            *w != 0.0
        });
    }
}

/// `M_c`: each existing connection is removed with probability
/// `remove_connection_rate`; then each non-input neuron gains, with
/// probability `add_connection_rate`, one connection from a uniformly chosen
/// unconnected column (bias included).
pub fn mutate_connections<R: Rng + ?Sized>(
    genome: &mut Genome,
    config: &MutationConfig,
    rng: &mut R,
) {
    let remove = prob(config.remove_connection_rate);
    let add = prob(config.add_connection_rate);
    let dist = normal(config.new_weight_sigma);
    let cols = genome.columns();
    for row in genome.rows_mut() {
        row.retain(|_| !rng.random_bool(remove));
    }
    for row in genome.rows_mut() {
        if !rng.random_bool(add) {
            continue;
        }
        // Free columns: those not listed.
        let free = cols - row.len();
        if free == 0 {
            continue;
        }
        let k = rng.random_range(0..free);
        if let Some(m) = nth_free(row, cols, k) {
            crate::genome::put(row, m, new_weight(&dist, rng));
        }
    }
}

/// `M_s`: deletes one random hidden neuron with probability
/// `delete_neuron_rate`; inserts one with probability `add_neuron_rate` (at
/// a random place among the non-input neurons, random kind and delay,
/// `new_neuron_connections` incoming connections from random columns and one
/// outgoing connection into a random other non-input neuron); then changes
/// each non-input neuron's kind with probability `kind_rate` and its delay
/// with probability `delay_rate`. Insertion and deletion go by row and column
/// of W, so every other connection is unchanged. Inputs and outputs are
/// never deleted.
pub fn mutate_structure<R: Rng + ?Sized>(
    genome: &mut Genome,
    config: &MutationConfig,
    rng: &mut R,
) {
    let inputs = genome.inputs();
    let delay = genome.max_delay();

    if rng.random_bool(prob(config.delete_neuron_rate)) {
        let hidden: Vec<usize> = genome.hidden().collect();
        if !hidden.is_empty() {
            let victim = hidden[rng.random_range(0..hidden.len())];
            // A hidden neuron can always be deleted.
            let _ = genome.delete_neuron(victim);
        }
    }

    let limit = config.max_neurons.min(MAX_NEURONS);
    if rng.random_bool(prob(config.add_neuron_rate)) && genome.neuron_count() < limit {
        let at = rng.random_range(inputs..=genome.neuron_count());
        let neuron = Neuron::new(random_kind(rng), rng.random_range(1..=delay));
        if genome.insert_neuron(at, neuron).is_ok() {
            let dist = normal(config.new_weight_sigma);
            let cols = genome.columns();
            for _ in 0..config.new_neuron_connections {
                let m = rng.random_range(0..cols);
                let w = new_weight(&dist, rng);
                let _ = genome.set_weight(at, m, w);
            }
            let targets = genome.neuron_count() - inputs - 1;
            if targets > 0 {
                let mut target = inputs + rng.random_range(0..targets);
                if target >= at {
                    target += 1;
                }
                let w = new_weight(&dist, rng);
                let _ = genome.set_weight(target, at, w);
            }
        }
    }

    let kind_rate = prob(config.kind_rate);
    let delay_rate = prob(config.delay_rate);
    for n in inputs..genome.neuron_count() {
        let mut neuron = genome.neurons()[n];
        if rng.random_bool(kind_rate) {
            // A different kind, uniformly among the other three.
            let others: Vec<Kind> = Kind::EVOLVABLE
                .into_iter()
                .filter(|k| *k != neuron.kind)
                .collect();
            neuron.kind = others[rng.random_range(0..others.len())];
        }
        if delay > 1 && rng.random_bool(delay_rate) {
            let d = rng.random_range(1..delay);
            neuron.delay = if d >= neuron.delay { d + 1 } else { d };
        }
        if neuron != genome.neurons()[n] {
            let _ = genome.set_neuron(n, neuron);
        }
    }
}
