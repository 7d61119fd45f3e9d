"""The threaded DP beside busy processes: does it ever run slower than one thread?

    python bench/bench_load.py [--runs 7] [--n 500] [--w 1000]

A dense random problem (n music segments, w motion segments, float32, the
full scan forced so every step does the same work, and the pruned kernel as
synth runs it) is solved by the cpu solver with one thread
(``DANCEKIT_SOLVER_THREADS=1``), with every thread of numba's pool
(``DANCEKIT_SOLVER_THREADS=<pool>``: the behaviour before the thread count
followed the load) and with ``auto`` (the default: threads only on cores
other processes leave free), quiet and beside one and two busy processes
(``while True: pass``). Each configuration runs in fresh processes (numba
fixes its pool at start): ``--rounds`` rounds, the three configurations
interleaved in a rotating order (the machine's drift falls on all alike),
each child the median of ``--runs`` solves; printed are the medians over the
rounds, and the ratios to the single-threaded time beside the same load.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".cache" / "numba"))

CHILD = r"""
import sys, time, statistics
import numpy as np
from dancekit.plugins import host
from dancekit.solve import Transitions
from dancekit_plugins.solver_cpu import forward_pass_cpu
import dancekit_plugins.solver_cpu as _solver_cpu  # noqa: E402

_solver_cpu.NUMPY_FIRST_SECONDS = 0.0  # time the numba kernels, never the first-solve numpy path
n, w, runs, prune = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
rng = np.random.default_rng(0)
R = rng.random((n, w), dtype=np.float32)
T = Transitions.dense(rng.random((w, w), dtype=np.float32)).weighted(0.6)
forward_pass_cpu(R[0], T, R[1:3], prune=prune)  # compile / load the cache
times = []
for _ in range(runs):
    t = time.perf_counter()
    forward_pass_cpu(R[0], T, R[1:], prune=prune)
    times.append(time.perf_counter() - t)
print(statistics.median(times))
"""


def solve_time(threads: str, n: int, w: int, runs: int, prune: bool) -> float:
    env = dict(os.environ, DANCEKIT_SOLVER_THREADS=threads)
    out = subprocess.run([sys.executable, "-c", CHILD, str(n), str(w), str(runs), "1" if prune else "0"],
                         env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.split()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3, help="solves per child process (median)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds per configuration (median)")
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--w", type=int, default=1000)
    a = ap.parse_args()
    import numba

    pool = str(numba.config.NUMBA_NUM_THREADS)
    print(f"n = {a.n}, w = {a.w}, {os.cpu_count()} CPUs, numba pool {pool} threads, median of {a.runs} solves")
    for busy in (0, 1, 2):
        hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
        try:
            time.sleep(1.0)
            for label, prune in (("full scan", False), ("pruned", True)):
                # the three configurations interleaved, in a rotating order, over --rounds
                # rounds: the machine's drift then falls on all three alike
                got = {"1": [], pool: [], "auto": []}
                order = ["1", pool, "auto"]
                for r in range(a.rounds):
                    for cfg in order[r % 3:] + order[:r % 3]:
                        got[cfg].append(solve_time(cfg, a.n, a.w, a.runs, prune))
                t1, tp, ta = (statistics.median(got[c]) for c in ("1", pool, "auto"))
                print(f"{busy} busy, {label:9}: 1 thread {t1 * 1e3:7.1f} ms | all {pool} threads {tp * 1e3:7.1f} ms "
                      f"({tp / t1:.2f}x) | auto {ta * 1e3:7.1f} ms ({ta / t1:.2f}x)", flush=True)
        finally:
            for h in hogs:
                h.kill()
                h.wait()


if __name__ == "__main__":
    main()
