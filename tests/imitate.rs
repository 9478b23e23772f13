//! `limber imitate` as a user runs it: the whole experiment on a tiny config, its JSON line, the
//! table and the chart, a cached re-run, and one-line errors for a bad config or demo file.

mod common;
use common::limber;

fn temp(name: &str) -> std::path::PathBuf {
    common::fresh_dir("imitate", name)
}

/// The quick preset, shrunk to seconds (each `key = ...` line replaced).
fn tiny_config(dir: &std::path::Path) -> std::path::PathBuf {
    tiny_config_of(include_str!("../imitate/presets/quick.toml"), dir, "30")
}

/// A preset's text shrunk the same way, training `iterations` meta-steps.
fn tiny_config_of(preset: &str, dir: &std::path::Path, iterations: &str) -> std::path::PathBuf {
    let tiny = [
        ("iterations", iterations),
        ("train_tasks", "4"),
        ("demos_per_task", "2"),
        ("test_tasks", "3"),
        ("test_demos", "2"),
        ("candidates", "40"),
        ("lstm_hidden", "16"),
        ("sizes", "[2, 4]"),
        ("shots", "[1, 2]"),
        ("trials", "2"),
    ];
    let text: Vec<String> = preset
        .lines()
        .map(
            |line| match tiny.iter().find(|(k, _)| line.starts_with(&format!("{k} ="))) {
                Some((k, v)) => format!("{k} = {v}"),
                None => line.to_string(),
            },
        )
        .collect();
    let path = dir.join("tiny.toml");
    std::fs::write(&path, text.join("\n")).unwrap();
    path
}

