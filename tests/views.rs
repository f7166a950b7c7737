//! The API's JSON, byte for byte: a fixed run is played to its end by a
//! real coordinator and local worker, every JSON endpoint is read, and
//! what it says is compared with `tests/golden/views.txt` (taken before
//! the engine's read model was reshaped, issue 21). Only what differs from
//! one run to the next is masked: times, durations and the process id in
//! a worker's name. Anything else that changes — a field renamed, moved,
//! reordered, formatted otherwise — fails the test. `EVOCTF_BLESS=1`
//! writes the file anew (review the diff before committing it).

use e2e::*;
use std::time::Duration;

const CONFIG: &str = r#"
name = "views"
seed = 5
population = 4
generations = 3
replays_every = 1

[game]
max_ticks = 120
# The golden file was taken on engine 1.
engine = 1

[absolute_fitness]
every = 1
games = 4
"#;

/// Keys whose values differ between two runs of the same configuration.
const VOLATILE: [&str; 10] = [
    "created_at",
    "joined_at",
    "updated_at",
    "started_at",
    "finished_at",
    "quarantined_at",
    "last_seen",
    "duration_ms",
    "elapsed_ms",
    "uptime_seconds",
];

/// `text` with the value of every `"key":` in [`VOLATILE`] replaced by
/// `"*"`, and worker names (`w<n>-<pid in hex>`) by `w<n>-*`.
fn masked(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    'scan: while !rest.is_empty() {
        for key in VOLATILE {
            let pattern = format!("\"{key}\":");
            if let Some(after) = rest.strip_prefix(pattern.as_str()) {
                out.push_str(&pattern);
                out.push_str("\"*\"");
                rest = &after[value_len(after)..];
                continue 'scan;
            }
        }
        if let Some(after) = rest.strip_prefix("\"w") {
            let digits = after.bytes().take_while(u8::is_ascii_digit).count();
            if digits > 0 && after[digits..].starts_with('-') {
                let hex = after[digits + 1..]
                    .bytes()
                    .take_while(u8::is_ascii_hexdigit)
                    .count();
                if hex > 0 && after[digits + 1 + hex..].starts_with('"') {
                    out.push_str(&format!("\"w{}-*\"", &after[..digits]));
                    rest = &after[digits + 1 + hex + 1..];
                    continue;
                }
            }
        }
        let c = rest.chars().next().unwrap();
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

/// The length of the JSON value `text` begins with: a string, or a
/// number, `null`, `true` or `false`.
fn value_len(text: &str) -> usize {
    let bytes = text.as_bytes();
    if bytes.first() == Some(&b'"') {
        let mut i = 1;
        while i < bytes.len() {
            match bytes[i] {
                b'\\' => i += 2,
                b'"' => return i + 1,
                _ => i += 1,
            }
        }
        return bytes.len();
    }
    bytes
        .iter()
        .take_while(|b| !matches!(b, b',' | b'}' | b']'))
        .count()
}

#[test]
fn every_endpoint_says_what_it_said_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("views.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let ports = Ports::new();
    let log = dir.path().join("coordinator.log");
    let _coordinator = start_coordinator(
        &dir.path().join("views.db"),
        &ports,
        &[
            "--run-config",
            config.to_str().unwrap(),
            "--local-workers",
            "1",
        ],
        &log,
    );
    let finished = |p: &str| json(ports.http, p)["status"] == "finished";
    wait_for(Duration::from_secs(300), || finished("/api/runs/1"));
    // Every exhibition is played (they go out after the tournaments).
    wait_for(Duration::from_secs(300), || {
        json(ports.http, "/api/runs/1/absolute")
            .as_array()
            .is_some_and(|a| a.len() == 3)
    });
    let champion = json(ports.http, "/api/runs/1/champion");
    let hash = champion["meta"]["id"]
        .as_str()
        .expect("the champion names its genome");
    let game = items(ports.http, "/api/runs/1/games?generation=0");
    let first = game
        .first()
        .map(|g| g["id"].to_string())
        .expect("the run has games");
    let mut said = String::new();
    for path in [
        "/api/runs".to_string(),
        "/api/runs/1".into(),
        "/api/runs/1/generations".into(),
        "/api/runs/1/games?generation=0".into(),
        "/api/runs/1/games?generation=2".into(),
        format!("/api/games/{first}"),
        "/api/runs/1/champion".into(),
        "/api/runs/1/replay".into(),
        "/api/runs/1/rollbacks".into(),
        "/api/runs/1/absolute".into(),
        format!("/api/genomes/{hash}"),
        "/api/runs/1/generations.csv".into(),
        "/healthz".into(),
        "/api/workers".into(),
        "/api/runs/77".into(),
    ] {
        let (status, body) = http(ports.http, "GET", &path, None).unwrap();
        let body = if path.ends_with(".csv") {
            // Its last column is each generation's duration.
            let rows = body
                .lines()
                .enumerate()
                .map(|(i, l)| match l.rsplit_once(',') {
                    Some((rest, _)) if i > 0 => format!("{rest},*"),
                    _ => l.to_string(),
                });
            rows.collect::<Vec<_>>().join("\n")
        } else {
            masked(&body)
        };
        said.push_str(&format!("GET {path} {status}\n{body}\n\n"));
    }
    let golden = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("golden/views.txt");
    if std::env::var_os("EVOCTF_BLESS").is_some() {
        std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
        std::fs::write(&golden, &said).unwrap();
    }
    let expected = std::fs::read_to_string(&golden).unwrap_or_default();
    if said != expected {
        let first_difference = said
            .lines()
            .zip(expected.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(said.lines().count().min(expected.lines().count()));
        panic!(
            "the API says otherwise than {} from line {}:\n  now:    {}\n  before: {}",
            golden.display(),
            first_difference + 1,
            said.lines().nth(first_difference).unwrap_or("(nothing)"),
            expected
                .lines()
                .nth(first_difference)
                .unwrap_or("(nothing)"),
        );
    }
}

#[test]
fn masking_hides_only_what_differs_between_runs() {
    let text = r#"{"id":3,"created_at":"2026-12-17T10:00:00Z","duration_ms":812,"worker":"w12-1f3a","name":"w1-x","note":"say \"created_at\":1"}"#;
    assert_eq!(
        masked(text),
        r#"{"id":3,"created_at":"*","duration_ms":"*","worker":"w12-*","name":"w1-x","note":"say \"created_at\":1"}"#
    );
}
