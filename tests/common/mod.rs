//! What the end-to-end tests share: running the binary, and a fresh folder per test.
#![allow(dead_code)] // each test binary uses its own part

use std::process::Command;

/// `limber ARGS…`: whether it succeeded, its standard output and error (no backtraces).
pub fn limber(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_limber"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("run limber");
    (
        out.status.success(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

/// An empty folder of this process for test `name` of `suite`.
pub fn fresh_dir(suite: &str, name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("limber-{suite}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
