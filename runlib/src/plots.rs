//! Pictures of a rollout's model errors (thesis Fig. 21/47 and 48): a histogram of the per-step
//! K-step error before and after adaptation, and both over time, as PNG and SVG, plus the CSV.

use crate::runlog::{ErrorRow, Event};
use anyhow::{anyhow, Result};
use plotters::coord::combinators::BindKeyPoints;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

const PRE: RGBColor = RGBColor(200, 80, 60);
const POST: RGBColor = RGBColor(40, 110, 190);

pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font ships with the binary, so PNG text needs no system fonts.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, include_bytes!("fonts/DejaVuSans.ttf"));
    });
}

pub(crate) fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting: {e:?}")
}

/// Draws one picture twice, as `{png}` and `{svg}` (the backends are different types, so the
/// drawing call is repeated per backend).
macro_rules! png_and_svg {
    ($png:expr, $svg:expr, $size:expr, |$area:ident| $draw:expr) => {{
        let $area = BitMapBackend::new(&$png, $size).into_drawing_area();
        $draw?;
        $area.present().map_err(err)?;
        let $area = SVGBackend::new(&$svg, $size).into_drawing_area();
        $draw?;
        $area.present().map_err(err)?;
    }};
}
pub(crate) use png_and_svg;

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

/// Steps a rolling median of the errors spans (centred; fewer at the ends).
const ROLLING: usize = 51;

/// The centred rolling median of `v` over [`ROLLING`] values.
fn rolling_median(v: &[f64]) -> Vec<f64> {
    let half = ROLLING / 2;
    (0..v.len())
        .map(|i| {
            let window = &v[i.saturating_sub(half)..(i + half + 1).min(v.len())];
            adapt::closed_loop::median(window.iter().copied()).expect("a window of at least one value")
        })
        .collect()
}

/// A dashed vertical line at each perturbation event (not one at step 0), its text beside it.
fn mark_events<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, Y>>,
    events: &[Event],
    (bottom, top): (f64, f64),
    label: bool,
) -> Result<()> {
    for (t, what) in events.iter().filter(|(t, _)| *t > 0) {
        let x = *t as f64;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x, bottom), (x, top)],
                6,
                4,
                BLACK.stroke_width(1),
            ))
            .map_err(err)?;
        if label {
            chart
                .draw_series(std::iter::once(Text::new(
                    format!(" {what}"),
                    (x, top),
                    ("sans-serif", 14).into_font(),
                )))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// Both errors over the rollout, read at a glance: each step's errors faint, their rolling
/// medians bold, and below them the rolling median of post / pre (under 1: adapting helped), the
/// perturbation events marked on both.
fn over_time<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, rows: &[ErrorRow], events: &[Event]) -> Result<()> {
    let t_max = rows.iter().map(|r| r.t).max().unwrap_or(1) as f64 + 1.0;
    let floor = 1e-9;
    let top = rows.iter().map(|r| r.pre.max(r.post)).fold(floor, f64::max) * 1.6;
    let bottom = rows
        .iter()
        .map(|r| r.pre.min(r.post))
        .fold(f64::INFINITY, f64::min)
        .max(floor)
        / 1.5;
    let pre: Vec<f64> = rows.iter().map(|r| r.pre.max(floor)).collect();
    let post: Vec<f64> = rows.iter().map(|r| r.post.max(floor)).collect();
    let ratio: Vec<f64> = pre.iter().zip(&post).map(|(p, q)| q / p).collect();
    let (pre_m, post_m, ratio_m) = (rolling_median(&pre), rolling_median(&post), rolling_median(&ratio));
    let overall = adapt::closed_loop::median(ratio.iter().copied()).unwrap_or(1.0);
    area.fill(&WHITE).map_err(err)?;
    let (upper, lower) = area.split_vertically((area.dim_in_pixel().1 as f64 * 0.62) as u32);
    let k = rows[0].k;
    let mut chart = ChartBuilder::on(&upper)
        .caption(format!("{k}-step model error over the rollout"), ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(10)
        .y_label_area_size(60)
        .build_cartesian_2d(
            0.0..t_max,
            (bottom..top).log_scale().with_key_points(log_ticks(bottom, top)),
        )
        .map_err(err)?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .x_labels(0)
        .y_desc("normalized error")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    let t = |i: usize| rows[i].t as f64;
    for (raw, rolled, color) in [(&pre, &pre_m, PRE), (&post, &post_m, POST)] {
        chart
            .draw_series(LineSeries::new(
                (0..rows.len()).map(|i| (t(i), raw[i])),
                color.mix(0.18).stroke_width(1),
            ))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                (0..rows.len()).map(|i| (t(i), rolled[i])),
                color.stroke_width(3),
            ))
            .map_err(err)?;
    }
    mark_events(&mut chart, events, (bottom, top), true)?;
    // The key, in the chart's top-left corner above the lines (the axis has headroom there).
    for (i, (name, color)) in [
        (format!("pre-update (θ*), rolling median of {ROLLING} steps"), PRE),
        ("post-update (φ_t), the same".to_string(), POST),
    ]
    .into_iter()
    .enumerate()
    {
        let (x, y) = chart.backend_coord(&(0.0, top));
        let (ox, oy) = upper.get_base_pixel();
        upper
            .draw(&Text::new(
                name,
                (x - ox + 10, y - oy + 6 + 18 * i as i32),
                ("sans-serif", 14).into_font().color(&color),
            ))
            .map_err(err)?;
    }
    let lo = ratio_m.iter().copied().fold(overall, f64::min).min(0.95) * 0.98;
    let hi = ratio_m.iter().copied().fold(overall, f64::max).max(1.02) * 1.02;
    let mut chart = ChartBuilder::on(&lower)
        .caption(
            format!("post / pre, rolling median (under 1: adapting helped; median over the rollout {overall:.3})"),
            ("sans-serif", 16),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .light_line_style(TRANSPARENT)
        .x_desc("step")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.2}"))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            vec![(0.0, 1.0), (t_max, 1.0)],
            BLACK.mix(0.5).stroke_width(1),
        ))
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            (0..rows.len()).map(|i| (t(i), ratio_m[i])),
            POST.stroke_width(2),
        ))
        .map_err(err)?;
    mark_events(&mut chart, events, (lo, hi), false)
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
    png_and_svg!(written[1], written[2], (900, 520), |a| histogram(&a, rows));
    png_and_svg!(written[3], written[4], (900, 700), |a| over_time(&a, rows, events));
    Ok(written)
}

