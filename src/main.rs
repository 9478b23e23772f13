//! `limber`: the command line. Parses, calls the library crates, prints.

/// mimalloc keeps freed tensor buffers for reuse instead of returning them to the OS and
/// page-faulting them back in (measured: README, "Speed").
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod cli;

use adapt::config::RuleKind;
use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use dynamics::infer::Precision;
use dynamics::meta::Order;
use envs::render::{Camera, RenderOptions};
use envs::EnvKind;
use limber::bench::{self, EnvWorkload, MetaGradWorkload, ModelWorkload};
use limber::{imitation, run, video};
use mpc::PlannerKind;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "limber", version, about = "Model-based control that learns to adapt")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Which experiment: a preset or a config file, and its folder.
#[derive(Args)]
struct ImitateArgs {
    /// quick (state input, minutes here), standard, or vision (80 × 64 images; give it its own --out).
    #[arg(long, default_value = "quick")]
    preset: String,
    /// A TOML config instead of a preset (the keys of configs/imitate/quick.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The experiment folder: datasets, checkpoints and results are cached there.
    #[arg(long, default_value = "runs/imitate-reach")]
    out: PathBuf,
}

#[derive(Subcommand)]
enum Imitate {
    /// Generate (or reuse) the expert demonstrations of the training and held-out tasks.
    Demos {
        #[command(flatten)]
        args: ImitateArgs,
    },
    /// Meta-train one method on the first --size training tasks (resumes a killed run).
    Train {
        #[command(flatten)]
        args: ImitateArgs,
        /// mil, mil-no-bt, contextual, lstm or lstm-attention.
        #[arg(long, default_value = "mil")]
        method: imitate::policy::Method,
        /// Meta-training tasks (default: all of the dataset's).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        size: Option<u64>,
        #[arg(long)]
        quiet: bool,
    },
    /// Success rates on held-out tasks for every method, dataset size and shot count.
    Eval {
        #[command(flatten)]
        args: ImitateArgs,
        /// The domain (only reach so far).
        #[arg(long, default_value = "reach", value_parser = ["reach"])]
        domain: String,
        /// Comma-separated methods instead of the config's.
        #[arg(long, value_delimiter = ',')]
        methods: Option<Vec<imitate::policy::Method>>,
        /// One JSON line with every row; no progress output.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum Command {
    /// The resolved configuration and where each value comes from.
    #[command(subcommand)]
    Config(cli::config::ConfigCommand),
    /// Measure a workload (one JSON line with --json).
    #[command(subcommand)]
    Bench(Bench),
    /// Meta-imitation learning (one-shot reaching): demonstrations, training, evaluation.
    #[command(subcommand)]
    Imitate(Imitate),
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
        /// Last line: {"return", "pre_error_median", "post_error_median"}.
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
        /// Comma-separated: mb, mb-de, gbac, rbac, mb-oracle, true-model.
        #[arg(
            long,
            default_value = "mb,mb-de,gbac,rbac,mb-oracle,true-model",
            value_delimiter = ','
        )]
        methods: Vec<String>,
        #[arg(long, value_parser = at_least_one, default_value_t = 3)]
        seeds: usize,
        #[arg(long)]
        seed: Option<u64>,
        /// The output folder (trained models are cached in OUT/models).
        #[arg(long, default_value = "runs/eval")]
        out: PathBuf,
        /// Print the table as JSON (task, method, mean and normalized return, per-seed returns).
        #[arg(long)]
        json: bool,
        /// Rewrite the rollout files of a Limber before 2026-12-22 in this eval folder into
        /// today's hashed keys (running nothing), then stop.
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

