//! A batch of episodes and its advantages: generalized advantage estimation (Schulman et al.
//! 2016) over rllab's linear feature baseline (a ridge regression of the returns on the
//! observation, its square and powers of time), fitted per batch.

use crate::policy::GaussianMlp;
use crate::{Env, RlError};
use dynamics::{Tensor, Var};
use rand::Rng;

/// One episode: T observations (each before its action), T actions, T rewards.
#[derive(Clone, Debug, Default)]
pub struct Episode {
    pub obs: Vec<Vec<f64>>,
    pub actions: Vec<Vec<f64>>,
    pub rewards: Vec<f64>,
}

impl Episode {
    pub fn total_reward(&self) -> f64 {
        self.rewards.iter().sum()
    }
}

/// Runs `policy` for at least `steps` environment steps, whole episodes only.
pub fn sample(
    env: &mut impl Env,
    policy: &GaussianMlp,
    params: &[Var<f64>],
    steps: usize,
    rng: &mut impl Rng,
) -> Result<Vec<Episode>, RlError> {
    let horizon = env.horizon();
    if steps < horizon {
        return Err(RlError::ShortBatch { steps, horizon });
    }
    let mut episodes = vec![];
    while episodes.len() * horizon < steps {
        let mut e = Episode::default();
        let mut obs = env.reset()?;
        for _ in 0..horizon {
            let a = policy.act(params, &obs, rng);
            let (next, r) = env.step(&a)?;
            e.obs.push(obs);
            e.actions.push(a);
            e.rewards.push(r);
            obs = next;
        }
        episodes.push(e);
    }
    Ok(episodes)
}

/// `n` episodes of copies of `env` run side by side, one forward pass of the policy per time
/// step for all of them (MAML's batches: 20 or 40 episodes of one task).
pub fn sample_episodes<E: Env + Clone>(
    env: &E,
    n: usize,
    policy: &GaussianMlp,
    params: &[Var<f64>],
    rng: &mut impl Rng,
) -> Result<Vec<Episode>, RlError> {
    let mut envs: Vec<E> = (0..n).map(|i| env.fork(i)).collect();
    let mut obs = envs.iter_mut().map(Env::reset).collect::<Result<Vec<_>, _>>()?;
    let mut episodes = vec![Episode::default(); n];
    for _ in 0..env.horizon() {
        let actions = policy.act_rows(params, &obs, rng);
        for (((env, e), o), a) in envs.iter_mut().zip(&mut episodes).zip(&mut obs).zip(actions) {
            let (next, r) = env.step(&a)?;
            e.obs.push(std::mem::replace(o, next));
            e.actions.push(a);
            e.rewards.push(r);
        }
    }
    Ok(episodes)
}

/// The mean over episodes of the undiscounted return.
pub fn mean_return(episodes: &[Episode]) -> f64 {
    episodes.iter().map(Episode::total_reward).sum::<f64>() / episodes.len() as f64
}

/// rllab's baseline features of step `t` of `horizon`: o, o², t', t'², t'³, 1 (t' = t / 100,
/// as rllab scales it).
fn features(obs: &[f64], t: usize) -> Vec<f64> {
    let s = t as f64 / 100.0;
    let mut f: Vec<f64> = obs.iter().map(|o| o.clamp(-10.0, 10.0)).collect();
    f.extend(obs.iter().map(|o| o.clamp(-10.0, 10.0).powi(2)));
    f.extend([s, s * s, s * s * s, 1.0]);
    f
}

/// The discounted return from each step of `e` on.
pub fn discounted_returns(rewards: &[f64], gamma: f64) -> Vec<f64> {
    let mut out = vec![0.0; rewards.len()];
    let mut acc = 0.0;
    for t in (0..rewards.len()).rev() {
        acc = rewards[t] + gamma * acc;
        out[t] = acc;
    }
    out
}

/// A linear baseline fitted to `episodes`' discounted returns (ridge 1e-5, increased tenfold
/// until the normal equations solve, as rllab does).
#[derive(Clone, Debug)]
pub struct LinearBaseline {
    pub weights: Vec<f64>,
}

