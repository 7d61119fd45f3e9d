"""Benchmark of the choreography DP solvers against librosa.sequence.viterbi.

Run: ``python bench/bench_dp.py`` (a few minutes; set NUMBA_CACHE_DIR).

(a) n = 500 music segments, w = 1000 motion segments, dense float32: every
    solver and librosa's Viterbi on the equivalent maximisation problem, same
    path asserted; time (median of >= 5 runs), ratio to Viterbi, and the best
    solver against a bound measured on this machine in the same run.
(b) scaling in w (n = 100) and in n (w = 250).
(c) with ``--pack PACK --music FILE``: the problem ``dancekit synth`` solves for
    that song and pack (its score matrix and the pack's dense costs, no
    division segments), every solver and Viterbi, same path asserted, and how
    much the cpu kernel pruned.

The equivalent Viterbi problem. librosa maximises
``log p_init[s_0] + sum_t log prob[s_t, t] + sum_t log trans[s_{t-1}, s_t]`` and
requires ``prob`` in [0, 1] and ``trans`` row-stochastic (it checks both).
With ``A = exp(-lam T)``, ``z_a = log sum_b A[a, b]`` and ``trans = A / e^z``,
``log trans[a, b] = -lam T[a, b] - z_a``; the ``-z_a`` depends only on the
source, so it is folded back into the emission of the previous step:
``log prob[t, a] = -R[t, a] + z_a`` for ``t < n-1`` (``-R`` at the last step),
shifted by its per-step maximum (a constant per step, which changes no argmax)
so ``prob <= 1``; ``p_init`` uniform. Then librosa's objective is ``-F(u)`` plus
a constant, and its argmax path is our argmin path.

The bounds. A DP step that scans the whole ``(w, w)`` cost matrix reads it
and does ``w^2`` add-compare operations, so a full-scan solver takes at least
``max(n * bytes(T) / read_bandwidth, n * w^2 / min_plus_rate)``, with
read_bandwidth measured by a numba kernel that streams the same tiled matrix
(one vector ``max`` per element, no index tracking) over all cores, and
min_plus_rate by a min-plus kernel on an L1-resident block (no memory limit),
each the fastest of 15 runs, probed in two sessions (before and after the
solvers' timing) and the faster of the two kept, so the bound is not inflated
by a slow moment. The bound is never taken from the kernel it bounds: if the
full scan beats it, the run says so and prints a ratio below 1.
The cpu solver prunes (see ``dancekit_plugins.solver_cpu``): it relaxes only
the seed rows and the (source, block) pairs that can reach a block's minimum,
``P`` pairs of ``CHUNK`` targets in all, counted by the kernel in the same run.
Its bound is the same formula for that work, ``max(P * CHUNK * 4 bytes /
read_bandwidth, P * CHUNK / min_plus_rate)``; ``cpu full scan`` (pruning off,
same result) is held against the full-scan bound.
"""
from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".cache" / "numba"))

import numba  # noqa: E402
import numpy as np  # noqa: E402
from numba import prange  # noqa: E402

import librosa  # noqa: E402
from dancekit.errors import DancekitError  # noqa: E402
from dancekit.plugins import host  # noqa: E402
from dancekit.solve import Transitions, solve  # noqa: E402
from dancekit_plugins.solver_cpu import CHUNK, CpuSolver, dense_tiles, forward_pass_cpu  # noqa: E402
import dancekit_plugins.solver_cpu as _solver_cpu  # noqa: E402

_solver_cpu.NUMPY_FIRST_SECONDS = 0.0  # time the numba kernels, never the first-solve numpy path
from timing import best_time, median_time  # bench/timing.py (this folder is on sys.path)

LAM = 0.6
REPEATS = 5


def problem(n, w, seed=0):
    rng = np.random.default_rng(seed)
    return rng.random((n, w), dtype=np.float32), rng.random((w, w), dtype=np.float32)


def viterbi_inputs(R, T, lam=LAM):
    """``prob (w, n)`` and ``transition (w, w)`` whose Viterbi path is our optimum."""
    L = lam * T.astype(np.float64)
    A = np.exp(-(L - L.min(axis=1, keepdims=True)))
    z = np.log(A.sum(axis=1)) - L.min(axis=1)
    trans = A / A.sum(axis=1, keepdims=True)
    lp = -R.astype(np.float64)
    lp[:-1] += z
    lp -= lp.max(axis=1, keepdims=True)
    return np.exp(lp).T.copy(), trans


