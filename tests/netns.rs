//! Network faults between real hosts: the coordinator and two workers each
//! in their own network namespace, joined by veth links. One worker's link
//! is cut in the middle of its leases and restored later; the lease must
//! expire, the other worker must carry on, the cut worker must come back,
//! and the run must end exactly as an undisturbed run does.
//!
//! Needs root and `ip` (iproute2), so it is ignored by a plain `cargo test`
//! and run by CI (as root) with `--ignored` (README); run that way without
//! them it fails, naming what is missing — it never passes without having
//! cut a link.
//!
//! All traffic stays inside namespaces this test creates (addresses
//! 10.77.0.0/16 exist only on its veth links) and the loopback interface.

use e2e::*;
use std::process::Command;
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
name = "netns"
seed = 23
population = 6
generations = 200

[game]
max_ticks = 150
"#;

const TOKEN: &str = "netns-token";

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The three namespaces and their links; removed on drop.
struct Net {
    coordinator: String,
    workers: [String; 2],
    /// The worker-side end of each worker's link (in that worker's namespace).
    worker_links: [String; 2],
    root_link: String,
}

impl Net {
    fn create() -> Result<Net, String> {
        let id = std::process::id() % 100_000;
        let net = Net {
            coordinator: format!("evoc{id}"),
            workers: [format!("evow1-{id}"), format!("evow2-{id}")],
            worker_links: [format!("w1e{id}"), format!("w2e{id}")],
            root_link: format!("rte{id}"),
        };
        net.remove();
        let c = net.coordinator.as_str();
        ip(&["netns", "add", c])?;
        ip(&["-n", c, "link", "set", "lo", "up"])?;
        // The test (root namespace) reaches the coordinator's HTTP on 10.77.0.2.
        let peer = format!("rtc{id}");
        ip(&[
            "link",
            "add",
            &net.root_link,
            "type",
            "veth",
            "peer",
            "name",
            &peer,
        ])?;
        ip(&["link", "set", &peer, "netns", c])?;
        ip(&["addr", "add", "10.77.0.1/24", "dev", &net.root_link])?;
        ip(&["link", "set", &net.root_link, "up"])?;
        ip(&["-n", c, "addr", "add", "10.77.0.2/24", "dev", &peer])?;
        ip(&["-n", c, "link", "set", &peer, "up"])?;
        for (i, ns) in net.workers.iter().enumerate() {
            let n = i + 1;
            ip(&["netns", "add", ns])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
            let c_end = format!("w{n}c{id}");
            let w_end = &net.worker_links[i];
            ip(&["link", "add", &c_end, "type", "veth", "peer", "name", w_end])?;
            ip(&["link", "set", &c_end, "netns", c])?;
            ip(&["link", "set", w_end, "netns", ns])?;
            ip(&[
                "-n",
                c,
                "addr",
                "add",
                &format!("10.77.{n}.1/24"),
                "dev",
                &c_end,
            ])?;
            ip(&["-n", c, "link", "set", &c_end, "up"])?;
            ip(&[
                "-n",
                ns,
                "addr",
                "add",
                &format!("10.77.{n}.2/24"),
                "dev",
                w_end,
            ])?;
            ip(&["-n", ns, "link", "set", w_end, "up"])?;
        }
        Ok(net)
    }

    fn set_worker_link(&self, i: usize, up: bool) {
        ip(&[
            "-n",
            &self.workers[i],
            "link",
            "set",
            &self.worker_links[i],
            if up { "up" } else { "down" },
        ])
        .expect("link state changes");
    }

    /// Whether worker `i`'s link has a carrier at the coordinator's end
    /// (a veth has none while its other end is down): the kernel's word
    /// that nothing can arrive over it.
    fn coordinator_end_has_carrier(&self, i: usize) -> bool {
        let id = std::process::id() % 100_000;
        let out = Command::new("ip")
            .args(["-n", &self.coordinator, "-j", "link", "show", "dev"])
            .arg(format!("w{}c{id}", i + 1))
            .output()
            .expect("ip runs");
        let links: serde_json::Value =
            serde_json::from_slice(&out.stdout).expect("ip -j prints JSON");
        let flags = links[0]["flags"].as_array().expect("a link has flags");
        !flags.iter().any(|f| f == "NO-CARRIER") && links[0]["operstate"] == "UP"
    }