impl LinearBaseline {
    pub fn fit(episodes: &[Episode], gamma: f64) -> Self {
        let dim = features(&episodes[0].obs[0], 0).len();
        let mut xtx = vec![0.0; dim * dim];
        let mut xty = vec![0.0; dim];
        for e in episodes {
            for (t, g) in discounted_returns(&e.rewards, gamma).iter().enumerate() {
                let f = features(&e.obs[t], t);
                for i in 0..dim {
                    xty[i] += f[i] * g;
                    for j in 0..dim {
                        xtx[i * dim + j] += f[i] * f[j];
                    }
                }
            }
        }
        let mut reg = 1e-5;
        loop {
            let mut a = xtx.clone();
            (0..dim).for_each(|i| a[i * dim + i] += reg);
            if let Some(weights) = cholesky_solve(&a, &xty, dim) {
                return Self { weights };
            }
            reg *= 10.0;
        }
    }

    pub fn predict(&self, obs: &[f64], t: usize) -> f64 {
        features(obs, t).iter().zip(&self.weights).map(|(f, w)| f * w).sum()
    }
}

/// Solves `a x = b` for a symmetric positive definite `a` (n × n, row-major); `None` if it is not.
pub fn cholesky_solve(a: &[f64], b: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = a[i * n + j] - (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum::<f64>();
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return None;
                }
                l[i * n + i] = s.sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
    let mut y = vec![0.0; n];
    for i in 0..n {
        y[i] = (b[i] - (0..i).map(|k| l[i * n + k] * y[k]).sum::<f64>()) / l[i * n + i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        x[i] = (y[i] - (i + 1..n).map(|k| l[k * n + i] * x[k]).sum::<f64>()) / l[i * n + i];
    }
    Some(x)
}

/// Episodes flattened for a policy step: observations, actions, advantages (normalized to mean
/// 0 and standard deviation 1, as rllab does).
pub struct Samples {
    pub obs: Var<f64>,
    pub actions: Var<f64>,
    pub advantages: Var<f64>,
}

/// GAE(γ, λ) advantages over a baseline fitted to this batch.
pub fn samples(episodes: &[Episode], gamma: f64, lambda: f64) -> Result<Samples, RlError> {
    // A NaN anywhere would reach every advantage through the baseline's fit: name where it is.
    for (episode, e) in episodes.iter().enumerate() {
        for step in 0..e.rewards.len() {
            for (what, ok) in [
                ("reward", e.rewards[step].is_finite()),
                ("observation", e.obs[step].iter().all(|x| x.is_finite())),
                ("action", e.actions[step].iter().all(|x| x.is_finite())),
            ] {
                if !ok {
                    return Err(RlError::NotFinite { what, episode, step });
                }
            }
        }
    }
    let baseline = LinearBaseline::fit(episodes, gamma);
    let (mut obs, mut actions, mut adv) = (vec![], vec![], vec![]);
    for (i, e) in episodes.iter().enumerate() {
        let horizon = e.rewards.len();
        let values: Vec<f64> = (0..horizon).map(|t| baseline.predict(&e.obs[t], t)).collect();
        let mut a = vec![0.0; horizon];
        let mut acc = 0.0;
        for t in (0..horizon).rev() {
            let next = if t + 1 < horizon { values[t + 1] } else { 0.0 };
            acc = e.rewards[t] + gamma * next - values[t] + gamma * lambda * acc;
            if !acc.is_finite() {
                return Err(RlError::NotFinite {
                    what: "advantage",
                    episode: i,
                    step: t,
                });
            }
            a[t] = acc;
        }
        adv.extend(a);
        e.obs.iter().for_each(|o| obs.extend(o));
        e.actions.iter().for_each(|x| actions.extend(x));
    }
    let n = adv.len();
    let mean = adv.iter().sum::<f64>() / n as f64;
    let std = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    let adv: Vec<f64> = adv.iter().map(|a| (a - mean) / (std + 1e-8)).collect();
    let (o, d) = (episodes[0].obs[0].len(), episodes[0].actions[0].len());
    Ok(Samples {
        obs: Var::constant(Tensor::from_vec(obs, (n, o))),
        actions: Var::constant(Tensor::from_vec(actions, (n, d))),
        advantages: Var::constant(Tensor::from_vec(adv, (n, 1))),
    })
}
