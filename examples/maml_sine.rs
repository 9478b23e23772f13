//! MAML sinusoid regression, the seeds' first experiment (protocol: docs/guides/autodiff.md).
//!
//!     cargo run --release --example maml_sine -- [--iterations N] [--method maml|fomaml|reptile] [--json]
//!
//! Trains the chosen method and the pretrained baseline for the same number of iterations, then
//! adapts both to 600 new tasks and prints pre-update, 1-step and 10-step MSE (mean and median).

use clap::{Parser, ValueEnum};
use dynamics::sine::{evaluate, train, Method, SineConfig, SineReport};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Clone, Copy, ValueEnum)]
enum MethodArg {
    Maml,
    Fomaml,
    Reptile,
}

#[derive(Parser)]
#[command(about = "MAML sinusoid regression: meta-train, then adapt to 600 new tasks")]
struct Args {
    /// Meta-training iterations (the protocol's 70,000 by default).
    #[arg(long, default_value_t = 70_000)]
    iterations: usize,
    #[arg(long, value_enum, default_value = "maml")]
    method: MethodArg,
    /// Inner step size, in training and at test time.
    #[arg(long, default_value_t = 0.01)]
    alpha: f32,
    /// Fine-tuning step size of the pretrained baseline (0.02 as in the MAML paper's figure).
    #[arg(long, default_value_t = 0.02)]
    finetune_lr: f32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print a JSON summary as the last line.
    #[arg(long)]
    json: bool,
}

fn run(config: &SineConfig, method: Method, lr: f32) -> SineReport {
    let bar = ProgressBar::new(config.iterations as u64)
        .with_style(ProgressStyle::with_template("{msg:>10} {bar:40} {pos}/{len} {eta}").expect("valid template"));
    bar.set_message(format!("{method:?}").to_lowercase());
    let theta = train(config, method, |i| {
        if i % 100 == 0 {
            bar.set_position(i as u64)
        }
    });
    bar.finish_and_clear();
    evaluate(config, method, &theta, lr)
}

fn main() {
    let args = Args::parse();
    let config = SineConfig {
        iterations: args.iterations,
        alpha: args.alpha,
        seed: args.seed,
        ..SineConfig::default()
    };
    let method = match args.method {
        MethodArg::Maml => Method::Maml,
        MethodArg::Fomaml => Method::Fomaml,
        MethodArg::Reptile => Method::Reptile,
    };
    let start = std::time::Instant::now();
    let meta = run(&config, method, config.alpha);
    let trained = start.elapsed().as_secs_f64();
    let baseline = run(&config, Method::Pretrained, args.finetune_lr);
    let last = config.test_steps;
    println!(
        "{} iterations, K = {}, α = {}, {} test tasks ({:.0} s meta-training)",
        config.iterations, config.k, config.alpha, config.test_tasks, trained
    );
    println!(
        "{:<12} {:>14} {:>22} {:>16}",
        "",
        "pre-update",
        "1 step (± CI95)",
        format!("{last} steps")
    );
    for (name, r) in [
        (format!("{method:?}").to_lowercase(), &meta),
        ("pretrained".to_string(), &baseline),
    ] {
        println!(
            "{name:<12} {:>6.3} / {:<6.3} {:>6.3} ± {:.3} / {:<6.3} {:>6.3} / {:<6.3}   (mean / median)",
            r.mean[0], r.median[0], r.mean[1], r.ci95_step1, r.median[1], r.mean[last], r.median[last]
        );
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "method": method,
                "iterations": config.iterations,
                "pre": meta.mean[0],
                "step1": meta.mean[1],
                "step10": meta.mean[last],
                "pre_median": meta.median[0],
                "step1_median": meta.median[1],
                "step10_median": meta.median[last],
                "pretrained_step1": baseline.mean[1],
                "pretrained_step10": baseline.mean[last],
            })
        );
    }
}
