//! `limber config show`: the resolved config of a run, each value with where it came from.

use adapt::config::{annotated, Document, Overrides, PrecisionSetting, RuleKind};
use anyhow::Result;
use clap::{Args, Subcommand};
use envs::{EnvKind, Task};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum ConfigCommand {
    /// Print the resolved config (TOML), each value followed by its source: the preset or file,
    /// per_env.ENV, per_rule.RULE, flag, or default.
    Show(ShowArgs),
    /// Every config key in Markdown: its type, its meaning, each preset's value, the merge order
    /// (docs/reference/config.md).
    Reference,
}

#[derive(Args)]
pub struct ShowArgs {
    /// quick, standard or paper.
    #[arg(long, default_value = "quick")]
    preset: String,
    /// A TOML config instead of a preset.
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, value_parser = |s: &str| s.parse::<EnvKind>())]
    env: Option<EnvKind>,
    /// mb, de, gbac or rbac.
    #[arg(long, value_parser = |s: &str| s.parse::<RuleKind>())]
    rule: Option<RuleKind>,
    /// A test task's letter (a–m): resolve for its env, as `eval` does for its row.
    #[arg(long, conflicts_with_all = ["env", "task_file"])]
    task: Option<char>,
    /// A task file: resolve for its env.
    #[arg(long, conflicts_with = "env")]
    task_file: Option<PathBuf>,
    #[arg(long)]
    seed: Option<u64>,
    /// Plain TOML, as a run folder's config.toml holds it (no sources).
    #[arg(long)]
    toml: bool,
}

pub fn run(command: ConfigCommand) -> Result<()> {
    let args = match command {
        ConfigCommand::Show(args) => args,
        ConfigCommand::Reference => {
            print!("{}", adapt::config::reference()?);
            return Ok(());
        }
    };
    let env = match (args.task, &args.task_file) {
        (Some(id), _) => Some(
            Task::builtin(id)
                .ok_or_else(|| anyhow::anyhow!("no test task ({id}); `limber tasks` lists them"))?
                .env,
        ),
        (None, Some(f)) => Some(Task::load(f)?.env),
        (None, None) => args.env,
    };
    let overrides = Overrides {
        env,
        rule: args.rule,
        seed: args.seed,
        ..Overrides::default()
    };
    let (config, origins) = Document::preset_or_file(&args.preset, args.config.as_deref())?.explain(&overrides)?;
    if args.toml {
        print!("{}", config.to_toml());
        return Ok(());
    }
    print!("{}", annotated(&config, &origins));
    if config.mpc.precision == PrecisionSetting::Auto {
        println!(
            "\n# mpc.precision = \"auto\" is decided when a run starts: {} on this CPU",
            config.mpc.precision.on_this_cpu()
        );
    }
    Ok(())
}
