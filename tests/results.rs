//! The committed eval tables come back from their committed experiment configs and rollouts:
//! every rollout is found under its key (nothing would be trained or run), and the table equals
//! the committed one, on any CPU.

use adapt::eval::{markdown, Cell};
use runlib::eval::{eval_spec, EvalArgs};
use std::path::{Path, PathBuf};

/// One committed table: its experiment config, the `limber eval` flags, the folder, and the file
/// the table was committed as.
struct Committed {
    config: &'static str,
    tasks: &'static str,
    methods: &'static str,
    out: &'static str,
    table: &'static str,
}

const TABLES: [Committed; 7] = [
    Committed {
        config: "eval-standard-2026-12-16",
        tasks: "abcdefghijklm",
        methods: "mb,mb-de,gbac,mb-oracle,true-model",
        out: "docs/eval-standard",
        table: "eval.json",
    },
    Committed {
        config: "ablation-kstep-gbac-ks4",
        tasks: "a",
        methods: "gbac",
        out: "docs/ablation-kstep/eval",
        table: "table-a.md",
    },
    Committed {
        config: "ablation-kstep-gbac-ks4",
        tasks: "bc",
        methods: "gbac",
        out: "docs/ablation-kstep/eval",
        table: "table-bc.md",
    },
    Committed {
        config: "ablation-rbac-ks4",
        tasks: "abc",
        methods: "rbac",
        out: "docs/ablation-rbac/eval-abc",
        table: "eval.json",
    },
    Committed {
        config: "eval-standard-pier-ks4",
        tasks: "g",
        methods: "gbac,mb",
        out: "docs/eval-standard/pier-ks4",
        table: "eval.json",
    },
    Committed {
        config: "eval-standard-mb-rw4",
        tasks: "abc",
        methods: "mb",
        out: "docs/eval-standard/mb-rw4",
        table: "eval-mb.md",
    },
    Committed {
        config: "eval-standard-mb-rw4",
        tasks: "abc",
        methods: "mb-de",
        out: "docs/eval-standard/mb-rw4",
        table: "eval-mb-de.md",
    },
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `t`'s spec as `limber eval` builds it from the repository's root (where tests run), so that
/// the page names the same command.
fn spec(t: &Committed) -> adapt::eval::EvalSpec {
    eval_spec(&EvalArgs {
        preset: "standard".into(),
        config: Some(PathBuf::from("configs/experiments").join(format!("{}.toml", t.config))),
        planner: None,
        tasks: Some(t.tasks.into()),
        task_files: vec![],
        methods: t.methods.split(',').map(String::from).collect(),
        seeds: 5,
        train_seeds: 1,
        trained_only: false,
        seed: None,
        out: PathBuf::from(t.out),
    })
    .unwrap()
}

/// The cells of `t`'s table, from the committed rollouts alone.
fn rebuilt(t: &Committed) -> Vec<Cell> {
    let spec = spec(t);
    let plan = spec.plan().unwrap();
    let missing: Vec<&Path> = plan.missing().iter().map(|j| j.file.as_path()).collect();
    assert!(missing.is_empty(), "{}: not found under their keys: {missing:?}", t.out);
    plan.cells().unwrap()
}

#[test]
fn the_committed_eval_tables_rebuild_from_their_rollouts() {
    for t in &TABLES {
        let cells = rebuilt(t);
        let committed = std::fs::read_to_string(root().join(t.out).join(t.table)).unwrap();
        if t.table.ends_with(".json") {
            // Every value the committed table holds comes back (tables written before a field
            // existed lack it).
            let committed: serde_json::Value = serde_json::from_str(&committed).unwrap();
            let committed = committed.get("cells").unwrap_or(&committed).as_array().unwrap();
            let rebuilt = serde_json::to_value(&cells).unwrap();
            assert_eq!(rebuilt.as_array().unwrap().len(), committed.len(), "{}", t.out);
            for (new, old) in rebuilt.as_array().unwrap().iter().zip(committed) {
                for (key, value) in old.as_object().unwrap() {
                    assert_eq!(&new[key], value, "{}/{}: {key} of {}", t.out, t.table, old["task"]);
                }
            }
            // Its page comes back byte for byte.
            let aggregate = adapt::eval::aggregate(&cells);
            let page = runlib::eval::page(&spec(t), &cells, aggregate.as_ref()).unwrap();
            let committed = std::fs::read_to_string(root().join(t.out).join("eval.md")).unwrap();
            assert!(
                page == committed,
                "{}/eval.md differs from the page its rollouts give:\n{page}",
                t.out
            );
        } else {
            let methods = cells.iter().map(|c| c.method).fold(vec![], |mut v, m| {
                if !v.contains(&m) {
                    v.push(m);
                }
                v
            });
            let table = markdown(&cells, &methods);
            assert!(committed.contains(&table), "{}/{}: rebuilt\n{table}", t.out, t.table);
        }
    }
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
