"""Cost of one numba parallel region under each threading layer, on this machine.

Run: ``python bench/bench_threads.py``. Each layer runs in its own process
(numba fixes the layer at the first parallel launch): 499 empty ``prange``
regions over the machine's threads, median of 9 timings; printed as
microseconds per region, with each layer's ratio to the fastest. dancekit
asks numba for OpenMP first (dancekit/__init__.py) because of this figure.
"""
from __future__ import annotations

import os
import subprocess
import sys

CHILD = r"""
import sys
sys.path.insert(0, sys.argv[1])
import numba, numpy as np
from numba import prange
from timing import median_time

@numba.njit(parallel=True)
def regions(m, x):
    for k in range(m):
        for p in prange(x.shape[0]):
            x[p] += 1.0
    return x

x = np.zeros(numba.get_num_threads())
regions(2, x)
t, _ = median_time(lambda: regions(499, x), 9)
print(numba.threading_layer(), t / 499 * 1e6)
"""


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    results = {}
    for layer in ("omp", "tbb", "workqueue"):
        env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING_LAYER")}
        env["NUMBA_THREADING_LAYER"] = layer
        run = subprocess.run([sys.executable, "-c", CHILD, here], env=env, capture_output=True, text=True)
        if run.returncode != 0:
            print(f"{layer:<10} unavailable ({run.stderr.strip().splitlines()[-1] if run.stderr else '?'})")
            continue
        got, us = run.stdout.split()
        results[layer] = float(us)
    best = min(results.values())
    print(f"{'layer':<10}{'us/region':>12}{'vs fastest':>12}")
    for layer, us in results.items():
        print(f"{layer:<10}{us:>12.2f}{us / best:>11.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
