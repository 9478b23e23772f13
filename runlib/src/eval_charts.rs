//! The comparison's charts, drawn as rliable draws them: interval estimates as points with
//! whiskers, one row per method and one panel per task or aggregate, labels beside the rows
//! instead of a legend over the data; and the performance profile.

use crate::plots::{err, png_and_svg, register_font};
use adapt::eval::{label, Aggregate, Cell, Method};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Each method's colour, the same in every chart.
fn colour(m: Method) -> RGBColor {
    match m {
        Method::Mb => RGBColor(110, 110, 110),
        Method::MbDe => RGBColor(200, 140, 40),
        Method::Gbac => RGBColor(40, 110, 190),
        Method::Rbac => RGBColor(150, 60, 160),
        Method::MbOracle => RGBColor(40, 150, 90),
        Method::TrueModel => RGBColor(0, 0, 0),
        Method::Random => RGBColor(170, 170, 170),
        Method::Mf => RGBColor(190, 60, 50),
        Method::MfOracle => RGBColor(120, 30, 25),
    }
}

/// One row of a panel: its label, colour, point and interval.
struct Row {
    label: String,
    colour: RGBColor,
    estimate: f64,
    low: f64,
    high: f64,
}

/// A panel of interval estimates: one row per entry, top to bottom, and a dashed vertical line
/// at `reference` (e.g. ½ for a probability of improvement).
fn intervals<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    x_desc: &str,
    rows: &[Row],
    x_range: Option<(f64, f64)>,
    reference: Option<f64>,
) -> Result<()> {
    let (lo, hi) = x_range.unwrap_or_else(|| {
        let lo = rows.iter().map(|r| r.low).fold(f64::INFINITY, f64::min);
        let hi = rows.iter().map(|r| r.high).fold(f64::NEG_INFINITY, f64::max);
        let pad = ((hi - lo) * 0.08).max(1e-6);
        (lo - pad, hi + pad)
    });
    let n = rows.len() as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(90)
        .build_cartesian_2d(lo..hi, 0.0..n)
        .map_err(err)?;
    let decimals = if hi - lo > 20.0 { 0 } else { 2 };
    chart
        .configure_mesh()
        .disable_y_mesh()
        .light_line_style(TRANSPARENT)
        .y_labels(0)
        .x_labels(5)
        .x_label_formatter(&|x| format!("{x:.decimals$}"))
        .x_desc(x_desc)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    if let Some(x) = reference {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x, 0.0), (x, n)],
                5,
                4,
                BLACK.mix(0.6).into(),
            ))
            .map_err(err)?;
    }
    for (i, r) in rows.iter().enumerate() {
        let y = n - i as f64 - 0.5;
        chart
            .draw_series(std::iter::once(ErrorBar::new_horizontal(
                y,
                r.low,
                r.estimate,
                r.high,
                r.colour.stroke_width(3),
                8,
            )))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Circle::new((r.estimate, y), 5, r.colour.filled())))
            .map_err(err)?;
        // Text on `area` is placed relative to its corner, the chart's coordinates absolutely.
        let (px, py) = chart.backend_coord(&(lo, y));
        let (ox, oy) = area.get_base_pixel();
        let (px, py) = (px - ox, py - oy);
        area.draw(&Text::new(
            r.label.clone(),
            (px - 8 - 7 * r.label.chars().count() as i32, py - 7),
            ("sans-serif", 14).into_font().color(&r.colour),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// `panels` panels side by side, at most `columns` a row, on a white page.
fn grid<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panels: usize,
    columns: usize,
) -> Result<Vec<DrawingArea<DB, Shift>>> {
    area.fill(&WHITE).map_err(err)?;
    let columns = columns.min(panels).max(1);
    let mut areas = area.split_evenly((panels.div_ceil(columns), columns));
    areas.truncate(panels);
    Ok(areas)
}

/// Per task of a group, each method's mean return and its interval.
fn group_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    tasks: &[&str],
    cells: &[Cell],
    methods: &[Method],
) -> Result<()> {
    for (panel, &task) in grid(area, tasks.len(), 3)?.iter().zip(tasks) {
        let row: Vec<&Cell> = methods
            .iter()
            .filter_map(|&m| cells.iter().find(|c| c.task == task && c.method == m))
            .collect();
        let rows: Vec<Row> = row
            .iter()
            .map(|c| Row {
                label: c.method.name().into(),
                colour: colour(c.method),
                estimate: c.mean,
                low: c.low,
                high: c.high,
            })
            .collect();
        let runs = row.iter().find(|c| c.method.trains()).map_or(1, |c| c.train_runs);
        let over = if runs > 1 {
            format!("{runs} training runs")
        } else {
            "env seeds".into()
        };
        intervals(
            panel,
            &format!("{}: 95% interval over {over}", label(task)),
            "return",
            &rows,
            None,
            None,
        )?;
    }
    Ok(())
}

