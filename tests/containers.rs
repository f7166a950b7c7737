//! The containers, running: `deploy/Dockerfile` built with BuildKit on a
//! Debian bookworm base made offline (`debootstrap --variant=minbase` and
//! `docker import`, when the image is not there yet) and this build's
//! binaries (`BINARIES=prebuilt`); then the stack of `deploy/compose.yaml`
//! (one coordinator, three workers, gRPC over TLS as `deploy/tls.yaml`
//! lays it over the stack) runs a small run. Mid-run the
//! coordinator's container is `docker kill`ed and started again, and the
//! workers are scaled to 1 and then to 4. The run must end with exactly the
//! generations and champion of the same run in-process.
//!
//! Needs root, Debian's `docker.io` (dockerd is started here if no engine
//! answers), `docker-compose` and `debootstrap`: ignored by a plain
//! `cargo test`, run by CI (as root) with `--ignored`; run that way without
//! them it fails, naming what is missing.

use e2e::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
name = "containers"
seed = 17
population = 6
generations = 100

[game]
max_ticks = 500

[absolute_fitness]
every = 0
"#;

const BASE: &str = "evoctf-base:bookworm";
const IMAGE: &str = "evoctf:e2e";
const LIMIT: Duration = Duration::from_secs(300);

/// The Docker CLI that talks BuildKit without the buildx plugin: Debian's
/// (docker.io), else whatever `docker` is on the PATH.
fn docker() -> &'static str {
    if Path::new("/usr/bin/docker").exists() {
        "/usr/bin/docker"
    } else {
        "docker"
    }
}

fn run(program: &str, args: &[&str]) -> (bool, String) {
    let out = Command::new(program)
        .args(args)
        .env("DOCKER_BUILDKIT", "1")
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {program}: {e}"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

fn must(program: &str, args: &[&str]) -> String {
    let (ok, text) = run(program, args);
    assert!(ok, "{program} {}: {text}", args.join(" "));
    text
}

/// A container engine answering: the one running, else a dockerd started
/// here (kept for the rest of the test).
fn engine(dir: &Path) -> Option<Proc> {
    if run(docker(), &["info"]).0 {
        return None;
    }
    let log = dir.join("dockerd.log");
    let dockerd = spawn_system("dockerd", &[], &log);
    let start = Instant::now();
    while !run(docker(), &["info"]).0 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "dockerd did not come up; its log:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    Some(dockerd)
}

/// Starts a program from the PATH (not one of ours) with its output in `log`.
fn spawn_system(program: &str, args: &[&str], log: &Path) -> Proc {
    let file = std::fs::File::create(log).unwrap();
    Proc {
        child: Command::new(program)
            .args(args)
            .stdout(file.try_clone().unwrap())
            .stderr(file)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {program}: {e}")),
        name: program.into(),
    }
}

/// The Debian base image, made offline if it is missing.
fn base_image(dir: &Path) {
    if run(docker(), &["image", "inspect", BASE]).0 {
        return;
    }
    let root = dir.join("rootfs");
    must(
        "debootstrap",
        &["--variant=minbase", "bookworm", root.to_str().unwrap()],
    );
    let mut tar = Command::new("tar")
        .arg("-C")
        .arg(&root)
        .args(["-c", "."])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let stream = tar.stdout.take().expect("tar's output");
    let ok = Command::new(docker())
        .args(["import", "-", BASE])
        .stdin(stream)
        .status()
        .unwrap()
        .success();
    assert!(
        ok && tar.wait().unwrap().success(),
        "docker import of the debootstrap root failed"
    );
}

/// The image, from the Dockerfile with this build's binaries (stripped, so
/// the context is small).
fn image(dir: &Path) {
    let context = dir.join("context");
    let bin = context.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for name in ["coordinator", "worker"] {
        let to = bin.join(name);
        std::fs::copy(bin_dir().join(name), &to).unwrap();
        must("strip", &[to.to_str().unwrap()]);
    }
    let dockerfile = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/Dockerfile");
    must(
        docker(),
        &[
            "build",
            "-q",
            "-f",
            dockerfile.to_str().unwrap(),
            "--build-arg",
            &format!("RUNTIME_IMAGE={BASE}"),
            "--build-arg",
            "BINARIES=prebuilt",
            "--build-arg",
            "PREBUILT=bin",
            "-t",
            IMAGE,
            context.to_str().unwrap(),
        ],
    );
}

/// The compose project of this test, taken down (volumes too) when dropped.
struct Stack {
    project: String,
    files: Vec<String>,
    env: Vec<(String, String)>,
}

impl Stack {
    /// `docker-compose` with this project, its files and environment.
    fn command(&self, args: &[&str]) -> Command {
        let mut c = Command::new("docker-compose");
        c.args(["-p", &self.project]);
        for f in &self.files {
            c.args(["-f", f]);
        }
        c.args(args)
            .envs(self.env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
            .env(
                "PATH",
                format!("/usr/bin:{}", std::env::var("PATH").unwrap_or_default()),
            )
            .stdin(Stdio::null());
        c
    }

    fn compose(&self, args: &[&str]) -> String {
        let out = self.command(args).output().expect("docker-compose runs");
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            out.status.success(),
            "docker-compose {}: {text}",
            args.join(" ")
        );
        text
    }

    /// The id of the service's container (its first).
    fn container(&self, service: &str) -> String {
        self.compose(&["ps", "-q", service])
            .lines()
            .next()
            .unwrap_or_default()
            .trim()
            .to_string()
    }

    fn workers(&self) -> usize {
        self.compose(&["ps", "-q", "worker"])
            .lines()
            .filter(|l| !l.trim().is_empty())
            .count()
    }
}

impl Drop for Stack {
    fn drop(&mut self) {
        let _ = self.command(&["down", "-v", "-t", "5"]).output();
    }
}

fn needs() -> Vec<&'static str> {
    let root = Command::new("id").arg("-u").output().unwrap();
    let mut missing = Vec::new();
    if String::from_utf8_lossy(&root.stdout).trim() != "0" {
        missing.push("root");
    }
    for (tool, what) in [
        ("dockerd", "docker.io (dockerd)"),
        ("docker-compose", "docker-compose"),
        ("debootstrap", "debootstrap"),
        ("strip", "binutils (strip)"),
    ] {
        let found = Command::new("sh")
            .args(["-c", &format!("command -v {tool}")])
            .output()
            .is_ok_and(|o| o.status.success());
        if !found {
            missing.push(what);
        }
    }
    missing
}

