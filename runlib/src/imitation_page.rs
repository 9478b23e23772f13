//! docs/results/imitation.md: the longer runs (from their folders' rows, or the harness logs
//! that measured them first), the `quick` preset's table, and memory-augmented MIL against MIL
//! over training seeds ([`MemoryStudy`]).

use anyhow::{anyhow, bail, Context, Result};
use imitate::experiment::Row;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// `docs/data/imitation.toml`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Imitation {
    quick: PathBuf,
    quick_command: String,
    run: Vec<ImitationRun>,
    memory: Option<MemoryStudy>,
}

/// One experiment file's run: its numbers come from its folder's `rows/` once `limber imitate
/// eval` has run there, and until then from the log of the harness run that measured it first.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ImitationRun {
    setting: String,
    method: String,
    config: PathBuf,
    out: PathBuf,
    log: Option<PathBuf>,
    harness: Option<String>,
}

/// The last "K-shot S/T" of a log, as (S, T).
fn shots(log: &str, k: usize) -> Option<(usize, usize)> {
    let key = format!("{k}-shot ");
    log.lines().rev().find_map(|l| {
        let rest = &l[l.find(&key)? + key.len()..];
        let (s, t) = rest.split_whitespace().next()?.split_once('/')?;
        Some((s.parse().ok()?, t.parse().ok()?))
    })
}

/// The experiment file `file` (named by `data`).
fn read_config(file: &Path, data: &Path) -> Result<imitate::experiment::ImitateConfig> {
    let text =
        std::fs::read_to_string(file).with_context(|| format!("{}: cannot read {}", data.display(), file.display()))?;
    Ok(imitate::experiment::ImitateConfig::from_toml(
        &text,
        &file.display().to_string(),
    )?)
}

/// Whether the folder `out` holds a run of `config` (from `file`): false while it holds none, an
/// error naming both when it holds another's.
fn holds_run(config: &imitate::experiment::ImitateConfig, file: &Path, out: &Path, data: &Path) -> Result<bool> {
    let Ok(ran) = std::fs::read_to_string(out.join("config.toml")) else {
        return Ok(false);
    };
    if ran != toml::to_string(config)? {
        bail!(
            "{}: {} ran another config than {} (run it again into a new folder)",
            data.display(),
            out.display(),
            file.display()
        );
    }
    Ok(true)
}

/// A run's (successes, trials) one-shot and 5-shot, the file they were read from, where they ran.
struct Measured {
    shots: [(usize, usize); 2],
    source: PathBuf,
    ran: String,
}

impl ImitationRun {
    fn results(&self, data: &Path) -> Result<Measured> {
        let config = read_config(&self.config, data)?;
        let (method, size) = match (&config.eval.methods[..], &config.eval.sizes[..]) {
            ([m], [s]) => (*m, *s),
            _ => bail!(
                "{}: {}: one method and one size per experiment file on this page",
                data.display(),
                self.config.display()
            ),
        };
        let row = |k: usize| -> Option<PathBuf> {
            Some(self.out.join("rows").join(format!("{method}-{size}-{k}.json"))).filter(|p| p.exists())
        };
        // The rows are the file's only if the folder ran the file's config.
        if let (Some(one), Some(five), true) = (row(1), row(5), holds_run(&config, &self.config, &self.out, data)?) {
            let read = |p: &Path| -> Result<imitate::experiment::Row> {
                serde_json::from_str(&std::fs::read_to_string(p)?)
                    .with_context(|| format!("{}: {}", data.display(), p.display()))
            };
            let rows = [read(&one)?, read(&five)?];
            let count = |r: &imitate::experiment::Row| ((r.success * r.trials as f64).round() as usize, r.trials);
            let ran = match crate::imitation::ran_on(&rows) {
                r if r.is_empty() => "not recorded".to_string(),
                r => r,
            };
            return Ok(Measured {
                shots: [count(&rows[0]), count(&rows[1])],
                source: self.out.join("eval.md"),
                ran,
            });
        }
        let log = self.log.as_ref().ok_or_else(|| {
            anyhow!(
                "{}: {} has no rows yet and the run names no log (run its `limber imitate eval`)",
                data.display(),
                self.out.display()
            )
        })?;
        let text = std::fs::read_to_string(log)
            .with_context(|| format!("{}: cannot read the log {}", data.display(), log.display()))?;
        let get = |k| {
            shots(&text, k).ok_or_else(|| anyhow!("{}: {}: no \"{k}-shot S/T\" line", data.display(), log.display()))
        };
        Ok(Measured {
            shots: [get(1)?, get(5)?],
            source: log.clone(),
            ran: "not recorded".into(),
        })
    }
}

