//! The command line, a module per subcommand: each parses its flags, calls the libraries and
//! prints. The value parsers the subcommands share are here.

pub mod bench;
pub mod config;
pub mod eval;
pub mod fewshot;
pub mod imitate;
pub mod meta_rl;
pub mod progress;
pub mod report;
pub mod rl;
pub mod rollout;
pub mod tasks;
pub mod train;

use adapt::config::RuleKind;
use envs::EnvKind;

/// A count that must be 1 or more (steps, candidates, seeds, …); clap names the argument.
pub fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("it must be 1 or more".into()),
        Ok(n) => Ok(n),
        Err(_) => Err("expected a whole number of 1 or more".into()),
    }
}

pub fn positive(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err("expected a positive number".into()),
    }
}

pub fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("video size '{s}': expected WIDTHxHEIGHT with even numbers from 16 to 4096, e.g. 640x480");
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let (w, h): (usize, usize) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    let ok = |v: usize| (16..=4096).contains(&v) && v.is_multiple_of(2);
    if ok(w) && ok(h) {
        Ok((w, h))
    } else {
        Err(bad())
    }
}

pub fn parse_env(s: &str) -> Result<EnvKind, String> {
    s.parse()
}

pub fn parse_rule(s: &str) -> Result<RuleKind, String> {
    s.parse()
}
