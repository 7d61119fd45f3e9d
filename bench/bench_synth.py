"""End-to-end synth of a ~3-minute song with a pack: wall time per stage, peak memory.

    python bench/bench_synth.py --pack /path/to/waltz [--music FILE] [--runs 3]

Runs one warm-up synth (numba compiles, librosa first call, caches), then
``--runs`` timed runs in this process, and prints the median per stage and
in total, the ratio of the cpu solver's total to the numpy solver's total
measured in the same run, and the peak resident memory of the process.
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".cache" / "numba"))
DATA = Path(os.environ.get("DANCEKIT_DATA", REPO.parent / "shared" / "data"))


def run(music, pack, solver):
    from dancekit.synth import synthesise

    t = time.perf_counter()
    r = synthesise(music, pack, solver=solver)
    return time.perf_counter() - t, r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pack", required=True)
    ap.add_argument("--music", default=str(DATA / "music" / "supertuxkart-data" / "subsea.ogg"))
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    from dancekit.pack import load_pack
    from dancekit.plugins import host

    t = time.perf_counter()
    pack = load_pack(a.pack, host())
    load_s = time.perf_counter() - t
    run(a.music, pack, "cpu")  # warm-up
    rows = {}
    for solver in ("cpu", "numpy"):
        totals, stages = [], {}
        for _ in range(a.runs):
            total, r = run(a.music, pack, solver)
            totals.append(total)
            for k, v in r.timings.items():
                stages.setdefault(k, []).append(v)
        rows[solver] = (statistics.median(totals), {k: statistics.median(v) for k, v in stages.items()}, r)
    cpu_total, cpu_stages, r = rows["cpu"]
    print(f"music {Path(a.music).name}: {r.motion.duration:.1f} s, {len(r.bounds)} music segments; "
          f"pack {pack.name}: {pack.n_segments} segments, {len(pack.selected)} coefficients, "
          f"learner {pack.manifest['learner']['name']}")
    print(f"pack load (once): {load_s:.2f} s")
    print("stage medians (s), cpu solver: " + ", ".join(f"{k} {v:.3f}" for k, v in cpu_stages.items()))
    print(f"total median cpu   {cpu_total:.2f} s  (target 5 s: {cpu_total / 5.0:.2f}x of target)")
    print(f"total median numpy {rows['numpy'][0]:.2f} s  (cpu/numpy total ratio {cpu_total / rows['numpy'][0]:.2f})")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS {peak:.0f} MiB (target 2048 MiB: {peak / 2048:.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
