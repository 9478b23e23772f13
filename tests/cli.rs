//! The `limber` binary as a user runs it.

use std::process::Command;

fn limber(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_limber"))
        .args(args)
        .output()
        .expect("run limber");
    (
        out.status.success(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

#[test]
fn tasks_prints_the_suite_as_markdown_and_json() {
    let (ok, md, _) = limber(&["tasks"]);
    assert!(ok);
    assert_eq!(md.lines().filter(|l| l.starts_with("| (")).count(), 13);
    let (ok, json, _) = limber(&["tasks", "--json"]);
    assert!(ok);
    let tasks: Vec<serde_json::Value> = serde_json::from_str(&json).unwrap();
    let letters: String = tasks.iter().map(|t| t["letter"].as_str().unwrap()).collect();
    assert_eq!(letters, "abcdefghijklm");
    for t in &tasks {
        for field in [
            "env",
            "perturbation",
            "schedule",
            "training_distribution",
            "group",
            "horizon",
        ] {
            assert!(!t[field].is_null(), "task {} lacks {field}", t["letter"]);
        }
    }
    assert_eq!(tasks[2]["schedule"]["schedule"], "switch");
    assert_eq!(tasks[1]["training_distribution"], "outside");
}

#[test]
fn an_unknown_env_is_a_clear_error() {
    let (ok, _, err) = limber(&["bench", "env", "--env", "dog"]);
    assert!(!ok);
    assert!(err.contains("unknown env 'dog'") && err.contains("cheetah"), "{err}");
}
