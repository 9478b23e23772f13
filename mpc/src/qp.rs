//! QP refinement of a sampling planner's best sequence (Clarabel). The model is linearized along
//! the sequence (its Jacobians, or central differences), the reward is expanded to second order
//! (its concave part, so the problem is convex), and a box-constrained QP on the action deltas,
//! inside a trust region and the action bounds, proposes a better sequence. The proposal is kept
//! only if the model's predicted return improves; otherwise the trust region is halved and the QP
//! re-solved with updated bounds (Clarabel settings: verbose off, presolve off, so data updates
//! are allowed). Meant for MLP models: recurrent state is not linearized.

use crate::rollout::Evaluator;
use crate::{BatchDynamics, BatchReward, Plan, Planner};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

#[derive(Clone, Debug)]
pub struct QpConfig {
    /// Largest change of any action entry in one refinement.
    pub trust_region: f32,
    /// Added to the QP's Hessian diagonal (a proximal term that keeps steps small where the
    /// reward is flat).
    pub regularization: f64,
    /// Re-solves with a halved trust region when a proposal does not improve.
    pub retries: usize,
    /// Step of the central differences.
    pub eps: f32,
}

impl Default for QpConfig {
    fn default() -> Self {
        Self {
            trust_region: 0.2,
            regularization: 1e-2,
            retries: 2,
            eps: 1e-2,
        }
    }
}

/// A planner whose plans are refined by a QP.
pub struct Refined<P, W> {
    pub inner: P,
    pub config: QpConfig,
    ws: Option<W>,
    eval: Evaluator<W>,
    solver: Option<DefaultSolver<f64>>,
    seq: Vec<f32>,
    cand: Vec<f32>,
    ret: [f32; 1],
    /// Whether the last plan's QP proposal was accepted.
    pub accepted: bool,
}

impl<P, W: Send> Refined<P, W> {
    pub fn new(inner: P, config: QpConfig) -> Self {
        Self {
            inner,
            config,
            ws: None,
            eval: Evaluator::new(1),
            solver: None,
            seq: vec![],
            cand: vec![],
            ret: [0.0],
            accepted: false,
        }
    }
}

/// The QP's data for one sequence: ½δuᵀPδu + qᵀδu, as dense f64.
struct Expansion {
    p: Vec<f64>,
    q: Vec<f64>,
}

fn jacobians<D: BatchDynamics>(
    model: &D,
    ws: &mut D::Workspace,
    (x, u): (&[f32], &[f32]),
    eps: f32,
    (ja, jb): (&mut [f32], &mut [f32]),
) {
    if model.jacobians(ws, x, u, ja, jb) {
        return;
    }
    let (s, a) = (x.len(), u.len());
    let rows = 2 * (s + a);
    let (mut xs, mut us, mut out) = (vec![0.0; rows * s], vec![0.0; rows * a], vec![0.0; rows * s]);
    for r in 0..rows {
        xs[r * s..(r + 1) * s].copy_from_slice(x);
        us[r * a..(r + 1) * a].copy_from_slice(u);
        let (k, sign) = (r / 2, if r % 2 == 0 { eps } else { -eps });
        if k < s {
            xs[r * s + k] += sign;
        } else {
            us[r * a + k - s] += sign;
        }
    }
    model.predict(ws, &xs, &us, &mut out);
    for k in 0..s + a {
        for i in 0..s {
            let d = (out[2 * k * s + i] - out[(2 * k + 1) * s + i]) / (2.0 * eps);
            if k < s {
                ja[i * s + k] = d;
            } else {
                jb[i * a + k - s] = d;
            }
        }
    }
}

