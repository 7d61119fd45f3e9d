"""What every benchmark here shares: the median of timed runs after a warm-up."""
from __future__ import annotations

import statistics
import time


def median_time(fn, runs: int):
    """``(median seconds, last result)`` of ``runs`` calls of ``fn`` after one warm-up call."""
    out = fn()  # warm-up (compilation, caches)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def best_time(fn, runs: int):
    """``(fastest seconds, last result)`` of ``runs`` calls after one warm-up call.

    For measuring what the machine can do at best (a bound), not what a solver takes.
    """
    out = fn()
    best = float("inf")
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out
