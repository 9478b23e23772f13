//! Fits a fresh model on the aggregate a training run collected (its `data.safetensors`, with the
//! run's own validation split), so that models compare on the same data without collecting any:
//! the run's `config.toml` with `KEY=VALUE` overrides (TOML values), e.g.
//!
//! `cargo run --release -p adapt --example refit -- runs/std-gbac-s2 runs/refit-w512 model.hidden=[512,512]`
//!
//! Prints one JSON line (validation loss, median K-step errors before and after adapting on the
//! validation paths, seconds) and writes `checkpoint.safetensors` into the output folder, for
//! `limber rollout --checkpoint` and `scripts/validate.sh`.
use adapt::config::{Document, Overrides};
use adapt::learner::Learner;
use adapt::train::{architecture, collected, split_validation, validation_errors, CHECKPOINT};
use rand::SeedableRng;
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [run, out, overrides @ ..] = args.as_slice() else {
        return Err("usage: refit RUN_DIR OUT_DIR [KEY=VALUE ...]".into());
    };
    let run = Path::new(run);
    let source = run.join("config.toml");
    let mut doc = Document::load(&source)?;
    for o in overrides {
        let (key, value) = o.split_once('=').ok_or_else(|| format!("{o}: not KEY=VALUE"))?;
        let value: toml::Table = toml::from_str(&format!("v = {value}"))?;
        doc.set(key, value["v"].clone());
    }
    let cfg = doc.resolve(&Overrides::default())?;
    let data = collected(run)?;
    let (fitted, validation) = split_validation(&data, cfg.train.validation_every);
    let clock = std::time::Instant::now();
    let mut rng = rand::rngs::StdRng::seed_from_u64(cfg.seed);
    let arch = architecture(&cfg, &envs::Env::new(cfg.env)?)?;
    let mut learner = Learner::new(arch, cfg.rule.clone(), cfg.train.lr, &mut rng);
    let fit = learner.fit(&fitted, validation.as_ref(), &cfg, &mut rng);
    let (pre, post) = match &validation {
        Some(val) => validation_errors(&learner, val, &cfg),
        None => (None, None),
    };
    std::fs::create_dir_all(out)?;
    std::fs::write(Path::new(out).join("config.toml"), cfg.to_toml())?;
    learner.save(&Path::new(out).join(CHECKPOINT), &cfg, &[])?;
    let line = serde_json::json!({
        "run": run, "overrides": overrides, "transitions": fitted.transitions(),
        "loss": fit.loss, "validation_loss": fit.validation, "pre_error": pre, "post_error": post,
        "seconds": clock.elapsed().as_secs_f64(),
    });
    println!("{line}");
    Ok(())
}
