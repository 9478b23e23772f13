//! Pictures of a rollout's model errors (thesis Fig. 21/47 and 48): a histogram of the per-step
//! K-step error before and after adaptation, and both over time, as PNG and SVG, plus the CSV.

use crate::runlog::{ErrorRow, Event};
use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

const PRE: RGBColor = RGBColor(200, 80, 60);
const POST: RGBColor = RGBColor(40, 110, 190);

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font ships with the binary, so PNG text needs no system fonts.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, include_bytes!("fonts/DejaVuSans.ttf"));
    });
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e:?}")
}

fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)
}

/// Histogram of log10(error), pre- and post-update, overlaid.
fn histogram<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, rows: &[ErrorRow]) -> Result<()> {
    let logs = |f: fn(&ErrorRow) -> f64| rows.iter().map(f).map(|e| e.max(1e-12).log10()).collect::<Vec<_>>();
    let (pre, post) = (logs(|r| r.pre), logs(|r| r.post));
    let lo = pre.iter().chain(&post).cloned().fold(f64::INFINITY, f64::min).floor();
    let hi = pre
        .iter()
        .chain(&post)
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil()
        .max(lo + 1.0);
    let bins = 40;
    let width = (hi - lo) / bins as f64;
    let count = |v: &[f64]| {
        let mut c = vec![0u32; bins];
        for x in v {
            c[(((x - lo) / width) as usize).min(bins - 1)] += 1;
        }
        c
    };
    let (cp, cq) = (count(&pre), count(&post));
    let top = cp.iter().chain(&cq).cloned().max().unwrap_or(1) as f64 * 1.1;
    area.fill(&WHITE).map_err(err)?;
    let k = rows[0].k;
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{k}-step model error, pre- vs post-update"), ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(lo..hi, 0.0..top)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("log10 of the normalized K-step error")
        .y_desc("steps")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (counts, color, name) in [(&cp, PRE, "pre-update (θ*)"), (&cq, POST, "post-update (φ_t)")] {
        chart
            .draw_series(counts.iter().enumerate().map(|(i, &c)| {
                let x0 = lo + i as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width, c as f64)], color.mix(0.45).filled())
            }))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.mix(0.6).filled()));
    }
    legend(&mut chart)
}

