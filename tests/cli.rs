//! The `limber` binary as a user runs it.

use std::process::Command;

mod common;
use common::limber;

/// The checkpoint `limber demo` ships.
const SHIPPED: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/runlib/assets/demo/cheetah_gbac.safetensors"
);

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

#[test]
fn the_meta_imitation_bench_times_a_meta_step_of_the_asked_method() {
    let (ok, out, err) = limber(&[
        "bench",
        "imitate",
        "--method",
        "lstm-attention",
        "--repeats",
        "2",
        "--json",
    ]);
    assert!(ok, "{err}");
    let line: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(line["method"], "lstm-attention");
    assert_eq!(line["meta_batch"], 5);
    assert!(line["p50_ms"].as_f64().unwrap() > 0.0, "{line}");
    let (ok, _, err) = limber(&["bench", "imitate", "--method", "maml"]);
    assert!(!ok && err.contains("'maml'") && err.contains("lstm-attention"), "{err}");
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
    // The resumed run's learning curve has every iteration, the killed part included.
    let csv = std::fs::read_to_string(killed.join("learning_curve.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 3,
        "a header and the small config's 3 iterations: {csv}"
    );
}

#[test]
fn training_writes_a_learning_curve_with_validation_losses_and_errors() {
    let dir = temp("curve");
    let config = dir.with_extension("toml");
    let small = include_str!("../adapt/tests/small.toml").replace("batch = 128", "batch = 128\nvalidation_every = 3");
    std::fs::write(&config, small).unwrap();
    let (ok, stdout, err) = limber(&[
        "train",
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{err}");
    // --json: one line per iteration with its validation loss and K-step errors, then a summary.
    let lines: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 3 + 1);
    for r in &lines[..3] {
        assert!(r["validation_loss"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["pre_error"].as_f64().unwrap() > 0.0 && r["post_error"].as_f64().unwrap() > 0.0);
    }
    assert!(
        err.is_empty() || !err.contains('\r'),
        "no progress bar with --json: {err}"
    );
    for f in [
        "learning_curve.png",
        "learning_curve.svg",
        "learning_curve.csv",
        "summary.md",
    ] {
        assert!(dir.join(f).metadata().unwrap().len() > 0, "{f}");
    }
    let csv = std::fs::read_to_string(dir.join("learning_curve.csv")).unwrap();
    let row: Vec<&str> = csv.lines().nth(3).unwrap().split(',').collect();
    assert_eq!(row[0], "2");
    assert!(
        row[5].parse::<f64>().unwrap() > 0.0,
        "validation loss in the CSV: {csv}"
    );
}

#[test]
fn a_task_file_runs_and_a_bad_value_names_its_field_and_file() {
    let dir = temp("task-file");
    std::fs::create_dir_all(&dir).unwrap();
    let ck = std::path::Path::new(SHIPPED);
    let good = dir.join("bshin_then_ffoot.toml");
    std::fs::write(
        &good,
        "env = \"cheetah\"\n[schedule]\nschedule = \"switch\"\nat = 50\nbefore = { kind = \"disabled_joint\", joint = 1 }\nafter = { kind = \"disabled_joint\", joint = 5 }\n",
    )
    .unwrap();
    let out = dir.join("run");
    let args = |task: &std::path::Path| {
        vec![
            "rollout".to_string(),
            "--checkpoint".into(),
            ck.to_str().unwrap().into(),
            "--task-file".into(),
            task.to_str().unwrap().into(),
            "--steps".into(),
            "80".into(),
            "--candidates".into(),
            "100".into(),
            "--planner".into(),
            "icem".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
            "--json".into(),
        ]
    };
    let run = |task: &std::path::Path| {
        let a = args(task);
        limber(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let (ok, stdout, err) = run(&good);
    assert!(ok, "{err}");
    assert!(serde_json::from_str::<serde_json::Value>(stdout.lines().last().unwrap()).unwrap()["return"].is_f64());
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("planner: icem 100 × "), "{summary}");
    // The test-time step and steps from the command line are what the rollout adapts with.
    let mut a = args(&good);
    a.extend(["--alpha", "0.05", "--inner-steps", "2"].map(String::from));
    let (ok, _, err) = limber(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(ok, "{err}");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("(α 0.05, 2 step(s)"), "{summary}");
    // Too short to measure a K-step error: refused before it runs, naming the setting.
    let mut a = args(&good);
    let steps = a.iter().position(|x| x == "80").unwrap();
    a[steps] = "5".into();
    let (ok, _, err) = limber(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        !ok && err.contains("5 steps") && err.contains("eval.error_horizon = 8"),
        "{err}"
    );
    let events = std::fs::read(out.join("rollout.mcap")).unwrap();
    assert!(
        String::from_utf8_lossy(&events).contains("disabled joint ffoot"),
        "the switch is logged"
    );
    for (text, field) in [
        ("env = \"cheetah\"\n[schedule]\nschedule = \"fixed\"\nkind = \"disabled_joint\"\njoint = 7\n", "schedule.joint = 7"),
        ("env = \"ant\"\n[schedule]\nschedule = \"fixed\"\nkind = \"crippled_leg\"\nleg = 7\nshrink = false\n", "schedule.leg = 7"),
        ("env = \"arm\"\n[schedule]\nschedule = \"fixed\"\nkind = \"object_force\"\ng = -1.0\n", "schedule.g = -1"),
        ("env = \"cheetah\"\n[schedule]\nschedule = \"fixed\"\nkind = \"object_force\"\ng = 1.0\n", "applies to arm"),
        ("env = \"cheetah-slope\"\n[schedule]\nschedule = \"fixed\"\nkind = \"terrain\"\nname = \"long\"\nwalls = [[490, 1.0]]\nwidth = 20\nheight = 1.0\n", "walls[0]"),
        ("env = \"cheetah\"\nsteps = 10\nschedul = 1\n", "schedul"),
    ] {
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, text).unwrap();
        let (ok, _, err) = run(&bad);
        assert!(!ok, "{text} was accepted");
        let line = err.lines().find(|l| l.starts_with("Error:")).unwrap_or(&err);
        assert!(line.contains(field) && line.contains("bad.toml"), "{field}: {err}");
    }
}

#[test]
fn demo_writes_its_log_and_pictures_and_prints_json() {
    let out = temp("demo");
    let (ok, stdout, err) = limber(&["demo", "--out", out.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let lines: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let (mb, last) = (&lines[0], &lines[1]);
    let (pre, post) = (
        last["pre_error_median"].as_f64().unwrap(),
        last["post_error_median"].as_f64().unwrap(),
    );
    assert_eq!((mb["rule"].as_str(), last["rule"].as_str()), (Some("mb"), Some("gbac")));
    assert!(last["return"].as_f64().unwrap().is_finite() && mb["return"].as_f64().unwrap().is_finite());
    assert!(post < pre, "the shipped GBAC model adapts: post {post} vs pre {pre}");
    assert_eq!(
        mb["pre_error_median"], mb["post_error_median"],
        "MB beside it does not adapt"
    );
    let out = out.join("gbac");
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
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    let (candidates, horizon) = runlib::run::DEMO_BUDGET;
    assert!(
        summary.contains(&format!("planner: rs {candidates} × {horizon}")),
        "the demo's budget: {summary}"
    );
    // `limber errors` rebuilds the pictures from the log alone.
    std::fs::remove_file(out.join("errors.csv")).unwrap();
    let (ok, stdout, err) = limber(&["errors", out.to_str().unwrap()]);
    assert!(ok && stdout.contains("post-update"), "{err}");
    let csv = std::fs::read_to_string(out.join("errors.csv")).unwrap();
    assert!(csv.lines().count() > 900 && csv.starts_with("t,k,pre,post"));
    // A checkpoint for another env is refused, naming both.
    let ck = out.parent().unwrap().join("checkpoint.safetensors");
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

#[test]
fn counts_of_zero_are_refused_at_parse_time_naming_the_argument() {
    for args in [
        &["rollout", "--checkpoint", "x", "--steps", "0"][..],
        &["rollout", "--checkpoint", "x", "--candidates", "0"],
        &["rollout", "--checkpoint", "x", "--horizon", "0"],
        &["rollout", "--checkpoint", "x", "--inner-steps", "0"],
        &["rollout", "--checkpoint", "x", "--alpha", "0"],
        &["eval", "--seeds", "0"],
        &["eval", "--train-seeds", "0"],
        &["bench", "mpc", "--candidates", "0"],
        &["bench", "imitate", "--meta-batch", "0"],
        &["rollout", "--checkpoint", "x", "--video-size", "321x240"],
    ] {
        let (ok, _, err) = limber(args);
        let flag = args[args.len() - 2];
        assert!(!ok, "{args:?} was accepted");
        assert!(
            err.contains(&format!("'{}", args[args.len() - 1])) && err.contains(flag),
            "{args:?}: {err}"
        );
        // Refused before anything ran: the checkpoint "x" was never opened.
        assert!(!err.contains("checkpoint"), "{args:?}: {err}");
    }
}

#[test]
fn eval_status_says_what_a_study_holds_and_trained_only_what_it_waits_for() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/adapt/tests/small.toml");
    let dir = temp("eval-status");
    let eval = |extra: &str| {
        let mut args = vec![
            "eval",
            "--config",
            config,
            "--tasks",
            "k",
            "--methods",
            "mb,random",
            "--seeds",
            "1",
            "--train-seeds",
            "2",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.push(extra);
        limber(&args)
    };
    let (ok, out, err) = eval("--status");
    assert!(ok, "{err}");
    assert!(
        out.contains("model arm-mb-s0: not trained")
            && out.contains("model arm-mb-s1: not trained")
            && out.contains("rollouts mb: 0 of 2 cached")
            && out.contains("rollouts random: 0 of 1 cached"),
        "{out}"
    );
    assert!(!dir.join("rollouts").exists(), "--status runs nothing");
    // --trained-only runs what needs no model, and names the models the rest wait for.
    let (ok, _, err) = eval("--trained-only");
    assert!(!ok && err.contains("arm-mb-s0, arm-mb-s1"), "{err}");
    let (_, out, _) = eval("--status");
    assert!(
        out.contains("rollouts random: 1 of 1 cached") && out.contains("rollouts mb: 0 of 2"),
        "{out}"
    );
    // Without it the eval trains both models; the page and the JSON are over training runs.
    let (ok, _, err) = eval("--json");
    assert!(ok, "{err}");
    let page = std::fs::read_to_string(dir.join("eval.md")).unwrap();
    assert!(
        page.contains("--train-seeds 2") && page.contains("two-level bootstrap"),
        "{page}"
    );
    let runs = page.split("## Each training run").nth(1).expect("a table of the runs");
    assert!(
        runs.contains("| (k) | mb | 0 |") && runs.contains("| (k) | mb | 1 |"),
        "{page}"
    );
    assert!(
        page.contains("model `arm-mb-s1`: trained from iteration 0 on"),
        "{page}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("eval.json")).unwrap()).unwrap();
    let mb = json["cells"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["method"] == "mb")
        .unwrap();
    assert_eq!(
        (mb["train_runs"].as_u64(), mb["train_seeds"].clone()),
        (Some(2), serde_json::json!([0, 1]))
    );
    assert!(mb.get("ci95").is_none() && mb["low"].as_f64() <= mb["high"].as_f64());
    // Without the true model there is no upper anchor, so no normalized score and no aggregate.
    assert!(json["aggregate"].is_null() && mb.get("score").is_none(), "{json}");
}

#[test]
fn a_second_writer_of_a_run_folder_is_refused_and_a_dead_ones_lock_is_taken_over() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/adapt/tests/small.toml");
    let dir = temp("locked");
    let mut child = Command::new(env!("CARGO_BIN_EXE_limber"))
        .args(["train", "--config", config, "--out", dir.to_str().unwrap()])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let lock = dir.join(".lock");
    while std::fs::read_to_string(&lock).map_or(true, |p| p.is_empty()) {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let (ok, _, err) = limber(&["train", "--config", config, "--out", dir.to_str().unwrap()]);
    assert!(!ok, "a second writer ran");
    assert!(
        err.contains(&format!("in use by process {}", child.id())) && err.contains(dir.to_str().unwrap()),
        "{err}"
    );
    // Killed, the first writer's lock goes with it: the folder resumes.
    child.kill().unwrap();
    child.wait().unwrap();
    let (ok, _, err) = limber(&["train", "--out", dir.to_str().unwrap(), "--resume"]);
    assert!(ok, "{err}");
}

#[test]
fn an_ensemble_plans_as_one_model_and_refuses_a_member_for_another_env() {
    let demo = SHIPPED;
    let dir = temp("ensemble");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec!["rollout", "--checkpoint", demo, "--task", "a", "--steps", "30"];
        args.extend(["--candidates", "200", "--json", "--out", out.to_str().unwrap()]);
        args.extend(extra);
        let (ok, stdout, err) = limber(&args);
        let last = stdout
            .lines()
            .last()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap());
        (
            ok,
            last,
            err,
            std::fs::read_to_string(out.join("summary.md")).unwrap_or_default(),
        )
    };
    let (ok, alone, err, _) = run("alone", &[]);
    assert!(ok, "{err}");
    // The mean of a model's predictions with its own is its prediction: the same rollout.
    let (ok, twice, err, summary) = run("twice", &["--ensemble", demo]);
    assert!(ok, "{err}");
    assert_eq!(alone.unwrap()["return"], twice.unwrap()["return"]);
    assert!(summary.contains("1 more ensemble members"), "{summary}");
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/adapt/tests/small.toml");
    let ant = dir.join("ant");
    let (ok, _, err) = limber(&[
        "train",
        "--config",
        config,
        "--env",
        "ant",
        "--out",
        ant.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let ant = ant.join("checkpoint.safetensors");
    let (ok, _, err, _) = run("mixed", &["--ensemble", ant.to_str().unwrap()]);
    let line = err.lines().find(|l| l.starts_with("Error:")).unwrap_or(&err);
    assert!(
        !ok && line.contains("--ensemble") && line.contains("env ant") && line.contains("cheetah"),
        "{err}"
    );
}

#[test]
fn dynamic_evaluation_of_a_context_model_needs_its_own_step() {
    let dir = temp("de-context");
    let config = dir.with_extension("toml");
    let small = include_str!("../adapt/tests/small.toml").replace("alpha = 0.01", "alpha = 1.0\ncontext = 4");
    std::fs::write(&config, small).unwrap();
    let (ok, _, err) = limber(&[
        "train",
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let ck = dir.join("checkpoint.safetensors");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "rollout",
            "--checkpoint",
            ck.to_str().unwrap(),
            "--rule",
            "de",
            "--steps",
            "20",
        ];
        args.extend(["--candidates", "50", "--out", dir.to_str().unwrap()]);
        args.extend(extra);
        limber(&args)
    };
    let (ok, _, err) = run(&[]);
    let line = err.lines().find(|l| l.starts_with("Error:")).unwrap_or(&err);
    assert!(
        !ok && line.contains("rule.alpha = 1") && line.contains("--alpha"),
        "{err}"
    );
    let (ok, _, err) = run(&["--alpha", "0.01"]);
    assert!(ok, "{err}");
}

#[test]
fn config_show_names_each_values_source_and_resolves_as_eval_and_train_do() {
    let (ok, shown, err) = limber(&[
        "config", "show", "--preset", "standard", "--env", "ant", "--rule", "gbac",
    ]);
    assert!(ok, "{err}");
    let line = |key: &str| {
        shown
            .lines()
            .find(|l| l.starts_with(&format!("{key} = ")))
            .unwrap_or_else(|| panic!("no {key} in\n{shown}"))
            .to_string()
    };
    assert!(line("alpha").contains("0.001") && line("alpha").ends_with("# per_env.ant"));
    assert!(line("kind").contains("gbac") && line("kind").ends_with("# flag"));
    assert!(line("prior_weight").contains("1.0") && line("prior_weight").ends_with("# per_env.ant"));
    assert!(line("lr").ends_with("# preset standard") && line("patience").ends_with("# default"));
    assert!(shown.contains("\"auto\" is decided when a run starts"));
    // RBAC's own table on the cheetah; GBAC's prior term is not RBAC's.
    let (_, rbac, _) = limber(&[
        "config", "show", "--preset", "standard", "--task", "a", "--rule", "rbac",
    ]);
    assert!(rbac
        .lines()
        .any(|l| l.starts_with("meta_batch = 64") && l.ends_with("# per_rule.rbac")));
    // The same inputs resolve to the same config on the command line, in the eval (the model it
    // trains for the ant's GBAC rows) and in training.
    let (ok, toml, _) = limber(&[
        "config", "show", "--preset", "standard", "--env", "ant", "--rule", "gbac", "--toml",
    ]);
    assert!(ok);
    let cli = adapt::config::Config::from_toml(&toml, "stdout")
        .unwrap()
        .for_this_cpu();
    let spec = runlib::eval::eval_spec(&runlib::eval::EvalArgs {
        preset: "standard".into(),
        config: None,
        planner: None,
        tasks: Some("h".into()),
        task_files: vec![],
        methods: vec!["gbac".into()],
        seeds: 1,
        train_seeds: 1,
        trained_only: false,
        seed: None,
        out: std::env::temp_dir().join("limber-config-show"),
    })
    .unwrap();
    let eval = spec
        .jobs_plan()
        .unwrap()
        .model("ant-gbac-s0")
        .unwrap()
        .expect("a model")
        .config;
    let train = runlib::run::train_config(
        "standard",
        None,
        Some(envs::EnvKind::Ant),
        Some(adapt::config::RuleKind::Gbac),
        None,
    )
    .unwrap()
    .for_this_cpu();
    assert_eq!(cli.to_toml(), eval.to_toml());
    assert_eq!(cli.to_toml(), train.to_toml());
    // A bad flag value is one line naming it.
    let (ok, _, err) = limber(&["config", "show", "--rule", "gbca"]);
    assert!(!ok && err.contains("unknown rule 'gbca'"), "{err}");
}

#[test]
fn the_python_package_links_none_of_the_command_lines_crates() {
    // python/ sits on the run library, not on the binary: no argument parser or progress bars.
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "-p",
            "limber-python",
            "-e",
            "normal",
            "--prefix",
            "none",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cargo tree");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let tree = String::from_utf8(out.stdout).unwrap();
    assert!(tree.lines().any(|l| l.starts_with("runlib ")), "{tree}");
    for crate_ in ["clap ", "indicatif ", "limber "] {
        assert!(!tree.lines().any(|l| l.starts_with(crate_)), "python/ links {crate_}");
    }
}

#[test]
fn the_model_free_row_trains_its_policies_at_the_models_budget_and_caches_its_rollouts() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/adapt/tests/small.toml");
    let dir = temp("eval-mf");
    let eval = || {
        limber(&[
            "eval",
            "--config",
            config,
            "--tasks",
            "k",
            "--methods",
            "mf,random",
            "--seeds",
            "2",
            "--train-seeds",
            "2",
            "--out",
            dir.to_str().unwrap(),
            "--json",
        ])
    };
    let (ok, _, err) = eval();
    assert!(ok, "{err}");
    assert!(
        err.contains("policy mf-arm-s0") && err.contains("policy mf-arm-s1"),
        "{err}"
    );
    // Each policy trained with the model-based methods' data (small.toml's rollouts, in whole
    // episodes of the arm's 500 steps) and its own seed.
    let small: toml::Value = toml::from_str(&std::fs::read_to_string(config).unwrap()).unwrap();
    let value = |key: &str| small["train"][key].as_integer().unwrap() as usize;
    let budget = (value("random_rollouts") + (value("iterations") - 1) * value("rollouts")) * value("steps");
    for seed in [0, 1] {
        let run = dir.join(format!("models/mf-arm-s{seed}"));
        let spec: toml::Value = toml::from_str(&std::fs::read_to_string(run.join("config.toml")).unwrap()).unwrap();
        assert_eq!(
            (spec["steps"].as_integer(), spec["seed"].as_integer()),
            (Some(budget as i64), Some(seed))
        );
        let curve = std::fs::read_to_string(run.join("train.jsonl")).unwrap();
        let last: serde_json::Value = serde_json::from_str(curve.lines().last().unwrap()).unwrap();
        let steps = last["steps"].as_u64().unwrap() as usize;
        assert!(
            steps >= budget && steps < budget + 500,
            "{steps} steps for a budget of {budget}"
        );
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("eval.json")).unwrap()).unwrap();
    let mf = json["cells"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["method"] == "mf")
        .unwrap();
    assert_eq!(mf["train_runs"].as_u64(), Some(2));
    // Run again: every rollout is cached, no policy trains; --status says the policies are trained.
    let (ok, _, err) = eval();
    assert!(ok && !err.contains("policy mf-"), "{err}");
    let (ok, out, err) = limber(&[
        "eval",
        "--config",
        config,
        "--tasks",
        "k",
        "--methods",
        "mf",
        "--seeds",
        "2",
        "--train-seeds",
        "2",
        "--out",
        dir.to_str().unwrap(),
        "--status",
    ]);
    assert!(
        ok && out.contains("model mf-arm-s1: trained") && out.contains("rollouts mf: 4 of 4 cached"),
        "{out}{err}"
    );
    // An MF oracle trains on a thesis task by letter: a user's task is refused, naming it.
    let task = dir.join("my-task.toml");
    let training = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/tasks/arm-training.toml");
    std::fs::copy(training, &task).unwrap();
    let (ok, _, err) = limber(&[
        "eval",
        "--config",
        config,
        "--task-file",
        task.to_str().unwrap(),
        "--methods",
        "mf-oracle",
        "--seeds",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("mf-oracle: task my-task is not a thesis test task"),
        "{err}"
    );
}
