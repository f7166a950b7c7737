//! evoctf's coordinator: it owns the SQLite database, runs the paper's
//! generational cycle, schedules every tournament game over gRPC to
//! stateless workers, and serves the REST API.
//!
//! The cycle itself is the `evolution` crate's (pure, no I/O); this crate
//! drives it over the network.
//!
//! * [`game`] — what a game is played for ([`game::GameKind`]), the one
//!   thing that tells a tournament game from one played for watchers.
//! * [`store`] — SQLite through sqlx, the only crate that speaks SQL (the
//!   `store` crate, re-exported).
//! * [`scheduler`] and [`referee`] — which games wait and who holds which,
//!   and whose word counts; sans-I/O, time passed in (the `dispatch`
//!   crate, re-exported).
//! * [`service`] — the engine around it: results, their storage, and the
//!   driver that closes generations.
//! * [`grpc`] — the worker protocol (protocol 3's unary calls, and the
//!   stream of protocol 4 in [`session`]); [`http`] — REST and the dashboard's
//!   pages, one module a resource; [`error`] — the one
//!   error type both speak, with its HTTP status and gRPC code.
//! * [`memory`] — the memory limit (a cgroup's, or the operator's) and
//!   what it leaves for the genomes of the runs.
//! * [`threads`] — the CPU time of the coordinator's threads, each named
//!   for what it does (the close's, the store's writer's).
//! * [`serve`] — the whole service as one call on listeners it is given;
//!   [`cli`] — the command line that makes its configuration.

pub mod cli;
pub mod error;
pub mod game;
pub mod grpc;
pub mod http;
pub mod memory;
pub use dispatch::{referee, scheduler};
pub mod serve;
pub mod service;
pub mod session;
pub use ::store;
pub mod threads;
pub mod token;
