//! The one configuration pipeline: a document (a preset or a file) → its `per_env` table for the
//! env → its `per_rule` table for the rule → typed [`Overrides`] (the command line's flags,
//! Python's keyword arguments) → validation → a resolved [`Config`]. Every command, the eval and
//! the Python package resolve through [`Document::resolve`], and [`Document::explain`] says where
//! each resolved value came from (`limber config show`).

use super::{Config, ConfigError, RuleKind, TrainTask};
use dynamics::infer::Precision;
use envs::EnvKind;
use mpc::PlannerKind;
use std::collections::BTreeMap;
use std::path::Path;

pub const QUICK: &str = include_str!("../../presets/quick.toml");
pub const STANDARD: &str = include_str!("../../presets/standard.toml");
pub const PAPER: &str = include_str!("../../presets/paper.toml");

/// Values set on top of a document, after its `per_env` and `per_rule` tables. `env` and `rule`
/// also choose which of those tables apply.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    pub env: Option<EnvKind>,
    pub rule: Option<RuleKind>,
    pub seed: Option<u64>,
    pub planner: Option<PlannerKind>,
    pub precision: Option<Precision>,
    /// The test budget (`eval.candidates`, `eval.horizon`).
    pub candidates: Option<usize>,
    pub horizon: Option<usize>,
    /// Test-time adaptation (`eval.alpha`, `eval.inner_steps`).
    pub alpha: Option<f32>,
    pub inner_steps: Option<usize>,
    /// Train on this task (the MB oracle's `train.task`).
    pub task: Option<TrainTask>,
}

impl Overrides {
    /// Only the env (and so its `per_env` table).
    pub fn env(env: EnvKind) -> Self {
        Self {
            env: Some(env),
            ..Self::default()
        }
    }

    /// The values as (dotted key, TOML value) pairs, in the order they apply.
    fn values(&self) -> Vec<(&'static str, toml::Value)> {
        let mut v: Vec<(&'static str, toml::Value)> = vec![];
        if let Some(s) = self.seed {
            v.push(("seed", toml::Value::Integer(s as i64)));
        }
        if let Some(p) = self.planner {
            v.push(("mpc.planner", p.name().into()));
        }
        if let Some(p) = self.precision {
            v.push(("mpc.precision", p.to_string().into()));
        }
        let count = |n: usize| toml::Value::Integer(n as i64);
        if let Some(c) = self.candidates {
            v.push(("eval.candidates", count(c)));
        }
        if let Some(h) = self.horizon {
            v.push(("eval.horizon", count(h)));
        }
        if let Some(a) = self.alpha {
            v.push(("eval.alpha", toml::Value::Float(a as f64)));
        }
        if let Some(s) = self.inner_steps {
            v.push(("eval.inner_steps", count(s)));
        }
        if let Some(t) = &self.task {
            v.push(("train.task", toml::Value::try_from(t).expect("a task serializes")));
        }
        v
    }
}

/// A config document as written, before any resolution; `source` (a preset's name or a path)
/// names it in every error.
#[derive(Clone, Debug)]
pub struct Document {
    table: toml::Table,
    source: String,
}

/// Where each resolved value came from, by dotted key: the document (its `source`),
/// `per_env.ENV`, `per_rule.RULE`, `flag`, or `default` (not written anywhere).
pub type Origins = BTreeMap<String, String>;

impl Document {
    /// A preset: quick, standard or paper.
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        let text = match name {
            "quick" => QUICK,
            "standard" => STANDARD,
            "paper" => PAPER,
            other => return Err(ConfigError::Preset(other.into())),
        };
        Self::parse(text, &format!("preset {name}"))
    }

    /// A TOML file of the user's (same keys as the presets).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Parse {
            source_name: path.display().to_string(),
            message: format!("cannot read it: {e}"),
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// A preset by name, or the file when there is one.
    pub fn preset_or_file(preset: &str, file: Option<&Path>) -> Result<Self, ConfigError> {
        match file {
            Some(f) => Self::load(f),
            None => Self::preset(preset),
        }
    }

