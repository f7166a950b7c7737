//! Architecture invariants that a test can check (ARCHITECTURE.md,
//! *Invariants*): the pure core and the scheduler and referee are built
//! with no I/O crate (read from `cargo metadata`, as Cargo resolves them,
//! not from the manifests' text), and only the coordinator's store speaks
//! SQL.

use serde_json::Value;
use std::collections::{BTreeSet, HashMap};
use std::path::Path;
use std::process::Command;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The workspace as Cargo sees it: `cargo metadata`, read once.
fn metadata() -> &'static Value {
    static METADATA: std::sync::OnceLock<Value> = std::sync::OnceLock::new();
    METADATA.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let out = Command::new(cargo)
            .args(["metadata", "--format-version", "1"])
            .current_dir(root())
            .output()
            .expect("cargo metadata runs");
        assert!(
            out.status.success(),
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON")
    })
}

/// Every crate `krate` (a member of the workspace) is built with, directly
/// or through others, when it is built on its own: the closure of its
/// normal dependencies (not dev-, not build-), where a workspace member's
/// optional dependency counts only if a feature turned on (by its
/// dependent, or by default unless the dependent turns defaults off)
/// turns it on, and an outside crate brings what Cargo resolved for it.
fn built_with(krate: &str) -> BTreeSet<String> {
    let m = metadata();
    let packages = m["packages"].as_array().unwrap();
    let members: HashMap<&str, &Value> = m["workspace_members"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|id| packages.iter().find(|p| p["id"] == *id))
        .map(|p| (p["name"].as_str().unwrap(), p))
        .collect();
    // The resolved graph of outside crates: name -> the names it uses.
    let ids: HashMap<&str, &str> = packages
        .iter()
        .map(|p| (p["id"].as_str().unwrap(), p["name"].as_str().unwrap()))
        .collect();
    let mut resolved: HashMap<&str, Vec<&str>> = HashMap::new();
    for node in m["resolve"]["nodes"].as_array().unwrap() {
        let name = ids[node["id"].as_str().unwrap()];
        let deps = node["deps"].as_array().unwrap().iter().filter(|d| {
            d["dep_kinds"]
                .as_array()
                .unwrap()
                .iter()
                .any(|k| k["kind"].is_null())
        });
        resolved
            .entry(name)
            .or_default()
            .extend(deps.map(|d| ids[d["pkg"].as_str().unwrap()]));
    }
    let mut seen = BTreeSet::new();
    // (crate, the features its dependent turned on, with its defaults?)
    let mut todo: Vec<(String, Vec<String>, bool)> = vec![(krate.to_string(), Vec::new(), true)];
    while let Some((name, asked, defaults)) = todo.pop() {
        if let Some(member) = members.get(name.as_str()) {
            let table = &member["features"];
            // Its features turned on, each expanded into what it turns on.
            let mut on: BTreeSet<String> = asked.into_iter().collect();
            if defaults {
                on.insert("default".into());
            }
            let mut grow: Vec<String> = on.iter().cloned().collect();
            while let Some(f) = grow.pop() {
                for g in table[f.as_str()].as_array().into_iter().flatten() {
                    let g = g.as_str().unwrap().to_string();
                    if on.insert(g.clone()) {
                        grow.push(g);
                    }
                }
            }
            let enabled = |dep: &str| {
                on.iter().any(|f| {
                    f == dep || *f == format!("dep:{dep}") || f.starts_with(&format!("{dep}/"))
                })
            };
            for dep in member["dependencies"].as_array().unwrap() {
                let dep_name = dep["name"].as_str().unwrap();
                if !dep["kind"].is_null() || (dep["optional"] == true && !enabled(dep_name)) {
                    continue;
                }
                let asked = dep["features"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|f| f.as_str().unwrap().to_string())
                    .collect();
                let defaults = dep["uses_default_features"] != false;
                if seen.insert(dep_name.to_string()) {
                    todo.push((dep_name.to_string(), asked, defaults));
                }
            }
        } else {
            for dep in resolved.get(name.as_str()).into_iter().flatten() {
                if seen.insert(dep.to_string()) {
                    todo.push((dep.to_string(), Vec::new(), true));
                }
            }
        }
    }
    seen
}

