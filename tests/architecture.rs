//! Architecture invariants that a test can check (ARCHITECTURE.md,
//! *Invariants*): the pure core depends on no I/O crate, and only the
//! coordinator's store speaks SQL.

use std::path::Path;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The `[dependencies]` of a crate of the workspace (not dev- or build-).
fn dependencies(krate: &str) -> Vec<String> {
    let text = std::fs::read_to_string(root().join(krate).join("Cargo.toml")).unwrap();
    let mut deps = Vec::new();
    let mut inside = false;
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            inside = line == "[dependencies]";
            continue;
        }
        if inside && !line.is_empty() && !line.starts_with('#') {
            if let Some((name, _)) = line.split_once(['=', '.']) {
                deps.push(name.trim().to_string());
            }
        }
    }
    deps
}

#[test]
fn the_pure_core_depends_on_no_io_crate() {
    // What the core may use: the numeric and data crates, and each other.
    let allowed = [
        "neural",
        "arena",
        "rand",
        "rand_chacha",
        "rand_distr",
        "serde",
        "serde_json",
        "serde_path_to_error",
        "toml",
        "thiserror",
        "sha2",
        "parry2d",
        "libm",
    ];
    for krate in ["neural", "arena", "evolution"] {
        let deps = dependencies(krate);
        assert!(!deps.is_empty(), "{krate} has dependencies");
        for d in &deps {
            assert!(
                allowed.contains(&d.as_str()),
                "{krate} depends on {d}, which is not one of the pure core's crates"
            );
        }
    }
}

#[test]
fn only_the_store_speaks_sql() {
    let mut offenders = Vec::new();
    for dir in [
        "neural/src",
        "arena/src",
        "evolution/src",
        "dashboard/src",
        "worker/src",
        "cli/src",
        "proto/src",
        "coordinator/src",
    ] {
        let mut dirs = vec![root().join(dir)];
        while let Some(d) = dirs.pop() {
            for entry in std::fs::read_dir(d).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    dirs.push(path);
                } else if path.extension().is_some_and(|e| e == "rs")
                    && !path.ends_with("coordinator/src/store.rs")
                {
                    let text = std::fs::read_to_string(&path).unwrap();
                    if text.contains("sqlx::") {
                        offenders.push(path.display().to_string());
                    }
                }
            }
        }
    }
    assert!(offenders.is_empty(), "SQL outside the store: {offenders:?}");
}

/// The coordinator's scheduler is sans-I/O: it names no runtime, no store,
/// no wire type and no clock (time is its callers' argument).
#[test]
fn the_scheduler_does_no_io_and_reads_no_clock() {
    let text = std::fs::read_to_string(root().join("coordinator/src/scheduler.rs")).unwrap();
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
        assert!(
            !outside_tests.contains(banned),
            "coordinator/src/scheduler.rs uses {banned}"
        );
    }
}

#[test]
fn only_the_c_interface_may_write_unsafe_code() {
    // Every crate takes the workspace lints (`unsafe_code = "forbid"`) but
    // `runtime`, whose C interface needs raw pointers; it denies unsafe
    // code outside its `ffi` module.
    let text = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let members = text
        .split_once("members = [")
        .and_then(|(_, rest)| rest.split_once(']'))
        .map(|(list, _)| list)
        .unwrap();
    for member in members.split(',').map(|m| m.trim().trim_matches('"')) {
        let manifest = std::fs::read_to_string(root().join(member).join("Cargo.toml")).unwrap();
        let inherits = manifest.contains("[lints]\nworkspace = true");
        if member == "runtime" {
            assert!(!inherits, "runtime sets its own lints");
            assert!(
                manifest.contains("unsafe_code = \"deny\""),
                "runtime denies unsafe code"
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
}
