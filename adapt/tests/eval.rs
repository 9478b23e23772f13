//! `limber eval`'s table: reproducible for a seed, normalized as the thesis does.

use adapt::config::{Config, Document, Overrides};
use adapt::eval::{evaluate, markdown, EvalSpec, EvalTask, Method};

/// The tests' small config, trained for two iterations at a small planning budget.
fn small() -> Document {
    let mut doc = Document::parse(include_str!("small.toml"), "small.toml").unwrap();
    doc.set("train.iterations", 2i64);
    doc.set("mpc.candidates", 50i64);
    doc.set("mpc.horizon", 3i64);
    doc
}

#[test]
fn the_eval_table_is_reproducible_and_normalized() {
    // In the document, so the values hold for every env and rule the eval resolves it for.
    let document = small();
    let dir = std::env::temp_dir().join(format!("limber-eval-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let spec = EvalSpec {
        document,
        overrides: Overrides::default(),
        tasks: vec![EvalTask::builtin('k').unwrap()],
        methods: vec![Method::Mb, Method::Gbac, Method::MbOracle, Method::TrueModel],
        seeds: 2,
        dir: dir.clone(),
    };
    let first = evaluate(&spec, &|_| {}).unwrap();
    assert!(
        dir.join("models/arm-mb/checkpoint.safetensors").exists()
            && dir.join("models/oracle-k/checkpoint.safetensors").exists()
    );
    // Again, with the cached models but every rollout run anew: the same numbers.
    let rollouts = dir.join("rollouts");
    assert_eq!(
        std::fs::read_dir(&rollouts).unwrap().count(),
        4 * 2,
        "one cached result per rollout"
    );
    std::fs::remove_dir_all(&rollouts).unwrap();
    let again = evaluate(&spec, &|_| {}).unwrap();
    for (a, b) in first.iter().zip(&again) {
        assert_eq!(a.returns, b.returns, "{:?}", a.method);
        assert_eq!(a.returns.len(), 2);
    }
    // A cached result altered on disk no longer matches its checksum: the eval names the file.
    let cached = rollouts.join("k-mb-0.json");
    let text = std::fs::read_to_string(&cached).unwrap();
    let mut file: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(file["rollout"]["method"], "mb", "the file says what it holds");
    file["outcome"]["ret"] = serde_json::json!(12345.0);
    std::fs::write(&cached, file.to_string()).unwrap();
    let e = evaluate(&spec, &|_| {}).unwrap_err().to_string();
    assert!(e.contains("k-mb-0.json") && e.contains("checksum"), "{e}");
    // A file of the text format before hashed keys is named, with the command that rewrites it.
    std::fs::write(&cached, "env = \"arm\"\n---\n{\"ret\":1.0}").unwrap();
    let e = evaluate(&spec, &|_| {}).unwrap_err().to_string();
    assert!(e.contains("k-mb-0.json") && e.contains("--migrate-cache"), "{e}");
    std::fs::write(&cached, &text).unwrap();
    let third = evaluate(&spec, &|_| {}).unwrap();
    for (a, b) in first.iter().zip(&third) {
        assert_eq!(a.returns, b.returns, "{:?}", a.method);
    }
    // Every rollout cached: the table is rebuilt without training (or loading) any model.
    std::fs::remove_dir_all(dir.join("models")).unwrap();
    let fourth = evaluate(&spec, &|_| {}).unwrap();
    assert!(!dir.join("models").exists(), "no model was trained");
    for (a, b) in third.iter().zip(&fourth) {
        assert_eq!(a.returns, b.returns);
    }
    // GBAC's prior weight changes GBAC's model and rollouts alone: every other rollout stays cached.
    let mut weighted = spec.document.clone();
    weighted.set("rule.prior_weight", 1.0);
    let changed = EvalSpec {
        document: weighted,
        overrides: Overrides::default(),
        tasks: spec.tasks.clone(),
        methods: spec.methods.clone(),
        seeds: spec.seeds,
        dir: dir.clone(),
    };
    let plan = changed.plan().unwrap();
    let missing: Vec<Method> = plan.missing().iter().map(|j| j.method).collect();
    assert_eq!(missing, [Method::Gbac, Method::Gbac], "only GBAC's rollouts run again");
    let toml = |name: &str| plan.model(name).unwrap().unwrap().config.to_toml();
    assert!(toml("arm-gbac").contains("prior_weight = 1.0") && !toml("arm-mb").contains("prior_weight"));
    // GBAC's cells carry its model errors; the true model has none.
    let gbac = first.iter().find(|c| c.method == Method::Gbac).unwrap();
    assert!(gbac.pre_error.is_some() && gbac.post_error.is_some());
    assert!(first
        .iter()
        .find(|c| c.method == Method::TrueModel)
        .unwrap()
        .pre_error
        .is_none());
    let norm = |m: Method| first.iter().find(|c| c.method == m).unwrap().normalized.unwrap();
    assert_eq!(norm(Method::MbOracle), 1.0);
    let lowest = first
        .iter()
        .map(|c| c.normalized.unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(lowest, 0.0);
    assert!(first.iter().all(|c| c.returns.iter().all(|r| r.is_finite())));
}

#[test]
fn a_task_file_is_a_row_of_its_own_with_an_oracle_trained_on_it() {
    let dir = std::env::temp_dir().join(format!("limber-eval-file-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("heavy_box.toml");
    std::fs::write(
        &file,
        "env = \"arm\"\nsteps = 40\n[schedule]\nschedule = \"fixed\"\nkind = \"object_force\"\ng = 1.5\n",
    )
    .unwrap();
    let spec = EvalSpec {
        document: small(),
        overrides: Overrides::default(),
        tasks: vec![EvalTask::from_file(&file).unwrap()],
        methods: vec![Method::Mb, Method::MbOracle, Method::TrueModel],
        seeds: 1,
        dir: dir.join("out"),
    };
    let cells = evaluate(&spec, &|_| {}).unwrap();
    assert!(cells.iter().all(|c| c.task == "heavy_box" && c.group.is_none()));
    assert!(cells.iter().all(|c| c.returns[0].is_finite()));
    assert!(markdown(&cells, &spec.methods).contains("| heavy_box | arm | your task |"));
    // The oracle trained on the file's task, written inline in its config.
    let stored = std::fs::read_to_string(dir.join("out/models/oracle-heavy_box/config.toml")).unwrap();
    let oracle = Config::from_toml(&stored, "stored").unwrap();
    let task = oracle.train.task.and_then(|t| t.task()).expect("an inline task");
    assert_eq!(task.schedule, envs::Task::load(&file).unwrap().schedule);
    // A one-letter name would read as a thesis task.
    let a = dir.join("a.toml");
    std::fs::copy(&file, &a).unwrap();
    let e = EvalTask::from_file(&a).err().unwrap().to_string();
    assert!(e.contains("longer than one letter"), "{e}");
}