/// `limber imitate eval --config CONFIG --out OUT --json`, which must succeed: its line and rows.
fn eval_rows(config: &std::path::Path, out: &std::path::Path) -> (String, Vec<serde_json::Value>) {
    let args = [
        "imitate",
        "eval",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    let (ok, stdout, stderr) = limber(&args);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    (stdout, v["rows"].as_array().unwrap().clone())
}

#[test]
fn eval_prints_one_json_line_and_writes_table_and_chart() {
    let dir = temp("eval");
    let config = tiny_config(&dir);
    let out = dir.join("exp");
    let args = [
        "imitate",
        "eval",
        "--domain",
        "reach",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    let (ok, stdout, stderr) = limber(&args);
    assert!(ok, "{stderr}");
    assert_eq!(stdout.lines().count(), 1, "one JSON line: {stdout}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let rows = v["rows"].as_array().unwrap();
    // random + 2 sizes × 5 methods × 2 shot counts.
    assert_eq!(rows.len(), 1 + 2 * 5 * 2, "{stdout}");
    for r in rows {
        for f in ["method", "shots", "dataset_size", "success", "trials"] {
            assert!(!r[f].is_null(), "row lacks {f}: {r}");
        }
        assert_eq!(r["trials"], 6);
        let s = r["success"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&s));
    }
    assert!(rows
        .iter()
        .any(|r| r["method"] == "mil" && r["dataset_size"] == 8 && r["shots"] == 2));
    for f in [
        "eval.md",
        "eval.json",
        "eval_imitation.png",
        "eval_imitation.svg",
        "data/train.safetensors",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // A second run reuses everything: the same line.
    let (ok, again, _) = limber(&args);
    assert!(ok);
    assert_eq!(again, stdout);

    // A finished experiment's folder refuses another config.
    let other = std::fs::read_to_string(&config)
        .unwrap()
        .replace("trials = 2", "trials = 3");
    std::fs::write(&config, other).unwrap();
    let (ok, _, stderr) = limber(&args);
    assert!(
        !ok && stderr.lines().count() == 1 && stderr.contains("another config"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn memory_variants_train_over_seeds_and_every_row_keeps_its_seed_and_task_hits() {
    let dir = temp("seeds");
    let config = tiny_config(&dir);
    let text: Vec<String> = std::fs::read_to_string(&config)
        .unwrap()
        .lines()
        .map(|l| match l {
            l if l.starts_with("methods =") => r#"methods = ["mil", "mil-lrre", "mil-matching"]"#.into(),
            l if l.starts_with("sizes =") => "sizes = [4]\ntrain_seeds = 2".into(),
            l => l.to_string(),
        })
        .collect();
    std::fs::write(&config, text.join("\n")).unwrap();
    let out = dir.join("exp");
    let (stdout, rows) = eval_rows(&config, &out);
    // random + 2 seeds × 3 methods × 2 shot counts.
    assert_eq!(rows.len(), 1 + 2 * 3 * 2, "{stdout}");
    for r in rows.iter().filter(|r| r["method"] != "random") {
        let hits: Vec<u64> = r["task_hits"]
            .as_array()
            .unwrap()
            .iter()
            .map(|h| h.as_u64().unwrap())
            .collect();
        assert_eq!(hits.len(), 3, "one count per test task: {r}");
        let success = hits.iter().sum::<u64>() as f64 / 6.0;
        assert!((r["success"].as_f64().unwrap() - success).abs() < 1e-12, "{r}");
        assert!(r["train_seed"].as_u64().is_some(), "{r}");
    }
    for m in ["mil", "mil-lrre", "mil-matching"] {
        let seeds: Vec<u64> = rows
            .iter()
            .filter(|r| r["method"] == m && r["shots"] == 1)
            .map(|r| r["train_seed"].as_u64().unwrap())
            .collect();
        assert_eq!(seeds, [0, 1], "{m}");
        // The first seed's files keep their old names; the second's differ from them.
        let (first, second) = (
            std::fs::read(out.join(format!("models/{m}-4.safetensors"))).unwrap(),
            std::fs::read(out.join(format!("models/{m}-4-seed1.safetensors"))).unwrap(),
        );
        assert_ne!(first, second, "{m}: two seeds, one model");
        assert!(out.join(format!("rows/{m}-4-1-seed1.json")).exists());
    }
    assert_eq!(eval_rows(&config, &out).0, stdout, "a second run reads every row back");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn vision_eval_renders_trains_and_scores_every_method() {
    let dir = temp("vision");
    // A vision meta-step costs about a second here: three of them show every method trains.
    let config = tiny_config_of(include_str!("../imitate/presets/vision.toml"), &dir, "3");
    let out = dir.join("exp");
    let (stdout, rows) = eval_rows(&config, &out);
    // random + 2 sizes × 4 methods (no attention for images) × 2 shot counts.
    assert_eq!(rows.len(), 1 + 2 * 4 * 2, "{stdout}");
    assert!(rows.iter().all(|r| r["method"] != "lstm-attention"));
    assert!(out.join("models/mil-4.safetensors").exists());

    // A network too small for its convolutions: one line naming the file and the field.
    let text = std::fs::read_to_string(&config)
        .unwrap()
        .replace("width = 80", "width = 4");
    std::fs::write(&config, text).unwrap();
    let stderr = demos_fails(&config, &dir.join("other"));
    assert!(
        stderr.contains("tiny.toml") && stderr.contains("policy.vision"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `limber imitate demos` with `config` into `out`, which must fail with one line: that line.
fn demos_fails(config: &std::path::Path, out: &std::path::Path) -> String {
    let (ok, _, stderr) = limber(&[
        "imitate",
        "demos",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && stderr.lines().count() == 1, "{stderr}");
    stderr
}

#[test]
fn a_bad_config_or_demo_file_is_one_line_naming_it() {
    let dir = temp("bad");
    let config = tiny_config(&dir);
    let text = std::fs::read_to_string(&config)
        .unwrap()
        .replace("meta_batch", "metabatch");
    std::fs::write(&config, text).unwrap();
    let stderr = demos_fails(&config, &dir);
    assert!(stderr.contains("tiny.toml") && stderr.contains("metabatch"), "{stderr}");

    // A file that is not a demo file where the training set should be.
    let config = tiny_config(&dir);
    let out = dir.join("exp");
    std::fs::create_dir_all(out.join("data")).unwrap();
    std::fs::write(out.join("data/train.safetensors"), b"not safetensors").unwrap();
    let stderr = demos_fails(&config, &out);
    assert!(stderr.contains("train.safetensors"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}
