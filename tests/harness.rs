//! Helpers for the end-to-end tests: build and start the real binaries,
//! talk HTTP to the coordinator, wait for runs.

pub mod otlp;

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The directory holding the `coordinator` and `worker` binaries, built
/// once per test process (debug profile) so the tests run what the tree says.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| build(false))
}

/// Builds `coordinator`, `worker` and `powercut` (the power-loss tests'
/// file system), release or debug, and returns where.
pub fn build(release: bool) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut args = vec![
        "build",
        "-q",
        "-p",
        "coordinator",
        "-p",
        "worker",
        "-p",
        "powercut",
    ];
    if release {
        // The benches' own profile (it is release's): the binaries and the
        // bench that starts them share their dependencies' builds, where
        // `--release` and `cargo bench` would build them over each other
        // in turn.
        args.extend(["--profile", "bench"]);
    }
    let status = Command::new(cargo)
        .args(&args)
        .current_dir(&root)
        .status()
        .expect("cargo build runs");
    assert!(status.success(), "building the binaries failed");
    let target =
        std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root.join("target"), PathBuf::from);
    target.join(if release { "release" } else { "debug" })
}

static RELEASE: OnceLock<bool> = OnceLock::new();

/// Use release binaries in this process (benchmarks).
pub fn use_release() {
    let _ = RELEASE.set(true);
}

fn binary(name: &str) -> PathBuf {
    // A path names a binary of another tree (a benchmark's A/B).
    if name.contains('/') {
        return PathBuf::from(name);
    }
    if RELEASE.get().copied().unwrap_or(false) {
        static DIR: OnceLock<PathBuf> = OnceLock::new();
        DIR.get_or_init(|| build(true)).join(name)
    } else {
        bin_dir().join(name)
    }
}

/// A free TCP port on the loopback interface, never the same twice in one
/// test process (the OS may hand a just-released port out again, and two
/// tests starting coordinators at once must not collide).
pub fn free_port() -> u16 {
    static GIVEN: std::sync::Mutex<Vec<u16>> = std::sync::Mutex::new(Vec::new());
    loop {
        let port = TcpListener::bind("127.0.0.1:0")
            .expect("bind")
            .local_addr()
            .expect("addr")
            .port();
        let mut given = GIVEN.lock().unwrap_or_else(|e| e.into_inner());
        if !given.contains(&port) {
            given.push(port);
            return port;
        }
    }
}

/// A process killed when dropped.
#[derive(Debug)]
pub struct Proc {
    pub child: Child,
    pub name: String,
}

impl Proc {
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// SIGTERM, then wait up to `limit` for a clean exit; returns its code.
    pub fn terminate(&mut self, limit: Duration) -> Option<i32> {
        let _ = Command::new("kill")
            .arg("-TERM")
            .arg(self.child.id().to_string())
            .status();
        let start = Instant::now();
        while start.elapsed() < limit {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        self.kill();
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Starts a binary with its logs in `log`.
pub fn spawn(binary: &str, args: &[String], log: &Path) -> Proc {
    spawn_in(None, binary, args, log)
}

/// Starts a binary, inside network namespace `netns` if given (`ip netns
/// exec`), with its logs in `log`.
pub fn spawn_in(netns: Option<&str>, binary: &str, args: &[String], log: &Path) -> Proc {
    spawn_with(netns, binary, args, &[], log)
}

/// Starts a binary as [`spawn_in`] does, with `env` added to its
/// environment.
pub fn spawn_with(
    netns: Option<&str>,
    binary: &str,
    args: &[String],
    env: &[(&str, &str)],
    log: &Path,
) -> Proc {
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .expect("log file");
    let mut command = match netns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns]).arg(self::binary(binary));
            c
        }
        None => Command::new(self::binary(binary)),
    };
    let child = command
        .args(args)
        // EVOCTF_TEST_LOG sets the binaries' filter (e.g. `info,sqlx=debug`
        // logs every statement with its time, for a profile).
        .env(
            "RUST_LOG",
            std::env::var("EVOCTF_TEST_LOG").unwrap_or_else(|_| "info,sqlx=warn".into()),
        )
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .stderr(file)
        .spawn()
        .expect("binary starts");
    Proc {
        child,
        name: binary.into(),
    }
}