    /// Parses a document; every `per_env` and `per_rule` table is checked by resolving it, so a
    /// bad value in a table not in use is found now, not in the run that uses it.
    pub fn parse(text: &str, source: &str) -> Result<Self, ConfigError> {
        let table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Parse {
            source_name: source.into(),
            message: e.message().to_string() + &e.span().map(|s| format!(" (at byte {})", s.start)).unwrap_or_default(),
        })?;
        let doc = Self {
            table,
            source: source.into(),
        };
        doc.resolve(&Overrides::default())?;
        let names = |key: &str| -> Vec<String> {
            doc.table
                .get(key)
                .and_then(|t| t.as_table())
                .map(|t| t.keys().cloned().collect())
                .unwrap_or_default()
        };
        for name in names("per_env") {
            let env: EnvKind = name.parse().map_err(|e: String| ConfigError::Parse {
                source_name: source.into(),
                message: format!("per_env.{name}: {e}"),
            })?;
            doc.resolve(&Overrides::env(env))?;
        }
        for name in names("per_rule") {
            let rule: RuleKind = name.parse().map_err(|e: String| ConfigError::Parse {
                source_name: source.into(),
                message: format!("per_rule.{name}: {e}"),
            })?;
            doc.resolve(&Overrides {
                rule: Some(rule),
                ..Overrides::default()
            })?;
        }
        Ok(doc)
    }

    /// A resolved config as a document of its own (a run folder's `config.toml`, a
    /// checkpoint's): it resolves to itself, with overrides on top.
    pub fn of(config: &Config, source: &str) -> Self {
        Self {
            table: toml::from_str(&config.to_toml()).expect("a serialized config parses"),
            source: source.into(),
        }
    }

    pub fn source(&self) -> &str {
        &self.source
    }

    /// Sets `dotted` (e.g. `"train.iterations"`) in the document itself, as editing the file
    /// would: it holds for every env and rule the document is resolved for.
    pub fn set(&mut self, dotted: &str, value: impl Into<toml::Value>) {
        set(&mut self.table, dotted, value.into());
    }

    /// The config for `overrides` (the document's own env and rule where they set none).
    pub fn resolve(&self, overrides: &Overrides) -> Result<Config, ConfigError> {
        self.explain(overrides).map(|(config, _)| config)
    }

    /// [`Document::resolve`], and where each of the config's values came from.
    pub fn explain(&self, overrides: &Overrides) -> Result<(Config, Origins), ConfigError> {
        let mut doc = self.table.clone();
        let per_env = doc.remove("per_env");
        let per_rule = doc.remove("per_rule");
        let mut origins = Origins::new();
        leaves(&doc, "", &mut |k| {
            origins.insert(k, self.source.clone());
        });
        let mut place = String::new();
        if let Some(env) = overrides.env {
            doc.insert("env".into(), env.name().into());
            origins.insert("env".into(), "flag".into());
        }
        let env = doc.get("env").and_then(|e| e.as_str()).map(str::to_string);
        let table = |tables: &Option<toml::Value>, name: &Option<String>| {
            tables.as_ref()?.get(name.as_ref()?)?.as_table().cloned()
        };
        if let Some(over) = table(&per_env, &env) {
            let label = format!("per_env.{}", env.clone().unwrap_or_default());
            leaves(&over, "", &mut |k| {
                origins.insert(k, label.clone());
            });
            merge(&mut doc, over);
            place += &format!(" (with {label})");
        }
        if let Some(rule) = overrides.rule {
            set(&mut doc, "rule.kind", rule.name().into());
            origins.insert("rule.kind".into(), "flag".into());
        }
        let rule = doc
            .get("rule")
            .and_then(|r| r.get("kind"))
            .and_then(|k| k.as_str())
            .map(str::to_string);
        if let Some(over) = table(&per_rule, &rule) {
            let label = format!("per_rule.{}", rule.clone().unwrap_or_default());
            leaves(&over, "", &mut |k| {
                origins.insert(k, label.clone());
            });
            merge(&mut doc, over);
            place += &format!(" (with {label})");
        }
        for (key, value) in overrides.values() {
            if let toml::Value::Table(t) = &value {
                leaves(t, &format!("{key}."), &mut |k| {
                    origins.insert(k, "flag".into());
                });
            }
            origins.insert(key.into(), "flag".into());
            set(&mut doc, key, value);
        }
        let source_name = format!("{}{place}", self.source);
        let mut config: Config =
            toml::Value::Table(doc)
                .try_into()
                .map_err(|e: toml::de::Error| ConfigError::Parse {
                    source_name: source_name.clone(),
                    message: e.message().to_string(),
                })?;
        // GBAC's alone (the multi-step loss GBAC's and RBAC's): no other rule's run depends on
        // it (nor is retrained for it).
        let kind = config.rule.kind;
        let unused = format!("not used by {}", kind.name());
        if kind != RuleKind::Gbac {
            config.rule.prior_weight = 0.0;
            config.rule.context = 0;
            for k in ["rule.prior_weight", "rule.context"] {
                origins.entry(k.into()).and_modify(|o| *o = unused.clone());
            }
        }
        if !matches!(kind, RuleKind::Gbac | RuleKind::Rbac) {
            config.rule.loss_steps = 0;
            origins
                .entry("rule.loss_steps".into())
                .and_modify(|o| *o = unused.clone());
        }
        config.validate(&source_name)?;
        Ok((config, origins))
    }
}

