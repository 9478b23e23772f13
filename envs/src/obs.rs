//! Observation layouts: each entry a named source (a joint position or velocity, a centre of
//! mass, an orientation entry), read from the simulation by MuJoCo names.

use crate::kind::{EnvKind, ANT_HINGES, ARM_JOINTS, CHEETAH_ACTUATORS};
use crate::mujoco::{MujocoError, Obj, Physics, Sim};

/// Where one observation entry comes from.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Source {
    Qpos(usize),
    Qvel(usize),
    /// Subtree centre of mass of a body, one axis.
    Com(usize, usize),
    /// Difference of two bodies' centres of mass, one axis.
    ComDiff(usize, usize, usize),
    /// Entry k of a body's orientation matrix.
    Xmat(usize, usize),
}

/// An observation layout: a source and a name per index.
#[derive(Clone, Debug)]
pub(crate) struct ObsSpec {
    sources: Vec<Source>,
    pub(crate) names: Vec<String>,
}

impl ObsSpec {
    fn push(&mut self, source: Source, name: String) {
        self.sources.push(source);
        self.names.push(name);
    }

    fn joints(&mut self, sim: &Sim, joints: &[&str], qpos: bool, skip_x: bool) -> Result<(), MujocoError> {
        const FREE_Q: [&str; 7] = ["x", "y", "z", "qw", "qx", "qy", "qz"];
        const FREE_V: [&str; 6] = ["vx", "vy", "vz", "wx", "wy", "wz"];
        for &j in joints {
            let (qa, va, nq, nv) = sim.joint_span(sim.id(Obj::Joint, j)?);
            let (adr, n) = if qpos { (qa, nq) } else { (va, nv) };
            for k in 0..n {
                let suffix = match n {
                    7 => format!(":{}", FREE_Q[k]),
                    6 => format!(":{}", FREE_V[k]),
                    _ => String::new(),
                };
                if skip_x && j == "rootx" && qpos {
                    continue;
                }
                let (kind, src) = if qpos {
                    ("qpos", Source::Qpos(adr + k))
                } else {
                    ("qvel", Source::Qvel(adr + k))
                };
                self.push(src, format!("{kind}:{j}{suffix}"));
            }
        }
        Ok(())
    }

    fn com(&mut self, body: usize, label: &str) {
        for (axis, a) in ["x", "y", "z"].iter().enumerate() {
            self.push(Source::Com(body, axis), format!("com:{label}:{a}"));
        }
    }

    pub(crate) fn build(kind: EnvKind, sim: &Sim) -> Result<Self, MujocoError> {
        let mut spec = ObsSpec {
            sources: vec![],
            names: vec![],
        };
        match kind {
            k if k.is_cheetah() => {
                // qpos[1:] (root x dropped) ++ qvel ++ torso subtree COM: 20-D.
                let joints = ["rootx", "rootz", "rooty"]
                    .into_iter()
                    .chain(CHEETAH_ACTUATORS)
                    .collect::<Vec<_>>();
                spec.joints(sim, &joints, true, true)?;
                spec.joints(sim, &joints, false, false)?;
                spec.com(sim.id(Obj::Body, "torso")?, "torso");
            }
            EnvKind::Ant => {
                // qpos (15) ++ qvel (14) ++ torso orientation (9) ++ torso subtree COM (3): 41-D.
                let joints = ["root"].into_iter().chain(ANT_HINGES).collect::<Vec<_>>();
                spec.joints(sim, &joints, true, false)?;
                spec.joints(sim, &joints, false, false)?;
                let torso = sim.id(Obj::Body, "torso")?;
                for k in 0..9 {
                    spec.push(Source::Xmat(torso, k), format!("xmat:torso:{}{}", k / 3, k % 3));
                }
                spec.com(torso, "torso");
            }
            _ => {
                // qpos (7 arm + 3 target) ++ qvel (10) ++ COM(object) − COM(target): 23-D.
                let joints = ARM_JOINTS
                    .iter()
                    .map(|j| format!("{j}_joint"))
                    .chain(["target_x", "target_y", "target_z"].map(String::from))
                    .collect::<Vec<_>>();
                let joints: Vec<&str> = joints.iter().map(String::as_str).collect();
                spec.joints(sim, &joints, true, false)?;
                spec.joints(sim, &joints, false, false)?;
                let (object, target) = (sim.id(Obj::Body, "object")?, sim.id(Obj::Body, "target")?);
                for (axis, a) in ["x", "y", "z"].iter().enumerate() {
                    spec.push(
                        Source::ComDiff(object, target, axis),
                        format!("object_minus_target:{a}"),
                    );
                }
            }
        }
        Ok(spec)
    }

    pub(crate) fn len(&self) -> usize {
        self.sources.len()
    }

    pub(crate) fn fill(&self, p: &impl Physics, out: &mut [f64]) {
        for (o, s) in out.iter_mut().zip(&self.sources) {
            *o = match *s {
                Source::Qpos(i) => p.qpos()[i],
                Source::Qvel(i) => p.qvel()[i],
                Source::Com(b, a) => p.subtree_com(b)[a],
                Source::ComDiff(b, c, a) => p.subtree_com(b)[a] - p.subtree_com(c)[a],
                Source::Xmat(b, k) => p.xmat(b)[k],
            };
        }
    }
}
