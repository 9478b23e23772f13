//! The results page's part for meta-RL: each method's curve with intervals over training seeds
//! and tasks, as a table and as the thesis' Figure 5 (SVG), and the page section that
//! `limber report` writes for each experiment of `docs/data/meta-rl.toml`.

use super::{open_committed, read_results, Curves, Method};
use crate::plots::err;
use anyhow::{Context, Result};
use plotters::prelude::*;
use serde::Deserialize;
use stats::Interval;
use std::path::{Path, PathBuf};

/// Each method's points after 0, 1, … adaptation steps: the mean over training seeds of each
/// model's mean over the held-out tasks, with a 95% interval from the two-level bootstrap
/// (training seeds, then tasks); `None` until a model of it is evaluated.
pub fn summary(results: &[(Method, Vec<Option<Curves>>)]) -> Vec<(Method, usize, Vec<Interval>)> {
    results
        .iter()
        .filter_map(|(m, seeds)| {
            let done: Vec<&Curves> = seeds.iter().flatten().collect();
            let steps = done.first()?.curves.first()?.len();
            let points = (0..steps)
                .map(|k| {
                    let runs: Vec<Vec<f64>> = done.iter().map(|c| c.curves.iter().map(|t| t[k]).collect()).collect();
                    stats::hierarchical_mean(&runs, stats::Bootstrap::default())
                })
                .collect();
            Some((*m, done.len(), points))
        })
        .collect()
}

/// The summary as a Markdown table: a row per method, a column per number of steps.
pub fn markdown(summary: &[(Method, usize, Vec<Interval>)]) -> String {
    let steps = summary.iter().map(|(_, _, p)| p.len()).max().unwrap_or(0);
    let mut md = String::from("| method | models |");
    for k in 0..steps {
        md += &format!(" {k} step{} |", if k == 1 { "" } else { "s" });
    }
    md += &format!("\n|---|---|{}\n", "---|".repeat(steps));
    for (m, n, points) in summary {
        md += &format!("| {} | {n} |", m.label());
        for p in points {
            md += &format!(" {:.1} [{:.1}, {:.1}] |", p.estimate, p.low, p.high);
        }
        md += "\n";
    }
    md
}

/// MAML's return minus `other`'s after each number of steps, paired: per training seed both
/// adapt on the same held-out tasks, so the difference is taken per (seed, task) before the
/// two-level bootstrap. `None` unless both have every seed the other has.
pub fn paired_difference(results: &[(Method, Vec<Option<Curves>>)], other: Method) -> Option<Vec<Interval>> {
    let seeds = |m: Method| results.iter().find(|(x, _)| *x == m).map(|(_, s)| s);
    let pairs: Vec<(&Curves, &Curves)> = seeds(Method::Maml)?
        .iter()
        .zip(seeds(other)?)
        .filter_map(|(a, b)| Some((a.as_ref()?, b.as_ref()?)))
        .collect();
    let steps = pairs.first()?.0.curves.first()?.len();
    let paired = pairs
        .iter()
        .all(|(a, b)| a.curves.len() == b.curves.len() && b.curves.iter().all(|c| c.len() == steps));
    paired.then(|| {
        (0..steps)
            .map(|k| {
                let runs: Vec<Vec<f64>> = pairs
                    .iter()
                    .map(|(a, b)| a.curves.iter().zip(&b.curves).map(|(x, y)| x[k] - y[k]).collect())
                    .collect();
                stats::hierarchical_mean(&runs, stats::Bootstrap::default())
            })
            .collect()
    })
}

fn colour(m: Method) -> RGBColor {
    match m {
        Method::Maml => RGBColor(40, 110, 190),
        Method::Pretrained => RGBColor(200, 140, 40),
        Method::Random => RGBColor(150, 150, 150),
        Method::Oracle => RGBColor(40, 150, 90),
    }
}

/// The thesis' Figure 5 (left) as SVG: the return after each number of adaptation steps, a
/// line per method with its 95% intervals as whiskers, the oracle dashed, labels at the lines'
/// ends instead of a legend over the data.
pub fn chart_svg(summary: &[(Method, usize, Vec<Interval>)], title: &str) -> Result<String> {
    crate::plots::register_font();
    let steps = summary.iter().map(|(_, _, p)| p.len()).max().unwrap_or(1);
    let lo = summary
        .iter()
        .flat_map(|(_, _, p)| p.iter().map(|i| i.low))
        .fold(f64::INFINITY, f64::min);
    let hi = summary
        .iter()
        .flat_map(|(_, _, p)| p.iter().map(|i| i.high))
        .fold(f64::NEG_INFINITY, f64::max);
    let pad = ((hi - lo) * 0.06).max(1e-6);
    let mut svg = String::new();
    {
        let area = SVGBackend::with_string(&mut svg, (720, 420)).into_drawing_area();
        area.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&area)
            .caption(title, ("sans-serif", 17))
            .margin(12)
            .margin_right(190)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.15..(steps as f64 - 0.85), (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_labels(steps)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .x_desc("policy-gradient steps on the new task")
            .y_desc("mean return")
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(err)?;
        for (m, _, points) in summary {
            let c = colour(*m);
            let xy: Vec<(f64, f64)> = points.iter().enumerate().map(|(k, p)| (k as f64, p.estimate)).collect();
            match m {
                Method::Oracle => chart
                    .draw_series(DashedLineSeries::new(xy.clone(), 6, 4, c.stroke_width(2)))
                    .map_err(err)?,
                _ => chart
                    .draw_series(LineSeries::new(xy.clone(), c.stroke_width(2)))
                    .map_err(err)?,
            };
            chart
                .draw_series(
                    points
                        .iter()
                        .enumerate()
                        .map(|(k, p)| ErrorBar::new_vertical(k as f64, p.low, p.estimate, p.high, c.filled(), 8)),
                )
                .map_err(err)?;
            let (x, y) = *xy.last().expect("a point");
            chart
                .draw_series(std::iter::once(Text::new(
                    m.label().to_string(),
                    (x + 0.08, y),
                    ("sans-serif", 13).into_font().color(&c),
                )))
                .map_err(err)?;
        }
        area.present().map_err(err)?;
    }
    Ok(svg)
}

