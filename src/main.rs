//! `limber`: the command line. Parses, calls the library crates, prints.

/// mimalloc keeps freed tensor buffers for reuse instead of returning them to the OS and
/// page-faulting them back in (measured: docs/guides/speed.md).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

mod cli;

use anyhow::Result;
use clap::{Parser, Subcommand};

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
    /// Model-free policies (TRPO) on the MuJoCo envs: the thesis' MF rows.
    #[command(subcommand)]
    Rl(cli::rl::Rl),
    /// MAML for RL against pretraining, random initialization and an oracle (2D navigation).
    MetaRl(cli::meta_rl::MetaRlArgs),
    /// Few-shot classification on generated glyphs (or Omniglot): pixel nearest neighbour,
    /// matching networks, the LRRE memory, MAML.
    #[command(subcommand)]
    Fewshot(cli::fewshot::Fewshot),
    /// Meta-train a model (Algorithm 6) into a run folder; --resume continues a killed run.
    Train(cli::train::TrainArgs),
    /// A closed-loop adaptive rollout (Algorithm 8) with its MCAP log, error plots and summary.
    Rollout(cli::rollout::RolloutArgs),
    /// Model-error histogram, error over time (PNG, SVG) and CSV of a rollout's run folder.
    Errors(cli::rollout::ErrorsArgs),
    /// The main job: the shipped GBAC cheetah, a joint disabled mid-way; log, plots, summary.
    Demo(cli::rollout::DemoArgs),
    /// The thesis comparison: methods × test tasks × training seeds × env seeds; intervals,
    /// normalized scores, IQM and P(X > MB), charts.
    Eval(cli::eval::EvalArgs),
    /// The thesis test tasks (a)–(m): env, perturbation, schedule, relation to training.
    Tasks(cli::tasks::TasksArgs),
    /// The results pages (docs/results/) and the README's headline, rebuilt from the committed
    /// data; trains and runs nothing.
    Report(cli::report::ReportArgs),
    /// The command-line reference in Markdown, from these definitions (docs/reference/cli.md).
    #[command(hide = true)]
    CliReference,
    /// Parse `limber ARGS…` as the command line would, running nothing: a documented command
    /// still parses (scripts/check_commands.py).
    #[command(hide = true)]
    CheckArgs {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Config(c) => cli::config::run(c),
        Command::Bench(b) => cli::bench::run(b),
        Command::Imitate(i) => cli::imitate::run(i),
        Command::MetaRl(a) => cli::meta_rl::run(a),
        Command::Rl(r) => cli::rl::run(r),
        Command::Fewshot(f) => cli::fewshot::run(f),
        Command::Train(a) => cli::train::run(a),
        Command::Rollout(a) => cli::rollout::rollout(a),
        Command::Errors(a) => cli::rollout::errors(a),
        Command::Demo(a) => cli::rollout::demo(a),
        Command::Eval(a) => cli::eval::run(a),
        Command::Tasks(a) => cli::tasks::run(a),
        Command::Report(a) => cli::report::run(a),
        Command::CliReference => {
            print!("{}", clap_markdown::help_markdown::<Cli>());
            Ok(())
        }
        Command::CheckArgs { args } => {
            Cli::try_parse_from(std::iter::once("limber".to_string()).chain(args))?;
            Ok(())
        }
    }
}
