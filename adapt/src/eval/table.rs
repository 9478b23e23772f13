//! The comparison as tables: Markdown rows of the mean and its 95% interval per method, the
//! normalized scores with the aggregate across tasks, the model errors before and after
//! adaptation.

use super::{Aggregate, Cell, Method};

/// A task id as tables show it: "(a)" for a thesis task's letter, a user's task by its name.
pub fn label(id: &str) -> String {
    if id.chars().count() == 1 {
        format!("({id})")
    } else {
        id.to_string()
    }
}

/// Half-width of the 95% confidence interval of the mean of `v` (Student's t; 0 for one value).
pub fn ci95(v: &[f64]) -> f64 {
    let n = v.len();
    if n < 2 {
        return 0.0;
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    // Two-sided 97.5% quantiles of t with n − 1 degrees of freedom.
    const T: [f64; 10] = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228];
    let t = T.get(n - 2).copied().unwrap_or(1.96 + 2.4 / (n - 1) as f64);
    t * (var / n as f64).sqrt()
}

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
        s += &interval(&agg.iqm[m.name()]);
    }
    s + "\n"
}
