//! A short MAML sinusoid run: one inner step must already beat both the unadapted model
//! (whose floor is the task-agnostic MSE ≈ 3.0) and the pretrained-then-fine-tuned baseline.

use dynamics::sine::{evaluate, train, Method, SineConfig};

#[test]
fn short_maml_run_adapts_in_one_step() {
    let config = SineConfig {
        iterations: 2_000,
        test_tasks: 300,
        ..SineConfig::default()
    };
    let maml = evaluate(
        &config,
        Method::Maml,
        &train(&config, Method::Maml, |_| {}),
        config.alpha,
    );
    let pretrained = evaluate(
        &config,
        Method::Pretrained,
        &train(&config, Method::Pretrained, |_| {}),
        0.02,
    );
    let (pre, step1) = (maml.mean[0], maml.mean[1]);
    assert!(
        pre > 2.5,
        "pre-update MSE {pre} is below the task-agnostic floor ≈ 3.0: the evaluation leaks task data"
    );
    assert!(
        step1 < 0.5 * pre,
        "1-step MSE {step1} is not far below the pre-update {pre}"
    );
    assert!(
        step1 < pretrained.mean[1],
        "MAML 1-step {step1} vs pretrained 1-step {}",
        pretrained.mean[1]
    );
    assert!(maml.mean[10] < step1, "more steps should keep improving at this stage");
}