/// The page, from `data`/imitation.toml; `generated` is the report's do-not-edit line.
pub fn page(data: &Path, generated: &str) -> Result<String> {
    let path = data.join("imitation.toml");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let data: Imitation = toml::from_str(&text).map_err(|e| anyhow!("{}: {}", path.display(), e.message()))?;
    let mut md = format!(
        "# Meta-imitation\n\n{generated} The data: [`{}`](../data/imitation.toml). The guide: [meta-imitation](../guides/imitation.md); the vision notebook: [imitation-vision](../notes/imitation-vision.md).\n\n## Longer runs\n\nSuccess on the held-out test tasks (150 tasks × 10 trials). Each row is an experiment file that `limber imitate eval --config FILE --out FOLDER` runs (training cached and resumed in the folder); the numbers are read from the folder's rows when it has run, else from the log of the `imitate/examples/validate.rs` run that measured the same settings first (the source column says which).\n\n| setting | method | one-shot | 5-shot | experiment | source | ran on |\n|---|---|---|---|---|---|---|\n",
        path.display()
    );
    for r in &data.run {
        let Measured {
            shots: [one, five],
            source,
            ran,
        } = r.results(&path)?;
        let cell = |(s, t): (usize, usize)| format!("{:.1}% ({s} of {t})", 100.0 * s as f64 / t as f64);
        let (kind, name) = match r.log.as_ref() == Some(&source) {
            true => (
                "harness log",
                source.file_name().unwrap_or_default().to_string_lossy().into_owned(),
            ),
            false => ("its run", r.out.display().to_string()),
        };
        md += &format!(
            "| {} | {} | {} | {} | [{}](../../{}) | {kind}: [{name}](../../{}) | {ran} |\n",
            r.setting,
            r.method,
            cell(one),
            cell(five),
            r.config.file_name().unwrap_or_default().to_string_lossy(),
            r.config.display(),
            source.display()
        );
    }
    md += "\nThe commands:\n\n```sh\n";
    for r in &data.run {
        md += &format!(
            "limber imitate eval --config {} --out {}\n",
            r.config.display(),
            r.out.display()
        );
    }
    md += "```\n";
    let harness: Vec<&String> = data.run.iter().filter_map(|r| r.harness.as_ref()).collect();
    if !harness.is_empty() {
        md += "\nThe harness runs whose logs stand in until then (its environment variables are the experiment files' settings):\n\n```sh\n";
        for h in harness {
            md += &format!("{h}\n");
        }
        md += "```\n";
    }
    #[derive(Deserialize)]
    struct Rows {
        rows: Vec<imitate::experiment::Row>,
    }
    let rows: Rows = serde_json::from_str(
        &std::fs::read_to_string(&data.quick)
            .with_context(|| format!("{}: cannot read {}", path.display(), data.quick.display()))?,
    )
    .with_context(|| format!("{}: {}", path.display(), data.quick.display()))?;
    md += &format!(
        "\n## The `quick` preset\n\nEvery method × dataset size × shots at the `quick` preset, from the committed output of\n\n```sh\n{}\n```\n\n{}",
        data.quick_command,
        crate::imitation::markdown(&rows.rows)
    );
    if let Some(study) = &data.memory {
        md += &study.section(&path)?;
    }
    Ok(md)
}

/// `[memory]` of docs/data/imitation.toml: MIL's memory variants against MIL over training
/// seeds, from the rows of one `limber imitate eval` folder whose config has `eval.train_seeds`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MemoryStudy {
    setting: String,
    config: PathBuf,
    out: PathBuf,
}

