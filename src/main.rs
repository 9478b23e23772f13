//! `limber`: the command line. Parses, calls the library crates, prints.

/// mimalloc keeps freed tensor buffers for reuse instead of returning them to the OS and
/// page-faulting them back in (measured: README, "Speed").
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod cli;

use adapt::config::RuleKind;
use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use cli::progress::Terminal;
use cli::{at_least_one, parse_env, parse_rule, parse_size, positive};
use dynamics::infer::Precision;
use envs::render::{Camera, RenderOptions};
use envs::EnvKind;
use mpc::PlannerKind;
use runlib::run;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "limber", version, about = "Model-based control that learns to adapt")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The resolved configuration and where each value comes from.
    #[command(subcommand)]
    Config(cli::config::ConfigCommand),
    /// Measure a workload (one JSON line with --json).
    #[command(subcommand)]
    Bench(cli::bench::Bench),
    /// Meta-imitation learning (one-shot reaching): demonstrations, training, evaluation.
    #[command(subcommand)]
    Imitate(cli::imitate::Imitate),
    /// Meta-train a model (Algorithm 6) into a run folder; --resume continues a killed run.
    Train {
        /// quick (minutes here) or paper (thesis table B.1.5).
        #[arg(long, default_value = "quick")]
        preset: String,
        /// A TOML config instead of a preset (same keys; an unknown key is an error).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, value_parser = parse_env)]
        env: Option<EnvKind>,
        /// mb, de, gbac or rbac.
        #[arg(long, value_parser = parse_rule)]
        rule: Option<RuleKind>,
        #[arg(long)]
        seed: Option<u64>,
        /// The run folder (default runs/train-ENV-RULE).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Continue the run in --out after its last finished iteration.
        #[arg(long)]
        resume: bool,
        /// One JSON line per iteration and a final one; no progress bar.
        #[arg(long)]
        json: bool,
    },
    /// A closed-loop adaptive rollout (Algorithm 8) with its MCAP log, error plots and summary.
    Rollout {
        #[arg(long)]
        checkpoint: PathBuf,
        /// More MLP checkpoints (comma-separated) planning with the checkpoint's model as one
        /// ensemble: predictions averaged, each member adapted by the rule (PETS-style).
        #[arg(long, value_delimiter = ',')]
        ensemble: Vec<PathBuf>,
        /// A test task letter (a–m); default: the checkpoint's env unperturbed.
        #[arg(long, conflicts_with = "task_file")]
        task: Option<char>,
        /// A task of your own in TOML (env, optional MJCF, perturbation schedule; README).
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
    },
    /// Model-error histogram, error over time (PNG, SVG) and CSV of a rollout's run folder.
    Errors { run: PathBuf },
    /// The main job: the shipped GBAC cheetah, a joint disabled mid-way; log, plots, summary.
    Demo {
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
    },
    /// The thesis comparison: methods × test tasks × seeds, normalized returns, bar charts.
    Eval {
        /// The preset every model is trained with: quick, standard or paper.
        #[arg(long, default_value = "quick")]
        preset: String,
        /// A TOML config instead of a preset (as `train --config`).
        #[arg(long)]
        config: Option<PathBuf>,
        /// rs, cem, icem or mppi for every rollout (training collection too), instead of the
        /// config's mpc.planner.
        #[arg(long)]
        planner: Option<PlannerKind>,
        /// Test task letters, e.g. abc (default: all, a–m, unless task files are given).
        #[arg(long)]
        tasks: Option<String>,
        /// Tasks of your own (TOML, as for `rollout --task-file`), each a row named by its file;
        /// repeat the flag for several.
        #[arg(long)]
        task_file: Vec<PathBuf>,
        /// Comma-separated: mb, mb-de, gbac, rbac, mb-oracle, true-model, random (with
        /// true-model and random, scores are normalized between them).
        #[arg(
            long,
            default_value = "mb,mb-de,gbac,rbac,mb-oracle,true-model,random",
            value_delimiter = ','
        )]
        methods: Vec<String>,
        /// Env seeds per model (0…S−1, the same for every training seed).
        #[arg(long, value_parser = at_least_one, default_value_t = 3)]
        seeds: usize,
        /// Models per (env, rule), trained with seeds SEED, SEED+1, …; the intervals are then
        /// over training runs.
        #[arg(long, value_parser = at_least_one, default_value_t = 1)]
        train_seeds: usize,
        /// Train nothing: run only the rollouts whose models OUT/models holds finished (e.g.
        /// trained apart with `limber train --out OUT/models/NAME`), and name those still
        /// missing (exit status 1 until none is).
        #[arg(long)]
        trained_only: bool,
        /// Print which models OUT holds trained and how many rollouts it has cached per
        /// method, running nothing.
        #[arg(long)]
        status: bool,
        /// The first training seed, and the offset of the env seeds (SEED·1000 + s).
        #[arg(long)]
        seed: Option<u64>,
        /// The output folder (trained models are cached in OUT/models).
        #[arg(long, default_value = "runs/eval")]
        out: PathBuf,
        /// Print the table as JSON: `cells` (per task and method the mean, its interval, the
        /// normalized scores, every return) and `aggregate` (IQM, P(X > MB)).
        #[arg(long)]
        json: bool,
        /// Rewrite the rollout files of a Limber before 2026-12-22 in this eval folder into
        /// today's hashed keys and names (running nothing), then stop.
        #[arg(long, value_name = "DIR", exclusive = true)]
        migrate_cache: Option<PathBuf>,
    },
    /// The thesis test tasks (a)–(m): env, perturbation, schedule, relation to training.
    Tasks {
        /// Print a JSON list instead of the Markdown table.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct VideoArgs {
    /// Also render OUT/rollout.mp4 (H.264, real time, with an overlay) and log the frames on
    /// /camera; needs EGL (README, "Videos").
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

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Config(c) => cli::config::run(c)?,
        Command::Bench(b) => cli::bench::run(b)?,
        Command::Imitate(i) => cli::imitate::run(i)?,
        Command::Train {
            preset,
            config,
            env,
            rule,
            seed,
            out,
            resume,
            json,
        } => {
            let cfg = run::train_config(&preset, config.as_deref(), env, rule, seed)?;
            let kind = serde_json::to_value(cfg.rule.kind)?;
            let out = out.unwrap_or_else(|| {
                PathBuf::from(format!("runs/train-{}-{}", cfg.env, kind.as_str().unwrap_or("rule")))
            });
            run::train(&cfg, &out, resume, json, &*cli::progress::bars(json))?;
        }
        Command::Rollout {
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
        } => {
            let task = match (task, task_file) {
                (Some(id), _) => Some(
                    envs::Task::builtin(id)
                        .ok_or_else(|| anyhow::anyhow!("no test task ({id}); `limber tasks` lists them"))?,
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
        }
        Command::Errors { run: dir } => {
            let (pre, post, files) = run::errors(&dir)?;
            for f in files {
                println!("wrote {}", f.display());
            }
            println!("median model error: pre-update {pre:.4}, post-update {post:.4}");
        }
        Command::Demo {
            out,
            seed,
            precision,
            planner,
            candidates,
            horizon,
            video,
            json,
        } => print_rollouts(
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
        ),
        Command::Eval {
            preset,
            config,
            planner,
            tasks,
            task_file,
            methods,
            seeds,
            train_seeds,
            trained_only,
            status,
            seed,
            out,
            json,
            migrate_cache,
        } => {
            if let Some(dir) = migrate_cache {
                let n = adapt::eval::migrate(&dir)?;
                println!("{}: {n} rollout files rewritten or renamed", dir.display());
                return Ok(());
            }
            let spec = runlib::eval::eval_spec(&runlib::eval::EvalArgs {
                preset,
                config,
                planner,
                tasks,
                task_files: task_file,
                methods,
                seeds,
                train_seeds,
                trained_only,
                seed,
                out,
            })?;
            if status {
                print!("{}", runlib::eval::status(&spec)?);
                return Ok(());
            }
            runlib::eval::eval(&spec, json, &Terminal::new())?;
        }
        Command::Tasks { json } => {
            if json {
                let tasks: Vec<_> = envs::suite::test_tasks()
                    .into_iter()
                    .map(|t| {
                        serde_json::json!({
                            "letter": t.id.to_string(), "env": t.env.name(), "perturbation": t.description,
                            "schedule": t.schedule, "training_distribution": t.relation, "group": t.group,
                            "horizon": t.horizon,
                        })
                    })
                    .collect();
                println!("{}", serde_json::Value::Array(tasks));
            } else {
                print!("{}", envs::suite::markdown());
            }
        }
    }
    Ok(())
}
