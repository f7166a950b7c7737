//! The worker side of evoctf's protocol, as a library: the `worker` binary
//! runs it, and the coordinator runs it for its local workers (through the
//! same gRPC path).

pub mod client;
pub mod games;
pub mod metrics;
pub mod stream;
