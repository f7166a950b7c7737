//! evoctf's dashboard: pages, charts and drawings rendered from plain data.
//! No database, no HTTP in here — the coordinator hands this crate values
//! and serves what it returns.

pub mod charts;
pub mod draw;
pub mod pages;
pub mod results;
