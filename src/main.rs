//! `limber`: the command line. Parses, calls the library crates, prints.

/// mimalloc keeps freed tensor buffers for reuse instead of returning them to the OS and
/// page-faulting them back in (measured: README, "Speed").
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use dynamics::meta::Order;
use limber::bench::{self, MetaGradWorkload, ModelWorkload};

#[derive(Parser)]
#[command(name = "limber", version, about = "Model-based control that learns to adapt")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Measure a workload (one JSON line with --json).
    #[command(subcommand)]
    Bench(Bench),
}

#[derive(Subcommand)]
enum Bench {
    /// The tape-free batched MLP forward on all cores.
    Model {
        #[arg(long, default_value_t = 2500)]
        rows: usize,
        #[command(flatten)]
        net: Net,
        #[command(flatten)]
        run: Run,
    },
    /// One GBAC meta-gradient over a meta-batch of tasks.
    MetaGrad {
        #[arg(long, default_value_t = 32)]
        tasks: usize,
        /// Past transitions per task (adaptation).
        #[arg(long, default_value_t = 32)]
        m: usize,
        /// Future transitions per task (post-update loss).
        #[arg(long, default_value_t = 32)]
        k: usize,
        /// 2: exact MAML; 1: first order.
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
        order: u8,
        #[command(flatten)]
        net: Net,
        #[command(flatten)]
        run: Run,
    },
}

#[derive(Args)]
struct Net {
    /// Hidden layer widths, comma-separated.
    #[arg(long, default_value = "512,512,512", value_delimiter = ',')]
    hidden: Vec<usize>,
    #[arg(long, default_value_t = 20)]
    obs: usize,
    #[arg(long, default_value_t = 6)]
    act: usize,
}

#[derive(Args)]
struct Run {
    #[arg(long, default_value_t = 20)]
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
    }
    Ok(())
}