/// The I/O and wire crates: a runtime, a database, HTTP, gRPC.
const IO: [&str; 10] = [
    "tokio", "sqlx", "tonic", "prost", "proto", "axum", "hyper", "utoipa", "mio", "tower",
];

#[test]
fn the_pure_core_depends_on_no_io_crate() {
    for krate in ["neural", "arena", "evolution", "ids"] {
        let deps = built_with(krate);
        assert!(!deps.is_empty(), "{krate} has dependencies");
        for banned in IO {
            assert!(
                !deps.contains(banned),
                "{krate} is built with {banned}, an I/O crate: the core does no I/O"
            );
        }
    }
    // The core's own order: neural below arena below evolution.
    assert!(!built_with("neural").contains("arena"));
    assert!(!built_with("arena").contains("evolution"));
}

#[test]
fn the_scheduler_and_referee_need_no_runtime_store_or_wire() {
    let deps = built_with("dispatch");
    for banned in IO {
        assert!(
            !deps.contains(banned),
            "dispatch (scheduler and referee) is built with {banned}"
        );
    }
    assert!(deps.contains("ids") && deps.contains("arena"));
    // The coordinator's engine is built on them, and the ids reach SQL
    // only through the coordinator's feature.
    let engine = built_with("coordinator");
    assert!(engine.contains("dispatch") && engine.contains("sqlx"));
}

#[test]
fn the_store_knows_nothing_of_http_or_the_api_schema() {
    let deps = built_with("store");
    for banned in ["axum", "utoipa", "utoipa-axum", "tower-http", "dashboard"] {
        assert!(
            !deps.contains(banned),
            "store is built with {banned}: its rows are not the API's views"
        );
    }
    assert!(deps.contains("sqlx"));
    // Nothing below the engine reaches the store.
    for krate in ["neural", "arena", "evolution", "ids", "dispatch", "worker"] {
        assert!(
            !built_with(krate).contains("store"),
            "{krate} is built with store"
        );
    }
}

#[test]
fn the_check_itself_sees_what_a_crate_is_built_with() {
    // So that the rules above cannot pass by seeing nothing: the worker is
    // built with a runtime and gRPC; the ids are built without SQL unless
    // asked.
    let worker = built_with("worker");
    assert!(worker.contains("tokio") && worker.contains("tonic") && worker.contains("proto"));
    assert!(!built_with("ids").contains("sqlx"));
    // Features count: proto by default has its gRPC service, but the
    // store asks for the messages alone.
    assert!(built_with("proto").contains("tonic"));
    assert!(built_with("store").contains("proto") && !built_with("store").contains("tonic"));
}