/// Gradient and diagonal second derivatives of r(x, u, x′) in each of its 2S + A inputs.
fn reward_derivatives<R: BatchReward>(
    reward: &R,
    (x, u, xn): (&[f32], &[f32], &[f32]),
    eps: f32,
) -> (Vec<f64>, Vec<f64>) {
    let (s, a) = (x.len(), u.len());
    let d = 2 * s + a;
    let rows = 1 + 2 * d;
    let (mut xs, mut us, mut ns, mut out) = (
        vec![0.0; rows * s],
        vec![0.0; rows * a],
        vec![0.0; rows * s],
        vec![0.0; rows],
    );
    for r in 0..rows {
        xs[r * s..(r + 1) * s].copy_from_slice(x);
        us[r * a..(r + 1) * a].copy_from_slice(u);
        ns[r * s..(r + 1) * s].copy_from_slice(xn);
        if r == 0 {
            continue;
        }
        let (k, sign) = ((r - 1) / 2, if r % 2 == 1 { eps } else { -eps });
        match k {
            k if k < s => xs[r * s + k] += sign,
            k if k < s + a => us[r * a + k - s] += sign,
            k => ns[r * s + k - s - a] += sign,
        }
    }
    reward.reward(&xs, &us, &ns, &mut out);
    let e = eps as f64;
    let g = (0..d)
        .map(|k| (out[1 + 2 * k] as f64 - out[2 + 2 * k] as f64) / (2.0 * e))
        .collect();
    let h = (0..d)
        .map(|k| (out[1 + 2 * k] as f64 - 2.0 * out[0] as f64 + out[2 + 2 * k] as f64) / (e * e))
        .collect();
    (g, h)
}

/// A reward input whose derivative in δu is `v`, with reward gradient `gk` and curvature `hk`,
/// adds gk·v to the gradient and min(hk, 0)·v vᵀ (the concave part) to the Hessian.
fn add_term(g: &mut [f64], hess: &mut [f64], v: &[f64], gk: f64, hk: f64) {
    let (n, hk) = (v.len(), hk.min(0.0));
    for (g, &vc) in g.iter_mut().zip(v) {
        *g += gk * vc;
    }
    if hk != 0.0 {
        for (r, &vr) in v.iter().enumerate().filter(|(_, &vr)| vr != 0.0) {
            for (h, &vc) in hess[r * n..(r + 1) * n].iter_mut().zip(v) {
                *h += hk * vr * vc;
            }
        }
    }
}

/// The return's expansion in δu: δx_{t+1} = A_t δx_t + B_t δu_t linearizes the model; the reward
/// contributes its gradient and the concave part of its diagonal curvature (Gauss–Newton style).
fn expand<D: BatchDynamics, R: BatchReward>(
    model: &D,
    ws: &mut D::Workspace,
    reward: &R,
    state: &[f32],
    seq: &[f32],
    config: &QpConfig,
) -> Expansion {
    let (s, a) = (model.state_dim(), model.action_dim());
    let h = seq.len() / a;
    let n = h * a;
    let (mut ja, mut jb) = (vec![0.0f32; s * s], vec![0.0f32; s * a]);
    // m: ∂x_t/∂U (S × n), starting at zero for the known current state.
    let mut m = vec![0.0f64; s * n];
    let mut m_next = vec![0.0f64; s * n];
    let (mut g, mut hess) = (vec![0.0f64; n], vec![0.0f64; n * n]);
    let mut x = state.to_vec();
    let mut xn = vec![0.0f32; s];
    model.begin(ws);
    for t in 0..h {
        let u = &seq[t * a..(t + 1) * a];
        model.predict(ws, &x, u, &mut xn);
        jacobians(model, ws, (&x, u), config.eps, (&mut ja, &mut jb));
        // m_next = A m + B E_t
        for i in 0..s {
            for c in 0..n {
                m_next[i * n + c] = (0..s).map(|k| ja[i * s + k] as f64 * m[k * n + c]).sum();
            }
            for j in 0..a {
                m_next[i * n + t * a + j] += jb[i * a + j] as f64;
            }
        }
        let (gr, hr) = reward_derivatives(reward, (&x, u, &xn), config.eps);
        // Terms in x_t (rows of m), u_t (unit rows) and x_{t+1} (rows of m_next).
        for (i, row) in m.chunks_exact(n).enumerate() {
            add_term(&mut g, &mut hess, row, gr[i], hr[i]);
        }
        for j in 0..a {
            let col = t * a + j;
            g[col] += gr[s + j];
            hess[col * n + col] += hr[s + j].min(0.0);
        }
        for (i, row) in m_next.chunks_exact(n).enumerate() {
            add_term(&mut g, &mut hess, row, gr[s + a + i], hr[s + a + i]);
        }
        std::mem::swap(&mut m, &mut m_next);
        std::mem::swap(&mut x, &mut xn);
    }
    // Minimize −(gᵀδu + ½δuᵀHδu) + ½λ‖δu‖².
    let p = (0..n * n)
        .map(|k| -hess[k] + if k / n == k % n { config.regularization } else { 0.0 })
        .collect();
    Expansion {
        p,
        q: g.iter().map(|v| -v).collect(),
    }
}

