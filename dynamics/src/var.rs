//! Reverse-mode autodiff over a graph of shared nodes.
//!
//! Every op's backward rule (in [`crate::ops`]) is written with the same differentiable ops, so
//! `grad(.., create_graph = true)` returns gradients that are themselves on the graph and can be
//! differentiated again: second order is backward twice, exact, with nothing silently detached.
//! With `create_graph = false` the backward pass runs with recording off and builds nothing.

use std::cell::Cell;
use std::collections::{HashMap, HashSet};
use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use crate::ops::Op;
use crate::tensor::{Axis, Shape, Tensor};
use crate::Float;

thread_local! {
    static RECORDING: Cell<bool> = const { Cell::new(true) };
}

static NEXT_ID: AtomicU64 = AtomicU64::new(0);

/// Whether ops on this thread record themselves for backward (PyTorch's grad mode).
pub fn is_recording() -> bool {
    RECORDING.with(|r| r.get())
}

/// Turns recording off on this thread until the guard is dropped.
pub fn no_grad() -> NoGradGuard {
    NoGradGuard {
        previous: RECORDING.with(|r| r.replace(false)),
    }
}

/// Restores the previous recording mode when dropped.
pub struct NoGradGuard {
    previous: bool,
}

impl Drop for NoGradGuard {
    fn drop(&mut self) {
        RECORDING.with(|r| r.set(self.previous));
    }
}

/// A value in the graph: a tensor plus, if it depends on a parameter, the op that made it.
pub struct Var<T: Float>(Arc<Node<T>>);

struct Node<T: Float> {
    id: u64,
    value: Tensor<T>,
    requires_grad: bool,
    op: Option<Op<T>>,
}

impl<T: Float> Clone for Var<T> {
    fn clone(&self) -> Self {
        Var(self.0.clone())
    }
}

impl<T: Float> fmt::Debug for Var<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Var#{}{} {:?}",
            self.0.id,
            if self.0.requires_grad { "*" } else { "" },
            self.0.value
        )
    }
}

impl<T: Float> Var<T> {
    fn new(value: Tensor<T>, requires_grad: bool, op: Option<Op<T>>) -> Self {
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        Var(Arc::new(Node {
            id,
            value,
            requires_grad,
            op,
        }))
    }

    /// A leaf that gradients can be taken with respect to (a parameter).
    pub fn param(value: Tensor<T>) -> Self {
        Self::new(value, true, None)
    }

    /// A leaf that is never differentiated (data, masks).
    pub fn constant(value: Tensor<T>) -> Self {
        Self::new(value, false, None)
    }

    pub fn scalar(value: T) -> Self {
        Self::constant(Tensor::scalar(value))
    }

    /// The result of `op`; recorded only if recording is on and an input needs gradients.
    pub(crate) fn from_op(value: Tensor<T>, op: Op<T>) -> Self {
        if is_recording() && op.inputs().iter().any(|v| v.requires_grad()) {
            Self::new(value, true, Some(op))
        } else {
            Self::new(value, false, None)
        }
    }

    pub fn value(&self) -> &Tensor<T> {
        &self.0.value
    }

    pub fn shape(&self) -> Shape {
        self.0.value.shape()
    }

    pub fn id(&self) -> u64 {
        self.0.id
    }

    pub fn requires_grad(&self) -> bool {
        self.0.requires_grad
    }

    /// The single value of a `1 × 1` variable.
    pub fn item(&self) -> T {
        self.0.value.item()
    }

    /// `self + other` for gradient accumulation: added into `self`'s buffer when nothing is being
    /// recorded and nothing else holds it (a variable used at every step of an unrolled LSTM
    /// otherwise costs a new weight-sized buffer per step), else a new sum.
    fn accumulate(mut self, other: &Var<T>) -> Var<T> {
        if !is_recording() {
            if let Some(node) = Arc::get_mut(&mut self.0) {
                if node.op.is_none() && node.value.add_in_place(&other.0.value) {
                    return self;
                }
            }
        }
        self.add(other)
    }

    /// The same value cut off from the graph (stop-gradient).
    pub fn detach(&self) -> Self {
        Self::constant(self.0.value.clone())
    }
}

impl<T: Float> Drop for Node<T> {
    /// Frees long chains (unrolled LSTMs, many inner steps) without deep recursion.
    fn drop(&mut self) {
        let Some(op) = self.op.take() else { return };
        let mut stack = op.into_inputs();
        while let Some(var) = stack.pop() {
            if let Ok(mut node) = Arc::try_unwrap(var.0) {
                if let Some(op) = node.op.take() {
                    stack.extend(op.into_inputs());
                }
            }
        }
    }
}