/// A coordinator's addresses.
#[derive(Clone, Debug)]
pub struct Ports {
    pub http: u16,
    pub grpc: u16,
}

impl Ports {
    pub fn new() -> Ports {
        Ports {
            http: free_port(),
            grpc: free_port(),
        }
    }

    pub fn grpc_url(&self) -> String {
        format!("http://127.0.0.1:{}", self.grpc)
    }
}

impl Default for Ports {
    fn default() -> Self {
        Ports::new()
    }
}

pub fn start_coordinator(db: &Path, ports: &Ports, extra: &[&str], log: &Path) -> Proc {
    start_coordinator_with(db, ports, extra, &[], log)
}

/// [`start_coordinator`] with `env` added to the coordinator's environment.
pub fn start_coordinator_with(
    db: &Path,
    ports: &Ports,
    extra: &[&str],
    env: &[(&str, &str)],
    log: &Path,
) -> Proc {
    start_coordinator_binary("coordinator", db, ports, extra, env, log)
}

/// [`start_coordinator_with`] of `binary` (a path, or a name in the build's
/// directory): another tree's coordinator, for an A/B.
pub fn start_coordinator_binary(
    binary: &str,
    db: &Path,
    ports: &Ports,
    extra: &[&str],
    env: &[(&str, &str)],
    log: &Path,
) -> Proc {
    let mut args = vec![
        "--db".to_string(),
        db.display().to_string(),
        "--http".into(),
        format!("127.0.0.1:{}", ports.http),
        "--grpc".into(),
        format!("127.0.0.1:{}", ports.grpc),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut p = spawn_with(None, binary, &args, env, log);
    let start = Instant::now();
    while http_get(ports.http, "/healthz").is_err() {
        let exited = p.child.try_wait().ok().flatten();
        if exited.is_some() || start.elapsed() > Duration::from_secs(60) {
            panic!(
                "the coordinator did not come up ({}); its log:\n{}",
                exited.map_or("timed out after 60 s".to_string(), |s| format!(
                    "exited: {s}"
                )),
                std::fs::read_to_string(log).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    p
}

/// Runs the coordinator on `db` with `args` (on loopback ports of the
/// system's choosing, no local workers), which must refuse to start; what
/// it said on stderr.
pub fn coordinator_refuses(db: &Path, args: &[&str]) -> String {
    let out = Command::new(bin_dir().join("coordinator"))
        .args(["--db", &db.display().to_string()])
        .args(args)
        .args([
            "--http",
            "127.0.0.1:0",
            "--grpc",
            "127.0.0.1:0",
            "--local-workers",
            "0",
        ])
        .output()
        .expect("the coordinator runs");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        !out.status.success(),
        "the coordinator started with {args:?}: {stderr}"
    );
    stderr
}

pub fn start_worker(ports: &Ports, extra: &[&str], log: &Path) -> Proc {
    let mut args = vec!["--coordinator".to_string(), ports.grpc_url()];
    args.extend(extra.iter().map(|s| s.to_string()));
    spawn("worker", &args, log)
}

/// A minimal HTTP/1.1 request; returns (status, body).
pub fn http(
    port: u16,
    method: &str,
    path: &str,
    body: Option<&str>,
) -> std::io::Result<(u16, String)> {
    http_to(&format!("127.0.0.1:{port}"), method, path, body)
}

/// A minimal HTTP/1.1 request to `addr` (host:port); returns (status, body).
pub fn http_to(
    addr: &str,
    method: &str,
    path: &str,
    body: Option<&str>,
) -> std::io::Result<(u16, String)> {
    http_with_token(addr, method, path, body, None)
}

/// The token every request of this process sends that is given none of its
/// own ([`read_with`]).
static READ_TOKEN: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// From now on, a request of this process given no token of its own sends
/// `token`: for a coordinator whose reads are private (served beyond
/// loopback, as in a container).
pub fn read_with(token: &str) {
    let set = READ_TOKEN.get_or_init(|| token.to_string());
    assert_eq!(set, token, "one read token a test process");
}

/// [`http_to`] with `Authorization: Bearer TOKEN` when a token is given
/// (or [`read_with`] gave one).
pub fn http_with_token(
    addr: &str,
    method: &str,
    path: &str,
    body: Option<&str>,
    token: Option<&str>,
) -> std::io::Result<(u16, String)> {
    let token = token.or(READ_TOKEN.get().map(String::as_str));
    let mut s = TcpStream::connect(addr)?;
    // A large body (a genome at the neuron limit), or a run seeded with
    // such genomes, takes a debug build longer to read and store.
    let limit = if body.map_or(0, str::len) > 1 << 20 || method != "GET" {
        300
    } else {
        10
    };
    s.set_read_timeout(Some(Duration::from_secs(limit)))?;
    let body = body.unwrap_or("");
    let auth = token.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n{auth}Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )?;
    let mut response = String::new();
    s.read_to_string(&mut response)?;
    let status = response
        .get(9..12)
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| std::io::Error::other("no status line"))?;
    let body = response
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    // Bodies may be chunked: undo it.
    Ok((status, dechunk(&body)))
}

fn dechunk(body: &str) -> String {
    let mut out = String::new();
    let mut rest = body;
    loop {
        let Some((size, tail)) = rest.split_once("\r\n") else {
            return body.to_string();
        };
        let Ok(n) = usize::from_str_radix(size.trim(), 16) else {
            return body.to_string();
        };
        if n == 0 {
            return out;
        }
        if tail.len() < n {
            return body.to_string();
        }
        out.push_str(&tail[..n]);
        rest = tail[n..].trim_start_matches("\r\n");
    }
}

/// GET `path` as raw bytes (for binary bodies, sent with a length, not
/// chunked): (status, content type, body).
pub fn http_get_bytes(port: u16, path: &str) -> std::io::Result<(u16, String, Vec<u8>)> {
    let mut s = TcpStream::connect(("127.0.0.1", port))?;
    s.set_read_timeout(Some(Duration::from_secs(10)))?;
    let auth = READ_TOKEN
        .get()
        .map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n{auth}\r\n"
    )?;
    let mut response = Vec::new();
    s.read_to_end(&mut response)?;
    let split = response
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or_else(|| std::io::Error::other("no end of headers"))?;
    let head = String::from_utf8_lossy(&response[..split]).to_string();
    let status = head
        .get(9..12)
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| std::io::Error::other("no status line"))?;
    let kind = head
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case("content-type")
                .then(|| v.trim().to_string())
        })
        .unwrap_or_default();
    Ok((status, kind, response[split + 4..].to_vec()))
}