/// The dotted keys of every value (not table) in `table`, each passed to `f`.
fn leaves(table: &toml::Table, prefix: &str, f: &mut dyn FnMut(String)) {
    for (k, v) in table {
        match v {
            toml::Value::Table(t) => leaves(t, &format!("{prefix}{k}."), f),
            _ => f(format!("{prefix}{k}")),
        }
    }
}

fn set(table: &mut toml::Table, dotted: &str, value: toml::Value) {
    let mut keys: Vec<&str> = dotted.split('.').collect();
    let last = keys.pop().expect("a key");
    let mut t = table;
    for k in keys {
        t = t
            .entry(k)
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .expect("config sections are tables");
    }
    t.insert(last.into(), value);
}

/// Merges `over` into `into`, table by table; other values are replaced.
fn merge(into: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}

/// The resolved config as TOML, each value followed by where it came from (`# per_env.ant`).
pub fn annotated(config: &Config, origins: &Origins) -> String {
    let table: toml::Table = toml::from_str(&config.to_toml()).expect("a serialized config parses");
    let mut out = String::new();
    let mut write = |table: &toml::Table, prefix: &str, out: &mut String| {
        for (k, v) in table {
            if v.is_table() {
                continue;
            }
            let key = format!("{prefix}{k}");
            let origin = origins.get(&key).map_or("default", String::as_str);
            let value = toml::to_string(&toml::Table::from_iter([(k.clone(), v.clone())])).expect("a value serializes");
            out.push_str(&format!("{:<48} # {origin}\n", value.trim_end()));
        }
    };
    write(&table, "", &mut out);
    fn sections(
        table: &toml::Table,
        prefix: &str,
        out: &mut String,
        write: &mut dyn FnMut(&toml::Table, &str, &mut String),
    ) {
        for (k, v) in table {
            if let toml::Value::Table(t) = v {
                let name = format!("{prefix}{k}");
                out.push_str(&format!("\n[{name}]\n"));
                write(t, &format!("{name}."), out);
                sections(t, &format!("{name}."), out, write);
            }
        }
    }
    sections(&table, "", &mut out, &mut write);
    out
}
