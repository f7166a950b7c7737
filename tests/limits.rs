//! Resource limits: the largest genomes the API takes, played by a real
//! worker. Twelve genomes at the neuron limit with every weight present
//! (1,024 neurons, 895,850 weights: 3.6 MB of JSON each, within the API's
//! 4 MiB body; 9.9 MB each on the wire) make a population whose genomes
//! are 118 MB: a lease that packed them all would be seven times a gRPC
//! message (16 MiB), and one game's two genomes alone are more than one.
//! Leases are bounded by their genomes' bytes, a fetch answers as many as
//! fit, and the worker's cache is bounded: the run ends identical to
//! in-process, with the worker's peak RSS under 256 MB.

use e2e::*;
use neural::{Genome, Kind, Neuron};
use std::time::Duration;

/// The sensor's inputs with the default game (5 classes × 30 sectors).
const INPUTS: usize = 150;

/// A genome at the neuron limit, every weight present; `k` makes it one of
/// its own.
fn largest(k: usize) -> Genome {
    let n = neural::MAX_NEURONS;
    let mut neurons = vec![Neuron::INPUT; INPUTS];
    neurons.extend((INPUTS..n).map(|_| Neuron::new(Kind::Sigmoid, 1)));
    let weights: Vec<Vec<f64>> = (INPUTS..n)
        .map(|r| {
            (0..=n)
                .map(|c| if (r + c + k) % 7 == 0 { -0.5 } else { 0.5 })
                .collect()
        })
        .collect();
    Genome::new(INPUTS, 1, neurons, vec![INPUTS, INPUTS + 1], weights).expect("a valid genome")
}

#[test]
fn a_worker_plays_the_largest_genomes_the_api_takes_within_256_mb() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("limits.db");
    let log = dir.path().join("limits.log");
    let ports = Ports::new();
    // One worker, trusted at join (no second worker to check it).
    let _coordinator = start_coordinator(
        &db,
        &ports,
        &[
            "--no-default-run",
            "--local-workers",
            "0",
            "--trust-after",
            "0",
        ],
        &log,
    );
    let genomes: Vec<Genome> = (0..12).map(largest).collect();
    let mut ids = Vec::new();
    for g in &genomes {
        let json = g.to_json();
        assert!(
            json.len() < 4 * 1024 * 1024,
            "{} bytes: over the API's body limit",
            json.len()
        );
        let started = std::time::Instant::now();
        let (status, body) = http(ports.http, "POST", "/api/genomes", Some(&json)).unwrap();
        assert_eq!(status, 201, "{body}");
        eprintln!(
            "imported a genome of {} bytes in {:.1} s",
            json.len(),
            started.elapsed().as_secs_f64()
        );
        let v: serde_json::Value = serde_json::from_str(&body).unwrap();
        ids.push(v["id"].as_str().unwrap().to_string());
    }
    let wire: usize = genomes.iter().map(proto::genome_wire_bytes).sum();
    assert!(
        wire > 7 * proto::MAX_MESSAGE_BYTES,
        "{wire} bytes: the genomes are to be far more than a message"
    );
    assert!(2 * proto::genome_wire_bytes(&genomes[0]) > proto::MAX_MESSAGE_BYTES);
    let config = serde_json::json!({
        "name": "limits",
        "seed": 3,
        "population": 12,
        "generations": 1,
        "replays": false,
        "seed_genomes": ids,
        "game": {"max_ticks": 5},
        "absolute_fitness": {"every": 0},
    })
    .to_string();
    let started = std::time::Instant::now();
    let (status, body) = http(ports.http, "POST", "/api/runs", Some(&config)).unwrap();
    assert_eq!(status, 201, "{body}");
    eprintln!(
        "the run was created in {:.1} s",
        started.elapsed().as_secs_f64()
    );

    let worker = start_worker(&ports, &["--threads", "1", "--name", "limits"], &log);
    let pid = worker.child.id();
    let mut peak = 0;
    wait_for(Duration::from_secs(900), || {
        peak = peak.max(status_kib(pid, "VmHWM"));
        run_finished(ports.http, 1)
    });
    peak = peak.max(status_kib(pid, "VmHWM"));

    let config = evolution::RunConfig::parse(&config, evolution::config::Format::Json).unwrap();
    let mut reference = evolution::Run::new(config, &genomes).expect("the run starts");
    reference.run_to_end(2).expect("the run ends");
    assert_same_as_run(ports.http, 1, &reference);
    eprintln!(
        "limits: 12 genomes of {} bytes on the wire ({wire} in all); the worker's peak RSS {:.1} MB",
        proto::genome_wire_bytes(&genomes[0]),
        peak as f64 / 1024.0
    );
    assert!(
        peak < 256 * 1024,
        "the worker's peak RSS was {peak} KiB, over 256 MB"
    );
}