/// Gradients of the sum of `output`'s elements with respect to each of `wrt`.
///
/// With `create_graph` the gradients are recorded on the graph (differentiate them again for
/// Hessian-vector products and MAML's meta-gradient); without it nothing is recorded and the
/// results are constants. A `wrt` that `output` does not depend on gets zeros.
pub fn grad<T: Float>(output: &Var<T>, wrt: &[Var<T>], create_graph: bool) -> Vec<Var<T>> {
    let _guard = (!create_graph).then(no_grad);
    let wanted: HashSet<u64> = wrt.iter().map(Var::id).collect();
    let mut grads: HashMap<u64, Var<T>> = HashMap::new();
    grads.insert(output.id(), Var::constant(Tensor::ones(output.shape())));
    let order = reverse_topological(output);
    // Only nodes with a path to some `wrt` are differentiated: a branch that leads elsewhere (a
    // vision policy's convolutions under an inner step on its MLP) costs nothing.
    let mut leads: HashSet<u64> = HashSet::new();
    for var in order.iter().rev() {
        let feeds = var
            .0
            .op
            .as_ref()
            .is_some_and(|op| op.inputs().iter().any(|v| leads.contains(&v.id())));
        if feeds || wanted.contains(&var.id()) {
            leads.insert(var.id());
        }
    }
    // Without `create_graph`, a parameter's gradient through several products `a·w` (a weight at
    // every step of an unrolled recurrence) is deferred and taken at the end as one product of
    // the stacked rows, Σ aᵢᵀgᵢ = [a₁; a₂; …]ᵀ[g₁; g₂; …]: one pass over a gradient the size of
    // the weight instead of a product and a sum per use.
    let deferrable: HashSet<u64> = if create_graph {
        HashSet::new()
    } else {
        let mut uses: HashMap<u64, usize> = HashMap::new();
        for var in &order {
            if let Some(Op::MatMul(a, w, false, false)) = &var.0.op {
                if w.0.op.is_none() && wanted.contains(&w.id()) && a.id() != w.id() {
                    *uses.entry(w.id()).or_default() += 1;
                }
            }
        }
        uses.into_iter().filter(|&(_, n)| n > 1).map(|(id, _)| id).collect()
    };
    let mut deferred: HashMap<u64, Products<T>> = HashMap::new();
    for var in order {
        if !leads.contains(&var.id()) {
            continue;
        }
        let g = if wanted.contains(&var.id()) {
            grads.get(&var.id()).cloned()
        } else {
            grads.remove(&var.id())
        };
        let (Some(g), Some(op)) = (g, &var.0.op) else {
            continue;
        };
        let mut defers = None;
        if let Op::MatMul(a, w, false, false) = op {
            if deferrable.contains(&w.id()) && a.id() != w.id() {
                let products = deferred.entry(w.id()).or_default();
                products.lhs.push(a.value().clone());
                products.grads.push(g.value().clone());
                defers = Some(w.id());
            }
        }
        let wants = |input: &Var<T>| leads.contains(&input.id()) && defers != Some(input.id());
        for (input, g_input) in op.backward(&var, &g, &wants) {
            let total = match grads.remove(&input.id()) {
                Some(previous) => previous.accumulate(&g_input),
                None => g_input,
            };
            grads.insert(input.id(), total);
        }
    }
    for (id, products) in deferred {
        let g = Var::constant(products.sum());
        let total = match grads.remove(&id) {
            Some(previous) => previous.accumulate(&g),
            None => g,
        };
        grads.insert(id, total);
    }
    wrt.iter()
        .map(|w| {
            grads
                .get(&w.id())
                .cloned()
                .unwrap_or_else(|| Var::constant(Tensor::zeros(w.shape())))
        })
        .collect()
}

/// A weight's deferred gradient contributions `aᵢᵀ·gᵢ` from products `aᵢ·w` (output gradient `gᵢ`).
struct Products<T: Float> {
    lhs: Vec<Tensor<T>>,
    grads: Vec<Tensor<T>>,
}

impl<T: Float> Default for Products<T> {
    fn default() -> Self {
        Self {
            lhs: Vec::new(),
            grads: Vec::new(),
        }
    }
}

impl<T: Float> Products<T> {
    /// Σ aᵢᵀ·gᵢ as one product of the stacked rows.
    fn sum(&self) -> Tensor<T> {
        let stack = |parts: &[Tensor<T>]| Tensor::concat(&parts.iter().collect::<Vec<_>>(), Axis::Rows);
        stack(&self.lhs).matmul(&stack(&self.grads), true, false)
    }
}

/// The nodes `root` depends on through recorded ops, each before all of its inputs.
fn reverse_topological<T: Float>(root: &Var<T>) -> Vec<Var<T>> {
    let mut order = Vec::new();
    let mut visited = HashSet::new();
    let mut stack = vec![(root.clone(), false)];
    while let Some((var, expanded)) = stack.pop() {
        if expanded {
            order.push(var);
            continue;
        }
        if !var.requires_grad() || !visited.insert(var.id()) {
            continue;
        }
        let inputs: Vec<Var<T>> = match &var.0.op {
            Some(op) => op.inputs().into_iter().filter(|v| v.requires_grad()).cloned().collect(),
            None => Vec::new(),
        };
        stack.push((var, true));
        stack.extend(
            inputs
                .into_iter()
                .filter(|v| !visited.contains(&v.id()))
                .map(|v| (v, false)),
        );
    }
    order.reverse();
    order
}
