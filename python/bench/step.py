"""The Python env wrapper's cost per step at batch size 1, beside Gymnasium's own HalfCheetah-v5.

    .mujoco/venv/bin/python python/bench/step.py [--steps 20000] [--repeats 5]

Every env steps the same seeded random actions from ``reset(seed=0)``. Prints one JSON line: steps
per second of the Rust env stepped in Rust (``Env.bench_steps``, the baseline), of ``limber.make("cheetah")`` stepped from Python, of the same env through
``gymnasium.make`` (with Gymnasium's checker and order wrappers), and of Gymnasium's
``HalfCheetah-v5`` (MuJoCo's Python bindings), each the best of the repeats; and the wrapper's
overhead over the Rust env (the bar: at most 15%).
"""

import argparse
import json
import time

import gymnasium
import numpy as np

import limber


def loop(env, actions):
    env.reset(seed=0)
    clock = time.perf_counter()
    for a in actions:
        env.step(a)
    return time.perf_counter() - clock


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    n = a.steps
    rng = np.random.default_rng(0)
    actions = list(rng.uniform(-1, 1, (n, 6)))
    # Episodes end after 1000 steps; stepping on is allowed (nothing terminates) and keeps the
    # loop free of resets, as in the Rust baseline.
    rust = limber.Env("cheetah")
    wrapper = limber.make("cheetah")
    registered = gymnasium.make("limber/HalfCheetah-v0", disable_env_checker=True)
    registered_checked = gymnasium.make("limber/HalfCheetah-v0")
    v5 = gymnasium.make("HalfCheetah-v5", disable_env_checker=True).unwrapped
    acts32 = [x.astype(np.float32) for x in actions]
    best = {
        "rust": min(rust.bench_steps(np.array(actions), 0) for _ in range(a.repeats)),
        "limber.make": min(loop(wrapper, actions) for _ in range(a.repeats)),
        "gymnasium.make": min(loop(registered, actions) for _ in range(a.repeats)),
        "gymnasium.make (checked)": min(loop(registered_checked, actions) for _ in range(a.repeats)),
        "HalfCheetah-v5": min(loop(v5, acts32) for _ in range(a.repeats)),
    }
    sps = {k: round(n / v) for k, v in best.items()}
    overhead = best["limber.make"] / best["rust"] - 1
    print(json.dumps({"steps": n, "steps_per_second": sps, "wrapper_overhead": round(overhead, 4)}))


if __name__ == "__main__":
    main()
