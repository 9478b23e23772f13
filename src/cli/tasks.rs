//! `limber tasks`: the thesis test tasks (a)–(m).

use anyhow::Result;
use clap::Args;

#[derive(Args)]
pub struct TasksArgs {
    /// Print a JSON list instead of the Markdown table.
    #[arg(long)]
    json: bool,
}

pub fn run(args: TasksArgs) -> Result<()> {
    let TasksArgs { json } = args;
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
    Ok(())
}