/// Both errors over the rollout, with the perturbation events marked.
fn over_time<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, rows: &[ErrorRow], events: &[Event]) -> Result<()> {
    let t_max = rows.iter().map(|r| r.t).max().unwrap_or(1) as f64 + 1.0;
    let top = rows.iter().map(|r| r.pre.max(r.post)).fold(1e-9, f64::max) * 1.05;
    let bottom = rows
        .iter()
        .map(|r| r.pre.min(r.post))
        .fold(f64::INFINITY, f64::min)
        .max(1e-9)
        / 1.5;
    area.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{}-step model error over the rollout", rows[0].k),
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, (bottom..top).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc("normalized error")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (pick, color, name) in [(0, PRE, "pre-update (θ*)"), (1, POST, "post-update (φ_t)")] {
        chart
            .draw_series(LineSeries::new(
                rows.iter()
                    .map(|r| (r.t as f64, if pick == 0 { r.pre } else { r.post }.max(bottom))),
                color.stroke_width(1),
            ))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], color.stroke_width(2)));
    }
    for (t, _) in events.iter().filter(|(t, _)| *t > 0) {
        chart
            .draw_series(LineSeries::new(
                [(*t as f64, bottom), (*t as f64, top)],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
    }
    legend(&mut chart)
}

/// Writes `errors.csv`, `errors_histogram.{png,svg}` and `errors_over_time.{png,svg}` into `dir`.
pub fn write_error_plots(dir: &Path, rows: &[ErrorRow], events: &[Event]) -> Result<Vec<std::path::PathBuf>> {
    register_font();
    let mut csv = String::from("t,k,pre,post\n");
    for r in rows {
        csv += &format!("{},{},{},{}\n", r.t, r.k, r.pre, r.post);
    }
    let written = vec![
        dir.join("errors.csv"),
        dir.join("errors_histogram.png"),
        dir.join("errors_histogram.svg"),
        dir.join("errors_over_time.png"),
        dir.join("errors_over_time.svg"),
    ];
    std::fs::write(&written[0], csv)?;
    let size = (900, 520);
    {
        let a = BitMapBackend::new(&written[1], size).into_drawing_area();
        histogram(&a, rows)?;
        a.present().map_err(err)?;
        let a = SVGBackend::new(&written[2], size).into_drawing_area();
        histogram(&a, rows)?;
        a.present().map_err(err)?;
        let a = BitMapBackend::new(&written[3], size).into_drawing_area();
        over_time(&a, rows, events)?;
        a.present().map_err(err)?;
        let a = SVGBackend::new(&written[4], size).into_drawing_area();
        over_time(&a, rows, events)?;
        a.present().map_err(err)?;
    }
    Ok(written)
}

/// Grouped bars: normalized return per task (x) and method (colour).
fn eval_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    tasks: &[char],
    methods: &[adapt::eval::Method],
    value: &dyn Fn(char, adapt::eval::Method) -> f64,
) -> Result<()> {
    let palette = [
        RGBColor(120, 120, 120),
        RGBColor(200, 140, 40),
        RGBColor(40, 110, 190),
        RGBColor(150, 60, 160),
        RGBColor(40, 150, 90),
        RGBColor(200, 80, 60),
    ];
    let top = tasks
        .iter()
        .flat_map(|&t| methods.iter().map(move |&m| (t, m)))
        .map(|(t, m)| value(t, m))
        .fold(1.2, f64::max);
    area.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..tasks.len() as f64, 0.0..top)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(tasks.len() + 1)
        .x_label_formatter(&|x| {
            tasks
                .get(x.floor() as usize)
                .map(|t| format!("({t})"))
                .unwrap_or_default()
        })
        .y_desc("return (MB oracle = 1, worst = 0)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    let width = 0.8 / methods.len() as f64;
    for (j, &m) in methods.iter().enumerate() {
        let color = palette[j % palette.len()];
        chart
            .draw_series(tasks.iter().enumerate().map(|(i, &t)| {
                let x0 = i as f64 + 0.1 + j as f64 * width;
                Rectangle::new([(x0, 0.0), (x0 + width * 0.9, value(t, m).max(0.0))], color.filled())
            }))
            .map_err(err)?
            .label(m.name())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
    }
    legend(&mut chart)
}

/// One bar chart per figure group (novel static, changing, extrapolation) of the normalized
/// returns: `eval_<group>.{png,svg}` in `dir`; groups without cells are skipped.
pub fn write_eval_charts(
    dir: &Path,
    cells: &[adapt::eval::Cell],
    methods: &[adapt::eval::Method],
) -> Result<Vec<std::path::PathBuf>> {
    use envs::suite::Group;
    register_font();
    let mut written = vec![];
    if cells.iter().all(|c| c.normalized.is_none()) {
        return Ok(written);
    }
    for (group, name) in [
        (Group::NovelStatic, "novel_static"),
        (Group::Changing, "changing"),
        (Group::Extrapolation, "extrapolation"),
    ] {
        let mut tasks: Vec<char> = cells.iter().filter(|c| c.group == group).map(|c| c.task).collect();
        tasks.dedup();
        if tasks.is_empty() {
            continue;
        }
        let value = |t: char, m: adapt::eval::Method| {
            cells
                .iter()
                .find(|c| c.task == t && c.method == m)
                .and_then(|c| c.normalized)
                .unwrap_or(0.0)
        };
        let title = format!("normalized return: {}", name.replace('_', " "));
        let (png, svg) = (
            dir.join(format!("eval_{name}.png")),
            dir.join(format!("eval_{name}.svg")),
        );
        {
            let a = BitMapBackend::new(&png, (900, 520)).into_drawing_area();
            eval_chart(&a, &title, &tasks, methods, &value)?;
            a.present().map_err(err)?;
            let a = SVGBackend::new(&svg, (900, 520)).into_drawing_area();
            eval_chart(&a, &title, &tasks, methods, &value)?;
            a.present().map_err(err)?;
        }
        written.push(png);
        written.push(svg);
    }
    Ok(written)
}
