//! `limber rollout`, `limber demo` and `limber errors`: closed-loop rollouts into run folders, and
//! the pictures of one.

use super::progress::Terminal;
use super::{at_least_one, parse_rule, parse_size, positive};
use adapt::config::RuleKind;
use anyhow::Result;
use clap::Args;
use dynamics::infer::Precision;
use envs::render::{Camera, RenderOptions};
use mpc::PlannerKind;
use runlib::run;
use std::path::PathBuf;

#[derive(Args)]
pub struct RolloutArgs {
    #[arg(long)]
    checkpoint: PathBuf,
    /// More MLP checkpoints (comma-separated) planning with the checkpoint's model as one
    /// ensemble: predictions averaged, each member adapted by the rule (PETS-style).
    #[arg(long, value_delimiter = ',')]
    ensemble: Vec<PathBuf>,
    /// A test task letter (a–m); default: the checkpoint's env unperturbed.
    #[arg(long, conflicts_with = "task_file")]
    task: Option<char>,
    /// A task of your own in TOML (env, optional MJCF, perturbation schedule; docs/guides/tasks.md).
    #[arg(long)]
    task_file: Option<PathBuf>,
    /// Override the checkpoint's update rule (mb, de, gbac).
    #[arg(long, value_parser = parse_rule, conflicts_with = "compare")]
    rule: Option<RuleKind>,
    /// Several rules on the same seed (e.g. mb,gbac): a run folder each in OUT/RULE, and with
    /// --video one side-by-side video.
    #[arg(long, value_parser = parse_rule, value_delimiter = ',')]
    compare: Vec<RuleKind>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, value_parser = at_least_one)]
    steps: Option<usize>,
    /// Plan in f32 or bf16 (AMX), instead of the checkpoint's mpc.precision.
    #[arg(long)]
    precision: Option<Precision>,
    /// rs, cem, icem or mppi, instead of the checkpoint's mpc.planner.
    #[arg(long)]
    planner: Option<PlannerKind>,
    /// Candidate sequences per plan, instead of the checkpoint's test budget (eval.candidates).
    #[arg(long, value_parser = at_least_one)]
    candidates: Option<usize>,
    /// Planning horizon, instead of the checkpoint's test budget (eval.horizon).
    #[arg(long, value_parser = at_least_one)]
    horizon: Option<usize>,
    /// Test-time inner step size of GBAC or MB+DE, instead of the checkpoint's (GBAC:
    /// eval.alpha, else rule.alpha).
    #[arg(long, value_parser = positive)]
    alpha: Option<f32>,
    /// Test-time inner steps of GBAC or MB+DE, instead of the checkpoint's (GBAC:
    /// eval.inner_steps, else rule.steps).
    #[arg(long, value_parser = at_least_one)]
    inner_steps: Option<usize>,
    #[arg(long, default_value = "runs/rollout")]
    out: PathBuf,
    #[command(flatten)]
    video: VideoArgs,
    /// Print one JSON line (one per rule with --compare).
    #[arg(long)]
    json: bool,
}

pub fn rollout(args: RolloutArgs) -> Result<()> {
    let RolloutArgs {
        checkpoint,
        ensemble,
        task,
        task_file,
        rule,
        compare,
        seed,
        steps,
        precision,
        planner,
        candidates,
        horizon,
        alpha,
        inner_steps,
        out,
        video,
        json,
    } = args;
    let task = match (task, task_file) {
        (Some(id), _) => Some(
            envs::Task::builtin(id).ok_or_else(|| anyhow::anyhow!("no test task ({id}); `limber tasks` lists them"))?,
        ),
        (None, Some(f)) => Some(envs::Task::load(&f)?),
        (None, None) => None,
    };
    let spec = run::RolloutSpec {
        checkpoint,
        ensemble,
        task,
        rules: if compare.is_empty() {
            rule.into_iter().collect()
        } else {
            compare
        },
        seed,
        steps,
        precision,
        planner,
        budget: (candidates, horizon),
        adaptation: (alpha, inner_steps),
        video: video.options(),
        out,
    };
    print_rollouts(&run::rollout(&spec, &Terminal::new())?, json);
    Ok(())
}

