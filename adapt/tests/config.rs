//! Presets and per-env settings: each env gets its own values, overrides hold across envs, and a
//! bad key or value is one line naming it and where it is.

use adapt::config::{Config, Document, Overrides, RuleKind};
use envs::EnvKind;
use mpc::PlannerKind;

#[test]
fn standard_resolves_the_thesis_values_per_env() {
    let doc = Document::preset("standard").unwrap();
    let resolve = |o: Overrides| doc.resolve(&o).unwrap();
    let rule = |rule: RuleKind, env: EnvKind| Overrides {
        rule: Some(rule),
        ..Overrides::env(env)
    };
    let cheetah = Config::preset("standard").unwrap();
    assert_eq!(cheetah.to_toml(), resolve(Overrides::default()).to_toml());
    assert_eq!(cheetah.env, EnvKind::Cheetah);
    assert_eq!((cheetah.rule.alpha, cheetah.train.m, cheetah.train.k), (0.01, 16, 16));
    assert_eq!(cheetah.test_budget(), (2500, 15));
    assert_eq!((cheetah.mpc.candidates, cheetah.mpc.horizon), (1000, 10));
    let ant = resolve(Overrides::env(EnvKind::Ant));
    assert_eq!(
        (ant.rule.alpha, ant.train.m, ant.train.k, ant.train.steps),
        (0.001, 16, 10, 500)
    );
    assert_eq!(ant.test_budget(), (1000, 15));
    assert!(ant.model.blind.contains(&"qpos:root:y".to_string()));
    let arm = resolve(Overrides::env(EnvKind::Arm));
    assert_eq!((arm.rule.alpha, arm.train.m, arm.train.k), (0.001, 16, 32));
    assert!(arm.model.blind.is_empty());
    // Back to an env without a per-env table: the shared values, not the ant's or arm's.
    let slope = resolve(Overrides::env(EnvKind::CheetahSlope));
    assert_eq!((slope.rule.alpha, slope.train.k, slope.train.steps), (0.01, 16, 1000));
    assert_eq!(slope.model.blind, ["com:torso:x"]);
    // The cheetah's 4-step loss holds on the pier, not on the slopes, and not its recency weight.
    let pier = resolve(Overrides::env(EnvKind::CheetahPier));
    assert_eq!((pier.rule.loss_steps, slope.rule.loss_steps), (4, 0));
    assert_eq!(pier.train.recent_weight, slope.train.recent_weight);
    assert_ne!(
        pier.train.recent_weight, cheetah.train.recent_weight,
        "per_env.cheetah is the cheetah's alone"
    );
    // GBAC's prior term on the ant and the arm only; no other rule carries it.
    assert_eq!(
        (cheetah.rule.prior_weight, ant.rule.prior_weight, arm.rule.prior_weight),
        (0.0, 1.0, 1.0)
    );
    assert_eq!(resolve(rule(RuleKind::Mb, EnvKind::Ant)).rule.prior_weight, 0.0);
    // So is its context step: an MB run and GBAC's other rules' rollouts do not depend on it.
    let mut context = doc.clone();
    context.set("rule.context", 8i64);
    let gbac = context.resolve(&Overrides::default()).unwrap();
    assert_eq!((gbac.rule.context, gbac.without_gbac_settings().rule.context), (8, 0));
    let mb = context.resolve(&rule(RuleKind::Mb, EnvKind::Cheetah)).unwrap();
    assert_eq!(mb.rule.context, 0);
    // The cheetah's 4-step loss is GBAC's and RBAC's, not the ant's; a rule's own table overrides
    // the env's; MB never carries it.
    assert_eq!(cheetah.rule.loss_steps, 4);
    assert_eq!(resolve(rule(RuleKind::Rbac, EnvKind::Cheetah)).rule.loss_steps, 4);
    assert_eq!(resolve(rule(RuleKind::Rbac, EnvKind::Ant)).rule.loss_steps, 0);
    let mut rbac = doc.clone();
    rbac.set("per_rule.rbac.rule.loss_steps", 8i64);
    let resolve = |o: Overrides| rbac.resolve(&o).unwrap();
    assert_eq!(resolve(rule(RuleKind::Rbac, EnvKind::Cheetah)).rule.loss_steps, 8);
    assert_eq!(resolve(rule(RuleKind::Mb, EnvKind::Cheetah)).rule.loss_steps, 0);
}