@numba.njit(parallel=True, fastmath=False, cache=True)
def _stream_read(tiles, passes, nth):
    """Each of ``nth`` tasks reads its share of the tiles ``passes`` times (per-lane max).

    The passes run inside the task (no barrier between them), so this is a
    lower bound on the time to read T once per DP step.
    """
    nch, w, ch = tiles.shape
    out = np.zeros((nth, ch), np.float32)
    for t in prange(nth):
        acc = out[t]
        for _ in range(passes):
            for c in range(t * nch // nth, (t + 1) * nch // nth):
                tile = tiles[c]
                for a in range(w):
                    r = tile[a]
                    for i in range(ch):
                        v = r[i]
                        acc[i] = v if v > acc[i] else acc[i]
    return out


@numba.njit(parallel=True, fastmath=False, cache=True)
def _min_plus_l1(block, h, passes, nch):
    """``passes * nch * rows * CH`` min-plus ops on one small block per task."""
    rows, ch = block.shape
    out = np.full((nch, ch), np.float32(np.inf))
    for c in prange(nch):
        acc = out[c]
        for _ in range(passes):
            for a in range(rows):
                x = h[a]
                r = block[a]
                for i in range(ch):
                    v = x + r[i]
                    acc[i] = v if v < acc[i] else acc[i]
    return out


class FullScanSolver(CpuSolver):
    """The cpu solver with pruning off: every dense step scans the whole matrix."""

    name = "cpu full scan"
    forward_pass = staticmethod(functools.partial(forward_pass_cpu, prune=False))


def pruned_work(R, T):
    """(source, block) pairs the cpu solver relaxes (seeds included) in the one-way pass, and stats."""
    stats = np.zeros(4, np.int64)
    forward_pass_cpu(R[0], Transitions.dense(T).weighted(LAM), np.ascontiguousarray(R[1:]), stats)
    return int(stats[2] + stats[3]), stats


def machine_bound(T, n):
    """Seconds for ``n`` full-scan DP steps at measured bandwidth and min-plus rate."""
    w = T.shape[0]
    tiles = dense_tiles(Transitions.dense(T).weighted(LAM))[0]
    nth = numba.get_num_threads()
    t_read, _ = best_time(lambda: _stream_read(tiles, n, nth), 3 * REPEATS)
    bandwidth = tiles.nbytes * n / t_read
    block = np.ascontiguousarray(tiles[0, :64])  # 64 x CHUNK floats = 16 KiB, in L1
    h = np.random.default_rng(1).random(64, dtype=np.float32)
    nch = nth
    passes = 20000
    t_mp, _ = best_time(lambda: _min_plus_l1(block, h, passes, nch), 3 * REPEATS)
    rate = passes * nch * block.size / t_mp
    t_mem = n * w * w * 4 / bandwidth
    t_ops = n * w * w / rate
    return max(t_mem, t_ops), bandwidth, rate, t_mem, t_ops


def solvers():
    out = {"cpu full scan": FullScanSolver()}
    for name in ("numpy", "cpu", "opencl"):
        s = host().get("solver", name)
        try:
            s.solve_chain(*problem(3, 4), LAM)
        except DancekitError as e:
            print(f"# {name}: unavailable ({e})")
            continue
        out[name] = s
    return out


def run_all(R, T, names, solvers_, with_viterbi=True, repeats=REPEATS):
    tr = Transitions.dense(T)
    times, paths = {}, {}
    if with_viterbi:
        prob, trans = viterbi_inputs(R, T)
        times["librosa viterbi"], paths["librosa viterbi"] = median_time(
            lambda: librosa.sequence.viterbi(prob, trans), repeats)
    for name in names:
        s = solvers_[name]
        times[name], res = median_time(lambda: solve(R, tr, LAM, solver=s, g=None, jobs=1), repeats)
        paths[name] = res.path
    ref = paths.get("numpy", paths.get("cpu full scan"))
    for k, p in paths.items():
        assert np.array_equal(np.asarray(p, dtype=np.int64), ref), f"{k}: path differs from the reference"
    return times


def real_problem(pack_dir, music):
    """``(R, T)`` of ``dancekit synth MUSIC --pack PACK`` (dense graph), captured from a real run."""
    import dancekit.solve as solve_module
    from dancekit.pack import load_pack
    from dancekit.plugins import host
    from dancekit.synth import synthesise

    got = {}
    real_solve = solve_module.solve

    def capture(R, trans, **kw):  # synthesise imports solve from dancekit.solve when it runs
        got["R"], got["T"] = np.array(R, dtype=np.float32), trans.to_dense()
        return real_solve(R, trans, **kw)

    solve_module.solve = capture
    try:
        synthesise(music, load_pack(pack_dir, host()), solver="numpy", g=None)
    finally:
        solve_module.solve = real_solve
    return got["R"], got["T"]


def main():
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pack", help="pack folder for (c), the problem of a real synth")
    ap.add_argument("--music", help="music file for (c)")
    args = ap.parse_args()
    print(f"# machine: {os.cpu_count()} CPUs, numba {numba.__version__} "
          f"(threading layer after warm-up below), librosa {librosa.__version__}")
    sv = solvers()
    names = list(sv)
    n, w = 500, 1000
    R, T = problem(n, w)
    print(f"\n## (a) n={n}, w={w}, dense float32, median of {REPEATS} runs, same path asserted")
    _, bw_before, rate_before, _, _ = machine_bound(T, n)  # the probes' first session
    times = run_all(R, T, names, sv)
    print(f"# numba threading layer: {numba.threading_layer()}")
    base = times["librosa viterbi"]
    print(f"{'solver':<18}{'time s':>10}{'vs viterbi':>12}")
    for k, t in times.items():
        print(f"{k:<18}{t:>10.4f}{base / t:>11.1f}x", flush=True)
    best = min((k for k in times if k != "librosa viterbi"), key=times.get)
    # The bound comes from the probes alone, never from the kernel it bounds: probed before
    # and after the solvers, the fastest of both sessions (a busy moment in one of them
    # then does not lower the machine's figure).
    _, bw, rate, _, _ = machine_bound(T, n)  # the second session
    bw, rate = max(bw, bw_before), max(rate, rate_before)
    t_mem, t_ops = n * T.nbytes / bw, n * w * w / rate
    bound = max(t_mem, t_ops)
    full = times["cpu full scan"]
    if full < bound:
        print(f"# the cpu full scan ({full:.4f} s) beat the probes' bound ({bound:.4f} s): the probes "
              "underestimated this machine in this run; the ratios below are then below 1, not corrected")
    print(f"\nfull-scan bound for n={n}, w={w}: read T n times at {bw / 1e9:.1f} GB/s -> {t_mem:.4f} s; "
          f"n w^2 min-plus at {rate / 1e9:.1f} Gop/s -> {t_ops:.4f} s; bound = {bound:.4f} s")
    print(f"cpu full scan: {full:.4f} s = {full / bound:.2f}x the full-scan bound")
    pairs, stats = pruned_work(R, T)
    share = pairs / ((n - 1) * -(-w // CHUNK) * w)
    p_mem, p_ops = pairs * CHUNK * 4 / bw, pairs * CHUNK / rate
    p_bound = max(p_mem, p_ops)
    print(f"cpu pruning: {stats[0]} pruned + {stats[1]} full-scan steps; {pairs} (source, block) pairs "
          f"relaxed = {share:.3f} of a full scan; pruned-work bound max({p_mem:.4f}, {p_ops:.4f}) = "
          f"{p_bound:.4f} s")
    if "cpu" in times:
        print(f"cpu: {times['cpu']:.4f} s = {times['cpu'] / p_bound:.2f}x the pruned-work bound, "
              f"{bound / times['cpu']:.2f}x under the full-scan bound")
    print(f"best solver: {best} {times[best]:.4f} s, {base / times[best]:.1f}x faster than librosa viterbi")

    print("\n## (b1) scaling in w, n=100 (numpy, viterbi and opencl only up to the w noted)", flush=True)
    limits = {"librosa viterbi": 1000, "numpy": 1000, "opencl": 2000, "cpu": 4000, "cpu full scan": 4000}
    cols = ["librosa viterbi"] + names
    print(f"{'w':>6}" + "".join(f"{k:>18}" for k in cols) + f"{'cpu/viterbi':>13}{'cpu ns/(n w^2)':>16}")
    for w in (250, 500, 1000, 2000, 4000):
        R, T = problem(100, w, seed=w)
        use = [k for k in names if w <= limits[k]]
        t = run_all(R, T, use, sv, with_viterbi=w <= limits["librosa viterbi"])
        cells = "".join(f"{t[k]:>18.4f}" if k in t else f"{'-':>18}" for k in cols)
        ratio = f"{t['librosa viterbi'] / t['cpu']:>12.1f}x" if "librosa viterbi" in t else f"{'-':>13}"
        print(f"{w:>6}{cells}{ratio}{t['cpu'] / (99 * w * w) * 1e9:>16.3f}", flush=True)

    print("\n## (b2) scaling in n, w=250", flush=True)
    print(f"{'n':>6}" + "".join(f"{k:>18}" for k in cols) + f"{'cpu/viterbi':>13}")
    for n in (125, 250, 500, 1000, 2000):
        R, T = problem(n, 250, seed=n)
        t = run_all(R, T, names, sv)
        cells = "".join(f"{t[k]:>18.4f}" for k in cols)
        print(f"{n:>6}{cells}{t['librosa viterbi'] / t['cpu']:>12.1f}x", flush=True)

    if args.pack and args.music:
        R, T = real_problem(args.pack, args.music)
        n, w = R.shape
        print(f"\n## (c) {Path(args.music).name} with {Path(args.pack).name}: n={n}, w={w}, dense "
              f"({np.isfinite(T).mean():.3f} finite), median of {REPEATS}, same path asserted", flush=True)
        t = run_all(R, T, names, sv)
        base = t["librosa viterbi"]
        for k, v in t.items():
            print(f"{k:<18}{v:>10.4f}{base / v:>11.1f}x", flush=True)
        pairs, stats = pruned_work(R, T)
        print(f"cpu pruning: {stats[0]} pruned + {stats[1]} full-scan steps; relaxed pairs in pruned steps "
              f"= {(stats[2] + stats[3]) / max(stats[0], 1) / (-(-w // CHUNK) * w):.3f} of a full scan")
    return 0


if __name__ == "__main__":
    sys.exit(main())