/// One panel of the learning curve: `series` (name, colour, value per iteration) over iterations.
fn curve_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    log: bool,
    series: &[(&str, RGBColor, Vec<Option<f64>>)],
) -> Result<()> {
    let n = series.iter().map(|s| s.2.len()).max().unwrap_or(1).max(2);
    let values: Vec<f64> = series
        .iter()
        .flat_map(|s| s.2.iter().flatten().copied())
        .filter(|v| v.is_finite() && (!log || *v > 0.0))
        .collect();
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if values.is_empty() {
        (0.1, 1.0)
    } else if log {
        (lo / 1.3, hi * 1.3)
    } else {
        let pad = ((hi - lo) * 0.08).max(1.0);
        (lo - pad, hi + pad)
    };
    let x = 0.0..(n - 1) as f64;
    // Linear labels with as many decimals as the range needs ("500", not "500.0"); log ticks are
    // round numbers already.
    let decimals = match hi - lo {
        span if span >= 20.0 => 0,
        span if span >= 2.0 => 1,
        _ => 3,
    };
    let y_label = move |v: &f64| match log {
        true => format!("{v}"),
        false => format!("{v:.decimals$}"),
    };
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc("iteration")
                // Iterations are whole numbers: one label each, up to a dozen.
                .x_labels(n.min(12))
                .x_label_formatter(&|v| format!("{v:.0}"))
                // A few light lines between labels, not ten between whole iterations.
                .max_light_lines(2)
                .y_desc(y_desc)
                .y_label_formatter(&y_label)
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(err)?;
            for (name, color, v) in series {
                let color = *color;
                let points: Vec<(f64, f64)> = v
                    .iter()
                    .enumerate()
                    .filter_map(|(i, y)| y.filter(|y| y.is_finite()).map(|y| (i as f64, y)))
                    .collect();
                chart
                    .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))
                    .map_err(err)?
                    .label(*name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], color.stroke_width(2)));
                chart
                    .draw_series(points.into_iter().map(|p| Circle::new(p, 3, color.filled())))
                    .map_err(err)?;
            }
            legend(&mut chart)
        }};
    }
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(60);
    if log {
        let ticks = log_ticks(lo, hi);
        draw!(builder
            .build_cartesian_2d(x, (lo..hi).log_scale().with_key_points(ticks))
            .map_err(err)?)
    } else {
        draw!(builder.build_cartesian_2d(x, lo..hi).map_err(err)?)
    }
}