pub fn http_get(port: u16, path: &str) -> std::io::Result<String> {
    let (status, body) = http(port, "GET", path, None)?;
    if status == 200 {
        Ok(body)
    } else {
        Err(std::io::Error::other(format!(
            "GET {path}: {status} {body}"
        )))
    }
}

pub fn json(port: u16, path: &str) -> serde_json::Value {
    serde_json::from_str(&http_get(port, path).expect("GET succeeds")).expect("JSON")
}

/// Every item of a list of the coordinator's API at `port` (`{items, total,
/// next}`), its pages followed to the end; the total checked.
pub fn items(port: u16, path: &str) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    let mut next = Some(path.to_string());
    let mut total = None;
    while let Some(path) = next {
        let page = json(port, &path);
        out.extend(
            page["items"]
                .as_array()
                .expect("a list's items")
                .iter()
                .cloned(),
        );
        total = page["total"].as_u64();
        next = page["next"].as_str().map(String::from);
    }
    assert_eq!(
        Some(out.len() as u64),
        total,
        "the items of {path} add up to its total"
    );
    out
}

pub fn wait_for(limit: Duration, ready: impl FnMut() -> bool) {
    wait_for_or(limit, ready, String::new);
}

/// [`wait_for`], saying what `explain` finds when it times out (the state
/// a failure in CI leaves no other trace of).
pub fn wait_for_or(
    limit: Duration,
    mut ready: impl FnMut() -> bool,
    explain: impl FnOnce() -> String,
) {
    let start = Instant::now();
    while !ready() {
        if start.elapsed() >= limit {
            panic!("timed out after {limit:?}\n{}", explain());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The last `n` lines of a log file, for a failure's message.
pub fn log_tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// Generations done by run `id`, or None while the coordinator is away.
pub fn generations_done(port: u16, id: u32) -> Option<u64> {
    let body = http_get(port, &format!("/api/runs/{id}")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&body).ok()?;
    v["generations_done"].as_u64()
}

/// The run's statistics without the timing fields, and its champion genome
/// — what must be identical between runs of the same configuration.
pub fn results(port: u16, id: u32) -> (Vec<serde_json::Value>, String) {
    let mut stats = items(port, &format!("/api/runs/{id}/generations"));
    for g in &mut stats {
        let g = g.as_object_mut().expect("an object");
        g.remove("duration_ms");
        g.remove("finished_at");
    }
    let champion = http_get(port, &format!("/api/runs/{id}/champion")).expect("champion");
    (stats, champion)
}

/// Asserts that run `id` of the coordinator at `port` ended with exactly
/// the generations (statistics and champions) and the champion genome of
/// `config` (TOML) run in-process by `evolution::Run`.
pub fn assert_same_as_in_process(port: u16, id: u32, config: &str) {
    let config = evolution::RunConfig::parse(config, evolution::config::Format::Toml)
        .expect("a valid run configuration");
    let mut reference = evolution::Run::new(config, &[]).expect("the run starts");
    reference.run_to_end(2).expect("the run ends");
    assert_same_as_run(port, id, &reference);
}

/// Asserts that run `id` of the coordinator at `port` ended with exactly
/// the generations (statistics and champions) and the champion genome of
/// `reference`, a finished in-process run.
pub fn assert_same_as_run(port: u16, id: u32, reference: &evolution::Run) {
    if let Some(difference) = differs_from_run(port, id, reference) {
        panic!("run {id} is not the in-process run: {difference}");
    }
}

/// Where run `id` of the coordinator at `port` differs from `reference`, a
/// finished in-process run (its generations' statistics and champions, and
/// the champion genome), if it does.
pub fn differs_from_run(port: u16, id: u32, reference: &evolution::Run) -> Option<String> {
    let (stats, champion) = results(port, id);
    if stats.len() != reference.history().len() {
        return Some(format!(
            "{} generations, in-process {}",
            stats.len(),
            reference.history().len()
        ));
    }
    for (got, want) in stats.iter().zip(reference.history()) {
        let g = want.generation;
        let fields = [
            ("generation", got["generation"] == g),
            ("best", got["best"] == want.stats.best),
            ("mean", got["mean"] == want.stats.mean),
            ("poorest", got["poorest"] == want.stats.poorest),
            ("wins", got["wins"] == want.stats.wins),
            ("positive", got["positive"] == want.stats.positive),
            ("champion", got["champion"] == want.champion_id.to_string()),
        ];
        if let Some((field, _)) = fields.iter().find(|(_, same)| !same) {
            return Some(format!("generation {g}'s {field}: {got}"));
        }
    }
    let genome = neural::Genome::from_json(&champion).expect("the champion reads");
    (genome != reference.champion().expect("a champion").genome)
        .then(|| "the champion genome".to_string())
}

/// SplitMix64: the tests' seeded schedules (kill moments, lies). One step
/// is `arena::derive_seed(state, 0)`, then the state moves on by γ.
pub fn splitmix(z: &mut u64) -> u64 {
    let out = arena::derive_seed(*z, 0);
    *z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    out
}

/// A sample of a Prometheus text (`/metrics`): `name` with its labels as
/// they are written (`evoctf_results_total{outcome="accepted"}`). A sample
/// that is not there is a failure, not a 0: an assertion on a renamed
/// metric would otherwise hold without checking anything.
pub fn metric_in(text: &str, name: &str) -> f64 {
    let value = text
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{name} ")))
        .unwrap_or_else(|| panic!("no sample {name} in the metrics:\n{text}"));
    value
        .parse()
        .unwrap_or_else(|_| panic!("the sample {name} is {value:?}, not a number"))
}

/// A sample of the coordinator's `/metrics` at `port` (see [`metric_in`]).
pub fn metric(port: u16, name: &str) -> f64 {
    metric_in(&http_get(port, "/metrics").expect("GET /metrics"), name)
}

/// Resident memory of process `pid`, in KiB (`/proc`), 0 if unknown.
pub fn rss_kib(pid: u32) -> u64 {
    status_kib(pid, "VmRSS")
}

/// A field in KiB of `/proc/PID/status` (`VmRSS`, `VmHWM`: the peak), 0
/// if unknown.
pub fn status_kib(pid: u32, field: &str) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// Whether run `id` of the coordinator at `port` has finished (false while
/// the coordinator is away).
pub fn run_finished(port: u16, id: u32) -> bool {
    http_get(port, &format!("/api/runs/{id}"))
        .ok()
        .and_then(|b| serde_json::from_str::<serde_json::Value>(&b).ok())
        .is_some_and(|v| v["status"] == "finished")
}

/// `coordinator --db DB backup TO`: whether it succeeded, and its stderr.
pub fn coordinator_backup(db: &Path, to: &Path) -> (bool, String) {
    let out = Command::new(bin_dir().join("coordinator"))
        .arg("--db")
        .arg(db)
        .arg("backup")
        .arg(to)
        .output()
        .expect("the coordinator runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// CPU seconds (user and system) a process has used, from `/proc`.
pub fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name (which is in parentheses).
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // utime and stime are fields 14 and 15 of stat (11 and 12 after the name).
    let hz = Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.trim().parse::<f64>().ok())
        .unwrap_or(100.0);
    (ticks(11) + ticks(12)) / hz
}

/// The seconds of the day of a coordinator timestamp
/// ("YYYY-MM-DDTHH:MM:SS.fffZ"), enough to time a run within a day.
pub fn seconds_of_day(stamp: &serde_json::Value) -> f64 {
    let t = stamp.as_str().unwrap_or_default();
    let hms = t.get(11..23).unwrap_or("00:00:00.000");
    let p: Vec<f64> = hms.split(':').filter_map(|x| x.parse().ok()).collect();
    p.first().copied().unwrap_or(0.0) * 3600.0
        + p.get(1).copied().unwrap_or(0.0) * 60.0
        + p.get(2).copied().unwrap_or(0.0)
}

/// Plays a leased game honestly, as a worker does, with the networks of
/// the genomes it names (by id), and gives the result as a worker reports
/// it (with the replay, if the game asked for one).
pub fn play(
    spec: &proto::v1::GameSpec,
    nets: &std::collections::HashMap<String, neural::Network>,
) -> proto::v1::GameResult {
    use arena::{Controller, Game, World};
    let world = World::from_spec(&spec.world_spec().expect("a world")).expect("a world");
    let config = spec.game_config().expect("a game");
    let controller = |h: &str| {
        if h == proto::KB {
            Controller::KnowledgeBased
        } else {
            Controller::Network(&nets[h])
        }
    };
    let game = Game::new(
        &world,
        &config,
        controller(&spec.red),
        controller(&spec.green),
        spec.seed,
    )
    .expect("a game");
    if spec.record_replay {
        let (outcome, replay) = game.run_with_replay(Some(spec.sensor_robot as usize));
        proto::v1::GameResult::from_outcome(
            spec.game_id,
            &outcome,
            serde_json::to_vec(&replay).expect("a replay"),
        )
    } else {
        proto::v1::GameResult::from_outcome(spec.game_id, &game.run(), Vec::new())
    }
}

/// A long run through the service under churn and load (issue 25's soak):
/// what [`soak`] is told.
#[derive(Debug, Clone)]
pub struct Soak {
    pub generations: u32,
    pub population: u32,
    pub max_ticks: u32,
    /// A worker is killed and a new one joins this often.
    pub churn: Duration,
    /// Requests a second the load generator makes against the run's pages
    /// and JSON.
    pub rate: u32,
}

/// One second of a soak, as sampled.
#[derive(Debug, Clone, Copy)]
pub struct SoakSample {
    pub seconds: f64,
    pub generation: u64,
    pub coordinator_rss_kib: u64,
    /// Of which anonymous memory (the heap; the rest is mostly the
    /// binary's pages).
    pub coordinator_anon_kib: u64,
    /// `evoctf_genome_bytes`: what the current generation's genomes hold.
    pub genome_bytes: u64,
    pub workers_rss_kib: u64,
    pub fds: u64,
    pub sockets: u64,
    pub db_bytes: u64,
    /// Of which the write-ahead log (`-wal`).
    pub wal_bytes: u64,
    /// `evoctf_checks_pending` and `evoctf_workers_known`: what the
    /// coordinator holds that grows with games or workers if it leaks.
    pub checks_pending: u64,
    pub workers_known: u64,
}

/// What a soak measured: the samples, each request's latency (with the
/// generation it was made at), and the requests that failed.
#[derive(Debug, Default)]
pub struct SoakReport {
    pub samples: Vec<SoakSample>,
    pub requests: Vec<(u64, f64)>,
    pub failed: Vec<String>,
    pub worker_kills: u32,
    pub config: String,
    /// The coordinator, still up on the finished run, and its HTTP port.
    pub coordinator: Option<Proc>,
    pub http: u16,
}

fn open_fds(pid: u32) -> (u64, u64) {
    let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/fd")) else {
        return (0, 0);
    };
    let (mut fds, mut sockets) = (0, 0);
    for e in dir.flatten() {
        fds += 1;
        if std::fs::read_link(e.path()).is_ok_and(|t| t.to_string_lossy().starts_with("socket:")) {
            sockets += 1;
        }
    }
    (fds, sockets)
}

fn file_bytes(db: &Path) -> u64 {
    let len = |p: PathBuf| std::fs::metadata(p).map_or(0, |m| m.len());
    let wal = PathBuf::from(format!("{}-wal", db.display()));
    len(db.to_path_buf()) + len(wal)
}

/// Runs `soak`: a coordinator with one run, two workers of which one is
/// killed and replaced every `churn`, a load generator at `rate` requests
/// a second, and a sampler every second, until the run ends.
pub fn soak(soak: &Soak, dir: &Path) -> SoakReport {
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
    use std::sync::{Arc, Mutex};
    let config = format!(
        "name = \"soak\"\nseed = 47\npopulation = {}\ngenerations = {}\n[game]\nmax_ticks = {}\n[absolute_fitness]\nevery = 0\n",
        soak.population, soak.generations, soak.max_ticks
    );
    let path = dir.join("soak.toml");
    std::fs::write(&path, &config).expect("config");
    let db = dir.join("soak.db");
    let log = dir.join("soak.log");
    let ports = Ports::new();
    let coordinator = start_coordinator(
        &db,
        &ports,
        &[
            "--run-config",
            &path.display().to_string(),
            "--local-workers",
            "0",
            "--lease-seconds",
            "5",
        ],
        &log,
    );
    let pid = coordinator.child.id();
    let worker = |i: u32| {
        start_worker(
            &ports,
            &["--threads", "1", "--name", &format!("soak-{i}")],
            &log,
        )
    };
    let workers = Arc::new(Mutex::new(vec![worker(0), worker(1)]));
    let done = Arc::new(AtomicBool::new(false));
    let generation = Arc::new(AtomicU64::new(0));
    let started = Instant::now();

    // The load: the run's page, its JSON, its charts, a page of its games.
    let load = {
        let (done, generation, port, rate) =
            (done.clone(), generation.clone(), ports.http, soak.rate);
        std::thread::spawn(move || {
            let mut requests = Vec::new();
            let mut failed = Vec::new();
            let every = Duration::from_secs_f64(1.0 / f64::from(rate.max(1)));
            let mut next = Instant::now();
            let mut i = 0u64;
            while !done.load(Relaxed) {
                let g = generation.load(Relaxed);
                let path = match i % 7 {
                    0 => "/runs/1".to_string(),
                    1 => "/api/runs/1".to_string(),
                    2 => "/api/runs/1/generations?limit=100".to_string(),
                    3 => "/api/runs/1/charts/fitness.svg".to_string(),
                    4 => "/api/runs/1/charts/wins.svg".to_string(),
                    5 => format!(
                        "/api/runs/1/games?generation={}&limit=50",
                        g.saturating_sub(1)
                    ),
                    _ => "/api/workers".to_string(),
                };
                let t = Instant::now();
                match http(port, "GET", &path, None) {
                    Ok((200, _)) => requests.push((g, t.elapsed().as_secs_f64() * 1e3)),
                    Ok((status, body)) => failed.push(format!("{path}: {status} {body}")),
                    Err(e) => failed.push(format!("{path}: {e}")),
                }
                i += 1;
                next += every;
                let now = Instant::now();
                if next > now {
                    std::thread::sleep(next - now);
                } else {
                    next = now;
                }
            }
            (requests, failed)
        })
    };
    // The sampler.
    let sampler = {
        let (done, generation, workers, db) = (
            done.clone(),
            generation.clone(),
            workers.clone(),
            db.clone(),
        );
        let port = ports.http;
        std::thread::spawn(move || {
            let mut samples = Vec::new();
            while !done.load(Relaxed) {
                if let Some(g) = generations_done(port, 1) {
                    generation.store(g, Relaxed);
                }
                let (fds, sockets) = open_fds(pid);
                let workers_rss = workers
                    .lock()
                    .map(|w| w.iter().map(|p| rss_kib(p.child.id())).sum())
                    .unwrap_or(0);
                let metrics = http_get(port, "/metrics").unwrap_or_default();
                let gauge = |name: &str| -> u64 {
                    metrics
                        .lines()
                        .find_map(|l| l.strip_prefix(&format!("{name} ")))
                        .and_then(|v| v.trim().parse::<f64>().ok())
                        .map_or(0, |v| v as u64)
                };
                samples.push(SoakSample {
                    checks_pending: gauge("evoctf_checks_pending"),
                    workers_known: gauge("evoctf_workers_known"),
                    seconds: started.elapsed().as_secs_f64(),
                    generation: generation.load(Relaxed),
                    coordinator_rss_kib: rss_kib(pid),
                    coordinator_anon_kib: status_kib(pid, "RssAnon"),
                    genome_bytes: gauge("evoctf_genome_bytes"),
                    workers_rss_kib: workers_rss,
                    fds,
                    sockets,
                    db_bytes: file_bytes(&db),
                    wal_bytes: std::fs::metadata(format!("{}-wal", db.display()))
                        .map_or(0, |m| m.len()),
                });
                std::thread::sleep(Duration::from_secs(1));
            }
            samples
        })
    };
    // The churn, until the run ends.
    let mut kills = 0;
    let mut last_churn = Instant::now();
    while !run_finished(ports.http, 1) {
        assert!(
            started.elapsed() < Duration::from_secs(6 * 3600),
            "the soak did not end in 6 h"
        );
        if last_churn.elapsed() >= soak.churn {
            let mut w = workers.lock().unwrap_or_else(|e| e.into_inner());
            let victim = (kills % 2) as usize;
            w[victim].kill();
            kills += 1;
            w[victim] = worker(kills + 1);
            last_churn = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    done.store(true, Relaxed);
    let (requests, failed) = load.join().expect("the load generator");
    let samples = sampler.join().expect("the sampler");
    SoakReport {
        samples,
        requests,
        failed,
        worker_kills: kills,
        config,
        coordinator: Some(coordinator),
        http: ports.http,
    }
}

impl SoakReport {
    /// The samples and requests of the `k`-th of `n` parts of the run (by
    /// generation), for curves.
    pub fn part(&self, k: u32, n: u32, generations: u32) -> (Vec<SoakSample>, Vec<f64>) {
        let lo = u64::from(generations) * u64::from(k) / u64::from(n);
        let hi = u64::from(generations) * u64::from(k + 1) / u64::from(n);
        let samples = self
            .samples
            .iter()
            .filter(|s| s.generation >= lo && s.generation < hi)
            .copied()
            .collect();
        let mut latency: Vec<f64> = self
            .requests
            .iter()
            .filter(|(g, _)| *g >= lo && *g < hi)
            .map(|(_, ms)| *ms)
            .collect();
        latency.sort_by(f64::total_cmp);
        (samples, latency)
    }

    /// A table of the run in `n` parts: generations, coordinator RSS (its
    /// anonymous part, and what the genomes hold of it) and worker RSS
    /// (medians), file descriptors and sockets (most), database
    /// bytes a generation, request latency p50 and p99.
    pub fn table(&self, n: u32, generations: u32) -> String {
        let mut out = String::from(
            "| generations | coordinator RSS MB | of it anonymous MB | genomes held MB | workers RSS MB | fds (sockets) | checks pending, workers known (most) | DB bytes/generation | WAL MB (most) | requests | p50 ms | p99 ms |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for k in 0..n {
            let (s, lat) = self.part(k, n, generations);
            if s.is_empty() {
                continue;
            }
            let median = |f: fn(&SoakSample) -> u64| {
                let mut v: Vec<u64> = s.iter().map(f).collect();
                v.sort_unstable();
                v[v.len() / 2]
            };
            let growth = {
                let (a, b) = (s[0], s[s.len() - 1]);
                let dg = b.generation.saturating_sub(a.generation).max(1);
                (b.db_bytes as f64 - a.db_bytes as f64) / dg as f64
            };
            let q = |p: f64| {
                if lat.is_empty() {
                    0.0
                } else {
                    lat[((lat.len() - 1) as f64 * p).round() as usize]
                }
            };
            out += &format!(
                "| {}–{} | {:.1} | {:.1} | {:.2} | {:.1} | {} ({}) | {}, {} | {:.0} | {:.1} | {} | {:.1} | {:.1} |\n",
                s[0].generation,
                s[s.len() - 1].generation,
                median(|x| x.coordinator_rss_kib) as f64 / 1024.0,
                median(|x| x.coordinator_anon_kib) as f64 / 1024.0,
                median(|x| x.genome_bytes) as f64 / (1 << 20) as f64,
                median(|x| x.workers_rss_kib) as f64 / 1024.0,
                s.iter().map(|x| x.fds).max().unwrap_or(0),
                s.iter().map(|x| x.sockets).max().unwrap_or(0),
                s.iter().map(|x| x.checks_pending).max().unwrap_or(0),
                s.iter().map(|x| x.workers_known).max().unwrap_or(0),
                growth,
                s.iter().map(|x| x.wal_bytes).max().unwrap_or(0) as f64 / (1 << 20) as f64,
                lat.len(),
                q(0.5),
                q(0.99),
            );
        }
        out
    }
}