#[test]
#[ignore = "needs root, docker.io, docker-compose and debootstrap; CI runs it as root with --ignored"]
fn the_compose_stack_survives_a_kill_and_scaling_and_ends_as_in_process() {
    let missing = needs();
    assert!(
        missing.is_empty(),
        "the container test cannot run: it needs {} (.ci/run installs them)",
        missing.join(", ")
    );
    let dir = tempfile::tempdir().unwrap();
    let dockerd = engine(dir.path());
    let started = Instant::now();
    base_image(dir.path());
    image(dir.path());
    eprintln!("image built in {:.1} s", started.elapsed().as_secs_f64());

    let env_file = dir.path().join("evoctf.env");
    std::fs::write(
        &env_file,
        "EVOCTF_TOKEN=e2e-token-0123456789\nEVOCTF_RUN_CONFIG=/config/run.toml\nEVOCTF_NO_DEFAULT_RUN=1\n",
    )
    .unwrap();
    let config_dir = dir.path().join("config");
    std::fs::create_dir_all(&config_dir).unwrap();
    std::fs::write(config_dir.join("run.toml"), CONFIG).unwrap();
    // The stack as deploy/compose.yaml defines it, with the run's
    // configuration mounted into the coordinator.
    let overlay = dir.path().join("e2e.yaml");
    std::fs::write(
        &overlay,
        format!(
            "services:\n  coordinator:\n    volumes:\n      - {}:/config:ro\n",
            config_dir.display()
        ),
    )
    .unwrap();
    // Over TLS, as deploy/README.md's recipe has it: the certificates in
    // a directory (readable by the image's user) and deploy/tls.yaml laid
    // over the stack.
    let certs = dir.path().join("certs");
    std::fs::create_dir_all(&certs).unwrap();
    {
        use rcgen::{BasicConstraints, CertificateParams, IsCa, KeyPair};
        use std::os::unix::fs::PermissionsExt;
        let ca_key = KeyPair::generate().unwrap();
        let mut ca_params = CertificateParams::new(Vec::<String>::new()).unwrap();
        ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        let ca = ca_params.self_signed(&ca_key).unwrap();
        let issuer = rcgen::Issuer::from_params(&ca_params, &ca_key);
        let key = KeyPair::generate().unwrap();
        let server = CertificateParams::new(vec!["coordinator".to_string()])
            .unwrap()
            .signed_by(&key, &issuer)
            .unwrap();
        for (name, text) in [
            ("ca.pem", ca.pem()),
            ("server.pem", server.pem()),
            ("server.key", key.serialize_pem()),
        ] {
            let path = certs.join(name);
            std::fs::write(&path, text).unwrap();
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        }
        std::fs::set_permissions(&certs, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let port = free_port();
    let stack = Stack {
        project: format!("evoctf-e2e-{}", std::process::id()),
        files: vec![
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../deploy/compose.yaml")
                .display()
                .to_string(),
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../deploy/tls.yaml")
                .display()
                .to_string(),
            overlay.display().to_string(),
        ],
        env: vec![
            ("EVOCTF_CERTS".into(), certs.display().to_string()),
            ("EVOCTF_IMAGE".into(), IMAGE.into()),
            ("EVOCTF_ENV_FILE".into(), env_file.display().to_string()),
            ("EVOCTF_HTTP_PORT".into(), port.to_string()),
        ],
    };
    stack.compose(&["up", "-d", "--no-build", "--scale", "worker=3"]);
    assert_eq!(stack.workers(), 3);
    // Served on 0.0.0.0 in its container, the coordinator's reads are
    // private: the health check is open, a read needs a token.
    wait_for(LIMIT, || http_get(port, "/healthz").is_ok());
    let (status, body) = http(port, "GET", "/api/runs", None).unwrap();
    assert_eq!(status, 401, "reads are private in the stack: {body}");
    read_with("e2e-token-0123456789");
    let done = |at_least: u64| {
        wait_for(LIMIT, || {
            generations_done(port, 1).is_some_and(|g| g >= at_least)
        })
    };
    done(10);

    // The coordinator's container killed, and started again: the run
    // continues from its database on the volume.
    let coordinator = stack.container("coordinator");
    must(docker(), &["kill", &coordinator]);
    let killed_at = generations_done(port, 1);
    assert!(killed_at.is_none(), "the coordinator still answers");
    let (_, state) = run(
        docker(),
        &["inspect", "-f", "{{.State.Running}}", &coordinator],
    );
    assert_eq!(state.trim(), "false", "the coordinator was killed");
    must(docker(), &["start", &coordinator]);
    wait_for(LIMIT, || http_get(port, "/healthz").is_ok());
    let after_kill = generations_done(port, 1).unwrap_or(0);
    assert!(
        (10..100).contains(&after_kill),
        "killed mid-run, and the run went on from where it was: {after_kill}"
    );

    // Scaled down to one worker, then up to four, while the run goes on.
    stack.compose(&[
        "up",
        "-d",
        "--no-build",
        "--no-recreate",
        "--scale",
        "worker=1",
    ]);
    assert_eq!(stack.workers(), 1);
    done(after_kill + 10);
    stack.compose(&[
        "up",
        "-d",
        "--no-build",
        "--no-recreate",
        "--scale",
        "worker=4",
    ]);
    assert_eq!(stack.workers(), 4);
    wait_for(LIMIT, || {
        http_get(port, "/api/runs/1")
            .ok()
            .and_then(|b| serde_json::from_str::<serde_json::Value>(&b).ok())
            .is_some_and(|v| v["status"] == "finished")
    });
    let workers = json(port, "/api/workers");
    let names: std::collections::BTreeSet<String> = workers["items"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|w| w["name"].as_str().map(String::from))
        .collect();
    assert!(
        names.len() >= 4,
        "four containers took part at least: {names:?}"
    );
    assert_same_as_in_process(port, 1, CONFIG);
    // The workers dialled the coordinator over TLS (deploy/tls.yaml).
    let worker = stack.container("worker");
    let (_, logs) = run(docker(), &["logs", &worker]);
    assert!(
        logs.contains("https://coordinator:50051"),
        "a worker's log: {logs}"
    );
    eprintln!("container test: {:.1} s", started.elapsed().as_secs_f64());
    drop(stack);
    // An engine started here stops cleanly (its containers are gone).
    if let Some(mut d) = dockerd {
        d.terminate(Duration::from_secs(30));
    }
}
