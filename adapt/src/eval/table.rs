//! The comparison as tables: Markdown rows of the mean and its 95% interval per method, the
//! normalized scores with the aggregate across tasks, the model errors before and after
//! adaptation.

use super::cells::{Aggregate, Cell};
use super::spec::{label, Method};

/// Median K-step errors before → after adaptation, one row per task, for the methods that adapt.
pub fn error_markdown(cells: &[Cell], methods: &[Method]) -> String {
    let adapting: Vec<Method> = methods
        .iter()
        .copied()
        .filter(|m| matches!(m, Method::MbDe | Method::Gbac | Method::Rbac))
        .collect();
    if adapting.is_empty() {
        return String::new();
    }
    let mut s = String::from("| task |");
    for m in &adapting {
        s += &format!(" {} pre → post |", m.name());
    }
    s += "\n|---|";
    s += &"---|".repeat(adapting.len());
    s += "\n";
    let mut tasks: Vec<&str> = cells.iter().map(|c| c.task.as_str()).collect();
    tasks.dedup();
    for t in tasks {
        s += &format!("| {} |", label(t));
        for m in &adapting {
            match cells.iter().find(|c| c.task == t && c.method == *m) {
                Some(Cell {
                    pre_error: Some(pre),
                    post_error: Some(post),
                    ..
                }) => {
                    let mark = if post < pre { "" } else { " ✗" };
                    s += &format!(" {pre:.4} → {post:.4}{mark} |");
                }
                _ => s += " — |",
            }
        }
        s += "\n";
    }
    s
}

/// The table as Markdown: one row per task and per method the mean, its 95% interval (± the
/// half-width over env seeds for one training run, [low, high] over training runs) and the
/// thesis' normalized return.
pub fn markdown(cells: &[Cell], methods: &[Method]) -> String {
    let mut s = String::from("| task | env | group |");
    for m in methods {
        s += &format!(" {} |", m.name());
    }
    s += "\n|---|---|---|";
    s += &"---|".repeat(methods.len());
    s += "\n";
    let mut tasks: Vec<&str> = cells.iter().map(|c| c.task.as_str()).collect();
    tasks.dedup();
    for t in tasks {
        let row: Vec<&Cell> = cells.iter().filter(|c| c.task == t).collect();
        let group = serde_json::to_value(row[0].group).unwrap();
        s += &format!(
            "| {} | {} | {} |",
            label(t),
            row[0].env,
            group.as_str().unwrap_or("your task").replace('_', " ")
        );
        for m in methods {
            match row.iter().find(|c| c.method == *m) {
                Some(c) => {
                    s += &match c.ci95 {
                        Some(h) => format!(" {:.1} ± {h:.1}", c.mean),
                        None => format!(" {:.1} [{:.1}, {:.1}]", c.mean, c.low, c.high),
                    };
                    s += &match c.normalized {
                        Some(n) => format!(" ({n:.2}) |"),
                        None => " |".into(),
                    };
                }
                None => s += " — |",
            }
        }
        s += "\n";
    }
    s
}

/// Normalized scores (random actions = 0, true model = 1) per task and method with their 95%
/// intervals, and a last row of each method's IQM across the aggregated tasks; empty without
/// both anchors.
pub fn score_markdown(cells: &[Cell], methods: &[Method], aggregate: Option<&Aggregate>) -> String {
    let Some(agg) = aggregate else {
        return String::new();
    };
    let shown: Vec<Method> = methods
        .iter()
        .copied()
        .filter(|m| agg.iqm.contains_key(m.name()))
        .collect();
    let mut s = String::from("| task |");
    for m in &shown {
        s += &format!(" {} |", m.name());
    }
    s += "\n|---|";
    s += &"---|".repeat(shown.len());
    s += "\n";
    let interval = |i: &stats::Interval| format!(" {:.2} [{:.2}, {:.2}] |", i.estimate, i.low, i.high);
    for t in &agg.tasks {
        s += &format!("| {} |", label(t));
        for m in &shown {
            match cells
                .iter()
                .find(|c| &c.task == t && c.method == *m)
                .and_then(|c| c.score.as_ref())
            {
                Some(i) => s += &interval(i),
                None => s += " — |",
            }
        }
        s += "\n";
    }
    s += "| **IQM** |";
    for m in &shown {
        s += &match agg.train_runs {
            // One run per cell: nothing to resample, so no interval.
            1 => format!(" {:.2} (one run) |", agg.iqm[m.name()].estimate),
            _ => interval(&agg.iqm[m.name()]),
        };
    }
    s + "\n"
}
