//! The standard process metrics of a Prometheus client (`process_*`), read
//! from Linux's `/proc/self`; elsewhere there are none (each is left out
//! when its file cannot be read).

use super::metrics::Exposition;

/// Clock ticks a second of `/proc/*/stat`'s times: the kernel's `USER_HZ`,
/// 100 on every Linux architecture (the userspace ABI fixes it).
const USER_HZ: f64 = 100.0;

/// Appends the process metrics that can be read.
pub(super) fn write(out: &mut Exposition) {
    let stat = std::fs::read_to_string("/proc/self/stat").ok();
    // The fields after the command (which is in parentheses and may hold
    // spaces): field 3 of proc(5) is `fields[0]`.
    let fields: Vec<&str> = stat
        .as_deref()
        .and_then(|s| s.rsplit_once(')'))
        .map(|(_, rest)| rest.split_whitespace().collect())
        .unwrap_or_default();
    let field = |n: usize| fields.get(n - 3).and_then(|v| v.parse::<f64>().ok());
    if let (Some(user), Some(system)) = (field(14), field(15)) {
        out.one(
            "process_cpu_seconds_total",
            "counter",
            "Total user and system CPU time spent in seconds.",
            (user + system) / USER_HZ,
        );
    }
    let boot = std::fs::read_to_string("/proc/stat").ok().and_then(|s| {
        s.lines()
            .find_map(|l| l.strip_prefix("btime "))
            .and_then(|v| v.trim().parse::<f64>().ok())
    });
    if let (Some(boot), Some(start)) = (boot, field(22)) {
        out.one(
            "process_start_time_seconds",
            "gauge",
            "Start time of the process since unix epoch in seconds.",
            boot + start / USER_HZ,
        );
    }
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kib = |key: &str| {
        status.lines().find_map(|l| {
            l.strip_prefix(key)?
                .trim()
                .strip_suffix("kB")?
                .trim()
                .parse::<f64>()
                .ok()
        })
    };
    if let Some(rss) = kib("VmRSS:") {
        out.one(
            "process_resident_memory_bytes",
            "gauge",
            "Resident memory size in bytes.",
            rss * 1024.0,
        );
    }
    if let Some(size) = kib("VmSize:") {
        out.one(
            "process_virtual_memory_bytes",
            "gauge",
            "Virtual memory size in bytes.",
            size * 1024.0,
        );
    }
    if let Ok(fds) = std::fs::read_dir("/proc/self/fd") {
        out.one(
            "process_open_fds",
            "gauge",
            "Number of open file descriptors.",
            fds.count() as f64,
        );
    }
    let limit = std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("Max open files"))
                .and_then(|rest| rest.split_whitespace().next())
                .and_then(|soft| soft.parse::<f64>().ok())
        });
    if let Some(limit) = limit {
        out.one(
            "process_max_fds",
            "gauge",
            "Maximum number of open file descriptors.",
            limit,
        );
    }
}
