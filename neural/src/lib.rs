//! The evolutionary neural controller of Nelson, Grant and Lee (IRI 2003, §II)
//! as fixed by `docs/MODEL.md` §2.
//!
//! * [`Genome`] — the chromosome `C = [W : N']` (Eq. 9): neuron kinds and
//!   delays (N), the weight matrix W with its bias column, the inputs, the
//!   outputs and the maximum delay δ. A `Genome` value is always valid: it can
//!   only be built through [`Genome::new`] or the JSON reader, which check it.
//! * [`Network`] and [`State`] — evaluation (Eq. 1–5). A `Network` is the
//!   compiled, immutable, shareable form of a genome; each robot owns a
//!   `State` (the δ-row matrix I).
//! * [`mutate`] — `C' = M_s(M_c(M_w(C)))` (Eq. 10) with a [`MutationConfig`],
//!   and [`random_genome`] for the "sub-minimally competent" initial
//!   population ([`InitConfig`]).
//! * [`json`] — the exchange format `evoctf-genome/1`.
//!
//! This crate does no I/O, reads no clock and owns no randomness: every
//! random choice comes from an RNG the caller passes in, so the same seed
//! gives the same genomes on every machine.
//!
//! Without its default feature `std` the crate is `#![no_std]` with `alloc`
//! only — the genome, its JSON and the network, for a controller on a robot
//! (docs/ROBOT.md) — and computes exactly what the `std` build does, except
//! that `exp` comes from `libm` instead of the platform's math library (the
//! two differ in the last bit for about one argument in ten; see [`STD`]).
//! Mutation and the random initial population need `std`.

#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

pub mod det;
mod engine;
mod genome;
pub mod json;
mod math;
#[cfg(feature = "std")]
mod mutation;
mod network;
mod network3;

pub use engine::{Engine, EngineNumberError, EngineSet};
pub use genome::{
    Genome, GenomeError, Kind, MAX_DELAY, MAX_INPUTS, MAX_NEURONS, MAX_OUTPUTS, MAX_WEIGHT, Neuron,
    Weight,
};
#[cfg(feature = "std")]
pub use json::write_json;
pub use json::{FORMAT, GenomeDocument, Meta};
#[cfg(feature = "std")]
pub use mutation::{
    ConfigError, InitConfig, MutationConfig, mutate, mutate_connections, mutate_patterns,
    mutate_structure, mutate_weights, random_genome,
};
pub use network::{Network, STATE_LIMIT, State, StepError};

/// Whether this build has `std` (the default) or is the `no_std` build,
/// whose `exp` is `libm`'s.
pub const STD: bool = cfg!(feature = "std");
