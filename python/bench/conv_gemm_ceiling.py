"""OpenBLAS (through numpy, all cores) on exactly the GEMMs of `limber bench conv`: the ceiling the
conv2d speed bar is measured against on the MIL shapes.

    .mujoco/venv/bin/python python/bench/conv_gemm_ceiling.py [--images 100]

For each of the three 3 x 3 x 30 stride-2 convolutions of 80 x 64 RGB images (im2col rows x patch
x filters: 1280N x 27 x 30, 320N x 270 x 30, 80N x 270 x 30) it times the forward product and the
two backward ones (filters, inputs), as `limber bench conv` counts them, and prints one JSON line
with their GFLOP/s. (A GEMM-peak script that times one large square-ish GEMM measures the other ceiling.)
"""

import argparse
import json
import time

import numpy as np


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--images", type=int, default=100)
    n_img = p.parse_args().images
    rng = np.random.default_rng(0)
    mats, flops = [], 0
    for m, k, n in [(1280 * n_img, 27, 30), (320 * n_img, 270, 30), (80 * n_img, 270, 30)]:
        a = rng.random((m, k), dtype=np.float32)
        w = rng.random((k, n), dtype=np.float32)
        g = rng.random((m, n), dtype=np.float32)
        mats.append((a, w, g))
        flops += 3 * 2 * m * k * n

    def run():
        for a, w, g in mats:
            a @ w, a.T @ g, g @ w.T

    for _ in range(3):
        run()
    times = []
    for _ in range(30):
        t = time.perf_counter()
        run()
        times.append(time.perf_counter() - t)
    gflops = flops / float(np.median(times)) / 1e9
    print(json.dumps({"peer": "numpy-openblas", "images": n_img, "gflops": round(gflops, 1)}))


if __name__ == "__main__":
    main()
