//! Every key a config may set, what it means and its type: the source of the configuration
//! reference (`limber config reference`, docs/reference/config.md), which also gives each
//! preset's value. A test checks that the list and the config types name the same keys.

use super::{Config, Document, Overrides};
use crate::config::ConfigError;

/// One key of a config: its dotted name, its type, what it does.
pub struct Key {
    pub name: &'static str,
    pub kind: &'static str,
    pub meaning: &'static str,
}

const fn key(name: &'static str, kind: &'static str, meaning: &'static str) -> Key {
    Key { name, kind, meaning }
}

pub const KEYS: &[Key] = &[
    key("env", "cheetah, cheetah-slope, cheetah-pier, ant or arm", "the environment trained on (`--env`)"),
    key("seed", "integer", "the run's seed, from which every other seed is derived by name (`adapt::seeds`); `--seed`"),
    key("model.hidden", "list of integers", "MLP hidden widths (MB, MB+DE, GBAC)"),
    key("model.lstm", "list of integers", "LSTM layer widths (RBAC; all equal); default [256, 256]"),
    key("model.blind", "list of observation names", "observations the model does not read (it still predicts their change), e.g. absolute positions a good policy drives beyond the training data; default none"),
    key("rule.kind", "mb, de, gbac or rbac", "the update rule: no adaptation, gradient steps at test time only (MB+DE), meta-trained gradient steps (GBAC), an LSTM's state (RBAC); `--rule`"),
    key("rule.steps", "integer", "inner gradient steps (GBAC, MB+DE)"),
    key("rule.alpha", "number", "inner step size α"),
    key("rule.order", "first or second", "GBAC's meta-gradient: first order, or exact second order through the inner step"),
    key("rule.learn_step_sizes", "bool", "GBAC: learn a step size per parameter entry (ψ, Meta-SGD style), starting at α; default false"),
    key("rule.prior_weight", "number", "GBAC: weight of θ's own one-step loss beside the post-update loss (0: the thesis' objective); default 0"),
    key("rule.context", "integer", "GBAC: entries of a learned context input that the inner step changes instead of every weight (CAVIA); 0: every weight; default 0"),
    key("rule.loss_steps", "integer", "GBAC and RBAC: score the adapted model on predictions rolled this many steps through each window's future (0 or 1: one step, the thesis); default 0"),
    key("train.iterations", "integer", "meta-training iterations (collect, then fit)"),
    key("train.random_rollouts", "integer", "rollouts of random actions at iteration 0"),
    key("train.rollouts", "integer", "MPC rollouts collected per later iteration"),
    key("train.steps", "integer", "steps per training rollout"),
    key("train.epochs", "integer", "fitting epochs per iteration"),
    key("train.meta_batch", "integer", "windows (tasks) per meta-gradient step"),
    key("train.m", "integer", "M: the past transitions a window adapts on (also the closed loop's window)"),
    key("train.k", "integer", "K: the future transitions a window's adapted model is scored on"),
    key("train.lr", "number", "Adam's learning rate"),
    key("train.batch", "integer", "rows per gradient step of MB's one-step fit"),
    key("train.validation_every", "integer", "every n-th rollout is held out for validation (0: none); the learning curve's validation loss and errors"),
    key("train.patience", "integer", "stop a round of fitting after this many epochs without a better validation loss (0: always `epochs`); default 0"),
    key("train.recent_weight", "number", "draw the newest path this many times as often as the oldest when fitting (0 or 1: uniform, the thesis); default 0"),
    key("train.task", "a test task's letter, or a task table", "train on this task instead of the env's training distribution (the MB oracle; a sampled schedule trains on a family of your own); default none"),
    key("mpc.candidates", "integer", "candidate action sequences per plan in training rollouts"),
    key("mpc.horizon", "integer", "planning horizon in training rollouts"),
    key("mpc.precision", "f32, bf16 or auto", "the planning model's arithmetic; auto: bf16 where the CPU has AMX tiles, else f32, decided when a run starts; default f32"),
    key("mpc.planner", "rs, cem, icem or mppi", "the sampling planner, at a budget of `candidates` sequences per plan; default rs"),
    key("mpc.refine", "bool", "refine each plan with the Clarabel QP (kept only where the model's return improves); default false"),
    key("mpc.filter.velocity", "number", "jerk-limited commands (rsruckig): the velocity limit, action units per second; the filter is off without `[mpc.filter]`"),
    key("mpc.filter.acceleration", "number", "the command filter's acceleration limit (per s²)"),
    key("mpc.filter.jerk", "number", "the command filter's jerk limit (per s³)"),
    key("eval.steps", "integer", "steps of a test rollout (`rollout`, `demo`; `eval` uses each task's thesis length)"),
    key("eval.error_horizon", "integer", "K of the K-step model error measured in test rollouts"),
    key("eval.candidates", "integer", "candidates per plan in test rollouts; `mpc.candidates` when absent"),
    key("eval.horizon", "integer", "planning horizon in test rollouts; `mpc.horizon` when absent"),
    key("eval.alpha", "number", "GBAC's test-time inner step size instead of `rule.alpha`; default none"),
    key("eval.inner_steps", "integer", "GBAC's test-time inner steps instead of `rule.steps`; default none"),
];

