//! `evoctf step` as a user runs it: a real process, a genome file, stdin.

use neural::{InitConfig, MutationConfig, Network, mutate, random_genome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::process::{Command, Stdio};

fn run_step(genome_json: &str, stdin: &str) -> (bool, String, String) {
    run_step_with(genome_json, stdin, &[])
}

fn run_step_with(genome_json: &str, stdin: &str, extra: &[&str]) -> (bool, String, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("genome.json");
    std::fs::write(&path, genome_json).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_evoctf"))
        .args(["step", "--genome"])
        .arg(&path)
        .args(extra)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // A process that refuses its genome exits before it reads a line: its
    // closed stdin is then no failure of the test (it was timing-dependent).
    if let Err(e) = child.stdin.take().unwrap().write_all(stdin.as_bytes()) {
        assert_eq!(e.kind(), std::io::ErrorKind::BrokenPipe, "{e}");
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.success(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

/// `n` random sensor frames of 150 readings, and the stdin that feeds them
/// to `evoctf step` (one JSON array a line).
fn frames(n: usize, rng: &mut ChaCha8Rng) -> (Vec<Vec<f64>>, String) {
    let frames: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..150).map(|_| rng.random_range(0.0..1.0)).collect())
        .collect();
    let stdin = frames
        .iter()
        .map(|f| serde_json::to_string(f).unwrap() + "\n")
        .collect();
    (frames, stdin)
}

#[test]
fn step_reproduces_the_library_on_random_controllers() {
    for seed in 0..5u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut genome = random_genome(150, 2, &InitConfig::default(), &mut rng).unwrap();
        for _ in 0..20 {
            genome = mutate(&genome, &MutationConfig::default(), &mut rng);
        }
        let (frames, stdin) = frames(30, &mut rng);
        let (ok, stdout, stderr) = run_step(&genome.to_json(), &stdin);
        assert!(ok, "seed {seed}: {stderr}");
        let net = Network::new(&genome);
        let mut state = net.new_state();
        let lines: Vec<&str> = stdout.lines().collect();
        assert_eq!(lines.len(), frames.len(), "seed {seed}");
        for (frame, line) in frames.iter().zip(lines) {
            let want = net.step_vec(&mut state, frame).unwrap();
            let got: Vec<f64> = serde_json::from_str(line).unwrap();
            assert_eq!(got, want, "seed {seed}");
        }
    }
}

/// `--engine 2` steps as the library's engine 2 does (inputs rounded to
/// `f32`), bit for bit; `--engine 7` is refused, naming it.
#[test]
fn step_takes_the_engine() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let genome = random_genome(150, 2, &InitConfig::default(), &mut rng).unwrap();
    let (frames, stdin) = frames(20, &mut rng);
    let (ok, stdout, stderr) = run_step_with(&genome.to_json(), &stdin, &["--engine", "2"]);
    assert!(ok, "{stderr}");
    let net = Network::new(&genome);
    let mut state = net.new_state();
    let mut want = vec![0.0; 2];
    for (frame, line) in frames.iter().zip(stdout.lines()) {
        net.step_engine_f64(neural::Engine::V2, &mut state, frame, &mut want)
            .unwrap();
        let got: Vec<f64> = serde_json::from_str(line).unwrap();
        assert_eq!(got, want);
    }
    let (ok, _, stderr) = run_step_with(&genome.to_json(), "", &["--engine", "7"]);
    assert!(!ok);
    assert!(
        stderr.contains("7 is not an engine this build has"),
        "{stderr}"
    );
}

const TINY: &str = r#"{"format":"evoctf-genome/1","inputs":1,"max_delay":1,"neurons":[{"kind":"input"},{"kind":"linear","delay":1}],"outputs":[1],"weights":[[1.0,1.0,0.0]]}"#;

#[test]
fn state_carries_over_and_blank_lines_are_skipped() {
    let (ok, stdout, _) = run_step(TINY, "[1]\n\n[2]\n[3]\n");
    assert!(ok);
    assert_eq!(stdout, "[1.0]\n[3.0]\n[6.0]\n");
}

#[test]
fn bad_lines_and_genomes_fail_with_a_message() {
    let (ok, stdout, stderr) = run_step(TINY, "[1]\n[1, 2]\n[5]\n");
    assert!(!ok);
    assert_eq!(
        stdout, "[1.0]\n",
        "output before the bad line is kept, none after"
    );
    assert!(
        stderr.contains("line 2: expected 1 inputs, found 2"),
        "{stderr}"
    );

    let (ok, _, stderr) = run_step(TINY, "not json\n");
    assert!(!ok);
    assert!(stderr.contains("line 1"), "{stderr}");

    let bad = TINY.replace(r#""delay":1"#, r#""delay":2"#);
    let (ok, _, stderr) = run_step(&bad, "[1]\n");
    assert!(!ok);
    assert!(stderr.contains("neurons[1].delay"), "{stderr}");
}