/// The IQM of the normalized scores and, if there are any, the probabilities of improvement.
fn aggregate_chart<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, iqm: &[Row], p: &[Row]) -> Result<()> {
    let panels = grid(area, 1 + !p.is_empty() as usize, 2)?;
    intervals(
        &panels[0],
        "IQM of normalized score",
        "score (random = 0, true model = 1)",
        iqm,
        None,
        None,
    )?;
    if let Some(panel) = panels.get(1) {
        intervals(
            panel,
            "probability of improvement",
            "P(X > MB)",
            p,
            Some((0.0, 1.0)),
            Some(0.5),
        )?;
    }
    Ok(())
}

fn size(panels: usize, columns: usize, rows_per_panel: usize) -> (u32, u32) {
    let columns = columns.min(panels).max(1);
    let height = 90 + 34 * rows_per_panel as u32;
    (columns as u32 * 330, panels.div_ceil(columns) as u32 * height)
}

/// The charts of a comparison in `dir`: per figure group `eval_<group>` (each task's mean return
/// and its interval per method); with both anchors, `aggregate` (IQM of the normalized scores and
/// P(method > MB)) and `profile` (the performance profile). PNG and SVG each.
pub fn write_eval_charts(
    dir: &Path,
    cells: &[Cell],
    methods: &[Method],
    aggregate: Option<&Aggregate>,
) -> Result<Vec<PathBuf>> {
    use envs::suite::Group;
    register_font();
    let mut written = vec![];
    let mut files = |name: &str| {
        let (png, svg) = (dir.join(format!("{name}.png")), dir.join(format!("{name}.svg")));
        written.push(png.clone());
        written.push(svg.clone());
        (png, svg)
    };
    for (group, name) in [
        (Some(Group::NovelStatic), "novel_static"),
        (Some(Group::Changing), "changing"),
        (Some(Group::Extrapolation), "extrapolation"),
        (None, "your_tasks"),
    ] {
        let mut tasks: Vec<&str> = cells
            .iter()
            .filter(|c| c.group == group)
            .map(|c| c.task.as_str())
            .collect();
        tasks.dedup();
        if tasks.is_empty() {
            continue;
        }
        let (png, svg) = files(&format!("eval_{name}"));
        png_and_svg!(png, svg, size(tasks.len(), 3, methods.len()), |a| group_chart(
            &a, &tasks, cells, methods
        ));
    }
    let Some(agg) = aggregate else { return Ok(written) };
    let iqm_rows: Vec<Row> = methods
        .iter()
        .filter_map(|&m| agg.iqm.get(m.name()).map(|i| (m, i)))
        .map(|(m, i)| Row {
            label: m.name().into(),
            colour: colour(m),
            estimate: i.estimate,
            low: i.low,
            high: i.high,
        })
        .collect();
    let p_rows: Vec<Row> = methods
        .iter()
        .filter_map(|&m| agg.p_improvement.get(m.name()).map(|p| (m, p)))
        .map(|(m, p)| Row {
            label: format!("{} > mb", m.name()),
            colour: colour(m),
            estimate: p.p,
            low: p.low,
            high: p.high,
        })
        .collect();
    let panels = 1 + !p_rows.is_empty() as usize;
    let (png, svg) = files("aggregate");
    png_and_svg!(png, svg, size(panels, 2, iqm_rows.len()), |a| aggregate_chart(
        &a, &iqm_rows, &p_rows
    ));
    let (png, svg) = files("profile");
    png_and_svg!(png, svg, (720, 440), |a| profile(&a, methods, agg));
    Ok(written)
}

/// The performance profile: per method, the fraction of (task, training run) normalized scores
/// above τ, against τ; each line's method named beside the plot.
fn profile<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, methods: &[Method], agg: &Aggregate) -> Result<()> {
    area.fill(&WHITE).map_err(err)?;
    let shown: Vec<Method> = methods
        .iter()
        .copied()
        .filter(|m| agg.iqm.contains_key(m.name()))
        .collect();
    let top = shown
        .iter()
        .flat_map(|&m| agg.run_scores[m.name()].concat())
        .fold(1.0, f64::max)
        * 1.05;
    let taus: Vec<f64> = (0..=200).map(|i| top * i as f64 / 200.0).collect();
    let (plot, side) = area.split_horizontally(600);
    let mut chart = ChartBuilder::on(&plot)
        .caption("performance profile", ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..top, 0.0..1.02)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("normalized score τ")
        .y_desc("fraction of runs with score > τ")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    for (i, &m) in shown.iter().enumerate() {
        let fraction = stats::performance_profile(&agg.run_scores[m.name()], &taus);
        chart
            .draw_series(LineSeries::new(
                taus.iter().copied().zip(fraction),
                colour(m).stroke_width(2),
            ))
            .map_err(err)?;
        side.draw(&Text::new(
            m.name().to_string(),
            (8, 60 + 24 * i as i32),
            ("sans-serif", 15).into_font().color(&colour(m)),
        ))
        .map_err(err)?;
    }
    Ok(())
}
