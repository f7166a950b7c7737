//! The C example (`examples/c/robot.c`), compiled with the machine's C
//! compiler against `libevoctf` and `include/evoctf.h`, loads an exported
//! champion (`examples/champion.json`, and its compact form), is fed the
//! sensor frames recorded in a replay of that champion's game, and prints
//! exactly the outputs the Rust controller computes from the same frames.

use arena::{Controller as Side, Game, GameConfig, World};
use evoctf::Controller;
use std::path::{Path, PathBuf};
use std::process::Command;

fn manifest() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Where cargo put `libevoctf` for this test: beside the test binary.
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().to_path_buf();
    assert!(
        dir.join("libevoctf.so").exists() || dir.join("libevoctf.a").exists(),
        "libevoctf is not in {}",
        dir.display()
    );
    dir
}

fn compile(out: &Path) {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let lib = library_dir();
    let status = Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"])
        .arg("-I")
        .arg(manifest().join("include"))
        .arg(manifest().join("examples/c/robot.c"))
        .arg("-L")
        .arg(&lib)
        .arg("-levoctf")
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .arg("-o")
        .arg(out)
        .status()
        .unwrap_or_else(|e| panic!("cannot run the C compiler {cc}: {e}"));
    assert!(status.success(), "{cc} failed to compile robot.c");
}

/// The champion's game against KB in fig6, with robot 0's sensor readings
/// recorded, as the frames a robot would feed its controller.
fn recorded_frames(champion: &str) -> Vec<Vec<f32>> {
    let genome = neural::GenomeDocument::from_json(champion).unwrap().genome;
    let net = neural::Network::new(&genome);
    let world = World::builtin("fig6").unwrap();
    let game = Game::new(
        &world,
        &GameConfig::default(),
        Side::Network(&net),
        Side::KnowledgeBased,
        1,
    )
    .unwrap();
    let (_, replay) = game.run_with_replay(Some(0));
    let sensor = replay.sensor.expect("the replay records robot 0's sensor");
    assert!(sensor.readings.len() > 20, "a game of a few ticks only");
    sensor
        .readings
        .iter()
        .map(|frame| frame.iter().map(|&r| f32::from(r) / 255.0).collect())
        .collect()
}

fn run(robot: &Path, genome: &Path, frames: &Path) -> std::process::Output {
    Command::new(robot)
        .arg(genome)
        .arg(frames)
        .output()
        .unwrap()
}

#[test]
fn the_c_example_steps_an_exported_champion_exactly_as_rust_does() {
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("robot");
    compile(&robot);

    let champion = std::fs::read_to_string(manifest().join("examples/champion.json")).unwrap();
    let json = dir.path().join("champion.json");
    std::fs::write(&json, &champion).unwrap();
    let genome = neural::GenomeDocument::from_json(&champion).unwrap().genome;
    let bin = dir.path().join("champion.bin");
    std::fs::write(&bin, proto::genome_to_compact(&genome)).unwrap();

    let frames = recorded_frames(&champion);
    let text: String = frames
        .iter()
        .map(|f| {
            f.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(" ")
                + "\n"
        })
        .collect();
    let frames_file = dir.path().join("frames.txt");
    std::fs::write(&frames_file, text).unwrap();

    let mut rust = Controller::from_json(&champion).unwrap();
    let expected: Vec<[f64; 2]> = frames
        .iter()
        .map(|f| {
            let mut out = [0.0; 2];
            rust.step_f32(f, &mut out).unwrap();
            out
        })
        .collect();
    assert!(
        expected.iter().any(|o| o != &expected[0]),
        "the controller answers every frame alike: a poor check"
    );

    for genome_file in [&json, &bin] {
        let out = run(&robot, genome_file, &frames_file);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "robot failed: {stderr}");
        assert!(stderr.contains("150 inputs, 2 outputs"), "{stderr}");
        let lines: Vec<[f64; 2]> = String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| {
                let v: Vec<f64> = l.split(' ').map(|x| x.parse().unwrap()).collect();
                [v[0], v[1]]
            })
            .collect();
        assert_eq!(lines.len(), frames.len());
        for (t, (c, r)) in lines.iter().zip(&expected).enumerate() {
            assert_eq!(
                c.map(f64::to_bits),
                r.map(f64::to_bits),
                "frame {t} from {}: C printed {c:?}, Rust computed {r:?}",
                genome_file.display()
            );
        }
    }
}

#[test]
fn the_c_example_reports_bad_input_with_the_librarys_message() {
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("robot");
    compile(&robot);
    let champion = std::fs::read_to_string(manifest().join("examples/champion.json")).unwrap();

    let cut = dir.path().join("cut.json");
    std::fs::write(&cut, &champion[..champion.len() / 2]).unwrap();
    let frames = dir.path().join("frames.txt");
    std::fs::write(&frames, "0.5 0.5 0.5\n").unwrap();
    let out = run(&robot, &cut, &frames);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("genome JSON: "), "{stderr}");
    assert!(stderr.contains("(status 2)"), "{stderr}");

    let json = dir.path().join("champion.json");
    std::fs::write(&json, &champion).unwrap();
    let out = run(&robot, &json, &frames);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("frame 0: step: expected 150 inputs, found 3 (status 4)"),
        "{stderr}"
    );

    let garbage = dir.path().join("garbage.bin");
    std::fs::write(&garbage, [0x0a, 0xff, 0xff, 0xff, 0xff, 0x0f]).unwrap();
    let out = run(&robot, &garbage, &frames);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("compact genome: "), "{stderr}");
}
