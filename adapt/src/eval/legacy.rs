//! `limber eval --migrate-cache`: rewrites the rollout files of a Limber before 2026-12-22, whose
//! key was the text of a config and a `Debug` dump of the loop's settings, into the hashed
//! [`RolloutKey`] files of today, without running anything, and renames files named before
//! training seeds were part of a name (`TASK-METHOD-SEED.json`). Each old key is parsed back into
//! the values it names and checked: a file this cannot read back exactly is left as it is and
//! named.

use super::cache::{self, rollout_key, Outcome};
use super::plan::rollout_file;
use super::spec::{EvalError, EvalTask, Method};
use crate::closed_loop::LoopConfig;
use crate::config::{Document, Overrides};
use dynamics::infer::Precision;
use mpc::PlannerKind;
use std::path::{Path, PathBuf};

/// Rewrites every old-format rollout file in `dir` (an eval folder, or a folder of rollout
/// files) and renames every file under an old name; returns how many files it changed. Files
/// already in today's format and name are left alone.
pub fn migrate(dir: &Path) -> Result<usize, EvalError> {
    let folder = match dir.join("rollouts") {
        r if r.is_dir() => r,
        _ => dir.to_path_buf(),
    };
    let io = |p: &Path, e: std::io::Error| EvalError::Spec(format!("{}: {e}", p.display()));
    let mut files: Vec<PathBuf> = std::fs::read_dir(&folder)
        .map_err(|e| io(&folder, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    let mut changed = 0;
    for path in files {
        let text = std::fs::read_to_string(&path).map_err(|e| io(&path, e))?;
        let new = match text.contains("\n---\n") {
            true => rewrite(&path, &text)?,
            false => text.clone(),
        };
        let name = folder.join(current_name(&path, &new)?.file_name().expect("a file name"));
        if new == text && name == path {
            continue;
        }
        if name != path && name.exists() {
            return Err(EvalError::Spec(format!(
                "{}: would be renamed {}, which exists; not migrated",
                path.display(),
                name.display()
            )));
        }
        let tmp = name.with_extension("tmp");
        std::fs::write(&tmp, new).map_err(|e| io(&tmp, e))?;
        std::fs::rename(&tmp, &name).map_err(|e| io(&name, e))?;
        if name != path {
            std::fs::remove_file(&path).map_err(|e| io(&path, e))?;
        }
        changed += 1;
    }
    Ok(changed)
}

/// The name today's eval gives the rollout in `text` (a file of today's format) found at `path`:
/// the task from its old name, method, training seed and loop seed from its key.
fn current_name(path: &Path, text: &str) -> Result<PathBuf, EvalError> {
    let bad = |what: &str| EvalError::Spec(format!("{}: {what}; not migrated", path.display()));
    let file: serde_json::Value = serde_json::from_str(text).map_err(|e| bad(&format!("does not parse ({e})")))?;
    let rollout = &file["rollout"];
    let method: Method = rollout["method"]
        .as_str()
        .and_then(|m| m.parse().ok())
        .ok_or_else(|| bad("no method in its key"))?;
    let loop_seed = rollout["run"]["seed"]
        .as_u64()
        .ok_or_else(|| bad("no seed in its key"))?;
    let train_seed = match method.trains() {
        true => Some(
            rollout["model"]["seed"]
                .as_u64()
                .ok_or_else(|| bad("no training seed in its key"))?,
        ),
        false => None,
    };
    let stem = path.file_stem().unwrap_or_default().to_string_lossy();
    let task = stem
        .strip_suffix(&format!("-{loop_seed}"))
        .map(|s| match train_seed {
            Some(t) => s.strip_suffix(&format!("-t{t}")).unwrap_or(s),
            None => s,
        })
        .and_then(|s| s.strip_suffix(&format!("-{}", method.name())))
        .ok_or_else(|| bad("a name not TASK-METHOD[-tTRAIN]-SEED"))?;
    Ok(rollout_file(task, method, train_seed, loop_seed))
}

/// The old checksum: the hash of key and value as the file held them.
fn old_checksum(key: &str, value: &str) -> String {
    format!(
        "xxh3:{:016x}",
        xxhash_rust::xxh3::xxh3_64(format!("{key}\n---\n{value}").as_bytes())
    )
}

/// Today's file for the old file `text` at `path` (`TASK-METHOD-SEED.json`).
fn rewrite(path: &Path, text: &str) -> Result<String, EvalError> {
    let bad = |what: &str| EvalError::Spec(format!("{}: {what}; not migrated", path.display()));
    let (key, rest) = text.split_once("\n---\n").ok_or_else(|| bad("no key"))?;
    let value = match rest.rsplit_once("\n---\n") {
        Some((value, sum)) if sum == old_checksum(key, value) => value,
        Some(_) => return Err(bad("does not match its checksum")),
        None => rest,
    };
    let outcome: Outcome = serde_json::from_str(value).map_err(|e| bad(&format!("outcome: {e}")))?;
    let stem = path.file_stem().unwrap_or_default().to_string_lossy();
    let (rest, _seed) = stem
        .rsplit_once('-')
        .ok_or_else(|| bad("a name not TASK-METHOD-SEED"))?;
    let (method, id) = Method::ALL
        .into_iter()
        .find_map(|m| Some((m, rest.strip_suffix(m.name())?.strip_suffix('-')?)))
        .ok_or_else(|| bad("a name without a method"))?;
    let mut chars = id.chars();
    let letter = match (chars.next(), chars.next()) {
        (Some(c), None) => c,
        _ => return Err(bad("a user's task (only the thesis' tasks are migrated; rerun it)")),
    };
    let task = EvalTask::builtin(letter)?;
    let (head, run) = key
        .rsplit_once("LoopConfig { ")
        .ok_or_else(|| bad("a key without loop settings"))?;
    let (run, mjcf) = match run.split_once("\nmjcf ") {
        Some((run, m)) => (run, Some(m)),
        None => (run, None),
    };
    if mjcf.is_some() {
        return Err(bad("a task with its own MJCF (not a thesis task)"));
    }
    let run = parse_loop(run).ok_or_else(|| bad("loop settings it cannot read"))?;
    let new_key = match method {
        Method::TrueModel => {
            let schedule = head
                .strip_suffix(' ')
                .ok_or_else(|| bad("a true-model key without a task"))?;
            if schedule != format!("{:?}", task.task.schedule) {
                return Err(bad("a true-model key for another schedule than its task's"));
            }
            rollout_key(None, method, &task, run)?
        }
        _ => {
            let doc = Document::parse(head.trim_end(), &path.display().to_string())?;
            rollout_key(Some((&doc, &Overrides::default())), method, &task, run)?
        }
    };
    Ok(cache::file_text(&new_key, &outcome))
}

/// The fields of `LoopConfig`'s old `Debug` text (after `LoopConfig { `).
fn parse_loop(text: &str) -> Option<LoopConfig> {
    let body = text.trim_end().strip_suffix('}')?.trim_end();
    let mut fields = std::collections::BTreeMap::new();
    for pair in body.split(", ") {
        let (k, v) = pair.split_once(": ")?;
        fields.insert(k, v);
    }
    let number = |k: &str| fields.get(k)?.parse::<u64>().ok();
    let (precision, planner) = (*fields.get("precision")?, *fields.get("planner")?);
    let precision = Precision::ALL.into_iter().find(|p| format!("{p:?}") == precision)?;
    let planner = PlannerKind::ALL.into_iter().find(|p| format!("{p:?}") == planner)?;
    // Old eval files planned without a command filter; a filter's text is not read back.
    if fields.get("filter") != Some(&"None") || fields.len() != 10 {
        return None;
    }
    Some(LoopConfig {
        steps: number("steps")? as usize,
        candidates: number("candidates")? as usize,
        horizon: number("horizon")? as usize,
        window: number("window")? as usize,
        error_horizon: number("error_horizon")? as usize,
        seed: number("seed")?,
        precision,
        planner,
        refine: fields.get("refine")?.parse().ok()?,
        filter: None,
    })
}
