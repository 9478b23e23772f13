//! `limber imitate demos | train | eval`: the meta-imitation experiment in a folder, with
//! progress bars on a terminal, the table as Markdown and JSON, and the success curves (thesis
//! Figure 25) as PNG and SVG.

use crate::plots::{self, err};
use crate::progress::Bars;
use anyhow::{Context, Result};
use imitate::experiment::{self, Experiment, ImitateConfig, Progress, Row};
use imitate::policy::Method;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The experiment a preset or file describes, opened in `out`.
pub fn open(preset: &str, file: Option<&Path>, methods: Option<Vec<Method>>, out: &Path) -> Result<Experiment> {
    let mut config = match file {
        Some(f) => ImitateConfig::from_toml(
            &std::fs::read_to_string(f).with_context(|| format!("read {}", f.display()))?,
            &f.display().to_string(),
        )?,
        None => ImitateConfig::preset(preset)?,
    };
    if let Some(m) = methods {
        config.eval.methods = m;
    }
    let mut exp = experiment::open(config, out)?;
    exp.ran_on = Some(serde_json::json!(adapt::machine::Machine::this()));
    Ok(exp)
}

/// A progress reporter: one bar per phase on `bars`.
fn reporter(bars: &dyn Bars) -> impl Fn(Progress) + Sync + '_ {
    move |p: Progress| match p {
        Progress::Demos { split, total } => {
            bars.start(total as u64, &format!("demonstrations ({split:?})").to_lowercase())
        }
        Progress::Rendering { split, total } => {
            bars.start(total as u64, &format!("rendering frames ({split:?})").to_lowercase())
        }
        Progress::Demo => bars.inc(1),
        Progress::Training {
            method,
            size,
            iterations,
        } => bars.start(iterations as u64, &format!("training {method} on {size} tasks")),
        Progress::Phase { what, total } => bars.start(total as u64, what),
        Progress::Iteration(i, _) => bars.set_position(i as u64),
        Progress::Row(row) => {
            bars.finish();
            eprintln!(
                "{} {}-shot, {} demonstrations: {:.1}% of {}",
                row.method,
                row.shots,
                row.dataset_size,
                100.0 * row.success,
                row.trials
            );
        }
    }
}

pub fn demos(exp: &Experiment, bars: &dyn Bars) -> Result<()> {
    let (train, test) = exp.datasets(&reporter(bars))?;
    for (name, d) in [("train", &train), ("test", &test)] {
        println!(
            "{}: {} tasks x {} demonstrations ({} expert attempts redrawn) in {}",
            name,
            d.tasks.len(),
            d.recipe.demos_per_task,
            d.retries,
            exp.dir.join("data").join(format!("{name}.safetensors")).display()
        );
    }
    Ok(())
}

pub fn train(exp: &Experiment, method: Method, size: Option<usize>, seed: Option<u64>, bars: &dyn Bars) -> Result<()> {
    let report = reporter(bars);
    let (data, _) = exp.datasets(&report)?;
    let frames = exp.frames(&data, &report)?;
    let size = size.unwrap_or(exp.config.data.train_tasks);
    anyhow::ensure!(
        (1..=data.tasks.len()).contains(&size),
        "--size {size}: the dataset has {} tasks",
        data.tasks.len()
    );
    let seed = seed.unwrap_or(exp.config.train.seed);
    exp.train(method, size, seed, &data, frames.as_ref(), &report)?;
    println!("{}", exp.checkpoint(method, size, seed).display());
    Ok(())
}

/// The evaluation's table; with `json` one JSON line (give `bars` = [`Quiet`](crate::progress::Quiet)).
pub fn eval(exp: &Experiment, json: bool, bars: &dyn Bars) -> Result<()> {
    let rows = exp.run(&reporter(bars))?;
    let md = markdown(&rows);
    std::fs::write(exp.dir.join("eval.md"), &md)?;
    let table = serde_json::json!({ "rows": rows });
    std::fs::write(exp.dir.join("eval.json"), serde_json::to_string_pretty(&table)?)?;
    let charts = chart(&exp.dir, &rows)?;
    if json {
        println!("{table}");
    } else {
        print!("{md}");
        for c in charts {
            println!("wrote {}", c.display());
        }
    }
    Ok(())
}

/// Success (%) per method and shots (rows) and dataset size (columns).
pub fn markdown(rows: &[Row]) -> String {
    let mut sizes: Vec<usize> = rows.iter().filter(|r| r.shots > 0).map(|r| r.dataset_size).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut out = String::from("| method | shots |");
    for s in &sizes {
        out += &format!(" {s} demos |");
    }
    out += "\n|---|---|";
    out += &"---|".repeat(sizes.len());
    out += "\n";
    let mut keys: Vec<(String, usize)> = vec![];
    for r in rows.iter().filter(|r| r.shots > 0) {
        if !keys.contains(&(r.method.clone(), r.shots)) {
            keys.push((r.method.clone(), r.shots));
        }
    }
    for (m, k) in keys {
        out += &format!("| {m} | {k} |");
        for s in &sizes {
            let runs: Vec<f64> = rows
                .iter()
                .filter(|r| r.method == m && r.shots == k && r.dataset_size == *s)
                .map(|r| 100.0 * r.success)
                .collect();
            out += &match runs[..] {
                [] => " — |".to_string(),
                [one] => format!(" {one:.1}% |"),
                _ => {
                    let (lo, hi) = runs
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
                    format!(
                        " {:.1}% ({lo:.1}–{hi:.1} over {} seeds) |",
                        stats::mean(&runs),
                        runs.len()
                    )
                }
            };
        }
        out += "\n";
    }
    if let Some(r) = rows.iter().find(|r| r.method == "random") {
        out += &format!(
            "\nRandom torques (the floor): {:.1}% of {} trials.\n",
            100.0 * r.success,
            r.trials
        );
    }
    let ran = ran_on(rows);
    if !ran.is_empty() {
        out += &format!("\nRan on: {ran}.\n");
    }
    out
}