#[derive(Subcommand)]
enum Bench {
    /// The tape-free batched MLP forward on all cores.
    Model {
        #[arg(long, value_parser = at_least_one, default_value_t = 2500)]
        rows: usize,
        #[command(flatten)]
        net: Net,
        #[command(flatten)]
        run: Run,
    },
    /// One GBAC meta-gradient over a meta-batch of tasks.
    MetaGrad {
        #[arg(long, value_parser = at_least_one, default_value_t = 32)]
        tasks: usize,
        /// Past transitions per task (adaptation).
        #[arg(long, value_parser = at_least_one, default_value_t = 32)]
        m: usize,
        /// Future transitions per task (post-update loss).
        #[arg(long, value_parser = at_least_one, default_value_t = 32)]
        k: usize,
        /// 2: exact MAML; 1: first order.
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
        order: u8,
        #[command(flatten)]
        net: Net,
        #[command(flatten)]
        run: Run,
    },
    /// One MPC plan with a peer-initialized model from a fixed state.
    Mpc {
        /// rs, cem, icem or mppi (all at the same budget of candidate sequences).
        #[arg(long, default_value = "rs")]
        planner: String,
        /// Candidate sequences per plan (the budget).
        #[arg(long, value_parser = at_least_one, default_value_t = 2500)]
        candidates: usize,
        #[arg(long, value_parser = at_least_one, default_value_t = 15)]
        horizon: usize,
        /// mlp (hidden layers from --hidden) or lstm (--lstm-hidden × --lstm-layers).
        #[arg(long, default_value = "mlp")]
        model: String,
        #[arg(long, value_parser = at_least_one, default_value_t = 256)]
        lstm_hidden: usize,
        #[arg(long, value_parser = at_least_one, default_value_t = 2)]
        lstm_layers: usize,
        /// Arithmetic of the model: f32, or bf16 on AMX tiles (products summed in f32).
        #[arg(long, default_value = "f32")]
        precision: Precision,
        #[command(flatten)]
        net: Net,
        #[command(flatten)]
        run: Run,
    },
    /// Vision MIL's convolutions (80×64 RGB, 3 × 3 × 30 filters, stride 2, three layers), forward
    /// and backward through the autodiff core, in GFLOP/s of their GEMMs.
    Conv {
        /// Images per batch.
        #[arg(long, value_parser = at_least_one, default_value_t = 100)]
        images: usize,
        #[command(flatten)]
        run: Run,
    },
    /// One meta-step of meta-imitation training (the quick preset's network, random
    /// demonstrations of the reaching domain's shape), the tasks in parallel.
    Imitate {
        /// mil, mil-no-bt, contextual, lstm or lstm-attention.
        #[arg(long, default_value = "mil")]
        method: imitate::policy::Method,
        /// LSTM units of the LSTM baselines (quick preset: 128; the thesis and standard: 512).
        #[arg(long, value_parser = at_least_one, default_value_t = 128)]
        lstm_hidden: usize,
        /// Tasks per meta-step.
        #[arg(long, value_parser = at_least_one, default_value_t = 5)]
        meta_batch: usize,
        #[command(flatten)]
        run: Run,
    },
    /// Frames per second of MuJoCo's offscreen renderer, and of the whole video path (render,
    /// overlay, H.264), at each size.
    Render {
        #[arg(long, default_value = "cheetah", value_parser = parse_env)]
        env: EnvKind,
        /// Frames per size.
        #[arg(long, value_parser = at_least_one, default_value_t = 200)]
        frames: usize,
        /// Comma-separated WIDTHxHEIGHT (default 320x240,640x480; with --reach 80x64).
        #[arg(long, value_delimiter = ',', value_parser = parse_size)]
        sizes: Vec<(usize, usize)>,
        /// With shadows.
        #[arg(long)]
        shadows: bool,
        /// The reaching domain's camera instead (vision MIL's frames, 80 × 64 unless --sizes),
        /// each frame a new scene and arm pose.
        #[arg(long, conflicts_with = "shadows")]
        reach: bool,
        /// Print one JSON line.
        #[arg(long)]
        json: bool,
    },
    /// Env steps per second against a bare mj_step loop on the same model and trajectory.
    Env {
        #[arg(long, default_value = "cheetah", value_parser = parse_env)]
        env: EnvKind,
        /// Steps per timed run.
        #[arg(long, value_parser = at_least_one, default_value_t = 2000)]
        steps: usize,
        #[command(flatten)]
        run: Run,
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

/// A count that must be 1 or more (steps, candidates, seeds, …); clap names the argument.
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("it must be 1 or more".into()),
        Ok(n) => Ok(n),
        Err(_) => Err("expected a whole number of 1 or more".into()),
    }
}

fn positive(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err("expected a positive number".into()),
    }
}

fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("video size '{s}': expected WIDTHxHEIGHT with even numbers from 16 to 4096, e.g. 640x480");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let (w, h): (usize, usize) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    let ok = |v: usize| (16..=4096).contains(&v) && v.is_multiple_of(2);
    if ok(w) && ok(h) {
        Ok((w, h))
    } else {
        Err(bad())
    }
}

fn parse_env(s: &str) -> Result<EnvKind, String> {
    s.parse()
}

