"""`limber bench mpc`'s workload in JAX: one random-shooting plan over a delta-state MLP.

N candidate sequences of H actions uniform in [-1, 1] are rolled through s' = s + f(s, a) from a
zero state; each scores the sum of s'[0] − 0.05·|a|²; the plan is the best one's first action.
`--dtype bf16` feeds each layer bf16 inputs and weights and sums in f32, Limber's bf16 arithmetic.
"""

import argparse

import jax
import jax.numpy as jnp

from common import median_seconds, mlp_params, report

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--candidates", type=int, default=2500)
parser.add_argument("--horizon", type=int, default=15)
parser.add_argument("--obs", type=int, default=20)
parser.add_argument("--act", type=int, default=6)
parser.add_argument("--hidden", default="512,512,512")
parser.add_argument("--repeats", type=int, default=10)
parser.add_argument("--dtype", choices=["f32", "bf16"], default="f32")
a = parser.parse_args()
hidden = [int(h) for h in a.hidden.split(",")]
sizes = [a.obs + a.act, *hidden, a.obs]
params = [(jnp.asarray(w), jnp.asarray(b)) for w, b in mlp_params(sizes)]
inputs = jnp.bfloat16 if a.dtype == "bf16" else jnp.float32


def layer(x, w, b):
    return jnp.dot(x.astype(inputs), w.astype(inputs), preferred_element_type=jnp.float32) + b


def next_state(s, act):
    x = jnp.concatenate([s, act], axis=-1)
    for w, b in params[:-1]:
        x = jax.nn.relu(layer(x, w, b))
    return s + layer(x, *params[-1])


@jax.jit
def plan(key):
    sequences = jax.random.uniform(key, (a.horizon, a.candidates, a.act), minval=-1.0, maxval=1.0)

    def step(s, act):
        s = next_state(s, act)
        return s, s[:, 0] - 0.05 * jnp.sum(act * act, axis=-1)

    _, rewards = jax.lax.scan(step, jnp.zeros((a.candidates, a.obs), jnp.float32), sequences)
    return sequences[0, jnp.argmax(rewards.sum(axis=0))]


keys = iter(jax.random.split(jax.random.PRNGKey(0), a.repeats + 1))
seconds = median_seconds(lambda: plan(next(keys)).block_until_ready(), a.repeats)
flop = 2 * a.candidates * a.horizon * sum(i * o for i, o in zip(sizes[:-1], sizes[1:]))
report(peer="jax", dtype=a.dtype, candidates=a.candidates, horizon=a.horizon, hidden=hidden,
       p50_ms=round(seconds * 1e3, 3), gflops=round(flop / seconds / 1e9, 1))
