"""End-to-end synth of a ~3-minute song with a pack: wall time per stage, peak memory,
and what a user waits for: a fresh ``dancekit synth`` process against the same work warm.

    python bench/bench_synth.py --pack /path/to/waltz [--music FILE] [--runs 3] [--fresh 5]

Runs one warm-up synth (numba compiles, caches), then ``--runs`` timed runs in this
process, and prints the median per stage and in total, the ratio of the cpu solver's
total to the numpy solver's total measured in the same run, and the peak resident memory
of the process. Then the cold-start check (issue 16): ``--fresh`` runs of ``dancekit
synth MUSIC --pack PACK`` each in a new process (wall time from launch to exit),
interleaved with as many warm runs in this process of the same work (load nothing,
``synthesise`` + ``write_clip``, as the CLI does), and prints both medians and their
ratio (target <= 1.5x, and <= 5 s fresh).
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
    ap.add_argument("--fresh", type=int, default=5, help="fresh-process runs (0: skip the cold-start check)")
    a = ap.parse_args()
    from dancekit.pack import load_pack
    from dancekit.plugins import host
    from dancekit_plugins import solver_cpu

    solver_cpu.NUMPY_FIRST_SECONDS = 0.0  # warm means the numba kernels (a fresh process starts on numpy)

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
    if a.fresh > 0:
        cold_start(a.music, pack, a.pack, a.fresh)
    return 0


def cold_start(music, pack, pack_arg, runs):
    """Median wall of ``runs`` fresh ``dancekit synth`` processes against the same work
    warm in this process (synthesise + write_clip, the pack already loaded), interleaved."""
    import subprocess
    import tempfile

    from dancekit.clip import write_clip

    exporter = _exporter()

    def warm(out):
        t = time.perf_counter()
        r = synthesise_cpu(music, pack)
        write_clip(r, out, "warm", "glb", exporter=exporter)
        return time.perf_counter() - t

    fresh_t, warm_t = [], []
    with tempfile.TemporaryDirectory() as tmp:
        warm(Path(tmp) / "w0")  # warm-up
        for i in range(runs):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "dancekit.cli", "synth", str(music), "--pack", str(pack_arg),
                            "--out", str(Path(tmp) / f"f{i}"), "--json"], check=True, stdout=subprocess.DEVNULL)
            fresh_t.append(time.perf_counter() - t)
            warm_t.append(warm(Path(tmp) / f"w{i + 1}"))
    f, w = statistics.median(fresh_t), statistics.median(warm_t)
    print(f"cold start: fresh dancekit synth {f:.2f} s (median of {runs}: "
          + ", ".join(f"{x:.2f}" for x in fresh_t) + f"), warm {w:.2f} s (" + ", ".join(f"{x:.2f}" for x in warm_t)
          + f"); fresh / warm {f / w:.2f}x (target <= 1.5x), fresh {f / 5.0:.2f}x of 5 s")


def synthesise_cpu(music, pack):
    from dancekit.synth import synthesise

    return synthesise(music, pack, solver="cpu")


def _exporter():
    from dancekit.plugins import host

    return host().exporter_for("glb")


if __name__ == "__main__":
    sys.exit(main())
