//! Crash safety as a user meets it: `limber train` and `limber eval` killed with SIGKILL at
//! seeded random moments, then resumed (or run again), finish with exactly the result of an
//! uninterrupted run; a disk that fills up during a checkpoint or dataset write leaves the
//! previous files intact and the run resumable.

use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SMALL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/adapt/tests/small.toml");
/// Kill points per command.
const KILLS: usize = 10;

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("limber-crash-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn limber(args: &[&str]) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_limber"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// Files under `dir`, recursively: a run's progress as it is written.
fn files_under(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    entries
        .flatten()
        .map(|e| if e.path().is_dir() { files_under(&e.path()) } else { 1 })
        .sum()
}

/// Where to kill a run: once `files` files exist in its folder, plus `delay`.
#[derive(Debug, Clone, Copy)]
struct KillPoint {
    files: usize,
    delay: Duration,
}

/// Runs `args` writing into `out`, kills it with SIGKILL at `at`; false if it had finished by
/// then. Counting files rather than timing from the start keeps the kill inside the run however
/// loaded the machine is.
fn kill_at(args: &[&str], out: &Path, at: KillPoint) -> bool {
    let mut child = Command::new(env!("CARGO_BIN_EXE_limber"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    while files_under(out) < at.files {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let start = Instant::now();
    while start.elapsed() < at.delay {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    true
}

/// Every tensor of a run folder's checkpoint (parameters and Adam moments).
fn tensors(dir: &Path) -> Vec<(String, Vec<f32>)> {
    let ck = dynamics::Checkpoint::<f32>::load(dir.join("checkpoint.safetensors")).unwrap();
    ck.tensors.into_iter().map(|(n, t)| (n, t.data().to_vec())).collect()
}

/// Kill points spread over a whole run that wrote `files` files in `wall`, seeded: after a
/// random number of them, plus a random part of the mean time between two.
fn kill_points(files: usize, wall: Duration, seed: u64) -> Vec<KillPoint> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let gap = wall / files.max(1) as u32;
    (0..KILLS)
        .map(|_| KillPoint {
            files: rng.random_range(0..files),
            delay: gap.mul_f64(rng.random_range(0.0..1.0)),
        })
        .collect()
}

#[test]
fn train_killed_anywhere_resumes_to_the_uninterrupted_tensors() {
    let whole = temp("train-whole");
    let clock = Instant::now();
    let (ok, err) = limber(&["train", "--config", SMALL, "--out", whole.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let expected = tensors(&whole);
    let mut killed = 0;
    let points = kill_points(files_under(&whole), clock.elapsed(), 7);
    for (i, at) in points.into_iter().enumerate() {
        let dir = temp(&format!("train-{i}"));
        let out = dir.to_str().unwrap();
        killed += kill_at(&["train", "--config", SMALL, "--out", out, "--json"], &dir, at) as usize;
        let (ok, err) = limber(&["train", "--config", SMALL, "--out", out, "--resume", "--json"]);
        assert!(ok, "kill {i} at {at:?}: {err}");
        assert_eq!(tensors(&dir), expected, "kill {i} at {at:?}");
    }
    assert!(
        killed >= KILLS / 2,
        "only {killed} of {KILLS} runs were still running when killed"
    );
}

#[test]
fn eval_killed_anywhere_finishes_with_the_uninterrupted_table() {
    let args = |out: &str| -> Vec<String> {
        [
            "eval",
            "--config",
            SMALL,
            "--tasks",
            "k",
            "--methods",
            "mb,gbac,true-model",
            "--seeds",
            "2",
            "--json",
            "--out",
            out,
        ]
        .map(String::from)
        .to_vec()
    };
    let run = |out: &str| {
        let a = args(out);
        let o = Command::new(env!("CARGO_BIN_EXE_limber"))
            .args(&a)
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let table: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        table
    };
    let whole = temp("eval-whole");
    let clock = Instant::now();
    let expected = run(whole.to_str().unwrap());
    let mut killed = 0;
    let points = kill_points(files_under(&whole), clock.elapsed(), 11);
    for (i, at) in points.into_iter().enumerate() {
        let dir = temp(&format!("eval-{i}"));
        let a = args(dir.to_str().unwrap());
        killed += kill_at(&a.iter().map(String::as_str).collect::<Vec<_>>(), &dir, at) as usize;
        assert_eq!(run(dir.to_str().unwrap()), expected, "kill {i} at {at:?}");
    }
    assert!(
        killed >= KILLS / 2,
        "only {killed} of {KILLS} evals were still running when killed"
    );
}

#[test]
fn a_full_disk_during_a_write_keeps_the_previous_files_and_the_run_resumes() {
    let whole = temp("disk-whole");
    let (ok, err) = limber(&["train", "--config", SMALL, "--out", whole.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let expected = tensors(&whole);
    for file in ["data.safetensors", "checkpoint.safetensors"] {
        let dir = temp(&format!("disk-{file}"));
        let out = dir.to_str().unwrap();
        // Stop after the first iteration's checkpoint.
        let mut child = Command::new(env!("CARGO_BIN_EXE_limber"))
            .args(["train", "--config", SMALL, "--out", out, "--json"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let ck = dir.join("checkpoint.safetensors");
        while !ck.exists() {
            std::thread::sleep(Duration::from_millis(2));
        }
        child.kill().unwrap();
        child.wait().unwrap();
        let before = std::fs::read(&ck).unwrap();
        let data_before = std::fs::read(dir.join("data.safetensors")).unwrap();
        // The next write of `file` goes through its temporary file, here a full device.
        let tmp = dir.join(format!("{file}.tmp"));
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink("/dev/full", &tmp).unwrap();
        let (ok, err) = limber(&["train", "--out", out, "--resume", "--json"]);
        assert!(!ok, "a write to a full disk succeeded");
        assert!(
            err.contains(file) && err.to_lowercase().contains("no space"),
            "{file}: {err}"
        );
        assert_eq!(
            std::fs::read(&ck).unwrap(),
            before,
            "{file}: the previous checkpoint changed"
        );
        if file == "data.safetensors" {
            assert_eq!(
                std::fs::read(dir.join(file)).unwrap(),
                data_before,
                "the previous dataset changed"
            );
        }
        dynamics::Checkpoint::<f32>::load(&ck).unwrap();
        // Space again: the run resumes to the uninterrupted result.
        std::fs::remove_file(&tmp).unwrap();
        let (ok, err) = limber(&["train", "--out", out, "--resume", "--json"]);
        assert!(ok, "{file}: {err}");
        assert_eq!(tensors(&dir), expected, "{file}");
    }
}
