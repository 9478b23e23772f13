"""`limber bench meta-grad`'s workload in JAX: one GBAC meta-gradient over a meta-batch of tasks.

Each task adapts θ by one gradient step of size α on its M past transitions (φ = θ − α∇L_past(θ))
and is scored on its K future ones (L_future(φ)); the meta-gradient is the gradient of the mean
over tasks with respect to θ, exact second order unless `--order 1` stops the inner gradient.
"""

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from common import median_seconds, mlp_params, report

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--tasks", type=int, default=32)
parser.add_argument("--m", type=int, default=32)
parser.add_argument("--k", type=int, default=32)
parser.add_argument("--obs", type=int, default=20)
parser.add_argument("--act", type=int, default=6)
parser.add_argument("--hidden", default="512,512,512")
parser.add_argument("--alpha", type=float, default=0.01)
parser.add_argument("--order", type=int, choices=[1, 2], default=2)
parser.add_argument("--repeats", type=int, default=10)
a = parser.parse_args()
hidden = [int(h) for h in a.hidden.split(",")]
theta = [(jnp.asarray(w), jnp.asarray(b)) for w, b in mlp_params([a.obs + a.act, *hidden, a.obs])]


def predict(params, x):
    for w, b in params[:-1]:
        x = jax.nn.relu(x @ w + b)
    w, b = params[-1]
    return x @ w + b


def loss(params, x, y):
    return jnp.mean((predict(params, x) - y) ** 2)


def post_update_loss(params, past_x, past_y, future_x, future_y):
    inner = jax.grad(loss)(params, past_x, past_y)
    if a.order == 1:
        inner = jax.lax.stop_gradient(inner)
    phi = jax.tree_util.tree_map(lambda p, g: p - a.alpha * g, params, inner)
    return loss(phi, future_x, future_y)


@jax.jit
def meta_gradient(params, *batch):
    tasks = jax.vmap(post_update_loss, in_axes=(None, 0, 0, 0, 0))
    return jax.grad(lambda p: jnp.mean(tasks(p, *batch)))(params)


rng = np.random.default_rng(1)
shapes = [(a.tasks, a.m, a.obs + a.act), (a.tasks, a.m, a.obs), (a.tasks, a.k, a.obs + a.act), (a.tasks, a.k, a.obs)]
batch = [jnp.asarray(rng.standard_normal(s).astype(np.float32)) for s in shapes]
seconds = median_seconds(lambda: jax.block_until_ready(meta_gradient(theta, *batch)), a.repeats)
report(peer="jax", tasks=a.tasks, m=a.m, k=a.k, hidden=hidden, order=a.order, p50_ms=round(seconds * 1e3, 3))