#[test]
fn an_override_holds_for_every_env_and_env_picks_its_table() {
    let doc = Document::preset("standard").unwrap();
    let flags = Overrides {
        planner: Some(PlannerKind::Icem),
        seed: Some(7),
        ..Overrides::default()
    };
    let ant = doc
        .resolve(&Overrides {
            env: Some(EnvKind::Ant),
            ..flags.clone()
        })
        .unwrap();
    assert_eq!(
        (ant.mpc.planner, ant.seed, ant.rule.alpha),
        (PlannerKind::Icem, 7, 0.001)
    );
    let cfg = doc
        .resolve(&Overrides {
            env: Some(EnvKind::Arm),
            ..flags
        })
        .unwrap();
    assert_eq!((cfg.env, cfg.train.k, cfg.seed), (EnvKind::Arm, 32, 7));
    // The resolved config written to a run folder (or a checkpoint) reads back to itself, by the
    // same pipeline, and takes flags on top.
    let again = Config::from_toml(&cfg.to_toml(), "config.toml").unwrap();
    assert_eq!(again.to_toml(), cfg.to_toml());
    let stored = Document::of(&cfg, "checkpoint");
    assert_eq!(stored.resolve(&Overrides::default()).unwrap().to_toml(), cfg.to_toml());
    let faster = stored
        .resolve(&Overrides {
            candidates: Some(100),
            ..Overrides::default()
        })
        .unwrap();
    assert_eq!((faster.test_budget().0, faster.train.k), (100, 32));
}

#[test]
fn bad_keys_and_values_name_themselves_and_the_file() {
    let standard = adapt::config::STANDARD;
    let err = |text: &str| Config::from_toml(text, "my.toml").unwrap_err().to_string();
    let e = err(&standard.replace("[per_env.ant.rule]\nalpha = 0.001", "[per_env.ant.rule]\nalpah = 0.001"));
    assert!(e.contains("my.toml (with per_env.ant)") && e.contains("alpah"), "{e}");
    let e = err(&format!("{standard}\n[per_env.dog.rule]\nalpha = 1.0\n"));
    assert!(e.contains("per_env.dog") && e.contains("unknown env 'dog'"), "{e}");
    let e = err(&standard.replace("precision = \"auto\"", "planner = \"lbfgs\""));
    assert!(e.contains("my.toml") && e.contains("lbfgs"), "{e}");
    let e = err(&format!(
        "{standard}\n[mpc.filter]\nvelocity = 1.0\nacceleration = -2.0\njerk = 5.0\n"
    ));
    assert!(e.contains("mpc.filter"), "{e}");
    let e = err(&standard.replace("validation_every = 10", "validation_every = 0\npatience = 3"));
    assert!(e.contains("train.patience"), "{e}");
    let e = err(&standard.replace("candidates = 2500", "candidates = 0"));
    assert!(e.contains("eval.candidates"), "{e}");
}

