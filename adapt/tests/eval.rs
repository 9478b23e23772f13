//! `limber eval`'s table: reproducible for a seed, normalized as the thesis does.

use adapt::config::Config;
use adapt::eval::{evaluate, EvalSpec, Method};

#[test]
fn the_eval_table_is_reproducible_and_normalized() {
    let mut config = Config::from_toml(include_str!("small.toml"), "small.toml").unwrap();
    config.train.iterations = 2;
    config.mpc.candidates = 50;
    config.mpc.horizon = 3;
    let dir = std::env::temp_dir().join(format!("limber-eval-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let spec = EvalSpec {
        config,
        tasks: vec!['k'],
        methods: vec![Method::Mb, Method::Gbac, Method::MbOracle, Method::TrueModel],
        seeds: 2,
        dir: dir.clone(),
    };
    let first = evaluate(&spec, &|_| {}).unwrap();
    assert!(
        dir.join("models/arm-mb/checkpoint.safetensors").exists()
            && dir.join("models/oracle-k/checkpoint.safetensors").exists()
    );
    // Again, with the cached models: the same numbers.
    let again = evaluate(&spec, &|_| {}).unwrap();
    for (a, b) in first.iter().zip(&again) {
        assert_eq!(a.returns, b.returns, "{:?}", a.method);
        assert_eq!(a.returns.len(), 2);
    }
    let norm = |m: Method| first.iter().find(|c| c.method == m).unwrap().normalized.unwrap();
    assert_eq!(norm(Method::MbOracle), 1.0);
    let lowest = first
        .iter()
        .map(|c| c.normalized.unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(lowest, 0.0);
    assert!(first.iter().all(|c| c.returns.iter().all(|r| r.is_finite())));
}
