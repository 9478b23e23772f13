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

fn temp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("limber-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn a_killed_training_run_resumes_with_nothing_lost() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/adapt/tests/small.toml");
    let (killed, whole) = (temp("killed"), temp("whole"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_limber"))
        .args(["train", "--config", config, "--out", killed.to_str().unwrap()])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it as soon as the first iteration's checkpoint is on disk.
    let ck = killed.join("checkpoint.safetensors");
    while !ck.exists() {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run was killed before it finished");
    let (ok, _, err) = limber(&["train", "--out", killed.to_str().unwrap(), "--resume"]);
    assert!(ok, "{err}");
    let (ok, _, err) = limber(&["train", "--config", config, "--out", whole.to_str().unwrap()]);
    assert!(ok, "{err}");
    // Every tensor (parameters and Adam moments) identical; the header's key order may differ.
    let read = |d: &std::path::Path| dynamics::Checkpoint::<f32>::load(d.join("checkpoint.safetensors")).unwrap();
    let (a, b) = (read(&killed), read(&whole));
    assert_eq!(a.tensors.len(), b.tensors.len());
    for ((na, ta), (nb, tb)) in a.tensors.iter().zip(&b.tensors) {
        assert!(na == nb && ta.data() == tb.data(), "tensor {na} differs after resuming");
    }
    assert_eq!(a.metadata["iterations_done"], b.metadata["iterations_done"]);
}

#[test]
fn demo_writes_its_log_and_pictures_and_prints_json() {
    let out = temp("demo");
    let (ok, stdout, err) = limber(&["demo", "--out", out.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let (pre, post) = (
        last["pre_error_median"].as_f64().unwrap(),
        last["post_error_median"].as_f64().unwrap(),
    );
    assert!(last["return"].as_f64().unwrap().is_finite());
    assert!(post < pre, "the shipped GBAC model adapts: post {post} vs pre {pre}");
    for f in [
        "rollout.mcap",
        "errors_histogram.png",
        "errors_histogram.svg",
        "errors_over_time.png",
        "errors.csv",
        "summary.md",
    ] {
        assert!(out.join(f).metadata().unwrap().len() > 0, "{f}");
    }
    // `limber errors` rebuilds the pictures from the log alone.
    std::fs::remove_file(out.join("errors.csv")).unwrap();
    let (ok, stdout, err) = limber(&["errors", out.to_str().unwrap()]);
    assert!(ok && stdout.contains("post-update"), "{err}");
    let csv = std::fs::read_to_string(out.join("errors.csv")).unwrap();
    assert!(csv.lines().count() > 900 && csv.starts_with("t,k,pre,post"));
    // A checkpoint for another env is refused, naming both.
    let ck = out.join("checkpoint.safetensors");
    let (ok, _, err) = limber(&[
        "rollout",
        "--checkpoint",
        ck.to_str().unwrap(),
        "--task",
        "h",
        "--out",
        temp("wrong").to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("env cheetah") && err.contains("ant"), "{err}");
}

#[test]
fn demo_plans_in_bf16_where_the_cpu_has_amx() {
    let out = temp("demo-bf16");
    let (ok, stdout, err) = limber(&["demo", "--out", out.to_str().unwrap(), "--precision", "bf16", "--json"]);
    if !dynamics::kernels::amx::available() {
        assert!(
            !ok && err.contains("AMX"),
            "without AMX, bf16 is refused naming why: {err}"
        );
        return;
    }
    assert!(ok, "{err}");
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let (pre, post) = (
        last["pre_error_median"].as_f64().unwrap(),
        last["post_error_median"].as_f64().unwrap(),
    );
    assert!(post < pre, "bf16 planning still adapts: post {post} vs pre {pre}");
    let (ok, _, err) = limber(&["demo", "--out", out.to_str().unwrap(), "--precision", "fp8"]);
    assert!(!ok && err.contains("fp8") && err.contains("bf16"), "{err}");
}