#[test]
fn a_rule_picks_its_per_rule_table_for_every_env() {
    let doc = Document::preset("standard").unwrap();
    let with = |rule: RuleKind, env: EnvKind| {
        doc.resolve(&Overrides {
            rule: Some(rule),
            ..Overrides::env(env)
        })
        .unwrap()
    };
    assert_eq!(Config::preset("standard").unwrap().train.meta_batch, 16);
    assert_eq!(with(RuleKind::Rbac, EnvKind::Cheetah).train.meta_batch, 64);
    let ant = with(RuleKind::Rbac, EnvKind::Ant);
    assert_eq!((ant.train.meta_batch, ant.train.k), (64, 10));
    assert_eq!(with(RuleKind::Mb, EnvKind::Cheetah).train.meta_batch, 16);
    let e = Config::from_toml(
        &format!(
            "{}\n[per_rule.rbac.train]\nmeta_bach = 3\n",
            adapt::config::STANDARD.replace("[per_rule.rbac.train]\nmeta_batch = 64\n", "")
        ),
        "my.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("per_rule.rbac") && e.contains("meta_bach"), "{e}");
}

#[test]
fn values_outside_their_range_are_refused_with_name_value_and_range() {
    let quick = adapt::config::QUICK;
    let with = |key: &str, value: &str| {
        let mut doc: toml::Table = toml::from_str(quick).unwrap();
        let (table, field) = key.split_once('.').unwrap();
        let v = toml::from_str::<toml::Table>(&format!("v = {value}")).unwrap()["v"].clone();
        doc[table].as_table_mut().unwrap().insert(field.into(), v);
        Config::from_toml(&toml::to_string(&doc).unwrap(), "q.toml")
            .err()
            .map(|e| e.to_string())
    };
    for (key, value, expected) in [
        ("train.m", "0", "train.m = 0: it must be 1 or more"),
        ("train.epochs", "0", "train.epochs = 0: it must be 1 or more"),
        ("train.iterations", "0", "train.iterations = 0"),
        ("rule.steps", "0", "rule.steps = 0"),
        ("eval.steps", "0", "eval.steps = 0"),
        ("mpc.candidates", "0", "mpc.candidates = 0"),
        ("eval.candidates", "0", "eval.candidates = 0"),
        ("rule.alpha", "-0.1", "rule.alpha = -0.1: it must be a positive number"),
        ("train.lr", "0.0", "train.lr = 0: it must be a positive number"),
        ("eval.alpha", "0.0", "eval.alpha = 0: it must be a positive number"),
        ("eval.inner_steps", "0", "eval.inner_steps = 0: it must be at least 1"),
        (
            "rule.prior_weight",
            "-1.0",
            "rule.prior_weight = -1: it must be a number of at least 0",
        ),
        ("train.k", "1000", "train.m + train.k"),
        (
            "train.recent_weight",
            "-2.0",
            "train.recent_weight = -2: it must be a number of at least 0",
        ),
    ] {
        let e = with(key, value).unwrap_or_else(|| panic!("{key} = {value} was accepted"));
        assert!(e.contains("q.toml") && e.contains(expected), "{key} = {value}: {e}");
    }
    assert!(with("train.m", "8").is_none(), "a value in range is accepted");
    // Values refused for what another key holds.
    let refused = |doc: &toml::Table| {
        Config::from_toml(&toml::to_string(doc).unwrap(), "q.toml")
            .unwrap_err()
            .to_string()
    };
    let mut doc: toml::Table = toml::from_str(quick).unwrap();
    let rule = doc["rule"].as_table_mut().unwrap();
    rule.insert("kind".into(), "gbac".into());
    rule.insert("context".into(), 8.into());
    rule.insert("learn_step_sizes".into(), true.into());
    let e = refused(&doc);
    assert!(
        e.contains("q.toml") && e.contains("rule.context = 8") && e.contains("rule.learn_step_sizes"),
        "{e}"
    );
    let rule = doc["rule"].as_table_mut().unwrap();
    rule.remove("context");
    rule.insert("loss_steps".into(), 100.into());
    let e = refused(&doc);
    assert!(
        e.contains("q.toml") && e.contains("rule.loss_steps = 100") && e.contains("train.k"),
        "{e}"
    );
}

#[test]
fn test_time_adaptation_overrides_the_rule_and_no_model() {
    let mut c = Config::preset("quick").unwrap();
    let trained = c.rule.clone();
    assert_eq!(c.test_rule(&trained).alpha, trained.alpha, "unset: the training rule's");
    c.eval.alpha = Some(0.1);
    c.eval.inner_steps = Some(3);
    let r = c.test_rule(&trained);
    assert_eq!((r.alpha, r.steps, r.kind), (0.1, 3, trained.kind));
    assert_eq!(
        c.without_test_adaptation().to_toml(),
        Config::preset("quick").unwrap().to_toml()
    );
    // standard's arm adapts at test time with a step of its own; the ant with its training one.
    let std = Document::preset("standard").unwrap();
    let arm = std.resolve(&Overrides::env(EnvKind::Arm)).unwrap();
    assert_eq!((arm.rule.alpha, arm.test_rule(&arm.rule).alpha), (0.001, 0.01));
    let ant = std.resolve(&Overrides::env(EnvKind::Ant)).unwrap();
    assert_eq!(ant.test_rule(&ant.rule).alpha, 0.001);
    // MB+DE keeps the step it is defined with.
    let de = adapt::config::RuleConfig {
        kind: adapt::config::RuleKind::De,
        ..arm.rule.clone()
    };
    assert_eq!(arm.test_rule(&de).alpha, 0.001);
}