/// Where `rows` were computed, e.g. "AMD EPYC (avx2) at commit 1234abc (3 rows)"; empty when no
/// row recorded it.
pub fn ran_on(rows: &[Row]) -> String {
    let mut seen: Vec<(String, usize)> = vec![];
    for r in rows {
        let Some(m) = &r.ran_on else { continue };
        let text = format!(
            "{} at commit {}",
            m["cpu"].as_str().unwrap_or("?"),
            m["limber"].as_str().unwrap_or("?")
        );
        match seen.iter_mut().find(|(t, _)| *t == text) {
            Some((_, n)) => *n += 1,
            None => seen.push((text, 1)),
        }
    }
    let parts: Vec<String> = seen
        .iter()
        .map(|(t, n)| format!("{t} ({n} row{})", if *n == 1 { "" } else { "s" }))
        .collect();
    parts.join("; ")
}

/// One per method of [`Method::ALL`], in its order.
const COLORS: [RGBColor; 7] = [
    RGBColor(40, 110, 190),
    RGBColor(120, 170, 230),
    RGBColor(200, 80, 60),
    RGBColor(40, 150, 90),
    RGBColor(150, 60, 160),
    RGBColor(200, 140, 40),
    RGBColor(90, 90, 90),
];

/// `eval_imitation.{png,svg}`: success against dataset size per method, one panel per shot count,
/// the random policy as a dashed line, the legend in a strip of its own (so that it hides no line).
fn chart(dir: &Path, rows: &[Row]) -> Result<Vec<PathBuf>> {
    plots::register_font();
    let (png, svg) = (dir.join("eval_imitation.png"), dir.join("eval_imitation.svg"));
    let mut shots: Vec<usize> = rows.iter().filter(|r| r.shots > 0).map(|r| r.shots).collect();
    shots.sort_unstable();
    shots.dedup();
    let size = (520 * shots.len().max(1) as u32 + LEGEND_WIDTH, 420);
    plots::png_and_svg!(png, svg, size, |area| draw(&area, rows, &shots));
    Ok(vec![png, svg])
}

/// The legend strip's width in pixels.
const LEGEND_WIDTH: u32 = 150;

fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    rows: &[Row],
    shots: &[usize],
) -> Result<()> {
    area.fill(&WHITE).map_err(err)?;
    let (panels, legend) = area.split_horizontally(area.dim_in_pixel().0 - LEGEND_WIDTH);
    let mut sizes: Vec<f64> = rows
        .iter()
        .filter(|r| r.dataset_size > 0)
        .map(|r| r.dataset_size as f64)
        .collect();
    sizes.sort_by(f64::total_cmp);
    sizes.dedup();
    let (min_size, max_size) = (*sizes.first().unwrap_or(&1.0), *sizes.last().unwrap_or(&1.0));
    let random = rows.iter().find(|r| r.method == "random").map(|r| 100.0 * r.success);
    let methods: Vec<(&str, RGBColor)> = Method::ALL
        .iter()
        .enumerate()
        .filter(|(_, m)| rows.iter().any(|r| r.method == m.name()))
        .map(|(i, m)| (m.name(), COLORS[i % COLORS.len()]))
        .collect();
    for (panel, &k) in panels.split_evenly((1, shots.len().max(1))).iter().zip(shots) {
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("{k}-shot success on held-out tasks"), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            // The x ticks are the dataset sizes themselves.
            .build_cartesian_2d(
                (min_size * 0.7..max_size * 1.4)
                    .log_scale()
                    .with_key_points(sizes.clone()),
                0.0..102.0,
            )
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("meta-training demonstrations")
            .y_desc("success (%)")
            .y_labels(6)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(err)?;
        for &(m, c) in &methods {
            // Over several training seeds, their mean.
            let mut pts: Vec<(f64, f64)> = sizes
                .iter()
                .filter_map(|&size| {
                    let runs: Vec<f64> = rows
                        .iter()
                        .filter(|r| r.method == m && r.shots == k && r.dataset_size as f64 == size)
                        .map(|r| 100.0 * r.success)
                        .collect();
                    (!runs.is_empty()).then(|| (size, stats::mean(&runs)))
                })
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                .map_err(err)?;
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(err)?;
        }
        if let Some(r) = random {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(min_size, r), (max_size, r)],
                    6,
                    4,
                    BLACK.stroke_width(1),
                ))
                .map_err(err)?;
        }
    }
    let font = ("sans-serif", 13).into_font();
    let entry = |i: usize| 50 + 22 * i as i32;
    for (i, &(m, c)) in methods.iter().enumerate() {
        let y = entry(i);
        legend
            .draw(&PathElement::new(vec![(8, y), (30, y)], c.stroke_width(2)))
            .map_err(err)?;
        legend.draw(&Text::new(m, (38, y - 7), font.clone())).map_err(err)?;
    }
    if random.is_some() {
        let y = entry(methods.len());
        for x in [8, 20] {
            legend
                .draw(&PathElement::new(vec![(x, y), (x + 6, y)], BLACK.stroke_width(1)))
                .map_err(err)?;
        }
        legend
            .draw(&Text::new("random torques", (38, y - 7), font))
            .map_err(err)?;
    }
    Ok(())
}
