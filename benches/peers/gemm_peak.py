"""The machine's practical f32 GEMM ceiling: NumPy's BLAS (OpenBLAS in the wheel) on a planning
layer's shape, (2500 × 512) · (512 × 512), all cores; the GFLOP/s `limber bench` rates against."""

import numpy as np

from common import median_seconds, report

rng = np.random.default_rng(0)
x = rng.random((2500, 512), dtype=np.float32)
w = rng.random((512, 512), dtype=np.float32)
seconds = median_seconds(lambda: x @ w, repeats=50, warmup=5)
report(peer="numpy-openblas", gflops=round(2 * 2500 * 512 * 512 / seconds / 1e9, 1))