/// One method at one shot count over the training seeds that have run: the success with its
/// interval over seeds and test tasks, each seed's, and the difference from MIL paired by seed
/// and test task (in points; absent for MIL itself).
#[derive(Debug)]
pub struct Line {
    pub method: String,
    pub shots: usize,
    pub seeds: Vec<(u64, f64)>,
    pub success: stats::Interval,
    pub difference: Option<stats::Interval>,
}

impl Line {
    /// Whether the paired difference's interval lies above zero, below it, or holds it.
    pub fn verdict(&self) -> &'static str {
        match self.difference {
            Some(d) if d.low > 0.0 => "helps",
            Some(d) if d.high < 0.0 => "hurts",
            Some(_) => "no difference shown",
            None => "",
        }
    }
}

/// A row's success per test task (a fraction).
fn per_task(row: &Row) -> Option<Vec<f64>> {
    let per = row.trials.checked_div(row.task_hits.len())?;
    Some(row.task_hits.iter().map(|&h| h as f64 / per as f64).collect())
}

/// The lines of `methods` × `shots` from `rows` (of several training seeds), the first method the
/// one the others are compared with; a method and shot count without rows has no line.
pub fn summary(rows: &[Row], methods: &[String], shots: &[usize]) -> Vec<Line> {
    let runs = |m: &str, k: usize| -> Vec<(u64, Vec<f64>)> {
        let mut v: Vec<(u64, Vec<f64>)> = rows
            .iter()
            .filter(|r| r.method == m && r.shots == k)
            .filter_map(|r| Some((r.train_seed?, per_task(r)?)))
            .collect();
        v.sort_by_key(|(s, _)| *s);
        v
    };
    let mut out = vec![];
    for &k in shots {
        let base = runs(&methods[0], k);
        for m in methods {
            let mine = runs(m, k);
            if mine.is_empty() {
                continue;
            }
            let boot = stats::Bootstrap::default().named(&format!("{m}-{k}"));
            let tasks: Vec<Vec<f64>> = mine.iter().map(|(_, t)| t.clone()).collect();
            let paired: Vec<Vec<f64>> = mine
                .iter()
                .filter_map(|(s, t)| {
                    let (_, b) = base.iter().find(|(bs, _)| bs == s)?;
                    (b.len() == t.len()).then(|| t.iter().zip(b).map(|(x, y)| 100.0 * (x - y)).collect())
                })
                .collect();
            out.push(Line {
                method: m.clone(),
                shots: k,
                seeds: mine.iter().map(|(s, t)| (*s, stats::mean(t))).collect(),
                success: stats::hierarchical_mean(&tasks, boot).normalized(0.0, 0.01),
                difference: (*m != methods[0] && !paired.is_empty())
                    .then(|| stats::hierarchical_mean(&paired, boot.named("paired"))),
            });
        }
    }
    out
}

/// An interval in points, signed (rounded first, so that no "-0.0" is printed).
fn points(i: &stats::Interval) -> String {
    let r = |x: f64| (x * 10.0).round() / 10.0 + 0.0;
    format!("{:+.1} [{:+.1}, {:+.1}]", r(i.estimate), r(i.low), r(i.high))
}