fn parse_rule(s: &str) -> Result<RuleKind, String> {
    s.parse()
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

#[derive(Args)]
struct Net {
    /// Hidden layer widths, comma-separated.
    #[arg(long, value_parser = at_least_one, default_value = "512,512,512", value_delimiter = ',')]
    hidden: Vec<usize>,
    #[arg(long, value_parser = at_least_one, default_value_t = 20)]
    obs: usize,
    #[arg(long, value_parser = at_least_one, default_value_t = 6)]
    act: usize,
}

#[derive(Args)]
struct Run {
    #[arg(long, value_parser = at_least_one, default_value_t = 20)]
    repeats: usize,
    /// Print one JSON line.
    #[arg(long)]
    json: bool,
}

fn report(json: bool, value: serde_json::Value) {
    if json {
        println!("{value}");
    } else if let Some(map) = value.as_object() {
        for (k, v) in map {
            println!("{k:>12}: {v}");
        }
    }
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Config(c) => cli::config::run(c)?,
        Command::Bench(Bench::Model { rows, net, run }) => {
            let mut w = ModelWorkload::new(rows, net.obs, net.act, &net.hidden);
            let t = bench::time(3, run.repeats, || w.run());
            let gflops = w.flops() / (t.p50_ms * 1e-3) / 1e9;
            report(
                run.json,
                serde_json::json!({
                    "bench": "model", "rows": rows, "hidden": net.hidden, "obs": net.obs, "act": net.act,
                    "threads": rayon::current_num_threads(),
                    "p50_ms": t.p50_ms, "p99_ms": t.p99_ms, "gflops": gflops,
                }),
            );
        }
        Command::Bench(Bench::MetaGrad {
            tasks,
            m,
            k,
            order,
            net,
            run,
        }) => {
            let order = if order == 2 { Order::Second } else { Order::First };
            let w = MetaGradWorkload::new(tasks, m, k, net.obs, net.act, &net.hidden, order);
            let t = bench::time(2, run.repeats, || {
                w.run();
            });
            report(
                run.json,
                serde_json::json!({
                    "bench": "meta-grad", "tasks": tasks, "m": m, "k": k, "hidden": net.hidden,
                    "order": if order == Order::Second { 2 } else { 1 },
                    "threads": rayon::current_num_threads(),
                    "p50_ms": t.p50_ms, "p99_ms": t.p99_ms,
                }),
            );
        }
        Command::Bench(Bench::Mpc {
            planner,
            candidates,
            horizon,
            model,
            lstm_hidden,
            lstm_layers,
            precision,
            net,
            run,
        }) => {
            let kind: PlannerKind = planner.parse().map_err(anyhow::Error::msg)?;
            let (obs, act) = (net.obs, net.act);
            let report_mpc = |t: bench::Timing, flops: f64, evaluated: usize| {
                report(
                    run.json,
                    serde_json::json!({
                        "bench": "mpc", "planner": planner, "model": model, "precision": precision, "candidates": candidates,
                        "horizon": horizon, "hidden": if model == "lstm" { vec![lstm_hidden; lstm_layers] } else { net.hidden.clone() },
                        "obs": obs, "act": act, "evaluated": evaluated, "threads": rayon::current_num_threads(),
                        "p50_ms": t.p50_ms, "p99_ms": t.p99_ms, "gflops": flops / (t.p50_ms * 1e-3) / 1e9,
                    }),
                )
            };
            match model.as_str() {
                "mlp" => {
                    let mut w = bench::MpcWorkload::new(
                        bench::peer_mlp_dynamics(obs, act, &net.hidden, precision)?,
                        kind,
                        candidates,
                        horizon,
                    );
                    let evaluated = w.run();
                    let t = bench::time(2, run.repeats, || {
                        w.run();
                    });
                    report_mpc(t, w.flops(evaluated), evaluated);
                }
                "lstm" => {
                    let model = bench::lstm_dynamics(obs, act, lstm_hidden, lstm_layers, precision)?;
                    let mut w = bench::MpcWorkload::new(model, kind, candidates, horizon);
                    let evaluated = w.run();
                    let t = bench::time(2, run.repeats, || {
                        w.run();
                    });
                    report_mpc(t, w.flops(evaluated), evaluated);
                }
                other => anyhow::bail!("unknown model '{other}' (one of: mlp, lstm)"),
            }
        }
        Command::Bench(Bench::Conv { images, run }) => {
            let w = bench::ConvWorkload::new(images);
            let t = bench::time(1, run.repeats, || w.run());
            report(
                run.json,
                serde_json::json!({
                    "bench": "conv", "images": images, "p50_ms": t.p50_ms,
                    "gflops": w.flops() / (t.p50_ms * 1e-3) / 1e9,
                }),
            );
        }
        Command::Bench(Bench::Imitate {
            method,
            lstm_hidden,
            meta_batch,
            run,
        }) => {
            let w = bench::ImitateWorkload::new(method, lstm_hidden, meta_batch)?;
            let t = bench::time(1, run.repeats, || w.run());
            report(
                run.json,
                serde_json::json!({
                    "bench": "imitate", "method": method, "lstm_hidden": lstm_hidden,
                    "meta_batch": meta_batch, "threads": rayon::current_num_threads(),
                    "p50_ms": t.p50_ms, "p99_ms": t.p99_ms,
                }),
            );
        }
        Command::Bench(Bench::Render {
            frames,
            sizes,
            reach: true,
            json,
            ..
        }) => {
            let sizes = if sizes.is_empty() { vec![(80, 64)] } else { sizes };
            let mut value = serde_json::json!({"bench": "render", "env": "reach", "frames": frames});
            for (width, height) in sizes {
                value[format!("{width}x{height}")] =
                    serde_json::json!({"render_fps": bench::reach_frames_per_second(width, height, frames)?});
            }
            report(json, value);
        }
        Command::Bench(Bench::Render {
            env,
            frames,
            sizes,
            shadows,
            reach: false,
            json,
        }) => {
            let sizes = if sizes.is_empty() {
                vec![(320, 240), (640, 480)]
            } else {
                sizes
            };
            let mut e = envs::Env::new(env)?;
            let mut value =
                serde_json::json!({"bench": "render", "env": env.name(), "frames": frames, "shadows": shadows});
            for (width, height) in sizes {
                let options = RenderOptions {
                    width,
                    height,
                    camera: Camera::Auto,
                    shadows,
                };
                let (render, video) = video::bench(&mut e, &options, frames)?;
                value[format!("{width}x{height}")] = serde_json::json!({"render_fps": render, "video_fps": video});
            }
            report(json, value);
        }
        Command::Bench(Bench::Env { env, steps, run }) => {
            let mut w = EnvWorkload::new(env, steps)?;
            // Interleaved, so both see the same machine state.
            let (mut env_ms, mut raw_ms) = (vec![], vec![]);
            for _ in 0..run.repeats.max(1) {
                env_ms.push(bench::time(1, 1, || {
                    std::hint::black_box(w.run_env());
                }));
                raw_ms.push(bench::time(1, 1, || {
                    std::hint::black_box(w.run_raw());
                }));
            }
            let p50 = |t: &mut Vec<bench::Timing>| {
                t.sort_by(|a, b| a.p50_ms.total_cmp(&b.p50_ms));
                t[t.len() / 2].p50_ms
            };
            let (e, r) = (p50(&mut env_ms), p50(&mut raw_ms));
            let per_s = |ms: f64| w.steps() as f64 / (ms * 1e-3);
            report(
                run.json,
                serde_json::json!({
                    "bench": "env", "env": env.name(), "steps": w.steps(),
                    "env_steps_per_s": per_s(e), "raw_steps_per_s": per_s(r),
                    "overhead": e / r - 1.0,
                }),
            );
        }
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
            run::train(&cfg, &out, resume, json)?;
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
            print_rollouts(&run::rollout(&spec)?, json);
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
        } => print_rollout(
            &run::demo(&out, seed, precision, planner, (candidates, horizon), video.options())?,
            json,
            false,
        ),
        Command::Eval {
            preset,
            config,
            planner,
            tasks,
            task_file,
            methods,
            seeds,
            seed,
            out,
            json,
            migrate_cache,
        } => {
            if let Some(dir) = migrate_cache {
                let n = adapt::eval::migrate(&dir)?;
                println!("{}: {n} rollout files rewritten", dir.display());
                return Ok(());
            }
            let spec = run::eval_spec(&run::EvalArgs {
                preset,
                config,
                planner,
                tasks,
                task_files: task_file,
                methods,
                seeds,
                seed,
                out,
            })?;
            run::eval(&spec, json)?;
        }
        Command::Imitate(Imitate::Demos { args }) => {
            imitation::demos(&imitation::open(&args.preset, args.config.as_deref(), None, &args.out)?)?
        }
        Command::Imitate(Imitate::Train {
            args,
            method,
            size,
            quiet,
        }) => imitation::train(
            &imitation::open(&args.preset, args.config.as_deref(), None, &args.out)?,
            method,
            size.map(|s| s as usize),
            quiet,
        )?,
        Command::Imitate(Imitate::Eval {
            args,
            domain: _,
            methods,
            json,
        }) => imitation::eval(
            &imitation::open(&args.preset, args.config.as_deref(), methods, &args.out)?,
            json,
        )?,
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