/// `docs/data/meta-rl.toml`: the MAML for RL experiments of docs/results/meta-rl.md.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MetaRl {
    #[serde(rename = "run")]
    runs: Vec<MetaRlRun>,
    /// Limber's TRPO against a well-kept implementation.
    #[serde(default, rename = "check")]
    checks: Vec<super::check::Check>,
}

/// One `limber meta-rl --config FILE --out FOLDER` experiment, and its chart's file name.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MetaRlRun {
    title: String,
    about: String,
    config: PathBuf,
    out: PathBuf,
    chart: String,
}

/// The meta-RL page (`meta-rl.md`) and a chart per experiment, from each folder's results
/// alone; `generated` is the pages' common first lines.
pub fn pages(data_dir: &Path, generated: &str) -> Result<Vec<(String, String)>> {
    let path = data_dir.join("meta-rl.toml");
    let text = std::fs::read_to_string(&path).with_context(|| format!("{}: cannot read", path.display()))?;
    let data: MetaRl = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
    let mut md = format!(
        "# Meta-reinforcement learning\n\n{generated} The data: [`{}`](../data/meta-rl.toml). The guide: [model-free learning and MAML for RL](../guides/rl.md).\n",
        path.display()
    );
    let mut pages = vec![];
    for run in &data.runs {
        let command = format!(
            "\n## {}\n\n{}\n\n```sh\nlimber meta-rl --config {} --out {}\n```\n\n",
            run.title,
            run.about,
            run.config.display(),
            run.out.display()
        );
        if !run.out.join("config.toml").exists() {
            md += &command;
            md += "Not run yet.\n";
            continue;
        }
        let study =
            open_committed(&run.config, &run.out).with_context(|| format!("{}: {}", path.display(), run.title))?;
        let results = read_results(&study)?;
        let summary = summary(&results);
        let expected = study.config.train_seeds * study.config.methods.len();
        let done: Vec<&Curves> = results.iter().flat_map(|(_, s)| s.iter().flatten()).collect();
        md += &command;
        if done.len() < expected {
            md += &format!("In progress: {} of {expected} models evaluated.\n\n", done.len());
        }
        if summary.is_empty() {
            continue;
        }
        md += &format!(
            "The mean return on {} held-out tasks after each policy-gradient step of {} episodes; in brackets a 95% interval over training seeds and tasks (two-level bootstrap).\n\n{}\n![{}]({})\n\n",
            study.config.eval.tasks,
            study.config.eval.episodes,
            markdown(&summary),
            run.title,
            run.chart
        );
        for other in [Method::Pretrained, Method::Random] {
            if let Some(d) = paired_difference(&results, other) {
                let steps: Vec<String> = d
                    .iter()
                    .enumerate()
                    .map(|(k, i)| format!("{k}: {:.1} [{:.1}, {:.1}]", i.estimate, i.low, i.high))
                    .collect();
                md += &format!(
                    "MAML minus {} after each number of steps, paired (the same held-out tasks per training seed): {}.\n\n",
                    other.label(),
                    steps.join("; ")
                );
            }
        }
        let lrs: Vec<String> = done
            .iter()
            .filter(|c| c.lrs.iter().any(|&lr| lr > 0.0))
            .map(|c| {
                format!(
                    "{} s{}: {}",
                    c.method.name(),
                    c.seed,
                    c.lrs.iter().map(|l| format!("{l}")).collect::<Vec<_>>().join(", ")
                )
            })
            .collect();
        md += &format!(
            "Step sizes (MAML's from the config; each baseline's chosen on training-distribution goals): {}.\n\n",
            lrs.join("; ")
        );
        let mut machines: Vec<String> = done
            .iter()
            .map(|c| format!("{} at commit {}", c.ran_on.cpu, c.ran_on.limber))
            .collect();
        machines.sort();
        machines.dedup();
        md += &format!("Ran on: {}.\n", machines.join("; "));
        pages.push((run.chart.clone(), chart_svg(&summary, &run.title)?));
    }
    for check in &data.checks {
        let (section, chart) = check.section().with_context(|| format!("{}", path.display()))?;
        md += &section;
        pages.extend(chart);
    }
    pages.insert(0, ("meta-rl.md".to_string(), md));
    Ok(pages)
}
