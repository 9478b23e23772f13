//! A learner as a safetensors checkpoint: parameters, Adam moments (and ψ's), normalizers,
//! architecture, rule and the run's config, so a run resumes exactly and tools can open it.

use super::{describe, Architecture, Learner, LearnerError, Net};
use crate::config::{Config, RuleConfig, RuleKind};
use dynamics::checkpoint::{Checkpoint, CheckpointError};
use dynamics::{Params, Tensor};
use std::path::Path;

impl Learner {
    /// Writes the checkpoint (atomically): parameters, Adam moments, normalizers, architecture,
    /// rule, the run's config and `extra` metadata.
    pub fn save(&self, path: &Path, cfg: &Config, extra: &[(&str, serde_json::Value)]) -> Result<(), CheckpointError> {
        let named = Params::new(
            self.params
                .names
                .iter()
                .map(|n| format!("model/{n}"))
                .zip(self.params.values())
                .collect(),
        );
        let psi: Vec<(String, Tensor<f32>)> = match &self.psi {
            Some((psi, _)) => psi
                .names
                .iter()
                .zip(psi.values())
                .map(|(n, v)| (format!("psi/{n}"), v))
                .collect(),
            None => vec![],
        };
        let mut ck = Checkpoint::new(&named)
            .with_adam("adam", &self.adam, &self.params)
            .with_tensors(psi)
            .with_meta("architecture", &self.arch)
            .with_meta("norms", &self.norms)
            .with_meta("rule", &self.rule)
            .with_meta("config", cfg);
        ck = match &self.psi {
            Some((psi, adam)) => ck.with_adam("adam_psi", adam, psi),
            None => ck.with_meta("adam_psi_t", &0u64),
        };
        for (k, v) in extra {
            ck = ck.with_meta(k, v);
        }
        ck.save(path)
    }

    /// Loads a checkpoint, refusing one for another env or architecture with a message naming
    /// the mismatch (or the tensor whose shape differs).
    pub fn load(path: &Path, expect: Option<&Architecture>) -> Result<(Self, Checkpoint<f32>), LearnerError> {
        let ck = Checkpoint::<f32>::load(path)?;
        let arch: Architecture = ck.meta("architecture")?;
        if let Some(e) = expect {
            if e != &arch {
                return Err(LearnerError::Mismatch {
                    path: path.display().to_string(),
                    expected: describe(e),
                    found: describe(&arch),
                });
            }
        }
        let net = Net::new(&arch);
        let params = ck.params(&net.param_shapes(), "model/")?;
        let lr = ck.meta::<Config>("config")?.train.lr;
        let adam = ck.adam("adam", lr, &params)?;
        let rule: RuleConfig = ck.meta("rule")?;
        let psi = if rule.kind == RuleKind::Gbac && rule.learn_step_sizes {
            let psi = ck.params(&net.param_shapes(), "psi/")?;
            let adam = ck.adam("adam_psi", lr, &psi)?;
            Some((psi, adam))
        } else {
            None
        };
        let learner = Self {
            psi,
            norms: ck.meta("norms")?,
            rule,
            net,
            params,
            adam,
            arch,
        };
        Ok((learner, ck))
    }
}
