"""Score-matrix throughput: the cross-correlation stage, numpy vs OpenCL.

For synthesis every music segment (n) is correlated with every motion segment
(W) on the K selected coefficients, the input of the rating model that fills
the score matrix S[n, W] (paper 5.3.1). This times that stage:

- numpy: :func:`dancekit.correlations.correlations_cross_selected` (batched
  matmul over the selected coefficients, chunked over music segments);
- OpenCL: :func:`dancekit.correlations.correlations_cross_opencl` (one work
  item per output element; includes host-device transfers).

Both include the standardisation of the features and write into one
preallocated (n, W, K) array reused across runs (a fresh 192 MB array costs
its page faults, ~0.1-0.4 s here, in either path). Prints the median of 5 runs
of each (after one warm-up, which also builds the OpenCL program), the pairs
per second, the largest difference, and the ratio numpy / OpenCL.

    python bench/bench_score.py [--n 400] [--w 2000] [--k 60] [--runs 5]
"""
from __future__ import annotations

import argparse

import numpy as np

from dancekit.correlations import correlations_cross_opencl, correlations_cross_selected
from timing import median_time  # bench/timing.py (this folder is on sys.path)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=400, help="music segments")
    ap.add_argument("--w", type=int, default=2000, help="motion segments")
    ap.add_argument("--k", type=int, default=60, help="selected coefficients")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--chunk", type=int, default=64, help="numpy: music segments per block")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(0)
    motion = rng.random((args.w, 6, 132)).astype(np.float32)
    music = rng.random((args.n, 6, 38)).astype(np.float32)
    selected = rng.choice(132 * 38, args.k, replace=False)
    pairs = args.n * args.w

    out_np = np.zeros((args.n, args.w, args.k), np.float32)
    out_cl = np.zeros_like(out_np)
    t_np, r_np = median_time(
        lambda: correlations_cross_selected(motion, music, selected, args.chunk, out=out_np), args.runs)
    print(f"cross-correlation stage, n={args.n} music x W={args.w} motion segments, K={args.k} coefficients")
    print(f"numpy : {t_np * 1e3:9.1f} ms  {pairs / t_np / 1e6:8.2f} M pairs/s")
    try:
        from dancekit.correlations import opencl_context

        ctx = opencl_context()
        dev = ", ".join(d.name for d in ctx.devices)
        t_cl, r_cl = median_time(lambda: correlations_cross_opencl(motion, music, selected, ctx=ctx, out=out_cl), args.runs)
    except Exception as exc:  # no pyopencl or no device: report, don't crash
        print(f"opencl: unavailable ({exc})")
        return
    print(f"opencl: {t_cl * 1e3:9.1f} ms  {pairs / t_cl / 1e6:8.2f} M pairs/s  [{dev}]")
    print(f"max |numpy - opencl| = {np.abs(r_np - r_cl).max():.2e}")
    print(f"ratio numpy / opencl = {t_np / t_cl:.2f}  (> 1: OpenCL faster), median of {args.runs} runs")


if __name__ == "__main__":
    main()
