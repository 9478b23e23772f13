//! Limber's run library: what the command line and the Python package share —
//! the run folders of `train`, `rollout`, `demo` and `eval` (logs, plots, videos, reports) and the
//! benchmark workloads of `limber bench` and the criterion benches.

pub mod bench;
pub mod curve;
pub mod eval;
pub mod eval_charts;
pub mod fewshot;
pub mod imitation;
pub mod imitation_page;
pub mod meta_rl;
pub mod plots;
pub mod policy_run;
pub mod progress;
pub mod report;
pub mod run;
pub mod runlog;
pub mod video;
