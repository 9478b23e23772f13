//! `limber eval`'s table: reproducible for a seed, normalized as the thesis does and between
//! random actions and the true model, over training seeds as well as env seeds.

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
        train_seeds: 1,
        trained_only: false,
        dir: dir.clone(),
    };
    let first = evaluate(&spec, &|_| {}).unwrap();
    assert!(
        dir.join("models/arm-mb-s0/checkpoint.safetensors").exists()
            && dir.join("models/oracle-k-s0/checkpoint.safetensors").exists()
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
    let cached = rollouts.join("k-mb-t0-0.json");
    let text = std::fs::read_to_string(&cached).unwrap();
    let mut file: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(file["rollout"]["method"], "mb", "the file says what it holds");
    file["outcome"]["ret"] = serde_json::json!(12345.0);
    std::fs::write(&cached, file.to_string()).unwrap();
    let e = evaluate(&spec, &|_| {}).unwrap_err().to_string();
    assert!(e.contains("k-mb-t0-0.json") && e.contains("checksum"), "{e}");
    // A file of the text format before hashed keys is named, with the command that rewrites it.
    std::fs::write(&cached, "env = \"arm\"\n---\n{\"ret\":1.0}").unwrap();
    let e = evaluate(&spec, &|_| {}).unwrap_err().to_string();
    assert!(e.contains("k-mb-t0-0.json") && e.contains("--migrate-cache"), "{e}");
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
        train_seeds: 1,
        trained_only: false,
        dir: dir.clone(),
    };
    let plan = changed.plan().unwrap();
    let missing: Vec<Method> = plan.missing().iter().map(|j| j.method).collect();
    assert_eq!(missing, [Method::Gbac, Method::Gbac], "only GBAC's rollouts run again");
    let toml = |name: &str| plan.model(name).unwrap().unwrap().config.to_toml();
    assert!(toml("arm-gbac-s0").contains("prior_weight = 1.0") && !toml("arm-mb-s0").contains("prior_weight"));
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
        train_seeds: 1,
        trained_only: false,
        dir: dir.join("out"),
    };
    let cells = evaluate(&spec, &|_| {}).unwrap();
    assert!(cells.iter().all(|c| c.task == "heavy_box" && c.group.is_none()));
    assert!(cells.iter().all(|c| c.returns[0].is_finite()));
    assert!(markdown(&cells, &spec.methods).contains("| heavy_box | arm | your task |"));
    // The oracle trained on the file's task, written inline in its config.
    let stored = std::fs::read_to_string(dir.join("out/models/oracle-heavy_box-s0/config.toml")).unwrap();
    let oracle = Config::from_toml(&stored, "stored").unwrap();
    let task = oracle.train.task.and_then(|t| t.task()).expect("an inline task");
    assert_eq!(task.schedule, envs::Task::load(&file).unwrap().schedule);
    // A one-letter name would read as a thesis task.
    let a = dir.join("a.toml");
    std::fs::copy(&file, &a).unwrap();
    let e = EvalTask::from_file(&a).err().unwrap().to_string();
    assert!(e.contains("longer than one letter"), "{e}");
}

