//! Every parser Limber feeds with files fed mutated files (proptest: byte edits, insertions and
//! truncations of a valid file): configs, task files, checkpoints and datasets, a user's MJCF
//! (MuJoCo's parser behind ours) and the MCAP log `limber errors` reads. None may panic, hang or
//! abort; every bad input is an `Err`. For checkpoints the property is stronger: a mutated file
//! either fails to load or loads exactly the tensors and metadata that were saved (the checksums).
//! Cases per target: `FUZZ_CASES` (default 256; docs/guides/reliability.md says how many ran).

use proptest::prelude::*;
use std::path::PathBuf;

fn cases(default: u32) -> u32 {
    std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("limber-fuzz-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Edits: overwrite bytes, insert bytes, then maybe truncate.
#[derive(Clone, Debug)]
struct Mutation {
    overwrite: Vec<(usize, u8)>,
    insert: Vec<(usize, u8)>,
    truncate: Option<usize>,
}

fn mutation() -> impl Strategy<Value = Mutation> {
    (
        prop::collection::vec((any::<usize>(), any::<u8>()), 0..6),
        prop::collection::vec((any::<usize>(), any::<u8>()), 0..3),
        prop::option::weighted(0.2, any::<usize>()),
    )
        .prop_map(|(overwrite, insert, truncate)| Mutation {
            overwrite,
            insert,
            truncate,
        })
}

fn mutate(seed: &[u8], m: &Mutation) -> Vec<u8> {
    let mut b = seed.to_vec();
    for &(at, v) in &m.overwrite {
        let i = at % b.len().max(1);
        if i < b.len() {
            b[i] = v;
        }
    }
    for &(at, v) in &m.insert {
        b.insert(at % (b.len() + 1), v);
    }
    if let Some(n) = m.truncate {
        b.truncate(n % (b.len() + 1));
    }
    b
}

/// Text targets also get mutations that keep it UTF-8 (so the parser, not the decoder, is fuzzed).
fn mutate_text(seed: &str, m: &Mutation) -> String {
    let bytes: Vec<u8> = mutate(seed.as_bytes(), m)
        .into_iter()
        .map(|c| if c.is_ascii() { c } else { c % 128 })
        .collect();
    String::from_utf8(bytes).unwrap()
}

const CONFIG: &str = adapt::config::STANDARD;
const TASK: &str = include_str!("../configs/tasks/cheetah-training.toml");
const SWITCH_TASK: &str = "env = \"cheetah\"\nsteps = 100\n[schedule]\nschedule = \"switch\"\nat = 30\nbefore = { kind = \"none\" }\nafter = { kind = \"disabled_joint\", joint = 1 }\n";

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases(256)))]

    #[test]
    fn config_parser(m in mutation()) {
        let _ = adapt::config::Config::from_toml(&mutate_text(CONFIG, &m), "fuzz.toml");
    }

    #[test]
    fn task_files(m in mutation(), which in any::<bool>()) {
        let dir = temp("task");
        let path = dir.join("t.toml");
        std::fs::write(&path, mutate_text(if which { TASK } else { SWITCH_TASK }, &m)).unwrap();
        if let Ok(task) = envs::Task::load(&path) {
            // A task that loads is one that runs: its env builds and takes its first steps.
            let mut env = task.env().unwrap();
            env.reset(0).unwrap();
            for _ in 0..3 {
                let _ = env.step(&vec![0.1; env.act_dim()]);
            }
        }
    }
}

/// A small checkpoint's bytes and what it holds.
fn checkpoint() -> (Vec<u8>, dynamics::Checkpoint<f32>) {
    use dynamics::nn::{Mlp, Params};
    use rand::SeedableRng;
    let mlp = Mlp::new(3, &[4], 2);
    let params: Params<f32> = mlp.init(&mut rand::rngs::StdRng::seed_from_u64(1));
    let dir = temp("ck-seed");
    let path = dir.join("seed.safetensors");
    dynamics::Checkpoint::new(&params)
        .with_meta("architecture", &mlp)
        .save(&path)
        .unwrap();
    let ck = dynamics::Checkpoint::<f32>::load(&path).unwrap();
    (std::fs::read(&path).unwrap(), ck)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases(256)))]

    #[test]
    fn checkpoints_load_what_was_saved_or_nothing(m in mutation()) {
        let (seed, saved) = checkpoint();
        let dir = temp("ck");
        let path = dir.join("m.safetensors");
        std::fs::write(&path, mutate(&seed, &m)).unwrap();
        for f32_or_f64 in [true, false] {
            if f32_or_f64 {
                if let Ok(ck) = dynamics::Checkpoint::<f32>::load(&path) {
                    prop_assert_eq!(&ck.metadata, &saved.metadata);
                    prop_assert_eq!(ck.tensors.len(), saved.tensors.len());
                    for ((a, x), (b, y)) in ck.tensors.iter().zip(&saved.tensors) {
                        prop_assert_eq!(a, b);
                        prop_assert_eq!(x.data(), y.data());
                    }
                }
            } else {
                // Datasets are f64 checkpoints: the same loader, another dtype.
                let _ = dynamics::Checkpoint::<f64>::load(&path);
            }
        }
    }
}

proptest! {
    // MuJoCo compiles each case (a few ms); fewer cases.
    #![proptest_config(ProptestConfig::with_cases(cases(128)))]

    #[test]
    fn user_mjcf(m in mutation()) {
        let dir = temp("mjcf");
        // The arm is one self-contained file; the cheetah's parts include each other.
        let arm = include_str!("../envs/assets/arm_7dof.xml");
        let path = dir.join("arm.xml");
        std::fs::write(&path, mutate_text(arm, &m)).unwrap();
        if let Ok(mut env) = envs::Env::from_path(envs::EnvKind::Arm, &path) {
            env.reset(0).unwrap();
            let _ = env.step(&[0.5; 7]);
        }
    }
}

/// `limber errors` on mutated logs: it reports or fails with a message, never panics (exit 101)
/// or dies of a signal.
#[test]
fn mcap_logs_read_back_by_limber_errors() {
    let dir = temp("mcap");
    let out = dir.join("run");
    let ok = std::process::Command::new(env!("CARGO_BIN_EXE_limber"))
        .args([
            "rollout",
            "--checkpoint",
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/runlib/assets/demo/cheetah_gbac.safetensors"
            ),
            "--steps",
            "30",
            "--candidates",
            "100",
            "--horizon",
            "4",
            "--precision",
            "f32",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let seed = std::fs::read(out.join("rollout.mcap")).unwrap();
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig::with_cases(cases(64)));
    runner
        .run(&mutation(), |m| {
            let case = dir.join("case");
            std::fs::create_dir_all(&case).unwrap();
            std::fs::write(case.join("rollout.mcap"), mutate(&seed, &m)).unwrap();
            let o = std::process::Command::new(env!("CARGO_BIN_EXE_limber"))
                .args(["errors", case.to_str().unwrap()])
                .env("RUST_BACKTRACE", "0")
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            prop_assert!(o.status.code().is_some(), "killed by a signal: {err}");
            prop_assert_ne!(o.status.code(), Some(101), "panicked: {}", err);
            if !o.status.success() {
                prop_assert!(err.contains("rollout.mcap"), "the message names the file: {err}");
            }
            Ok(())
        })
        .unwrap();
}
