use super::*;
use crate::progress::{KillAt, Quiet};

const SMALL: &str = r#"
domain = "nav"
train_seeds = 1
methods = ["maml", "pretrained", "random"]
[policy]
hidden = [8]
activation = "relu"
log_std = 0.0
[train]
iterations = 3
meta_batch = 2
episodes = 2
inner_lr = 0.1
max_kl = 0.01
gamma = 0.99
lambda = 1.0
[eval]
tasks = 2
seed = 9
episodes = 2
maml_lrs = [0.1, 0.05]
baseline_lrs = [0.01, 0.1]
validation_tasks = 2
validation_seed = 5
"#;

fn folder(name: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("limber-meta-rl-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("config.toml");
    std::fs::write(&config, SMALL).unwrap();
    (config, dir.join("out"))
}

/// The learning curve without its timings, and the final parameters.
fn trained(study: &Study, m: Method) -> (Vec<String>, Vec<f64>) {
    let dir = study.model_dir(m, 0);
    let lines = std::fs::read_to_string(dir.join("train.jsonl"))
        .unwrap()
        .lines()
        .map(|l| l.split(",\"seconds\"").next().unwrap().to_string())
        .collect();
    let saved = GaussianMlp::load(&dir.join("policy.safetensors"), "nav").unwrap();
    (lines, rl::trpo::flatten(&saved.params))
}

#[test]
fn a_killed_run_resumes_to_the_same_models_and_results() {
    let (config, whole) = folder("whole");
    let study = open(&config, &whole).unwrap();
    let results = study.run(&Quiet).unwrap();
    assert_eq!(results.len(), 3);
    assert!(results.iter().all(|c| c.curves.len() == 2 && c.curves[0].len() == 3));
    let (config_b, parts) = folder("parts");
    let killed = open(&config_b, &parts).unwrap();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| killed.run(&KillAt(2))));
    assert!(outcome.is_err(), "the run was killed");
    assert_eq!(trained(&killed, Method::Maml).0.len(), 2, "two iterations were done");
    let resumed = open(&config_b, &parts).unwrap().run(&Quiet).unwrap();
    for m in [Method::Maml, Method::Pretrained] {
        assert_eq!(trained(&study, m), trained(&killed, m), "{m:?}");
    }
    let curves = |r: &[Curves]| r.iter().map(|c| (c.lrs.clone(), c.curves.clone())).collect::<Vec<_>>();
    assert_eq!(curves(&results), curves(&resumed));
}

#[test]
fn a_folder_of_another_experiment_is_refused() {
    let (config, out) = folder("other");
    open(&config, &out).unwrap();
    std::fs::write(&config, SMALL.replace("iterations = 3", "iterations = 4")).unwrap();
    let e = open(&config, &out).err().unwrap().to_string();
    assert!(
        e.contains("was made with another config") && e.contains("give another --out"),
        "{e}"
    );
    std::fs::write(&config, SMALL.replace("domain = \"nav\"", "domain = \"cheetah\"")).unwrap();
    let e = format!("{:#}", open(&config, &out).err().unwrap());
    assert!(
        e.contains("config.toml") && e.contains("unknown variant `cheetah`"),
        "{e}"
    );
}

#[test]
fn the_cheetah_direction_study_trains_and_evaluates_every_method() {
    let (config, out) = folder("cheetah");
    let small = SMALL
        .replace("domain = \"nav\"", "domain = \"cheetah-direction\"")
        .replace(
            "methods = [\"maml\", \"pretrained\", \"random\"]",
            "methods = [\"maml\", \"oracle\"]",
        )
        .replace("iterations = 3", "iterations = 1");
    std::fs::write(&config, small).unwrap();
    let results = open(&config, &out).unwrap().run(&Quiet).unwrap();
    assert_eq!(results.len(), 2);
    for r in &results {
        assert!(r.curves.iter().flatten().all(|x| x.is_finite()), "{r:?}");
    }
    // The oracle's policy reads the goal: one input more than the cheetah's observation.
    let oracle = GaussianMlp::load(&out.join("models/oracle-s0/best.safetensors"), "cheetah-direction").unwrap();
    let maml = GaussianMlp::load(&out.join("models/maml-s0/best.safetensors"), "cheetah-direction").unwrap();
    assert_eq!(oracle.policy.obs, maml.policy.obs + 1);
}

#[test]
fn maml_against_a_baseline_is_paired_per_seed_and_task() {
    let curves = |method, seed, shift: f64| Curves {
        method,
        seed,
        lrs: vec![0.1],
        // Tasks far apart: unpaired intervals would be wide, the paired difference is exact.
        curves: (0..5)
            .map(|t| vec![10.0 * t as f64 + shift, 20.0 * t as f64 + 2.0 * shift])
            .collect(),
        ran_on: Machine::this(),
    };
    let results = vec![
        (
            Method::Maml,
            vec![Some(curves(Method::Maml, 0, 1.0)), Some(curves(Method::Maml, 1, 1.5))],
        ),
        (
            Method::Pretrained,
            vec![
                Some(curves(Method::Pretrained, 0, 0.0)),
                Some(curves(Method::Pretrained, 1, 0.0)),
            ],
        ),
    ];
    let d = page::paired_difference(&results, Method::Pretrained).expect("paired");
    for (k, want) in [(0, (1.0, 1.5)), (1, (2.0, 3.0))] {
        let i = d[k];
        assert!(i.low >= want.0 - 1e-9 && i.high <= want.1 + 1e-9, "step {k}: {i:?}");
        assert!((i.estimate - (want.0 + want.1) / 2.0).abs() < 1e-9, "step {k}: {i:?}");
    }
    assert!(
        page::paired_difference(&results, Method::Random).is_none(),
        "no random results"
    );
}
