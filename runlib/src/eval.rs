//! `limber eval`: the comparison's spec from the command line's arguments, and its table, JSON and
//! charts in the eval folder.

use crate::plots;
use crate::progress::Bars;
use crate::run::write;
use adapt::config::{Document, Overrides};
use adapt::runlock::RunLock;
use anyhow::Result;
use mpc::PlannerKind;
use std::path::PathBuf;

/// What `limber eval` (and `limber.ray`) is asked for, as the command line says it.
pub struct EvalArgs {
    pub preset: String,
    pub config: Option<PathBuf>,
    pub planner: Option<PlannerKind>,
    /// Test task letters (`None`: all, unless task files are given).
    pub tasks: Option<String>,
    pub task_files: Vec<PathBuf>,
    pub methods: Vec<String>,
    pub seeds: usize,
    pub seed: Option<u64>,
    pub out: PathBuf,
}

/// The comparison `args` ask for.
pub fn eval_spec(args: &EvalArgs) -> Result<adapt::eval::EvalSpec> {
    let letters = args.tasks.clone().unwrap_or_else(|| {
        if args.task_files.is_empty() {
            "abcdefghijklm".into()
        } else {
            String::new()
        }
    });
    let mut tasks = letters
        .chars()
        .map(adapt::eval::EvalTask::builtin)
        .collect::<Result<Vec<_>, _>>()?;
    for f in &args.task_files {
        tasks.push(adapt::eval::EvalTask::from_file(f)?);
    }
    let methods = args
        .methods
        .iter()
        .map(|m| m.parse::<adapt::eval::Method>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(anyhow::Error::msg)?;
    let document = Document::preset_or_file(&args.preset, args.config.as_deref())?;
    Ok(adapt::eval::EvalSpec {
        document,
        overrides: Overrides {
            seed: args.seed,
            planner: args.planner,
            ..Overrides::default()
        },
        tasks,
        methods,
        seeds: args.seeds,
        dir: args.out.clone(),
    })
}

/// `limber eval`: the table (Markdown and JSON files, stdout), and bar charts per figure group.
pub fn eval(spec: &adapt::eval::EvalSpec, json: bool, bars: &dyn Bars) -> Result<()> {
    let (table, value) = eval_files(spec, bars)?;
    if json {
        println!("{value}");
    } else {
        print!("{table}");
    }
    Ok(())
}

/// Runs the eval (whatever its folder does not hold yet) and writes `eval.md`, `eval.json` and
/// the charts, holding the folder's lock; returns the Markdown table and the JSON rows.
pub fn eval_files(spec: &adapt::eval::EvalSpec, bars: &dyn Bars) -> Result<(String, serde_json::Value)> {
    let _lock = RunLock::acquire(&spec.dir)?;
    eval_files_locked(spec, bars)
}

/// [`eval_files`] for a caller that already holds the folder's lock (the Ray driver).
pub fn eval_files_locked(spec: &adapt::eval::EvalSpec, bars: &dyn Bars) -> Result<(String, serde_json::Value)> {
    let clock = std::time::Instant::now();
    bars.start(0, "eval");
    let progress = |m: &str| bars.println(m);
    let cells = adapt::eval::evaluate(spec, &progress)?;
    bars.finish();
    let base = spec.document.resolve(&spec.overrides)?;
    let table = adapt::eval::markdown(&cells, &spec.methods);
    let errors = adapt::eval::error_markdown(&cells, &spec.methods);
    let letters: String = spec
        .tasks
        .iter()
        .filter(|t| t.file.is_none())
        .map(|t| t.id.as_str())
        .collect();
    let mut tasks = format!("--tasks {letters}");
    for f in spec.tasks.iter().filter_map(|t| t.file.as_ref()) {
        tasks += &format!(" --task-file {}", f.display());
    }
    let methods: Vec<&str> = spec.methods.iter().map(|m| m.name()).collect();
    let md = format!(
        "# Evaluation\n\nCommand: `limber eval {tasks} --methods {} --seeds {} --seed {}` with {} ({:.0} s). Each cell: mean return over seeds ± the half-width of its 95% interval (normalized: MB oracle = 1, worst method = 0).\n\n{table}\nMedian {}-step model error over the seeds, pre-update → post-update (✗: not lower after adapting):\n\n{errors}",
        methods.join(","),
        spec.seeds,
        base.seed,
        spec.document.source(),
        clock.elapsed().as_secs_f64(),
        base.eval.error_horizon,
    );
    write(&spec.dir.join("eval.md"), &md)?;
    let value = serde_json::to_value(&cells)?;
    write(&spec.dir.join("eval.json"), &serde_json::to_string_pretty(&value)?)?;
    for f in plots::write_eval_charts(&spec.dir, &cells, &spec.methods)? {
        eprintln!("wrote {}", f.display());
    }
    Ok((table, value))
}