#[derive(Args)]
pub struct DemoArgs {
    #[arg(long, default_value = "runs/demo")]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Plan in f32 or bf16 (AMX tiles), instead of the checkpoint's mpc.precision.
    #[arg(long)]
    precision: Option<Precision>,
    /// rs, cem, icem or mppi, instead of the checkpoint's mpc.planner.
    #[arg(long)]
    planner: Option<PlannerKind>,
    /// Candidate sequences per plan (the thesis' test budget: 2500 × 15).
    #[arg(long, default_value_t = run::DEMO_BUDGET.0, value_parser = at_least_one)]
    candidates: usize,
    /// Planning horizon.
    #[arg(long, default_value_t = run::DEMO_BUDGET.1, value_parser = at_least_one)]
    horizon: usize,
    #[command(flatten)]
    video: VideoArgs,
    /// A line per rule, MB's then the adapting model's, the last
    /// {"return", "pre_error_median", "post_error_median", "rule"}.
    #[arg(long)]
    json: bool,
}

pub fn demo(args: DemoArgs) -> Result<()> {
    let DemoArgs {
        out,
        seed,
        precision,
        planner,
        candidates,
        horizon,
        video,
        json,
    } = args;
    print_rollouts(
        &run::demo(
            &out,
            seed,
            precision,
            planner,
            (candidates, horizon),
            video.options(),
            &Terminal::new(),
        )?,
        json,
    );
    Ok(())
}

#[derive(Args)]
pub struct ErrorsArgs {
    run: PathBuf,
}

pub fn errors(args: ErrorsArgs) -> Result<()> {
    let (pre, post, files) = run::errors(&args.run)?;
    for f in files {
        println!("wrote {}", f.display());
    }
    println!("median model error: pre-update {pre:.4}, post-update {post:.4}");
    Ok(())
}

#[derive(Args)]
pub struct VideoArgs {
    /// Also render OUT/rollout.mp4 (H.264, real time, with an overlay) and log the frames on
    /// /camera; needs EGL (docs/guides/training-and-rollouts.md, "Videos").
    #[arg(long)]
    video: bool,
    /// Video frame size, WIDTHxHEIGHT (even numbers).
    #[arg(long, default_value = "320x240", value_parser = parse_size)]
    video_size: (usize, usize),
    /// auto (a side view following the torso; the arm: a fixed view of the reach), free (the
    /// whole model) or the name of a camera in the MJCF.
    #[arg(long, default_value = "auto")]
    camera: Camera,
    /// Draw shadows (about ten times the rendering time on a software rasterizer).
    #[arg(long)]
    shadows: bool,
}

impl VideoArgs {
    fn options(&self) -> Option<RenderOptions> {
        self.video.then(|| RenderOptions {
            width: self.video_size.0,
            height: self.video_size.1,
            camera: self.camera.clone(),
            shadows: self.shadows,
        })
    }
}

fn print_rollouts(outcomes: &[run::RolloutOutcome], json: bool) {
    for o in outcomes {
        print_rollout(o, json, outcomes.len() > 1);
    }
}

/// The summary line of a rollout (`labelled` with its rule when several ran).
fn print_rollout(o: &run::RolloutOutcome, json: bool, labelled: bool) {
    let r = &o.rollout;
    let (ret, pre, post) = (r.total_return, r.pre_error_median(), r.post_error_median());
    for f in &o.files {
        eprintln!("wrote {}", f.display());
    }
    let rule = o.rule.name();
    if json {
        let mut v = serde_json::json!({"return": ret, "pre_error_median": pre, "post_error_median": post});
        if labelled {
            v["rule"] = rule.into();
        }
        println!("{v}");
    } else {
        println!(
            "{}return {ret:.2}; median {}-step model error: pre-update {:.4}, post-update {:.4}",
            if labelled { format!("{rule}: ") } else { String::new() },
            r.error_horizon,
            pre.unwrap_or(f64::NAN),
            post.unwrap_or(f64::NAN)
        );
    }
}