impl MemoryStudy {
    /// The config, and the folder's rows (none before it has run; an error if it ran another).
    fn rows(&self, data: &Path) -> Result<(imitate::experiment::ImitateConfig, Vec<Row>)> {
        let config = read_config(&self.config, data)?;
        if !holds_run(&config, &self.config, &self.out, data)? {
            return Ok((config, vec![]));
        }
        let mut rows = vec![];
        let dir = self.out.join("rows");
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .into_iter()
            .flatten()
            .filter_map(|e| Some(e.ok()?.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        files.sort();
        for f in files {
            let row: Row = serde_json::from_str(&std::fs::read_to_string(&f)?)
                .with_context(|| format!("{}: {}", data.display(), f.display()))?;
            rows.push(row);
        }
        Ok((config, rows))
    }

    fn lines(&self, data: &Path) -> Result<(imitate::experiment::ImitateConfig, Vec<Row>, Vec<Line>)> {
        let (config, rows) = self.rows(data)?;
        let methods: Vec<String> = config.eval.methods.iter().map(|m| m.to_string()).collect();
        let lines = summary(&rows, &methods, &config.eval.shots);
        Ok((config, rows, lines))
    }

    fn section(&self, data: &Path) -> Result<String> {
        let (config, rows, lines) = self.lines(data)?;
        let seeds = config.eval.train_seeds;
        let mut md = format!(
            "\n## Memory-augmented MIL over training seeds\n\nMIL against its memory variants ([`imitate/src/recall.rs`](../../imitate/src/recall.rs)): `mil-lrre` reads an LRRE memory written from the demonstration's steps, `mil-matching` attends over them as matching networks do; both put the answer (an action) beside MIL's last hidden layer, and adapt as MIL does. Setting: {}; {seeds} training seeds each, every one scored on the same held-out tasks ({} tasks × {} trials). Success is the mean over seeds with a 95% bootstrap interval over seeds and then tasks; the difference from MIL is paired by seed and task, in points.\n\n```sh\nlimber imitate eval --config {} --out {}\n```\n\n| method | shots | success | difference from MIL | verdict | each seed |\n|---|---|---|---|---|---|\n",
            self.setting,
            config.data.test_tasks,
            config.eval.trials,
            self.config.display(),
            self.out.display()
        );
        if lines.is_empty() {
            md += "| (not run yet) | | | | | |\n";
        }
        for l in &lines {
            let each: Vec<String> = l.seeds.iter().map(|(s, v)| format!("{s}: {:.1}%", 100.0 * v)).collect();
            let of = match l.seeds.len() {
                n if n < seeds => format!(" ({n} of {seeds} seeds)"),
                _ => String::new(),
            };
            md += &format!(
                "| {} | {} | {:.1}% [{:.1}, {:.1}]{of} | {} | {} | {} |\n",
                l.method,
                l.shots,
                l.success.estimate,
                l.success.low,
                l.success.high,
                l.difference.as_ref().map_or("—".into(), points),
                l.verdict(),
                each.join(", ")
            );
        }
        let ran = crate::imitation::ran_on(&rows);
        if !ran.is_empty() {
            md += &format!("\nRan on: {ran}.\n");
        }
        Ok(md)
    }
}

/// The README's sentence on whether memory helps MIL, from `data`/imitation.toml's `[memory]`
/// (none without one, or before every method has run).
pub fn memory_finding(data: &Path, page: &str) -> Result<Option<String>> {
    let path = data.join("imitation.toml");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let data: Imitation = toml::from_str(&text).map_err(|e| anyhow!("{}: {}", path.display(), e.message()))?;
    let Some(study) = data.memory else { return Ok(None) };
    let (config, _, lines) = study.lines(&path)?;
    let full = lines.len() == config.eval.methods.len() * config.eval.shots.len()
        && lines.iter().all(|l| l.seeds.len() == config.eval.train_seeds);
    if !full {
        return Ok(None);
    }
    Ok(Some(finding(&lines, &study.setting, config.eval.train_seeds, page)))
}

/// The sentence: a plain answer first (yes where an interval lies above zero, no where every
/// one lies below, else not shown), then each variant's paired differences and its seeds' range.
fn finding(lines: &[Line], setting: &str, seeds: usize, page: &str) -> String {
    let with = |v: &str| -> Vec<String> {
        lines
            .iter()
            .filter(|l| l.verdict() == v)
            .map(|l| format!("`{}` {}-shot", l.method, l.shots))
            .collect()
    };
    let compared = lines.iter().filter(|l| l.difference.is_some()).count();
    let (helps, hurts) = (with("helps"), with("hurts"));
    let answer = if !helps.is_empty() {
        format!("Yes for {}", helps.join(", "))
    } else if hurts.len() == compared {
        "No: every variant is below MIL".to_string()
    } else {
        "Not shown: no variant's difference from MIL has its interval above zero".to_string()
    };
    let mut variants: Vec<&str> = vec![];
    for l in lines.iter().filter(|l| l.difference.is_some()) {
        if !variants.contains(&l.method.as_str()) {
            variants.push(&l.method);
        }
    }
    let each: Vec<String> = variants
        .iter()
        .map(|m| {
            let mine: Vec<&Line> = lines.iter().filter(|l| l.method == *m).collect();
            let diffs: Vec<String> = mine
                .iter()
                .map(|l| {
                    format!(
                        "{} points {}-shot",
                        points(l.difference.as_ref().expect("compared")),
                        l.shots
                    )
                })
                .collect();
            let values: Vec<f64> = mine
                .iter()
                .flat_map(|l| l.seeds.iter().map(|(_, v)| 100.0 * v))
                .collect();
            let (lo, hi) = values
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
            format!("`{m}` {} (its seeds from {lo:.1}% to {hi:.1}%)", diffs.join(", "))
        })
        .collect();
    let mil: Vec<String> = lines
        .iter()
        .filter(|l| l.difference.is_none())
        .map(|l| format!("{:.1}% {}-shot", l.success.estimate, l.shots))
        .collect();
    format!(
        "**Does memory help MIL?** {answer}, on reaching ({setting}; {seeds} training seeds each). Against MIL's {}: {}. Intervals: 95% over seeds and test tasks, paired by both; [the table]({page}#memory-augmented-mil-over-training-seeds).",
        mil.join(" and "),
        each.join("; ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shots_reads_the_last_line_of_each_kind() {
        let log = "mil 25 tasks: 1-shot 1/4\nmil 25 tasks: 1-shot 3/4 (misses: 1)\n12:00 mil: 5-shot 2/4\n";
        assert_eq!(shots(log, 1), Some((3, 4)));
        assert_eq!(shots(log, 5), Some((2, 4)));
        assert_eq!(shots(log, 10), None);
    }

    fn row(method: &str, seed: u64, hits: Vec<usize>) -> Row {
        Row {
            method: method.into(),
            shots: 1,
            dataset_size: 100,
            success: hits.iter().sum::<usize>() as f64 / (10 * hits.len()) as f64,
            trials: 10 * hits.len(),
            train_seed: Some(seed),
            task_hits: hits,
            ran_on: None,
        }
    }

    #[test]
    fn the_memory_summary_pairs_seeds_and_tasks_and_says_which_way() {
        let methods = ["mil".to_string(), "better".into(), "same".into()];
        let mut rows = vec![];
        for seed in 0..3u64 {
            let base: Vec<usize> = (0..20).map(|t| 1 + (t + seed as usize) % 8).collect();
            rows.push(row("mil", seed, base.clone()));
            // Two more successes of ten on every task, whatever the seed: +20 points.
            rows.push(row("better", seed, base.iter().map(|h| h + 2).collect()));
            // One more on half the tasks and one fewer on the other half: no difference.
            let same = base
                .iter()
                .enumerate()
                .map(|(t, h)| if t % 2 == 0 { h + 1 } else { h - 1 });
            rows.push(row("same", seed, same.collect()));
        }
        let lines = summary(&rows, &methods, &[1, 5]);
        assert_eq!(lines.len(), 3, "no 5-shot rows, no 5-shot lines");
        let [mil, better, same] = &lines[..] else { panic!() };
        assert!(mil.difference.is_none() && mil.verdict().is_empty());
        assert_eq!(mil.seeds.len(), 3);
        let d = better.difference.unwrap();
        assert!((d.estimate - 20.0).abs() < 1e-9 && d.low > 19.9, "{d:?}");
        assert_eq!(better.verdict(), "helps");
        assert!((better.success.estimate - mil.success.estimate - 20.0).abs() < 1e-9);
        assert_eq!(same.verdict(), "no difference shown", "{:?}", same.difference);
        let sentence = finding(&lines, "a setting", 3, "page.md");
        assert!(sentence.contains("Yes for `better` 1-shot,"), "{sentence}");
        assert!(sentence.contains("`same` +0.0"), "{sentence}");
        let without: Vec<Line> = summary(&rows, &["mil".to_string(), "same".into()], &[1]);
        assert!(finding(&without, "s", 3, "p").contains("Not shown:"));
        // A seed only one method ran is not paired.
        rows.push(row("better", 7, vec![9; 20]));
        let lines = summary(&rows, &methods, &[1]);
        assert_eq!(lines[1].seeds.len(), 4);
        assert!((lines[1].difference.unwrap().estimate - 20.0).abs() < 1e-9);
    }
}
