//! The meta-RL page's check of Limber's TRPO against a well-kept implementation (issue 49): two
//! learning curves of the same budget and settings on the same task, each a JSON line per
//! iteration with `steps` and `mean_return` (Limber's `train.jsonl` and the peer's), as a table
//! and an SVG chart.

use crate::plots::err;
use anyhow::{Context, Result};
use plotters::prelude::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One `[[check]]` of `docs/data/meta-rl.toml`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Check {
    title: String,
    about: String,
    /// The commands that made the curves.
    commands: Vec<String>,
    /// (label, curve file) per implementation, Limber's first.
    curves: Vec<(String, PathBuf)>,
    chart: String,
}

#[derive(Deserialize)]
struct Point {
    steps: usize,
    mean_return: f64,
}

fn read(path: &Path) -> Result<Vec<Point>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    text.lines()
        .enumerate()
        .map(|(i, l)| serde_json::from_str(l).with_context(|| format!("{} line {}", path.display(), i + 1)))
        .collect()
}

impl Check {
    /// The section's Markdown and its chart (file name, SVG); a curve not there yet is said.
    pub(super) fn section(&self) -> Result<(String, Option<(String, String)>)> {
        let mut md = format!(
            "\n## {}\n\n{}\n\n```sh\n{}\n```\n\n",
            self.title,
            self.about,
            self.commands.join("\n")
        );
        let mut curves = Vec::new();
        for (label, path) in &self.curves {
            if path.exists() {
                curves.push((label.as_str(), read(path)?));
            } else {
                md += &format!("{label}: not run yet.\n\n");
            }
        }
        // Compare at the steps both reached.
        let common = curves.iter().map(|(_, c)| c.len()).min().unwrap_or(0);
        if curves.len() < 2 || common == 0 {
            return Ok((md, None));
        }
        md += "Mean return of each iteration's episodes:\n\n| steps |";
        for (label, _) in &curves {
            md += &format!(" {label} |");
        }
        md += &format!("\n|---|{}\n", "---|".repeat(curves.len()));
        let every = common.div_ceil(10);
        for i in (0..common).filter(|i| (i + 1) % every == 0 || *i == 0) {
            md += &format!("| {} |", curves[0].1[i].steps);
            for (_, c) in &curves {
                md += &format!(" {:.1} |", c[i].mean_return);
            }
            md += "\n";
        }
        md += &format!("\n![{}]({})\n", self.title, self.chart);
        Ok((md, Some((self.chart.clone(), chart_svg(&curves, common, &self.title)?))))
    }
}

const COLOURS: [RGBColor; 2] = [RGBColor(40, 110, 190), RGBColor(200, 140, 40)];

fn chart_svg(curves: &[(&str, Vec<Point>)], points: usize, title: &str) -> Result<String> {
    crate::plots::register_font();
    let shown = || curves.iter().flat_map(|(_, c)| c[..points].iter());
    let lo = shown().map(|p| p.mean_return).fold(f64::INFINITY, f64::min);
    let hi = shown().map(|p| p.mean_return).fold(f64::NEG_INFINITY, f64::max);
    let right = shown().map(|p| p.steps).max().unwrap_or(1) as f64 / 1e6;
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
            .build_cartesian_2d(0.0..right * 1.02, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("environment steps (millions)")
            .y_desc("mean return of the iteration's episodes")
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(err)?;
        for ((label, c), colour) in curves.iter().zip(COLOURS.iter().cycle()) {
            let xy: Vec<(f64, f64)> = c[..points]
                .iter()
                .map(|p| (p.steps as f64 / 1e6, p.mean_return))
                .collect();
            chart
                .draw_series(LineSeries::new(xy.clone(), colour.stroke_width(2)))
                .map_err(err)?;
            let (x, y) = *xy.last().expect("a point");
            chart
                .draw_series(std::iter::once(Text::new(
                    label.to_string(),
                    (x + right * 0.01, y),
                    ("sans-serif", 13).into_font().color(colour),
                )))
                .map_err(err)?;
        }
        area.present().map_err(err)?;
    }
    Ok(svg)
}
