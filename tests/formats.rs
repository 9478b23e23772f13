//! docs/reference/formats.md against what the code writes: a small training run, a rollout of
//! it, its checkpoint and MCAP log, and the committed eval, meta-imitation and meta-RL folders must hold
//! exactly the files, keys and channels the page's tables name.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn page() -> String {
    std::fs::read_to_string(root().join("docs/reference/formats.md")).unwrap()
}

/// The backticked names in the first column of the first table after `heading`. An entry
/// `` `a.png`, `.svg` `` names `a.png` and `a.svg`.
fn names(md: &str, heading: &str) -> BTreeSet<String> {
    let at = md
        .find(&format!("\n{heading}\n"))
        .unwrap_or_else(|| panic!("no heading {heading}"));
    let mut out = BTreeSet::new();
    let rows = md[at..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2);
    for row in rows {
        let cell = row.split('|').nth(1).unwrap();
        let mut last = String::new();
        for name in cell.split('`').skip(1).step_by(2) {
            let name = match name.strip_prefix('.') {
                Some(ext) if !last.is_empty() => format!("{}.{ext}", last.rsplit_once('.').unwrap().0),
                _ => name.to_string(),
            };
            last = name.clone();
            out.insert(name);
        }
    }
    assert!(!out.is_empty(), "{heading}: no table");
    out
}

fn files(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

/// A safetensors header's metadata keys, read as another tool reads them: 8 bytes of length,
/// then JSON.
fn safetensors_metadata(path: &Path) -> BTreeSet<String> {
    let bytes = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    header["__metadata__"].as_object().unwrap().keys().cloned().collect()
}

fn limber(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_limber")).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "limber {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_run_and_rollout_folders_checkpoint_and_log_are_what_the_page_says() {
    let md = page();
    let dir = std::env::temp_dir().join(format!("limber-formats-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (run, rollout) = (dir.join("run"), dir.join("rollout"));
    let small = root().join("adapt/tests/small.toml");
    limber(&[
        "train",
        "--config",
        small.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert_eq!(
        files(&run),
        names(&md, "## A training run folder (`limber train --out DIR`)")
    );

    assert_eq!(
        safetensors_metadata(&run.join("checkpoint.safetensors")),
        names(&md, "### A model checkpoint (`checkpoint.safetensors`)")
    );

    let checkpoint = run.join("checkpoint.safetensors");
    limber(&[
        "rollout",
        "--checkpoint",
        checkpoint.to_str().unwrap(),
        "--task",
        "c",
        "--steps",
        "40",
        "--out",
        rollout.to_str().unwrap(),
    ]);
    // The video is the one file that needs `--video` (and EGL): tests/video.rs makes it.
    let mut want = names(&md, "## A rollout folder (`limber rollout --out DIR`, `limber demo`)");
    assert!(want.remove("rollout.mp4"));
    assert_eq!(files(&rollout), want);

    let bytes = std::fs::read(rollout.join("rollout.mcap")).unwrap();
    // The channels the file declares (a short rollout has no perturbation message, say).
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let topics: BTreeSet<String> = summary.channels.values().map(|c| c.topic.clone()).collect();
    let mut want = names(&md, "### MCAP channels");
    assert!(want.remove("/camera"), "frames are logged with --video only");
    assert_eq!(topics, want);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_committed_eval_and_imitation_folders_are_what_the_page_says() {
    let md = page();
    // A finished eval (without its models) and a study in parts (with them).
    let (eval, study) = (
        root().join("docs/eval-standard"),
        root().join("docs/cheetah-comparison"),
    );
    let rollout = study.join("rollouts/a-gbac-t0-0.json");
    let value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(rollout).unwrap()).unwrap();
    let keys: BTreeSet<String> = value.as_object().unwrap().keys().cloned().collect();
    assert_eq!(keys, names(&md, "A rollout's cache file is a JSON object:"));
    let listed = names(&md, "## An eval folder (`limber eval --out DIR`)");
    let on_page = |f: &str| {
        listed
            .iter()
            .any(|n| n.starts_with(f) || (f.starts_with("eval_") && n.starts_with("eval_GROUP")))
    };
    for f in files(&eval)
        .into_iter()
        .filter(|f| eval.join(f).is_file() || f == "rollouts")
    {
        assert!(on_page(&f), "docs/eval-standard/{f} is not on the page");
    }
    assert!(study.join("models/cheetah-mb-s0/checkpoint.safetensors").exists() && on_page("models"));

    let imitation = root().join("docs/imitate-quick");
    let listed = names(
        &md,
        "## A meta-imitation experiment folder (`limber imitate … --out DIR`)",
    );
    for f in files(&imitation) {
        assert!(
            listed.iter().any(|n| n.starts_with(&f)),
            "docs/imitate-quick/{f} is not on the page"
        );
    }
    let row: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(imitation.join("rows/mil-10-1.json")).unwrap()).unwrap();
    let keys: Vec<&String> = row.as_object().unwrap().keys().collect();
    let page_row = md
        .lines()
        .find(|l| l.contains("`rows/METHOD-SIZE-SHOTS.json`"))
        .unwrap();
    for k in keys {
        assert!(page_row.contains(k.as_str()), "a row's key {k} is not on the page");
    }
}

#[test]
fn the_committed_meta_rl_folder_is_what_the_page_says() {
    let md = page();
    let folder = root().join("docs/meta-rl/nav");
    let listed = names(&md, "## A meta-RL experiment folder (`limber meta-rl --out DIR`)");
    for f in files(&folder) {
        assert!(
            listed.iter().any(|n| n.starts_with(&f)),
            "docs/meta-rl/nav/{f} is not on the page"
        );
    }
    let model = folder.join("models/maml-s0");
    let want: BTreeSet<String> = ["policy.safetensors", "best.safetensors", "train.jsonl"]
        .map(String::from)
        .into();
    assert_eq!(files(&model), want);
    let line = std::fs::read_to_string(model.join("train.jsonl")).unwrap();
    let line: serde_json::Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
    let keys: BTreeSet<String> = line.as_object().unwrap().keys().cloned().collect();
    assert_eq!(keys, names(&md, "A line of `train.jsonl` is one iteration:"));
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(folder.join("results/maml-s0.json")).unwrap()).unwrap();
    let page_row = md.lines().find(|l| l.contains("`results/METHOD-sSEED.json`")).unwrap();
    for k in result.as_object().unwrap().keys() {
        assert!(page_row.contains(k.as_str()), "a result's key {k} is not on the page");
    }
    let header = safetensors_metadata(&model.join("best.safetensors"));
    assert_eq!(
        header,
        names(&md, "### Policies (`policy.safetensors`, `best.safetensors`)")
    );
}

#[test]
fn a_policy_run_folder_is_what_the_page_says() {
    let md = page();
    let dir = std::env::temp_dir().join(format!("limber-formats-rl-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    limber(&[
        "rl",
        "train",
        "--steps",
        "2000",
        "--batch",
        "1000",
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(
        files(&dir),
        names(&md, "## A policy run folder (`limber rl train --out DIR`)")
    );
    let line = std::fs::read_to_string(dir.join("train.jsonl")).unwrap();
    let line: serde_json::Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
    let keys: BTreeSet<String> = line.as_object().unwrap().keys().cloned().collect();
    assert_eq!(keys, names(&md, "A line of a policy run's `train.jsonl`:"));
    assert_eq!(
        safetensors_metadata(&dir.join("policy.safetensors")),
        names(&md, "### Policies (`policy.safetensors`, `best.safetensors`)")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