/// A memory cgroup limited to `bytes`, v2 or v1, whichever this machine
/// mounts; removed on drop.
struct MemoryLimit {
    dir: std::path::PathBuf,
    v2: bool,
}

impl MemoryLimit {
    fn new(name: &str, bytes: u64) -> MemoryLimit {
        let v2 = std::path::Path::new("/sys/fs/cgroup/cgroup.controllers").exists();
        let dir = if v2 {
            std::path::PathBuf::from("/sys/fs/cgroup").join(name)
        } else {
            std::path::PathBuf::from("/sys/fs/cgroup/memory").join(name)
        };
        std::fs::create_dir_all(&dir)
            .unwrap_or_else(|e| panic!("cannot make the cgroup {} (root?): {e}", dir.display()));
        let (limit, swap) = if v2 {
            ("memory.max", "memory.swap.max")
        } else {
            ("memory.limit_in_bytes", "memory.memsw.limit_in_bytes")
        };
        std::fs::write(dir.join(limit), bytes.to_string()).unwrap();
        // No swap to escape to, where the kernel lets us say so.
        let _ = std::fs::write(
            dir.join(swap),
            if v2 { "0".into() } else { bytes.to_string() },
        );
        MemoryLimit { dir, v2 }
    }

    fn add(&self, pid: u32) {
        std::fs::write(self.dir.join("cgroup.procs"), pid.to_string()).unwrap();
    }

    /// The most memory charged to the group, if the kernel says.
    fn peak(&self) -> Option<u64> {
        let file = if self.v2 {
            "memory.peak"
        } else {
            "memory.max_usage_in_bytes"
        };
        std::fs::read_to_string(self.dir.join(file))
            .ok()
            .and_then(|s| s.trim().parse().ok())
    }

    /// Times the limit was hit (v2: `max` events; v1: `failcnt`).
    fn hits(&self) -> u64 {
        if self.v2 {
            std::fs::read_to_string(self.dir.join("memory.events"))
                .unwrap_or_default()
                .lines()
                .find_map(|l| l.strip_prefix("max "))
                .and_then(|v| v.trim().parse().ok())
                .unwrap_or(0)
        } else {
            std::fs::read_to_string(self.dir.join("memory.failcnt"))
                .ok()
                .and_then(|s| s.trim().parse().ok())
                .unwrap_or(0)
        }
    }
}

impl Drop for MemoryLimit {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir(&self.dir);
    }
}

#[test]
#[ignore = "needs root (a memory cgroup); run with --ignored"]
fn the_coordinator_runs_a_population_of_1000_within_256_mb() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("cgroup.db");
    let log = dir.path().join("cgroup.log");
    let ports = Ports::new();
    let mut coordinator = start_coordinator(
        &db,
        &ports,
        &["--no-default-run", "--local-workers", "0"],
        &log,
    );
    let limit = MemoryLimit::new(&format!("evoctf-limits-{}", std::process::id()), 256 << 20);
    limit.add(coordinator.child.id());
    let config = r#"{"name": "thousand", "seed": 8, "population": 1000, "generations": 3,
        "replays": false, "game": {"max_ticks": 20}, "absolute_fitness": {"every": 0}}"#;
    let (status, body) = http(ports.http, "POST", "/api/runs", Some(config)).unwrap();
    assert_eq!(status, 201, "{body}");
    let _workers: Vec<Proc> = (0..2)
        .map(|i| {
            start_worker(
                &ports,
                &["--threads", "1", "--name", &format!("w{i}")],
                &log,
            )
        })
        .collect();
    wait_for(Duration::from_secs(900), || {
        if let Ok(Some(status)) = coordinator.child.try_wait() {
            panic!(
                "the coordinator died under the limit ({status}); peak {:?} bytes",
                limit.peak()
            );
        }
        run_finished(ports.http, 1)
    });
    let peak = limit.peak().unwrap_or(0);
    eprintln!(
        "cgroup: P = 1000, 3 generations of 2,000 games; the coordinator's peak {:.1} MB of 256 (limit hit {} times)",
        peak as f64 / (1 << 20) as f64,
        limit.hits()
    );
    assert!(coordinator.child.try_wait().unwrap().is_none(), "it lives");
    coordinator.kill();
}
