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

/// A genome at the neuron limit, every weight present; `k` (below 13)
/// makes it one of its own.
fn largest(k: usize) -> Genome {
    let n = neural::MAX_NEURONS;
    let mut neurons = vec![Neuron::INPUT; INPUTS];
    neurons.extend((INPUTS..n).map(|_| Neuron::new(Kind::Sigmoid, 1)));
    let weights: Vec<Vec<f64>> = (INPUTS..n)
        .map(|r| {
            (0..=n)
                .map(|c| {
                    if (r + c + k).is_multiple_of(13) {
                        -0.5
                    } else {
                        0.5
                    }
                })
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

/// A coordinator (no default run, no local workers) moved into a memory
/// cgroup of 256 MB of its own, named for `tag`.
fn limited_coordinator(
    dir: &std::path::Path,
    tag: &str,
    ports: &Ports,
    log: &std::path::Path,
) -> (Proc, MemoryLimit) {
    let coordinator = start_coordinator(
        &dir.join(format!("{tag}.db")),
        ports,
        &["--no-default-run", "--local-workers", "0"],
        log,
    );
    let limit = MemoryLimit::new(&format!("evoctf-{tag}-{}", std::process::id()), 256 << 20);
    limit.add(coordinator.child.id());
    (coordinator, limit)
}

#[test]
#[ignore = "needs root (a memory cgroup); run with --ignored"]
fn the_coordinator_runs_a_population_of_1000_within_256_mb() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("cgroup.log");
    let ports = Ports::new();
    let (mut coordinator, limit) = limited_coordinator(dir.path(), "limits", &ports, &log);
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

/// A genome as long runs grow them: the 400th mutant of a random genome,
/// with structure changing often (`neural/tests/lineage.rs`' second
/// lineage: 232 neurons, 8,860 connections, 144 KB in memory).
fn grown() -> Genome {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let init = neural::InitConfig {
        density: 0.1,
        ..neural::InitConfig::default()
    };
    let config = neural::MutationConfig {
        add_neuron_rate: 0.3,
        delete_neuron_rate: 0.1,
        add_connection_rate: 0.3,
        remove_connection_rate: 0.02,
        pattern_rate: 0.2,
        pattern_channels: 5,
        ..neural::MutationConfig::default()
    };
    let mut genome = neural::random_genome(INPUTS, 2, &init, &mut rng).expect("a valid genome");
    for _ in 0..400 {
        genome = neural::mutate(&genome, &config, &mut rng);
    }
    genome
}

/// `POST /api/genomes`: the id of `genome`, imported.
fn import(port: u16, genome: &Genome) -> String {
    let (status, body) = http(port, "POST", "/api/genomes", Some(&genome.to_json())).unwrap();
    assert_eq!(status, 201, "{body}");
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    v["id"].as_str().unwrap().to_string()
}

/// A population of 1,000 grown genomes is 138 MiB, and a close holds two
/// generations: under 256 MB it cannot be closed. The coordinator reads
/// its cgroup's limit and keeps within it: a run whose close would not fit
/// is refused at creation, naming the limit (its seeds read only up to the
/// first that does not fit); one that grows past it is paused after the close that grew it,
/// with the reason, and is not resumed. The kernel never has to kill it.
#[test]
#[ignore = "needs root (a memory cgroup); run with --ignored"]
fn a_population_of_1000_grown_genomes_is_refused_or_paused_within_256_mb_never_killed() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("grown.log");
    let ports = Ports::new();
    let (mut coordinator, limit) = limited_coordinator(dir.path(), "grown", &ports, &log);

    // Eight genomes at the neuron limit hold 109 MiB: their close, 218 MiB,
    // is more than the 192 MiB the limit leaves for genomes (seven, 191
    // MiB, would fit).
    let mut largest_ids: Vec<String> = (0..8).map(|k| import(ports.http, &largest(k))).collect();
    // A ninth names no genome: reading stops before it, at the eighth
    // (else the answer would be "no genome").
    largest_ids.push("0".repeat(64));
    let seeded = |name: &str, seeds: &[String]| {
        serde_json::json!({
            "name": name, "seed": 5, "population": 1000, "generations": 5,
            "replays": false, "seed_genomes": seeds,
            "game": {"max_ticks": 20}, "absolute_fitness": {"every": 0},
        })
        .to_string()
    };
    let (status, body) = http(
        ports.http,
        "POST",
        "/api/runs",
        Some(&seeded("largest", &largest_ids)),
    )
    .unwrap();
    assert_eq!(status, 400, "{body}");
    for part in [
        "population: a close of this run would hold",
        "256.0 MiB (the memory cgroup's memory.",
        "less 64.0 MiB kept for the coordinator",
    ] {
        assert!(body.contains(part), "{part:?} not in {body}");
    }
    let (_, runs) = http(ports.http, "GET", "/api/runs", None).unwrap();
    assert!(runs.contains("\"total\":0"), "nothing stored: {runs}");

    // One grown genome in every place is held once (144 KB): the run is
    // created. Its first close breeds 500 mutants of it (70 MiB), and a
    // close of that generation fits; the second close's generation holds
    // about 720 distinct genomes (over 100 MiB), whose close would not.
    let grown_id = import(ports.http, &grown());
    let seeds = vec![grown_id; 1000];
    let (status, body) = http(
        ports.http,
        "POST",
        "/api/runs",
        Some(&seeded("grown", &seeds)),
    )
    .unwrap();
    assert_eq!(status, 201, "{body}");
    let run: serde_json::Value = serde_json::from_str(&body).unwrap();
    let run = run["id"].as_i64().unwrap();
    let _workers: Vec<Proc> = (0..2)
        .map(|i| {
            start_worker(
                &ports,
                &["--threads", "1", "--name", &format!("g{i}")],
                &log,
            )
        })
        .collect();
    let mut view = serde_json::Value::Null;
    wait_for(Duration::from_secs(900), || {
        if let Ok(Some(status)) = coordinator.child.try_wait() {
            panic!(
                "the coordinator died under the limit ({status}); peak {:?} bytes",
                limit.peak()
            );
        }
        // (A request may time out while a close of 1,000 genomes keeps
        // the debug build's one async thread busy.)
        let Ok((200, body)) = http(ports.http, "GET", &format!("/api/runs/{run}"), None) else {
            return false;
        };
        view = serde_json::from_str(&body).unwrap();
        assert_ne!(view["status"], "finished", "never paused: {view}");
        view["status"] == "paused"
    });
    assert_eq!(view["generations_done"], 2, "{}", view["error"]);
    let reason = view["error"].as_str().unwrap();
    assert!(
        reason.starts_with(&format!("paused: a close of run {run} would hold"))
            && reason.contains("the memory cgroup's memory."),
        "{reason}"
    );
    let (status, body) =
        http(ports.http, "POST", &format!("/api/runs/{run}/resume"), None).unwrap();
    assert_eq!(status, 409, "{body}");
    assert!(body.contains(&format!("run {run} stays paused")), "{body}");
    let (_, metrics) = http(ports.http, "GET", "/metrics", None).unwrap();
    let held: f64 = metrics
        .lines()
        .find_map(|l| l.strip_prefix("evoctf_genome_bytes "))
        .and_then(|v| v.parse().ok())
        .unwrap();
    assert!(held > 100e6, "{held} bytes held after the close");
    assert!(metrics.contains(&format!("evoctf_memory_limit_bytes {}", 256u64 << 20)));
    let peak = limit.peak().unwrap_or(0);
    eprintln!(
        "cgroup: 1,000 grown genomes ({:.1} MiB held after the second close); the coordinator's peak {:.1} MiB of 256 (limit hit {} times); {reason}",
        held / f64::from(1 << 20),
        peak as f64 / (1 << 20) as f64,
        limit.hits()
    );
    assert!(coordinator.child.try_wait().unwrap().is_none(), "it lives");
    coordinator.kill();
}