/// The upper triangle of a dense n × n matrix as CSC.
fn upper_csc(dense: &[f64], n: usize) -> CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
    for c in 0..n {
        for r in 0..=c {
            rowval.push(r);
            nzval.push(dense[r * n + c]);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

/// Box bounds on δu: within the trust region and keeping u + δu in [-1, 1], as `[I; −I] δu ≤ b`.
fn bounds(seq: &[f32], radius: f32) -> Vec<f64> {
    let upper = seq.iter().map(|&u| (radius.min(1.0 - u)).max(0.0) as f64);
    let lower = seq.iter().map(|&u| ((-radius).max(-1.0 - u)).min(0.0) as f64);
    upper.chain(lower.map(|l| -l)).collect()
}

impl<P, D: BatchDynamics, R: BatchReward> Planner<D, R> for Refined<P, D::Workspace>
where
    P: Planner<D, R>,
{
    fn plan(&mut self, model: &D, reward: &R, state: &[f32]) -> Plan<'_> {
        let (s, a) = (model.state_dim(), model.action_dim());
        let p = self.inner.plan(model, reward, state);
        let (base, dropped, evaluated) = (p.predicted_return, p.dropped, p.evaluated);
        self.seq.clear();
        self.seq.extend_from_slice(p.sequence);
        self.accepted = false;
        let (mut best, mut proposals) = (base, 0);
        if base.is_finite() {
            let ws = self.ws.get_or_insert_with(|| model.workspace(2 * (s + a)));
            let e = expand(model, ws, reward, state, &self.seq, &self.config);
            let n = self.seq.len();
            let mut radius = self.config.trust_region;
            let b = bounds(&self.seq, radius);
            let solver = match &mut self.solver {
                Some(solver) if solver.variables.x.len() == n => {
                    let _ = solver.update_P(&upper_csc(&e.p, n).nzval);
                    let _ = solver.update_q(&e.q);
                    let _ = solver.update_b(&b);
                    solver
                }
                slot => {
                    let settings = DefaultSettingsBuilder::default()
                        .verbose(false)
                        .presolve_enable(false)
                        .max_iter(50)
                        .build()
                        .expect("valid settings");
                    // [I; −I]: column c holds +1 in row c and −1 in row n + c.
                    let constraints = CscMatrix::new(
                        2 * n,
                        n,
                        (0..=n).map(|c| 2 * c).collect(),
                        (0..n).flat_map(|c| [c, n + c]).collect(),
                        (0..n).flat_map(|_| [1.0, -1.0]).collect(),
                    );
                    let cones = [SupportedConeT::NonnegativeConeT(2 * n)];
                    let solver = DefaultSolver::new(&upper_csc(&e.p, n), &e.q, &constraints, &b, &cones, settings)
                        .expect("a well-formed QP");
                    slot.insert(solver)
                }
            };
            for attempt in 0..=self.config.retries {
                if attempt > 0 {
                    radius /= 2.0;
                    let _ = solver.update_b(&bounds(&self.seq, radius));
                }
                solver.solve();
                if !matches!(
                    solver.solution.status,
                    SolverStatus::Solved | SolverStatus::AlmostSolved
                ) {
                    continue;
                }
                self.cand.clear();
                self.cand.extend(
                    self.seq
                        .iter()
                        .zip(&solver.solution.x)
                        .map(|(&u, &d)| (u + d as f32).clamp(-1.0, 1.0)),
                );
                self.eval
                    .evaluate(model, reward, state, &self.cand, n / a, &mut self.ret);
                proposals += 1;
                if self.ret[0] > best {
                    best = self.ret[0];
                    std::mem::swap(&mut self.seq, &mut self.cand);
                    self.accepted = true;
                    break;
                }
            }
        }
        Plan {
            action: &self.seq[..a],
            sequence: &self.seq,
            predicted_return: best,
            dropped,
            evaluated: evaluated + proposals,
        }
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    fn budget(&self) -> usize {
        self.inner.budget()
    }
}
