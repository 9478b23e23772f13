//! Where a result was produced: the CPU (its name and the instruction sets planning uses) and
//! the Limber commit, recorded with every eval rollout and training invocation because a study
//! may move between machines.

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Machine {
    /// The CPU's model name and its widest vector extensions, e.g. "AMD EPYC (avx2)".
    pub cpu: String,
    /// The commit the binary was built at ("+changes": with uncommitted changes).
    pub limber: String,
}

impl Machine {
    /// This machine and this build.
    pub fn this() -> Self {
        Self {
            cpu: cpu(),
            limber: env!("LIMBER_COMMIT").to_string(),
        }
    }
}

/// The CPU's model name and, of AVX2, AVX-512 and AMX, the extensions it has.
fn cpu() -> String {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        info.lines()
            .find(|l| l.split(':').next().is_some_and(|k| k.trim() == name))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_string())
    };
    let name = field("model name").unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let flags = field("flags").unwrap_or_default();
    let has: Vec<&str> = ["avx2", "avx512f", "amx_bf16"]
        .into_iter()
        .filter(|f| flags.split_whitespace().any(|x| x == *f))
        .collect();
    match has.is_empty() {
        true => name,
        false => format!("{name} ({})", has.join(", ")),
    }
}
