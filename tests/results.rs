//! The committed results come back from the committed data: every eval table from its experiment's
//! config and rollouts (every rollout found under its key; nothing would be trained or run), and
//! the results pages of `limber report`, on any CPU.

use runlib::eval::{eval_spec, EvalArgs};
use runlib::report::{registry, Committed, Experiment};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_committed_eval_tables_rebuild_from_their_rollouts() {
    // Tests run from the repository's root, where `limber eval` names its paths from.
    let registry = registry().unwrap();
    let tables: Vec<(&Experiment, &Committed)> = registry
        .evals
        .iter()
        .flat_map(|e| e.committed.iter().map(move |c| (e, c)))
        .collect();
    assert!(tables.len() >= 7, "the registry names the committed tables");
    for (e, t) in &tables {
        let spec = e.spec(Some(t)).unwrap();
        let cells = e.cells(&spec).unwrap();
        let committed = std::fs::read_to_string(root().join(&e.out).join(&t.file)).unwrap();
        if t.file.ends_with(".json") {
            // Every value the committed table holds comes back (tables written before a field
            // existed lack it).
            let committed: serde_json::Value = serde_json::from_str(&committed).unwrap();
            let committed = committed.get("cells").unwrap_or(&committed).as_array().unwrap();
            let rebuilt = serde_json::to_value(&cells).unwrap();
            assert_eq!(rebuilt.as_array().unwrap().len(), committed.len(), "{}", e.name);
            for (new, old) in rebuilt.as_array().unwrap().iter().zip(committed) {
                for (key, value) in old.as_object().unwrap() {
                    assert_eq!(&new[key], value, "{}/{}: {key} of {}", e.name, t.file, old["task"]);
                }
            }
            // Its page comes back byte for byte.
            let aggregate = adapt::eval::aggregate(&cells);
            let page = runlib::eval::page(&spec, &cells, aggregate.as_ref()).unwrap();
            let committed = std::fs::read_to_string(root().join(&e.out).join("eval.md")).unwrap();
            assert!(
                page == committed,
                "{}/eval.md differs from the page its rollouts give:\n{page}",
                e.out.display()
            );
        } else {
            let table = adapt::eval::markdown(&cells, &spec.methods);
            assert!(committed.contains(&table), "{}/{}: rebuilt\n{table}", e.name, t.file);
        }
    }
}

fn limber(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_limber"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap()
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

#[test]
fn the_results_pages_come_back_byte_for_byte_from_the_committed_data() {
    // As a user would: into an empty folder (docs/results deleted), then the committed pages and
    // the README's block checked in place.
    let dir = std::env::temp_dir().join(format!("limber-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = limber(&["report", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let committed = files(&root().join("docs/results"));
    let names: Vec<&str> = committed.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        files(&dir),
        committed,
        "docs/results/ ({names:?}) differs from `limber report`'s"
    );
    let out = limber(&["report", "--check"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    // A page edited by hand is named.
    let page = dir.join("speed.md");
    std::fs::write(&page, "# edited\n").unwrap();
    let out = limber(&["report", "--check", "--out", dir.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("speed.md") && !err.contains("ablations.md"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_changed_value_of_an_experiment_misses_its_cached_rollouts() {
    // The key names what a rollout depends on: GBAC's test-time step is part of GBAC's rollouts
    // alone, so MB's stay cached.
    let dir = std::env::temp_dir().join(format!("limber-results-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("configs/experiments/eval-standard-pier-ks4.toml")).unwrap();
    let changed = dir.join("changed.toml");
    assert!(
        text.trim_end().ends_with("horizon = 15"),
        "the file ends in its [eval] table"
    );
    std::fs::write(&changed, format!("{text}alpha = 0.02\n")).unwrap();
    let spec = eval_spec(&EvalArgs {
        preset: "standard".into(),
        config: Some(changed),
        planner: None,
        tasks: Some("g".into()),
        task_files: vec![],
        methods: vec!["gbac".into(), "mb".into()],
        seeds: 5,
        train_seeds: 1,
        trained_only: false,
        seed: None,
        out: root().join("docs/eval-standard/pier-ks4"),
    })
    .unwrap();
    let plan = spec.plan().unwrap();
    let missing: Vec<_> = plan.missing().iter().map(|j| j.method.name()).collect();
    assert_eq!(missing, ["gbac"; 5]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn old_rollout_files_migrate_to_the_committed_ones() {
    // Files as Limber wrote them before hashed keys (copies of committed ones as they were, one
    // per kind of key, with and without a checksum), rewritten into exactly the files committed
    // since.
    let fixtures = root().join("tests/fixtures/legacy-rollouts");
    for folder in ["eval-standard", "ablation-kstep/eval"] {
        let dir = std::env::temp_dir().join(format!("limber-migrate-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("rollouts")).unwrap();
        let old = fixtures.join(folder);
        let mut names: Vec<_> = std::fs::read_dir(&old)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        assert!(!names.is_empty(), "fixtures in {}", old.display());
        for name in &names {
            std::fs::copy(old.join(name), dir.join("rollouts").join(name)).unwrap();
        }
        assert_eq!(adapt::eval::migrate(&dir).unwrap(), names.len());
        // Under today's names (with the training seed of a learned method's model).
        let migrated: Vec<_> = std::fs::read_dir(dir.join("rollouts"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(migrated.len(), names.len());
        for name in &migrated {
            let text = std::fs::read_to_string(dir.join("rollouts").join(name)).unwrap();
            let committed = root().join("docs").join(folder).join("rollouts").join(name);
            assert_eq!(
                text,
                std::fs::read_to_string(&committed).unwrap_or_default(),
                "{folder}/{name:?}"
            );
        }
        // Once migrated, nothing is left to rewrite.
        assert_eq!(adapt::eval::migrate(&dir).unwrap(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
    // An old file altered by hand no longer matches its checksum: refused, named, left as it is.
    let dir = std::env::temp_dir().join(format!("limber-migrate-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(fixtures.join("ablation-kstep/eval/b-gbac-3.json")).unwrap();
    let altered = text.replace("\"ret\":", "\"ret\":1");
    std::fs::write(dir.join("b-gbac-3.json"), &altered).unwrap();
    let e = adapt::eval::migrate(&dir).unwrap_err().to_string();
    assert!(e.contains("b-gbac-3.json") && e.contains("checksum"), "{e}");
    assert_eq!(std::fs::read_to_string(dir.join("b-gbac-3.json")).unwrap(), altered);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_gain_family_trains_on_its_task_file_and_its_test_tasks_lie_inside_it() {
    let doc = adapt::config::Document::load(&root().join("configs/experiments/cheetah-gains.toml")).unwrap();
    let cfg = doc.resolve(&adapt::config::Overrides::default()).unwrap();
    let trains_on = cfg.train.task.and_then(|t| t.task()).expect("a training task").schedule;
    let file = envs::Task::load(&root().join("configs/tasks/gains-training.toml")).unwrap();
    assert_eq!(
        trains_on, file.schedule,
        "configs/tasks/gains-training.toml is what it trains on"
    );
    for name in ["gains-weak-front", "gains-weak-back", "gains-mixed"] {
        let task = envs::Task::load(&root().join(format!("configs/tasks/{name}.toml"))).unwrap();
        match task.schedule {
            envs::Schedule::Fixed(envs::Perturbation::ActuatorGains { gains }) => {
                assert!(gains.iter().all(|g| (0.3..=1.5).contains(g)), "{name}: {gains:?}")
            }
            s => panic!("{name}: {s:?}"),
        }
    }
}
