//! `limber fewshot eval`: the few-shot glyph benchmark ([`fewshot`]) as a run folder. With an
//! output folder, the config is saved as `config.toml` and each method's rows as
//! `results/<method>.json` the moment it finishes, so a killed run continues with the next
//! method and a finished one is read back, not rerun; a folder made with another config is
//! refused.

use crate::progress::Bars;
use adapt::machine::Machine;
use anyhow::{bail, Context, Result};
use fewshot::{BenchConfig, Row};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One method's results as `results/<method>.json` holds them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MethodResults {
    pub rows: Vec<Row>,
    pub seconds: f64,
    pub ran_on: Machine,
}

/// The benchmark's config: a preset by name, or a TOML file of the same fields; `omniglot`
/// (Omniglot's folder layout) replaces its data.
pub fn config(preset: &str, file: Option<&Path>, omniglot: Option<PathBuf>) -> Result<BenchConfig> {
    let mut cfg: BenchConfig = match file {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
            toml::from_str(&text).with_context(|| path.display().to_string())?
        }
        None => fewshot::preset(preset)
            .with_context(|| format!("no few-shot preset {preset:?} (there are \"quick\" and \"paper\")"))?,
    };
    if omniglot.is_some() {
        cfg.omniglot = omniglot;
    }
    let e = &cfg.eval;
    if cfg.methods.is_empty() || e.ways.is_empty() || e.shots.is_empty() || e.episodes == 0 {
        bail!("the few-shot config needs methods, eval.ways, eval.shots and eval.episodes");
    }
    if cfg.omniglot.is_none() && cfg.net.size != cfg.glyphs.size {
        bail!(
            "net.size {} differs from glyphs.size {}: the network reads the images at their size",
            cfg.net.size,
            cfg.glyphs.size
        );
    }
    Ok(cfg)
}

/// Whether the data has the classes and images the config's episodes draw: a clear error
/// naming the split and class instead of a failed draw mid-run.
fn check_data(cfg: &BenchConfig, data: &fewshot::Dataset) -> Result<()> {
    let (e, t) = (&cfg.eval, &cfg.train);
    let most_ways = e.ways.iter().max().copied().unwrap_or(0);
    let test_images =
        (e.shots.iter().max().copied().unwrap_or(0) + e.queries).max(e.shots.iter().max().map_or(1, |s| s + 1));
    let train_images = (t.shots + t.queries).max(t.rounds);
    for (name, split, images) in [
        ("background", &data.background, train_images),
        ("evaluation", &data.evaluation, test_images),
    ] {
        if split.len() < most_ways {
            bail!(
                "{most_ways}-way episodes need {most_ways} classes; the {name} split has {}",
                split.len()
            );
        }
        if let Some(c) = (0..split.len()).find(|&c| split.count(c) < images) {
            bail!(
                "the {name} split's class {}/{} has {} images; the episodes draw {images} of each",
                split.classes[c].alphabet,
                split.classes[c].name,
                split.count(c)
            );
        }
    }
    Ok(())
}

/// Runs (or, in `out`, continues) the benchmark and returns every method's rows.
pub fn eval(cfg: &BenchConfig, out: Option<&Path>, bars: &dyn Bars) -> Result<Vec<Row>> {
    if let Some(out) = out {
        let saved = out.join("config.toml");
        let text = toml::to_string(cfg)?;
        if saved.exists() {
            let before: BenchConfig =
                toml::from_str(&std::fs::read_to_string(&saved)?).with_context(|| saved.display().to_string())?;
            if &before != cfg {
                bail!("{} holds a run of another config; give another --out", out.display());
            }
        } else {
            std::fs::create_dir_all(out.join("results")).with_context(|| out.display().to_string())?;
            std::fs::write(&saved, text)?;
        }
    }
    let mut data = None;
    let mut rows = Vec::new();
    for &method in &cfg.methods {
        let path = out.map(|o| o.join("results").join(format!("{}.json", method.name())));
        if let Some(p) = path.as_ref().filter(|p| p.exists()) {
            let done: MethodResults =
                serde_json::from_str(&std::fs::read_to_string(p)?).with_context(|| p.display().to_string())?;
            rows.extend(done.rows);
            continue;
        }
        if data.is_none() {
            bars.println("generating the data");
            let loaded = fewshot::bench::data(cfg)?;
            check_data(cfg, &loaded)?;
            data = Some(loaded);
        }
        let start = Instant::now();
        let done = MethodResults {
            rows: fewshot::bench::run_method(cfg, data.as_ref().expect("loaded"), method, &|m| bars.println(m)),
            seconds: start.elapsed().as_secs_f64(),
            ran_on: Machine::this(),
        };
        if let Some(p) = &path {
            std::fs::create_dir_all(p.parent().expect("results/"))?;
            std::fs::write(p, serde_json::to_string_pretty(&done)? + "\n")?;
        }
        rows.extend(done.rows);
    }
    Ok(rows)
}

/// The rows as a Markdown table: accuracy (%) and its 95% interval per method, ways and shots.
pub fn markdown(rows: &[Row]) -> String {
    let mut s =
        String::from("| method | ways | shots | accuracy (%) | 95% interval | episodes |\n|---|---|---|---|---|---|\n");
    for r in rows {
        s += &format!(
            "| {} | {} | {} | {:.1} | [{:.1}, {:.1}] | {} |\n",
            r.method,
            r.ways,
            r.shots,
            100.0 * r.accuracy,
            100.0 * r.interval[0],
            100.0 * r.interval[1],
            r.episodes
        );
    }
    s
}