/// The value `key` has in `config`, as TOML writes it (none: absent).
fn value(config: &Config, key: &str) -> Option<String> {
    let table: toml::Value = toml::from_str(&config.to_toml()).expect("a serialized config parses");
    let v = key.split('.').try_fold(&table, |t, k| t.get(k))?;
    Some(match v {
        toml::Value::Table(_) => "a task".into(),
        v => v.to_string(),
    })
}

/// The configuration reference in Markdown: the merge order, then every key with its type, its
/// meaning and each preset's value (for the cheetah and its default rule; `per_env` and
/// `per_rule` tables change some, which `limber config show` tells per env and rule).
pub fn reference() -> Result<String, ConfigError> {
    let presets = ["quick", "standard", "paper"];
    let configs: Vec<Config> = presets
        .iter()
        .map(|p| Document::preset(p)?.resolve(&Overrides::default()))
        .collect::<Result<_, _>>()?;
    let mut s = String::from(
        "# Configuration reference\n\n\
         Generated by `limber config reference` from `adapt::config::keys` and the presets \
         (a test fails when a key of the config types is missing here, or when this page is not \
         what the command prints).\n\n\
         A run's config is resolved in one order (`adapt::config::Document`): the preset \
         (`--preset quick|standard|paper`, the files in `adapt/presets/`) or your file \
         (`--config FILE`, the same keys) → its `[per_env.ENV]` tables for the run's env → its \
         `[per_rule.RULE]` tables for the run's rule → the command line's flags (`--env`, `--rule`, \
         `--seed`, `--planner`, `--precision`, `--candidates`, `--horizon`, `--alpha`, \
         `--inner-steps`) → validation (an unknown key or a bad value is one line naming the key, \
         the value and the file). `limber config show --preset P --env E --rule R` prints the \
         resolved values and where each came from. Values below are each preset's for the \
         cheetah with its own rule (GBAC); — : not set.\n\n",
    );
    let mut section = None;
    for k in KEYS {
        let top = k.name.split_once('.').map_or("", |(t, _)| t);
        if section != Some(top) {
            section = Some(top);
            let title = if top.is_empty() {
                "Top level".to_string()
            } else {
                format!("`[{top}]`")
            };
            s += &format!(
                "\n## {title}\n\n| key | type | meaning | quick | standard | paper |\n|---|---|---|---|---|---|\n"
            );
        }
        s += &format!("| `{}` | {} | {} |", k.name, k.kind, k.meaning);
        for c in &configs {
            s += &format!(" {} |", value(c, k.name).map_or("—".into(), |v| format!("`{v}`")));
        }
        s += "\n";
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{FilterConfig, TrainTask};

    /// The dotted keys `config` sets, tables of values (a task) as one key.
    pub fn keys_of(config: &Config) -> Vec<String> {
        let table: toml::Table = toml::from_str(&config.to_toml()).expect("a serialized config parses");
        let mut out = vec![];
        fn walk(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
            for (k, v) in t {
                let name = format!("{prefix}{k}");
                match v {
                    toml::Value::Table(inner) if name != "train.task" => walk(inner, &format!("{name}."), out),
                    _ => out.push(name),
                }
            }
        }
        walk(&table, "", &mut out);
        out
    }

    #[test]
    fn the_reference_names_every_key_of_the_config_types_and_no_other() {
        // A config with every optional key set and every default-skipped key away from its default.
        let mut c = Document::preset("standard")
            .unwrap()
            .resolve(&Overrides::default())
            .unwrap();
        c.model.blind = vec!["com:torso:x".into()];
        c.rule.learn_step_sizes = true;
        c.rule.prior_weight = 1.0;
        c.rule.context = 4;
        c.rule.loss_steps = 4;
        c.train.patience = 3;
        c.train.recent_weight = 4.0;
        c.train.task = Some(TrainTask::Builtin('a'));
        c.mpc.filter = Some(FilterConfig {
            velocity: 1.0,
            acceleration: 2.0,
            jerk: 3.0,
        });
        c.eval.candidates = Some(10);
        c.eval.horizon = Some(5);
        c.eval.alpha = Some(0.1);
        c.eval.inner_steps = Some(2);
        let mut of_types = keys_of(&c);
        of_types.sort();
        let mut listed: Vec<String> = KEYS.iter().map(|k| k.name.to_string()).collect();
        listed.sort();
        assert_eq!(listed, of_types);
    }
}