/// The crates a workspace member names itself as normal dependencies.
fn direct(krate: &str) -> BTreeSet<String> {
    let m = metadata();
    let p = m["packages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == krate && p["source"].is_null())
        .unwrap_or_else(|| panic!("{krate} is a member of the workspace"));
    p["dependencies"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|d| d["kind"].is_null())
        .map(|d| d["name"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn the_dashboard_serves_nothing_and_the_worker_draws_nothing() {
    // `dashboard` renders plain data: no runtime, no HTTP, no database.
    let dashboard = built_with("dashboard");
    for banned in IO {
        assert!(
            !dashboard.contains(banned),
            "dashboard is built with {banned}: it renders plain data only"
        );
    }
    // `worker` is the service only: the local tools (and their drawing)
    // are `cli`'s.
    assert!(
        !built_with("worker").contains("dashboard"),
        "worker is built with dashboard"
    );
}

#[test]
fn wire_types_are_made_in_proto_alone() {
    // Only `proto` generates and names the protobuf types (the others
    // reach prost through it or through tonic, never define messages).
    let members: Vec<String> = metadata()["packages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["source"].is_null())
        .map(|p| p["name"].as_str().unwrap().to_string())
        .collect();
    // The end-to-end tests' OTLP receiver (tests/otlp.rs) decodes
    // OpenTelemetry's messages with prost, and defines none.
    const DECODERS: [&str; 1] = ["e2e"];
    let makers: Vec<&String> = members
        .iter()
        .filter(|m| {
            direct(m).iter().any(|d| {
                d.ends_with("prost-build") || (d == "prost" && !DECODERS.contains(&m.as_str()))
            })
        })
        .collect();
    assert_eq!(
        makers,
        [&"proto".to_string()],
        "crates that make wire types"
    );
    for (file, code) in sources("tests") {
        // (Spelt in halves, so that this line is not what it looks for.)
        let (derive, prost) = (concat!("der", "ive("), concat!("pro", "st::"));
        let derives = code
            .lines()
            .any(|l| l.contains(derive) && l.contains(prost));
        assert!(
            !derives,
            "{file} defines a protobuf message: wire types are proto's"
        );
    }
}

#[test]
fn only_the_store_speaks_sql() {
    let offenders = mentions(
        &[
            "neural/src",
            "arena/src",
            "evolution/src",
            "dashboard/src",
            "worker/src",
            "cli/src",
            "proto/src",
            "dispatch/src",
            "coordinator/src",
        ],
        &["sqlx::"],
    );
    assert!(offenders.is_empty(), "SQL outside the store: {offenders:?}");
}

/// `file: needle` for every Rust file under `dirs` whose code (outside
/// comments) contains one of `needles`.
fn mentions(dirs: &[&str], needles: &[&str]) -> Vec<String> {
    let mut found = Vec::new();
    for dir in dirs {
        for (file, code) in sources(dir) {
            for needle in needles {
                if code.contains(needle) {
                    found.push(format!("{file}: {needle}"));
                }
            }
        }
    }
    found
}

/// The Rust files under `dir` (relative to the workspace root), with their
/// text outside comments.
fn sources(dir: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut dirs = vec![root().join(dir)];
    while let Some(d) = dirs.pop() {
        for entry in std::fs::read_dir(d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let text = std::fs::read_to_string(&path).unwrap();
                let code = text
                    .lines()
                    .filter(|l| !l.trim_start().starts_with("//"))
                    .collect::<Vec<_>>()
                    .join("\n");
                let name = path.strip_prefix(root()).unwrap().display().to_string();
                out.push((name, code));
            }
        }
    }
    out.sort();
    out
}

/// Every workspace member's directory (sources, tests, benches and
/// examples alike), from the workspace manifest.
fn member_dirs() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    text.split_once("members = [")
        .and_then(|(_, rest)| rest.split_once(']'))
        .map(|(list, _)| list)
        .unwrap()
        .split(',')
        .map(|m| m.trim().trim_matches('"').to_string())
        .filter(|m| !m.is_empty())
        .collect()
}

#[test]
fn the_genome_type_is_defined_in_neural_alone() {
    // Others convert to and from `neural::Genome` (the wire's `v1::Genome`
    // is generated into `proto`'s build output, not its sources).
    let mut defined = BTreeSet::new();
    for dir in member_dirs() {
        // (Not this file, which names the definition it expects.)
        for (file, code) in sources(&dir)
            .into_iter()
            .filter(|(f, _)| f != "tests/architecture.rs")
        {
            for line in code.lines() {
                let words: Vec<&str> = line.split_whitespace().collect();
                for pair in words.windows(2) {
                    let named = pair[1]
                        .split(|c: char| !(c.is_alphanumeric() || c == '_'))
                        .next()
                        .unwrap_or_default();
                    if ["struct", "enum", "type", "union", "trait"].contains(&pair[0])
                        && named == "Genome"
                    {
                        defined.insert(format!("{file}: {}", line.trim()));
                    }
                }
            }
        }
    }
    assert_eq!(
        defined.into_iter().collect::<Vec<_>>(),
        ["neural/src/genome.rs: pub struct Genome {"],
        "where a type named Genome is defined"
    );
}

#[test]
fn in_the_core_only_a_run_starts_threads() {
    // neural and arena never start a thread; evolution only in `Run`
    // (scoped threads that play a generation's games), whose results do
    // not depend on their number (cli/tests/experiment.rs).
    let starts = mentions(
        &[
            "neural/src",
            "arena/src",
            "evolution/src",
            "ids/src",
            "dispatch/src",
        ],
        &[
            "thread::spawn",
            "thread::scope",
            "thread::Builder",
            "thread::{",
            "rayon",
        ],
    );
    assert_eq!(starts, ["evolution/src/run.rs: thread::scope"]);
}

/// The scheduler and the referee read no clock: time is their callers'
/// argument (that they use no I/O crate, Cargo holds: see above).
#[test]
fn the_scheduler_and_referee_read_no_clock() {
    for file in ["dispatch/src/scheduler.rs", "dispatch/src/referee.rs"] {
        reads_no_clock(file);
    }
}

/// A pilot (`arena::Pilot`, the ceiling's oracle: it sees the whole game)
/// is a trait object borrowed for one game: nothing outside `arena` (its
/// own examples and tests) names one, so none is planned, sent, stored or
/// played for a run, and none leaves the process that made it.
#[test]
fn pilots_never_leave_the_arena() {
    let dirs: Vec<String> = member_dirs().into_iter().filter(|m| m != "arena").collect();
    let dirs: Vec<&str> = dirs.iter().map(String::as_str).collect();
    let found: Vec<String> = mentions(&dirs, &["Pilot"])
        .into_iter()
        .filter(|f| !f.starts_with("tests/architecture.rs"))
        .collect();
    assert!(found.is_empty(), "pilots outside arena: {found:?}");
    // The check sees them where they are.
    assert!(!mentions(&["arena/examples"], &["Pilot"]).is_empty());
}

/// The engine reads the time and waits through the clock it is given
/// (`service/clock.rs`), so its tests run on a clock they move: nothing
/// else in the service reads the monotonic clock or sets a timer of tokio's.
#[test]
fn the_engine_reads_time_only_from_its_clock() {
    let found = mentions(
        &["coordinator/src/service"],
        &["Instant::now", "tokio::time", ".elapsed()"],
    );
    assert_eq!(
        found,
        [
            "coordinator/src/service/clock.rs: Instant::now",
            "coordinator/src/service/clock.rs: tokio::time",
        ]
    );
}

fn reads_no_clock(file: &str) {
    let text = std::fs::read_to_string(root().join(file)).unwrap();
    let code: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    for banned in [
        "tokio",
        "crate::store",
        "sqlx",
        "proto::",
        "v1::",
        "Instant::now",
        "SystemTime",
        "std::fs",
        "std::net",
    ] {
        // Its tests may read the clock once, as the origin of virtual time.
        let outside_tests = code.split("#[cfg(test)]").next().unwrap();
        assert!(!outside_tests.contains(banned), "{file} uses {banned}");
    }
}

#[test]
fn only_the_c_interface_may_write_unsafe_code() {
    // Every crate takes the workspace lints (`unsafe_code = "forbid"`) but
    // `runtime`, whose C interface needs raw pointers; it denies unsafe
    // code outside its `ffi` module. And `coordinator`, whose one unsafe
    // call is `mallopt` at start (`fewer_malloc_arenas` in its main.rs).
    // What the lints say: forbidden in the workspace (no crate can allow
    // it again), and in runtime every unsafe block documented.
    let lints = |manifest: &str, table: &str| -> Vec<String> {
        manifest
            .split_once(&format!("{table}]\n"))
            .map(|(_, rest)| rest.split("\n[").next().unwrap_or_default())
            .unwrap_or_default()
            .lines()
            .map(|l| l.split_whitespace().collect::<String>())
            .collect()
    };
    let text = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let members = text
        .split_once("members = [")
        .and_then(|(_, rest)| rest.split_once(']'))
        .map(|(list, _)| list)
        .unwrap();
    for member in members.split(',').map(|m| m.trim().trim_matches('"')) {
        let manifest = std::fs::read_to_string(root().join(member).join("Cargo.toml")).unwrap();
        let inherits = manifest.contains("[lints]\nworkspace = true");
        if member == "runtime" || member == "coordinator" {
            assert!(!inherits, "{member} sets its own lints");
            assert!(
                manifest.contains("unsafe_code = \"deny\""),
                "{member} denies unsafe code"
            );
            assert!(
                lints(&manifest, "[lints.clippy")
                    .contains(&"undocumented_unsafe_blocks=\"deny\"".to_string()),
                "{member}'s unsafe blocks must say why they are sound"
            );
        } else {
            assert!(inherits, "{member} does not take the workspace lints");
        }
    }
    let lib = std::fs::read_to_string(root().join("runtime/src/lib.rs")).unwrap();
    assert!(
        !lib.contains("allow(unsafe_code)"),
        "unsafe code outside runtime's ffi"
    );
    // The coordinator's: one function, one block.
    let mut allowed = Vec::new();
    let mut blocks = 0;
    for (name, code) in sources("coordinator") {
        if code.contains("allow(unsafe_code)") {
            allowed.push(name);
        }
        blocks += code.matches("unsafe {").count();
    }
    assert_eq!(
        allowed,
        ["coordinator/src/main.rs"],
        "the coordinator (its tests and benches too) allows unsafe code in its main.rs alone"
    );
    assert_eq!(blocks, 1, "the coordinator's one unsafe block is mallopt's");
    assert!(lints(&text, "[workspace.lints.rust").contains(&"unsafe_code=\"forbid\"".to_string()));
    let runtime = std::fs::read_to_string(root().join("runtime/Cargo.toml")).unwrap();
    assert!(
        lints(&runtime, "[lints.clippy")
            .contains(&"undocumented_unsafe_blocks=\"deny\"".to_string()),
        "runtime's unsafe blocks must say why they are sound"
    );
}

/// A version `1.88` or `1.88.0` as numbers to compare.
fn version(v: &str) -> Vec<u64> {
    let mut parts: Vec<u64> = v
        .split('.')
        .map(|p| p.parse().unwrap_or_else(|_| panic!("a version: {v}")))
        .collect();
    parts.resize(3, 0);
    parts
}

#[test]
fn no_dependency_needs_a_newer_rust_than_the_workspace_says() {
    let m = metadata();
    let members: BTreeSet<&str> = m["workspace_members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|id| id.as_str().unwrap())
        .collect();
    let packages = m["packages"].as_array().unwrap();
    let ours = packages
        .iter()
        .find(|p| members.contains(p["id"].as_str().unwrap()))
        .and_then(|p| p["rust_version"].as_str())
        .expect("the workspace states its rust-version");
    let newer: Vec<String> = packages
        .iter()
        .filter_map(|p| {
            let needs = p["rust_version"].as_str()?;
            (version(needs) > version(ours))
                .then(|| format!("{} {} needs {needs}", p["name"], p["version"]))
        })
        .collect();
    assert!(
        newer.is_empty(),
        "the workspace says rust-version = {ours}, but: {newer:?}"
    );
}

/// Every run configuration in the repository named "paper" says its
/// engine (1, the paper run's): one that names none starts on the default
/// engine of new runs, unlike the coordinator's default paper run.
#[test]
fn every_run_called_paper_names_engine_1() {
    let mut files = Vec::new();
    let mut dirs = vec![root().to_path_buf()];
    while let Some(d) = dirs.pop() {
        for entry in std::fs::read_dir(d).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if path.is_dir() {
                if !name.starts_with('.') && name != "target" && name != "node_modules" {
                    dirs.push(path);
                }
            } else if [".toml", ".yaml", ".yml", ".env"]
                .iter()
                .any(|e| name.ends_with(e))
            {
                files.push(path);
            }
        }
    }
    let mut paper = Vec::new();
    for path in files {
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        if text.contains("name = \"paper\"") {
            let file = path.strip_prefix(root()).unwrap().display().to_string();
            assert!(
                text.lines()
                    .any(|l| l.trim_start().starts_with("engine = 1")),
                "{file} defines a run \"paper\" that names no engine 1"
            );
            paper.push(file);
        }
    }
    assert!(
        paper.iter().any(|f| f.contains("configmap"))
            && paper.iter().any(|f| f.ends_with("experiments/paper.toml")),
        "the paper runs found: {paper:?}"
    );
}

/// Every environment variable the binaries read is in deploy/README.md's
/// table, so compose and Kubernetes users can find it.
#[test]
fn every_environment_variable_is_documented_for_deployment() {
    let table = std::fs::read_to_string(root().join("deploy/README.md")).unwrap();
    let mut missing = Vec::new();
    for dir in ["coordinator/src", "worker/src", "shell/src"] {
        for (file, code) in sources(dir) {
            for (i, needle) in code.match_indices("env = \"") {
                let name = code[i + needle.len()..].split('"').next().unwrap();
                // `#[arg(env = "…")]`'s, not `cfg(target_env = "gnu")`.
                if !name.starts_with("EVOCTF_") && name != "RUST_LOG" {
                    continue;
                }
                if !table.contains(&format!("`{name}`")) {
                    missing.push(format!("{file}: {name}"));
                }
            }
        }
    }
    assert!(missing.is_empty(), "not in deploy/README.md: {missing:?}");
}