/// Ticks for the log axes here over `lo..hi`: 1, 2 and 5 times each power of ten; every mantissa 1–9
/// where that gives fewer than three, powers of ten alone where it gives more than a dozen.
/// (plotters' own ticks crowd nine labels into the top of each decade, and give a range inside one
/// decade a single label.)
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let ticks = |mantissas: &[f64]| {
        let mut out = Vec::new();
        let mut exp = lo.log10().floor() as i32;
        while 10f64.powi(exp) <= hi {
            for m in mantissas {
                // Dividing by an exact power of ten rounds once, so labels print as `0.3`, not `0.30000000000000004`.
                let v = if exp < 0 {
                    m / 10f64.powi(-exp)
                } else {
                    m * 10f64.powi(exp)
                };
                if (lo..=hi).contains(&v) {
                    out.push(v);
                }
            }
            exp += 1;
        }
        out
    };
    let coarse = ticks(&[1.0, 2.0, 5.0]);
    if coarse.len() < 3 {
        ticks(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    } else if coarse.len() > 12 {
        ticks(&[1.0])
    } else {
        coarse
    }
}

fn learning_curve<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: &[adapt::train::IterationReport],
) -> Result<()> {
    area.fill(&WHITE).map_err(err)?;
    let panels = area.split_evenly((3, 1));
    let col = |f: fn(&adapt::train::IterationReport) -> Option<f64>| rows.iter().map(f).collect::<Vec<_>>();
    curve_panel(
        &panels[0],
        "mean return of the iteration's training rollouts (iteration 0: random actions)",
        "return",
        false,
        &[("return", RGBColor(40, 150, 90), col(|r| Some(r.mean_return)))],
    )?;
    curve_panel(
        &panels[1],
        "loss after fitting (normalized units)",
        "loss",
        true,
        &[
            ("training", RGBColor(120, 120, 120), col(|r| Some(r.loss as f64))),
            (
                "validation paths",
                RGBColor(150, 60, 160),
                col(|r| r.validation_loss.map(f64::from)),
            ),
        ],
    )?;
    let k = rows.first().map_or(0, |r| r.error_horizon);
    curve_panel(
        &panels[2],
        &format!("median {k}-step error on the validation paths"),
        "normalized error",
        true,
        &[
            ("pre-update (θ*)", PRE, col(|r| r.pre_error)),
            ("post-update", POST, col(|r| r.post_error)),
        ],
    )
}

/// Writes `learning_curve.csv` and `learning_curve.{png,svg}` (return, losses and K-step errors
/// per iteration) into a training run folder.
pub fn write_learning_curve(dir: &Path, rows: &[adapt::train::IterationReport]) -> Result<Vec<std::path::PathBuf>> {
    register_font();
    let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
    let mut csv = String::from(
        "iteration,rollouts,transitions,mean_return,loss,validation_loss,pre_error,post_error,epochs,seconds\n",
    );
    for r in rows {
        csv += &format!(
            "{},{},{},{},{},{},{},{},{},{}\n",
            r.iteration,
            r.rollouts,
            r.transitions,
            r.mean_return,
            r.loss,
            opt(r.validation_loss.map(f64::from)),
            opt(r.pre_error),
            opt(r.post_error),
            r.epochs,
            r.seconds
        );
    }
    let written = vec![
        dir.join("learning_curve.csv"),
        dir.join("learning_curve.png"),
        dir.join("learning_curve.svg"),
    ];
    std::fs::write(&written[0], csv)?;
    png_and_svg!(written[1], written[2], (900, 900), |a| learning_curve(&a, rows));
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::log_ticks;

    #[test]
    fn log_ticks_label_every_range_without_crowding() {
        // The learning curve's error panel: 1-2-5 within each decade.
        assert_eq!(log_ticks(0.0068, 0.25), vec![0.01, 0.02, 0.05, 0.1, 0.2]);
        // A loss inside one decade gets every mantissa, including those below its first power of ten.
        assert_eq!(
            log_ticks(0.028, 0.17),
            vec![0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.1]
        );
        // Many decades: powers of ten only.
        assert_eq!(log_ticks(1e-6, 1.5), vec![1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1, 1.0]);
    }
}
