//! `limber fewshot` as a user runs it: the JSON line, the run folder that continues a killed run,
//! and Omniglot's folder layout written and read back.

mod common;
use common::limber;

fn temp(name: &str) -> std::path::PathBuf {
    common::fresh_dir("fewshot", name)
}

/// A config small enough for a test: 20 + 10 characters, an 8-filter network, a few steps.
const TINY: &str = r#"
methods = ["pixel-nn", "matching", "lrre", "maml"]
seed = 0
rotations = true
[glyphs]
seed = 0
background_alphabets = 3
background_characters = 20
evaluation_alphabets = 2
evaluation_characters = 10
renderings = 6
size = 28
[net]
size = 28
channels = 8
blocks = 4
[train]
steps = 3
lr = 0.001
shots = 1
queries = 2
meta_batch = 2
inner_lr = 0.4
inner_steps = 1
test_steps = 1
rounds = 3
slots = 32
key_size = 16
[eval]
episodes = 6
queries = 2
ways = [5]
shots = [1, 2]
seed = 3
"#;

fn rows(stdout: &str) -> Vec<serde_json::Value> {
    let line: serde_json::Value = serde_json::from_str(stdout.trim()).expect("one JSON line");
    line["rows"].as_array().expect("rows").clone()
}

#[test]
fn eval_prints_a_json_line_per_run_and_its_folder_continues_a_killed_run() {
    let dir = temp("eval");
    let config = dir.join("tiny.toml");
    std::fs::write(&config, TINY).unwrap();
    let out = dir.join("run");
    let args = [
        "fewshot",
        "eval",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    let (ok, stdout, stderr) = limber(&args);
    assert!(ok, "{stderr}");
    let first = rows(&stdout);
    let names: Vec<(&str, u64)> = first
        .iter()
        .map(|r| (r["method"].as_str().unwrap(), r["shots"].as_u64().unwrap()))
        .collect();
    let methods = ["pixel-nn", "matching", "lrre", "maml"];
    assert_eq!(
        names,
        methods.iter().flat_map(|m| [(*m, 1), (*m, 2)]).collect::<Vec<_>>()
    );
    for r in &first {
        let a = r["accuracy"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&a) && r["episodes"] == 6 && r["ways"] == 5, "{r}");
    }
    for m in methods {
        assert!(out.join("results").join(format!("{m}.json")).is_file(), "{m}");
    }
    // A run killed after two methods: the next one computes the rest, the same rows.
    std::fs::remove_file(out.join("results/lrre.json")).unwrap();
    std::fs::remove_file(out.join("results/maml.json")).unwrap();
    let (ok, stdout, stderr) = limber(&args);
    assert!(ok, "{stderr}");
    assert_eq!(rows(&stdout), first, "the resumed run differs");
    assert!(
        stderr.contains("training lrre") && !stderr.contains("training matching"),
        "{stderr}"
    );
    // Another config in the same folder is refused, naming the folder.
    std::fs::write(&config, TINY.replace("episodes = 6", "episodes = 7")).unwrap();
    let (ok, _, stderr) = limber(&args);
    assert!(
        !ok && stderr.contains("another config") && stderr.contains(out.to_str().unwrap()),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_glyphs_written_in_omniglots_layout_are_read_back_by_eval() {
    let dir = temp("layout");
    let glyphs = dir.join("glyphs");
    let (ok, stdout, stderr) = limber(&[
        "fewshot",
        "glyphs",
        "--preset",
        "quick",
        "--size",
        "28",
        "--out",
        glyphs.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("964 background and 659 evaluation characters"),
        "{stdout}"
    );
    let first = glyphs.join("images_background/Alphabet_01/character01");
    assert_eq!(std::fs::read_dir(&first).unwrap().count(), 20);
    // The quick preset's glyphs, read from PNG, with pixel nearest neighbour only.
    let config = dir.join("pixels.toml");
    std::fs::write(
        &config,
        TINY.replace(r#"["pixel-nn", "matching", "lrre", "maml"]"#, r#"["pixel-nn"]"#),
    )
    .unwrap();
    let (ok, stdout, stderr) = limber(&[
        "fewshot",
        "eval",
        "--config",
        config.to_str().unwrap(),
        "--omniglot",
        glyphs.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let r = rows(&stdout);
    assert_eq!(r.len(), 2);
    // The same episodes drawn from 659 evaluation characters are far easier to tell apart than chance.
    assert!(r[0]["accuracy"].as_f64().unwrap() > 0.3, "{stdout}");
    let (ok, _, stderr) = limber(&["fewshot", "eval", "--omniglot", dir.join("nothing").to_str().unwrap()]);
    assert!(
        !ok && stderr.contains("images_background") && stderr.contains("no such folder"),
        "{stderr}"
    );
    // Too few renderings for the episodes: one line naming the class, before anything trains.
    std::fs::write(&config, TINY.replace("renderings = 6", "renderings = 3")).unwrap();
    let (ok, _, stderr) = limber(&["fewshot", "eval", "--config", config.to_str().unwrap()]);
    assert!(
        !ok && stderr.contains("class Alphabet_04/character01 has 3 images"),
        "{stderr}"
    );
    let (ok, _, stderr) = limber(&["fewshot", "eval", "--preset", "huge"]);
    assert!(!ok && stderr.contains("no few-shot preset \"huge\""), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}