    fn remove(&self) {
        let _ = ip(&["link", "del", &self.root_link]);
        for ns in self.workers.iter().chain([&self.coordinator]) {
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        self.remove();
    }
}

fn finished(addr: &str) -> bool {
    http_to(addr, "GET", "/api/runs/1", None)
        .ok()
        .and_then(|(_, b)| serde_json::from_str::<serde_json::Value>(&b).ok())
        .is_some_and(|v| v["status"] == "finished")
}

fn done(addr: &str) -> u64 {
    http_to(addr, "GET", "/api/runs/1", None)
        .ok()
        .and_then(|(_, b)| serde_json::from_str::<serde_json::Value>(&b).ok())
        .and_then(|v| v["generations_done"].as_u64())
        .unwrap_or(0)
}

/// Results accepted from workers named `name`.
fn games_of(addr: &str, name: &str) -> i64 {
    http_to(addr, "GET", "/api/workers", None)
        .ok()
        .and_then(|(_, b)| serde_json::from_str::<serde_json::Value>(&b).ok())
        .map(|v| {
            v["items"]
                .as_array()
                .map(|ws| {
                    ws.iter()
                        .filter(|w| w["name"] == name)
                        .filter_map(|w| w["games"].as_i64())
                        .sum()
                })
                .unwrap_or(0)
        })
        .unwrap_or(0)
}

/// The value of a metric of the coordinator's `/metrics`.
fn metric(addr: &str, name: &str) -> Option<f64> {
    let (_, body) = http_to(addr, "GET", "/metrics", None).ok()?;
    body.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
}

fn wait(limit: Duration, what: &str, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(
            start.elapsed() < limit,
            "timed out after {limit:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
#[ignore = "needs root and iproute2 (ip netns); CI runs it as root with --ignored"]
fn a_cut_link_expires_leases_and_changes_no_result() {
    let root = Command::new("id")
        .arg("-u")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    assert_eq!(
        root,
        Some(true),
        "the netns fault test cannot run: it needs root (CI runs it as root)"
    );
    let net = Net::create().unwrap_or_else(|e| {
        panic!("the netns fault test cannot run: cannot create network namespaces ({e})")
    });
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let config = config.display().to_string();

    // The undisturbed run, on loopback, for comparison.
    let ports = Ports::new();
    let want = {
        let _c = start_coordinator(
            &dir.path().join("ref.db"),
            &ports,
            &["--run-config", &config, "--local-workers", "2"],
            &dir.path().join("ref.log"),
        );
        wait(Duration::from_secs(300), "the reference run", || {
            finished(&format!("127.0.0.1:{}", ports.http))
        });
        results(ports.http, 1)
    };

    // The same run across the namespaces.
    let http = "10.77.0.2:8080";
    let log = dir.path().join("coordinator.log");
    let args: Vec<String> = [
        "--db",
        &dir.path().join("run.db").display().to_string(),
        "--http",
        http,
        "--grpc",
        "0.0.0.0:50051",
        "--token",
        TOKEN,
        "--local-workers",
        "0",
        "--lease-seconds",
        "2",
        "--run-config",
        &config,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let _c = spawn_in(Some(&net.coordinator), "coordinator", &args, &log);
    wait(Duration::from_secs(30), "the coordinator", || {
        http_to(http, "GET", "/healthz", None).is_ok()
    });
    // Served beyond loopback, its reads are private: from another
    // namespace, a read without a token is refused; the test reads with
    // the operator's.
    let (status, _) = http_to(http, "GET", "/api/runs", None).unwrap();
    assert_eq!(status, 401, "a read from the network without a token");
    read_with(TOKEN);
    let _workers: Vec<Proc> = (0..2)
        .map(|i| {
            let n = i + 1;
            let args: Vec<String> = [
                "--coordinator",
                &format!("http://10.77.{n}.1:50051"),
                "--token",
                TOKEN,
                "--threads",
                "1",
                "--name",
                &format!("w{n}"),
            ]
            .iter()
            .map(|s| s.to_string())
            .collect();
            spawn_in(
                Some(&net.workers[i]),
                "worker",
                &args,
                &dir.path().join(format!("w{n}.log")),
            )
        })
        .collect();

    wait(Duration::from_secs(120), "two generations", || {
        done(http) >= 2
    });
    assert!(
        games_of(http, "w1") > 0,
        "worker 1 was playing before the cut"
    );
    // Cut worker 1 off while it holds leases (workers always hold the next batch).
    net.set_worker_link(0, false);
    let cut_at = done(http);
    let log_text = || std::fs::read_to_string(&log).unwrap_or_default();
    // Worker 1's games go to worker 2: when their leases expire, or before,
    // as copies lent to an idle worker at the end of a generation.
    wait(
        Duration::from_secs(60),
        "worker 1's leases to expire or its games to be played by worker 2",
        || log_text().contains("lease expired") || done(http) >= cut_at + 2,
    );
    wait(
        Duration::from_secs(120),
        "worker 2 to carry the run",
        || done(http) >= cut_at + 2,
    );
    eprintln!(
        "cut worker 1's link at generation {cut_at}; generation {} reached without it ({})",
        done(http),
        if log_text().contains("lease expired") {
            "a lease of worker 1 expired"
        } else {
            "its games were played as copies"
        }
    );
    // Hold the run while worker 1 finds its way back, so that there is work
    // left for it when it does.
    let pause = |action: &str| {
        let (status, body) = http_with_token(
            http,
            "POST",
            &format!("/api/runs/1/{action}"),
            None,
            Some(TOKEN),
        )
        .unwrap();
        assert_eq!(status, 200, "{action}: {body}");
    };
    pause("pause");
    // Nothing can arrive over the cut link: the kernel says its
    // coordinator end has no carrier. And whatever worker 1 reported
    // before the cut is stored: the coordinator holds no result unstored.
    assert!(
        !net.coordinator_end_has_carrier(0),
        "worker 1's link is cut"
    );
    wait(
        Duration::from_secs(10),
        "every accepted result to be stored",
        || metric(http, "evoctf_results_unstored") == Some(0.0),
    );
    let w1_before = games_of(http, "w1");
    // Restore the link and resume: worker 1 (on its old connection, or a
    // new one if it gave the old up) plays again.
    net.set_worker_link(0, true);
    wait(
        Duration::from_secs(10),
        "worker 1's link to come up",
        || net.coordinator_end_has_carrier(0),
    );
    pause("resume");
    wait(Duration::from_secs(120), "worker 1 to report again", || {
        games_of(http, "w1") > w1_before || finished(http)
    });
    eprintln!(
        "link restored; worker 1 reported again ({} results) at generation {}",
        games_of(http, "w1"),
        done(http)
    );
    wait(Duration::from_secs(300), "the run to finish", || {
        finished(http)
    });
    assert!(
        games_of(http, "w1") > w1_before,
        "worker 1 never reported again after the link came back (the run ended first: make it longer)"
    );
    // Identical to the undisturbed run.
    let (status, body) = http_to(http, "GET", "/api/runs/1/generations", None).unwrap();
    assert_eq!(status, 200);
    let page: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert!(page["next"].is_null(), "one page: {page}");
    let mut got: Vec<serde_json::Value> = serde_json::from_value(page["items"].clone()).unwrap();
    for g in &mut got {
        let g = g.as_object_mut().unwrap();
        g.remove("duration_ms");
        g.remove("finished_at");
    }
    let (_, champion) = http_to(http, "GET", "/api/runs/1/champion", None).unwrap();
    assert_eq!((got, champion), want, "coordinator log:\n{}", log_text());
}
