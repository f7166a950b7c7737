//! The memory the coordinator may use, and how much of it its genomes may
//! hold (docs/RELIABILITY.md, "Resource limits").
//!
//! What grows with a run is its genomes: the population, its hall of fame
//! and its ancestor, and at a generation's close the next generation bred
//! from them beside them. A coordinator under a memory limit (a cgroup's,
//! or `--memory-limit`) refuses a run whose close would not fit, and pauses
//! one that grows past it, naming the limit, rather than being killed by
//! the kernel mid-close.

use std::path::Path;

/// Kept for the coordinator itself (its code, the store's page caches,
/// requests, leases in flight) beside its genomes.
pub const RESERVE: u64 = 64 << 20;

/// Kept for each worker's stream open (protocol 4) beside the genomes: its
/// connection's buffers (HTTP/2 windows, TLS) and its session's queues and
/// copy of the worker's genome cache. The coordinator's resident memory
/// grows by about 50–60 KiB a connection in the capacity bench (68.7 MB
/// at 64 connections, 128.8 at 1,024, 261.2 at 4,096: docs/BENCHMARKS.md),
/// rounded up.
pub const SESSION_BYTES: u64 = 64 << 10;

/// Where the limit comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Limit {
    /// `--memory-limit`.
    Bytes(u64),
    /// The process's memory cgroup (v2 `memory.max`, v1
    /// `memory.limit_in_bytes`, the least of its own and its ancestors'),
    /// read at every look: a limit raised while the coordinator runs
    /// counts at once.
    Cgroup,
}

impl Limit {
    /// The limit now, and what it is; `None` if there is none.
    pub fn read(&self) -> Option<(u64, String)> {
        match self {
            Limit::Bytes(b) => Some((*b, "--memory-limit".into())),
            Limit::Cgroup => {
                cgroup_limit(Path::new("/proc/self/cgroup"), Path::new("/sys/fs/cgroup"))
                    .map(|(b, file)| (b, format!("the memory cgroup's {file}")))
            }
        }
    }
}

/// What the coordinator's genomes may hold.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Budget {
    pub limit: Limit,
    /// Kept for the rest of the process: [`RESERVE`] and the local
    /// workers' caches of networks.
    pub reserve: u64,
    /// The local workers it was made for (named in its reasons).
    pub local_workers: usize,
}

impl Budget {
    /// A budget under `limit` for a coordinator with `local_workers` local
    /// workers, each caching up to `cache` bytes of networks.
    pub fn new(limit: Limit, local_workers: usize, cache: u64) -> Budget {
        Budget {
            limit,
            reserve: RESERVE + local_workers as u64 * cache,
            local_workers,
        }
    }

    /// The bytes genomes may hold now, with the limit and where it comes
    /// from; `None` without a limit.
    pub fn for_genomes(&self) -> Option<(u64, u64, String)> {
        let (limit, source) = self.limit.read()?;
        Some((limit.saturating_sub(self.reserve), limit, source))
    }

    /// Whether genomes of `need` bytes fit; the reason if not, naming the
    /// limit and what it leaves for genomes.
    pub fn check(&self, need: u64) -> Result<(), String> {
        let Some((budget, limit, source)) = self.for_genomes() else {
            return Ok(());
        };
        self.check_against(need, budget, limit, &source, 0)
    }

    /// [`Budget::check`] against a limit read already (`budget` of it
    /// left for genomes).
    pub fn check_against(
        &self,
        need: u64,
        budget: u64,
        limit: u64,
        source: &str,
        streams: usize,
    ) -> Result<(), String> {
        if need <= budget {
            return Ok(());
        }
        let workers = match self.local_workers {
            0 => String::new(),
            1 => " and its local worker's cache of networks".to_string(),
            n => format!(" and its {n} local workers' caches of networks"),
        };
        let streams = match streams {
            0 => String::new(),
            n => format!(
                ", less {} for the {n} workers' streams open",
                mb(n as u64 * SESSION_BYTES)
            ),
        };
        Err(format!(
            "that is more than the {} the memory limit leaves for genomes: {} ({source}) less {} kept for the coordinator{workers}{streams}",
            mb(budget),
            mb(limit),
            mb(self.reserve)
        ))
    }
}

/// Bytes in mebibytes, for people (the unit limits are set in).
pub fn mb(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / f64::from(1 << 20))
}

