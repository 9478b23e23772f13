//! `limber bench`: one workload timed (p50/p99), one JSON line with --json.

use super::{at_least_one, parse_env, parse_size};
use anyhow::Result;
use clap::{Args, Subcommand};
use dynamics::infer::Precision;
use dynamics::meta::Order;
use envs::render::{Camera, RenderOptions};
use envs::EnvKind;
use mpc::PlannerKind;
use runlib::bench::{self, EnvWorkload, MetaGradWorkload, ModelWorkload};
use runlib::video;

#[derive(Subcommand)]
pub enum Bench {
    /// The tape-free batched MLP forward on all cores.
    Model {
        /// Rows of the forward (a plan's candidate sequences).
        #[arg(long, value_parser = at_least_one, default_value_t = mpc::budget::TEST.0)]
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
        #[arg(long, value_parser = at_least_one, default_value_t = mpc::budget::TEST.0)]
        candidates: usize,
        #[arg(long, value_parser = at_least_one, default_value_t = mpc::budget::TEST.1)]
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
pub struct Net {
    /// Hidden layer widths, comma-separated.
    #[arg(long, value_parser = at_least_one, default_value = "512,512,512", value_delimiter = ',')]
    hidden: Vec<usize>,
    #[arg(long, value_parser = at_least_one, default_value_t = 20)]
    obs: usize,
    #[arg(long, value_parser = at_least_one, default_value_t = 6)]
    act: usize,
}

#[derive(Args)]
pub struct Run {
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

pub fn run(bench: Bench) -> Result<()> {
    match bench {
        Bench::Model { rows, net, run } => {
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
        Bench::MetaGrad {
            tasks,
            m,
            k,
            order,
            net,
            run,
        } => {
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
        Bench::Mpc {
            planner,
            candidates,
            horizon,
            model,
            lstm_hidden,
            lstm_layers,
            precision,
            net,
            run,
        } => {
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
        Bench::Conv { images, run } => {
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
        Bench::Imitate {
            method,
            lstm_hidden,
            meta_batch,
            run,
        } => {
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
        Bench::Render {
            frames,
            sizes,
            reach: true,
            json,
            ..
        } => {
            let sizes = if sizes.is_empty() { vec![(80, 64)] } else { sizes };
            let mut value = serde_json::json!({"bench": "render", "env": "reach", "frames": frames});
            for (width, height) in sizes {
                value[format!("{width}x{height}")] =
                    serde_json::json!({"render_fps": bench::reach_frames_per_second(width, height, frames)?});
            }
            report(json, value);
        }
        Bench::Render {
            env,
            frames,
            sizes,
            shadows,
            reach: false,
            json,
        } => {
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
        Bench::Env { env, steps, run } => {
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
    }
    Ok(())
}
