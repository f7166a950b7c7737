//! Running the `evoctf` binary as a user does.

use std::process::Command;

/// Runs `evoctf ARGS`: whether it succeeded, its stdout and its stderr.
pub fn evoctf(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_evoctf"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}
