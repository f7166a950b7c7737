//! The CPU time of the coordinator's own threads, read from Linux's
//! `/proc/self/task/*/schedstat` (nanoseconds on the CPU, the scheduler's
//! own count); elsewhere there is none (`None`, and the metrics built on it
//! are left out).
//!
//! The threads that do one thing each are named for it, so that their time
//! can be told apart: [`CLOSE`] (the generations' closes,
//! `service::closer`), [`WRITER`] (every write to the database: the store's
//! one writer connection) and the readers (`store`'s read connections).

use std::time::Duration;

/// The thread that closes generations.
pub const CLOSE: &str = "evoctf-close";

/// The thread of the store's writer connection (`store::WRITER_THREAD`).
pub const WRITER: &str = store::WRITER_THREAD;

/// The CPU time of the calling thread.
pub fn this_thread() -> Option<Duration> {
    schedstat("/proc/thread-self/schedstat")
}

/// The CPU time of thread `tid` of this process.
pub fn of(tid: u32) -> Option<Duration> {
    schedstat(&format!("/proc/self/task/{tid}/schedstat"))
}

/// The id of the calling thread (`/proc/thread-self` names it).
pub fn this_id() -> Option<u32> {
    let link = std::fs::read_link("/proc/thread-self").ok()?;
    link.file_name()?.to_str()?.parse().ok()
}

/// The CPU time of every thread of this process, summed by name (the
/// kernel's `comm`, with a trailing number dropped: a pool's threads are
/// one line), sorted by name.
pub fn by_name() -> Vec<(String, Duration)> {
    let mut out: std::collections::BTreeMap<String, Duration> = Default::default();
    for (name, cpu) in threads() {
        *out.entry(name).or_default() += cpu;
    }
    out.into_iter().collect()
}

/// The CPU time of the threads named `name` (summed; `None` if there is
/// none, or no `/proc`).
pub fn named(name: &str) -> Option<Duration> {
    threads()
        .into_iter()
        .filter(|(n, _)| n == name)
        .map(|(_, cpu)| cpu)
        .reduce(|a, b| a + b)
}

/// Every thread of this process: its name (trailing number dropped) and
/// CPU time.
fn threads() -> Vec<(String, Duration)> {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    tasks
        .filter_map(|t| {
            let t = t.ok()?;
            let tid: u32 = t.file_name().to_str()?.parse().ok()?;
            let comm = std::fs::read_to_string(t.path().join("comm")).ok()?;
            let cpu = of(tid)?;
            Some((pool_name(comm.trim_end()), cpu))
        })
        .collect()
}

/// A thread's name without the number a pool gives each of its threads
/// (`evoctf-read-3` is `evoctf-read`).
fn pool_name(comm: &str) -> String {
    let base = comm.trim_end_matches(|c: char| c.is_ascii_digit());
    let base = base.strip_suffix('-').unwrap_or(base);
    if base.is_empty() { comm } else { base }.to_string()
}

/// The first field of a `schedstat` file: nanoseconds on the CPU.
fn schedstat(path: &str) -> Option<Duration> {
    let text = std::fs::read_to_string(path).ok()?;
    let ns: u64 = text.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pools_threads_are_one_name() {
        assert_eq!(pool_name("evoctf-read-3"), "evoctf-read");
        assert_eq!(pool_name("evoctf-writer"), "evoctf-writer");
        assert_eq!(pool_name("tokio-runtime-w"), "tokio-runtime-w");
        assert_eq!(pool_name("42"), "42");
    }

    #[test]
    fn a_thread_that_works_is_counted_on_linux() {
        let Some(before) = this_thread() else {
            // No /proc: nothing to count.
            return;
        };
        let mut x = 0_u64;
        let started = std::time::Instant::now();
        while started.elapsed() < Duration::from_millis(30) {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        let after = this_thread().expect("read once, read again");
        assert!(after > before, "{after:?} after {before:?}");
        let id = this_id().expect("the calling thread's id");
        assert!(of(id).expect("its time by id") >= after);
        assert!(!by_name().is_empty());
    }
}