/// The least memory limit of the cgroup `proc_cgroup` names (the format of
/// `/proc/self/cgroup`) and of its ancestors, under `root` (where the
/// cgroup file systems are mounted), with the file it was read from.
/// `None` if there is none, or it cannot be read.
pub fn cgroup_limit(proc_cgroup: &Path, root: &Path) -> Option<(u64, &'static str)> {
    let text = std::fs::read_to_string(proc_cgroup).ok()?;
    let mut least: Option<(u64, &'static str)> = None;
    let mut take = |found: Option<(u64, &'static str)>| {
        if let Some((b, f)) = found
            && least.is_none_or(|(l, _)| b < l)
        {
            least = Some((b, f));
        }
    };
    for line in text.lines() {
        // `hierarchy-id:controllers:path`; v2 is `0::path`.
        let mut parts = line.splitn(3, ':');
        let (Some(_), Some(controllers), Some(path)) = (parts.next(), parts.next(), parts.next())
        else {
            continue;
        };
        if controllers.is_empty() {
            take(walk(&root.to_path_buf(), path, "memory.max"));
        } else if controllers.split(',').any(|c| c == "memory") {
            take(walk(&root.join("memory"), path, "memory.limit_in_bytes"));
        }
    }
    least
}

/// The least limit in `file` of the cgroup at `path` under `mount` and of
/// its ancestors up to `mount` itself.
fn walk(mount: &std::path::PathBuf, path: &str, file: &'static str) -> Option<(u64, &'static str)> {
    let mut dir = mount.join(path.trim_start_matches('/'));
    let mut least: Option<u64> = None;
    loop {
        if let Ok(text) = std::fs::read_to_string(dir.join(file)) {
            // "max" (v2) is none; v1 writes none as a huge number.
            if let Ok(b) = text.trim().parse::<u64>()
                && b < (1 << 62)
            {
                least = Some(least.map_or(b, |l| l.min(b)));
            }
        }
        if dir == *mount || !dir.pop() || !dir.starts_with(mount) {
            break;
        }
    }
    least.map(|b| (b, file))
}

/// A size as a user writes it: bytes, or a number with `K`, `M`, `G` or
/// `T`, with or without `B` or `iB` after it; all are powers of 1024, as
/// Docker and systemd read them.
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let shift = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 0,
        "k" | "kb" | "kib" => 10,
        "m" | "mb" | "mib" => 20,
        "g" | "gb" | "gib" => 30,
        "t" | "tb" | "tib" => 40,
        other => {
            return Err(format!(
                "{text:?}: unknown unit {other:?} (bytes, or K, M, G or T)"
            ));
        }
    };
    let value: f64 = number
        .parse()
        .map_err(|_| format!("{text:?} is not a size (say 256M or 1G)"))?;
    let bytes = value * (1u64 << shift) as f64;
    if !(1.0..=u64::MAX as f64 / 2.0).contains(&bytes) {
        return Err(format!("{text:?} is out of range"));
    }
    Ok(bytes as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_as_a_user_writes_them() {
        assert_eq!(parse_size("268435456"), Ok(256 << 20));
        assert_eq!(parse_size("256M"), Ok(256 << 20));
        assert_eq!(parse_size("256MiB"), Ok(256 << 20));
        assert_eq!(parse_size(" 1.5g "), Ok(3 << 29));
        assert_eq!(parse_size("64k"), Ok(64 << 10));
        assert!(
            parse_size("256Q")
                .unwrap_err()
                .contains("unknown unit \"q\"")
        );
        assert!(
            parse_size("lots")
                .unwrap_err()
                .contains("unknown unit \"lots\"")
        );
        assert!(parse_size("1.2.3M").unwrap_err().contains("not a size"));
        assert!(parse_size("G").unwrap_err().contains("not a size"));
        assert!(parse_size("0").unwrap_err().contains("out of range"));
        assert!(parse_size("").is_err());
    }

    fn cgroups(files: &[(&str, &str)], proc: &str) -> Option<(u64, &'static str)> {
        let dir = tempfile::tempdir().unwrap();
        for (path, text) in files {
            let p = dir.path().join("fs").join(path);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, text).unwrap();
        }
        std::fs::create_dir_all(dir.path().join("fs")).unwrap();
        std::fs::write(dir.path().join("cgroup"), proc).unwrap();
        cgroup_limit(&dir.path().join("cgroup"), &dir.path().join("fs"))
    }

    #[test]
    fn a_cgroup_v2_limit_is_the_least_of_its_own_and_its_ancestors() {
        let files = [
            ("memory.max", "max\n"),
            ("a/memory.max", "1073741824\n"),
            ("a/b/memory.max", "max\n"),
        ];
        assert_eq!(cgroups(&files, "0::/a/b\n"), Some((1 << 30, "memory.max")));
        let files = [("a/memory.max", "max\n"), ("a/b/memory.max", "268435456\n")];
        assert_eq!(
            cgroups(&files, "0::/a/b\n"),
            Some((256 << 20, "memory.max"))
        );
        // No limit anywhere, or a cgroup at the root (a container's own
        // namespace).
        assert_eq!(cgroups(&[("a/memory.max", "max\n")], "0::/a\n"), None);
        assert_eq!(
            cgroups(&[("memory.max", "536870912\n")], "0::/\n"),
            Some((512 << 20, "memory.max"))
        );
    }

    #[test]
    fn a_cgroup_v1_limit_is_read_from_the_memory_controller() {
        let files = [
            ("memory/memory.limit_in_bytes", "9223372036854771712\n"),
            ("memory/x/memory.limit_in_bytes", "268435456\n"),
            ("cpu/x/cpu.shares", "1024\n"),
        ];
        let proc = "12:cpu,cpuacct:/x\n4:memory:/x\n1:name=systemd:/x\n";
        assert_eq!(
            cgroups(&files, proc),
            Some((256 << 20, "memory.limit_in_bytes"))
        );
        // Unlimited (v1 writes a huge number).
        let files = [("memory/x/memory.limit_in_bytes", "9223372036854771712\n")];
        assert_eq!(cgroups(&files, "4:memory:/x\n"), None);
    }

    #[test]
    fn a_budget_names_the_limit_and_what_it_keeps() {
        let budget = Budget::new(Limit::Bytes(256 << 20), 2, 64 << 20);
        assert_eq!(budget.reserve, 192 << 20);
        assert_eq!(budget.check(64 << 20), Ok(()));
        let why = budget.check((64 << 20) + 1).unwrap_err();
        assert_eq!(
            why,
            "that is more than the 64.0 MiB the memory limit leaves for genomes: 256.0 MiB (--memory-limit) less 192.0 MiB kept for the coordinator and its 2 local workers' caches of networks"
        );
        // None kept beyond the limit: nothing fits.
        let tight = Budget::new(Limit::Bytes(32 << 20), 0, 64 << 20);
        assert!(tight.check(1).is_err());
        assert_eq!(tight.for_genomes().unwrap().0, 0);
    }
}