#[test]
fn training_seeds_are_models_of_their_own_rolled_out_on_the_same_env_seeds() {
    let dir = std::env::temp_dir().join(format!("limber-eval-train-seeds-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let spec = |train_seeds, trained_only| EvalSpec {
        document: small(),
        overrides: Overrides::default(),
        tasks: vec![EvalTask::builtin('k').unwrap()],
        methods: vec![Method::Mb, Method::MbDe, Method::TrueModel, Method::Random],
        seeds: 2,
        train_seeds,
        trained_only,
        dir: dir.clone(),
    };
    let one = evaluate(&spec(1, false), &|_| {}).unwrap();
    // A second training seed adds its model's rollouts; nothing that ran is run again, and the
    // methods that train nothing run once per env seed whatever the training seeds.
    let two = spec(2, false);
    let plan = two.plan().unwrap();
    let missing: Vec<(Method, Option<u64>)> = plan.missing().iter().map(|j| (j.method, j.train_seed)).collect();
    assert_eq!(
        missing,
        [
            (Method::Mb, Some(1)),
            (Method::Mb, Some(1)),
            (Method::MbDe, Some(1)),
            (Method::MbDe, Some(1))
        ]
    );
    // In parts: with --trained-only what can run runs (a lost true-model rollout here), and the
    // eval names the model the rest wait for instead of training it.
    let truth_file = dir.join("rollouts/k-true-model-1.json");
    std::fs::remove_file(&truth_file).unwrap();
    let e = evaluate(&spec(2, true), &|_| {}).unwrap_err().to_string();
    assert!(e.contains("4 rollouts wait") && e.contains("arm-mb-s1"), "{e}");
    assert!(truth_file.exists() && !dir.join("models/arm-mb-s1").exists());
    // Trained apart (as `limber train --out OUT/models/arm-mb-s1` would), the model is used.
    let job = plan.model("arm-mb-s1").unwrap().unwrap();
    adapt::train::train(&job.config, &plan.model_dir("arm-mb-s1"), false, &mut |_, _| {}, |_| {}).unwrap();
    let cells = evaluate(&spec(2, true), &|_| {}).unwrap();
    let config = |s: u64| {
        Config::from_toml(
            &std::fs::read_to_string(dir.join(format!("models/arm-mb-s{s}/config.toml"))).unwrap(),
            "stored",
        )
        .unwrap()
    };
    let (s0, s1) = (config(0), config(1));
    assert_eq!((s0.seed, s1.seed), (0, 1));
    assert_eq!(
        Config { seed: 0, ..s1.clone() }.to_toml(),
        s0.to_toml(),
        "the models differ in their seed alone"
    );
    // Both models start from the same env seeds.
    let run_seed = |f: &str| {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("rollouts").join(f)).unwrap()).unwrap();
        assert!(v["ran_on"]["cpu"].is_string(), "{f} says where it ran");
        v["rollout"]["run"]["seed"].clone()
    };
    assert_eq!(run_seed("k-mb-t0-1.json"), run_seed("k-mb-t1-1.json"));
    let cell = |m: Method| cells.iter().find(|c| c.method == m).unwrap();
    let mb = cell(Method::Mb);
    assert_eq!(
        (mb.train_runs, mb.train_seeds.clone(), mb.returns.len()),
        (2, vec![0, 1], 4)
    );
    assert_eq!(
        &mb.returns[..2],
        &one.iter().find(|c| c.method == Method::Mb).unwrap().returns[..],
        "training seed 0's runs come first"
    );
    let runs = mb.runs();
    assert_eq!(mb.mean, (stats::mean(&runs[0]) + stats::mean(&runs[1])) / 2.0);
    assert!(mb.ci95.is_none() && mb.low <= mb.mean && mb.mean <= mb.high);
    let truth = cell(Method::TrueModel);
    assert_eq!((truth.train_runs, truth.returns.len()), (1, 2));
    assert!(truth.ci95.is_some());
    // Normalized between the anchors: random actions 0, the true model 1.
    assert_eq!(cell(Method::Random).score.unwrap().estimate, 0.0);
    assert!((truth.score.unwrap().estimate - 1.0).abs() < 1e-12);
    let agg = adapt::eval::aggregate(&cells).expect("both anchors ran");
    assert_eq!((agg.tasks.clone(), agg.train_runs), (vec!["k".to_string()], 2));
    assert!(agg.iqm.contains_key("mb") && agg.iqm.contains_key("mb-de") && !agg.iqm.contains_key("random"));
    let p = agg.p_improvement["mb-de"];
    assert!(
        (0.0..=1.0).contains(&p.low) && p.low <= p.p && p.p <= p.high && p.high <= 1.0,
        "{p:?}"
    );
    assert_eq!(
        agg.p_improvement.keys().collect::<Vec<_>>(),
        ["mb-de"],
        "only adapting methods"
    );
    // One task: its own probability is the aggregate's.
    assert_eq!(agg.p_improvement_per_task["k"]["mb-de"].p, p.p);
    std::fs::remove_dir_all(&dir).unwrap();
}
