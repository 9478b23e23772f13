"""What the peers share: the MLP of Limber's bench workloads (ReLU hidden layers, a linear head,
weights N(0, 1/fan_in), zero biases, from one seed) and a timing loop that reports the median."""

import json
import time

import numpy as np


def mlp_params(sizes, seed=0):
    """[(w, b)] for the layer sizes [inputs, hidden…, outputs], as float32 NumPy arrays."""
    rng = np.random.default_rng(seed)
    return [
        ((rng.standard_normal((i, o)) / np.sqrt(i)).astype(np.float32), np.zeros(o, np.float32))
        for i, o in zip(sizes[:-1], sizes[1:])
    ]


def median_seconds(call, repeats, warmup=1):
    """The median wall time of `call()` over `repeats` calls, after `warmup` untimed ones."""
    for _ in range(warmup):
        call()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def report(**fields):
    """One JSON line, as `limber bench` prints."""
    print(json.dumps(fields))