/// Writes the config's generated glyphs at `size` × `size` in Omniglot's folder layout under
/// `out` (to look at, or to read back with `omniglot`); returns the data written.
pub fn write_glyphs(cfg: &BenchConfig, size: usize, out: &Path) -> Result<fewshot::Dataset> {
    let data = fewshot::glyphs::generate_at(&cfg.glyphs, size);
    fewshot::omniglot::write(&data, out)?;
    Ok(data)
}

/// The papers' Omniglot accuracies (%) at 5-way 1-shot, 5-way 5-shot, 20-way 1-shot and 20-way
/// 5-shot, printed beside ours for reference: pixels and matching networks from Vinyals et al.
/// 2016 (Table 1), LRRE from Kaiser et al. 2017, MAML from Finn et al. 2017 (Table 1).
const PAPERS: [(&str, [f64; 4]); 4] = [
    ("pixel-nn", [41.7, 63.2, 26.7, 42.6]),
    ("matching", [98.1, 98.9, 93.8, 98.5]),
    ("lrre", [98.4, 99.6, 95.0, 98.6]),
    ("maml", [98.7, 99.9, 95.8, 98.9]),
];

/// `docs/data/fewshot.toml`: the few-shot runs of docs/results/fewshot.md.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Runs {
    #[serde(rename = "run")]
    runs: Vec<RunEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RunEntry {
    title: String,
    about: String,
    /// The command's arguments after `limber fewshot eval`, without `--out`.
    args: String,
    out: PathBuf,
}

/// The few-shot page from each run folder's config and results alone; `generated` is the
/// pages' common first lines.
pub fn page(data_dir: &Path, generated: &str) -> Result<String> {
    let path = data_dir.join("fewshot.toml");
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}: cannot read", path.display()))?;
    let data: Runs = toml::from_str(&text).with_context(|| path.display().to_string())?;
    let mut md = format!(
        "# Few-shot classification\n\n{generated} The data: [`{}`](../data/fewshot.toml). The guide: [memory for meta-learning](../guides/memory.md).\n",
        path.display()
    );
    for run in &data.runs {
        md += &format!(
            "\n## {}\n\n{}\n\n```sh\nlimber fewshot eval {} --out {}\n```\n\n",
            run.title,
            run.about,
            run.args,
            run.out.display()
        );
        let saved = run.out.join("config.toml");
        if !saved.exists() {
            md += "Not run yet.\n";
            continue;
        }
        let cfg: BenchConfig =
            toml::from_str(&std::fs::read_to_string(&saved)?).with_context(|| saved.display().to_string())?;
        let mut done = Vec::new();
        for m in &cfg.methods {
            let p = run.out.join("results").join(format!("{}.json", m.name()));
            if p.exists() {
                let r: MethodResults =
                    serde_json::from_str(&std::fs::read_to_string(&p)?).with_context(|| p.display().to_string())?;
                done.push(r);
            }
        }
        if done.len() < cfg.methods.len() {
            md += &format!("In progress: {} of {} methods done.\n\n", done.len(), cfg.methods.len());
        }
        let columns: Vec<(usize, usize)> = cfg
            .eval
            .ways
            .iter()
            .flat_map(|&w| cfg.eval.shots.iter().map(move |&s| (w, s)))
            .collect();
        md += &format!(
            "Accuracy (%) on {} episodes per column of the evaluation classes, {} queries per class (LRRE: its online protocol, one presentation per class and round), the same episodes for every method; in brackets a 95% interval over episodes. In parentheses the papers' Omniglot numbers, for reference (not targets: other data, other scale).\n\n| method |",
            cfg.eval.episodes, cfg.eval.queries
        );
        for (w, s) in &columns {
            md += &format!(" {w}-way {s}-shot |");
        }
        md += &format!("\n|---|{}\n", "---|".repeat(columns.len()));
        for r in &done {
            let name = &r.rows[0].method;
            md += &format!("| {name} |");
            for (w, s) in &columns {
                let cell = r.rows.iter().find(|x| x.ways == *w && x.shots == *s);
                let paper = PAPERS.iter().find(|(m, _)| m == name).and_then(|(_, p)| {
                    [(5, 1), (5, 5), (20, 1), (20, 5)]
                        .iter()
                        .position(|c| c == &(*w, *s))
                        .map(|i| p[i])
                });
                md += &match cell {
                    Some(x) => format!(
                        " {:.1} [{:.1}, {:.1}]{} |",
                        100.0 * x.accuracy,
                        100.0 * x.interval[0],
                        100.0 * x.interval[1],
                        paper.map_or(String::new(), |p| format!(" ({p:.1})"))
                    ),
                    None => " – |".into(),
                };
            }
            md += "\n";
        }
        let mut machines: Vec<String> = done
            .iter()
            .map(|r| {
                format!(
                    "{} ({:.0} s) on {} at commit {}",
                    r.rows[0].method, r.seconds, r.ran_on.cpu, r.ran_on.limber
                )
            })
            .collect();
        machines.sort();
        md += &format!("\nRan: {}; f64 throughout.\n", machines.join("; "));
    }
    Ok(md)
}
