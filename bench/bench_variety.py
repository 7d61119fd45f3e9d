"""The use limit on real songs: the price rounds alone against the rounds and the repair.

    python bench/bench_variety.py --pack starter [--pack /path/to/cha-cha ...] [SONG ...]

Default songs: the four shared songs (../shared/data/music/**/*.ogg). For each song and
pack, the problem ``dancekit synth`` solves (the rating, the transitions, the counted
music segments, the standing limit, phrase starts: caught from
:func:`dancekit.synth.synthesise`) is solved twice in this process with
:func:`dancekit.solve.solve_varied`:

* ``rounds only``: 24 price rounds, no repair (synth before the repair; the balance's
  cross-validation still solves this way, ``balance.BALANCE_ROUNDS``);
* ``default``: synth's 8 rounds, then :func:`dancekit.solve.repair_uses`.

Prints per problem the uses over the limit, eq. 3 of the unpriced rating (lower is
better), solves and window solves, and the wall time of each (median of ``--runs``), then
the totals. The two are measured in the same run on the same problem.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".cache" / "numba"))
DATA = Path(os.environ.get("DANCEKIT_DATA", REPO.parent / "shared" / "data"))


def caught_problem(song: Path, pack):
    """``(R, transitions, kwargs)`` of the use-limited solve synth runs for ``song``."""
    from dancekit import solve as S
    from dancekit import synth as SY

    got = {}
    real = S.solve_varied

    def catch(R, transitions, **kw):
        got.update(R=R, transitions=transitions, kw=kw)
        return real(R, transitions, **kw)

    S.solve_varied = catch  # synthesise imports it from dancekit.solve when it runs
    try:
        SY.synthesise(song, pack)
    finally:
        S.solve_varied = real
    return got["R"], got["transitions"], {k: v for k, v in got["kw"].items() if k != "rounds" and k != "repair"}


def timed(fn, runs: int):
    out, times = None, []
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("songs", nargs="*")
    ap.add_argument("--pack", action="append", default=None, help="a pack name or folder (repeat for several)")
    ap.add_argument("--runs", type=int, default=1)
    a = ap.parse_args()
    from dancekit.pack import load_pack
    from dancekit.plugins import host
    from dancekit.solve import solve_varied

    songs = [Path(s) for s in a.songs] or sorted((DATA / "music").rglob("*.ogg"))
    if not songs:
        sys.exit(f"no songs given and none under {DATA / 'music'}")
    packs = a.pack or ["starter"]
    plugins = host()
    print(f"{len(songs)} songs x {len(packs)} packs, {a.runs} run(s) each, {os.cpu_count()} CPUs")
    print(f"{'song':18s} {'pack':12s} | {'rounds only: over, eq.3, solves, s':38s} | default: over, eq.3, solves + windows, s")
    total = {"old_over": 0, "new_over": 0, "old_s": 0.0, "new_s": 0.0, "worse": 0}
    for ref in packs:
        pack = load_pack(ref, plugins)
        for song in songs:
            R, tr, kw = caught_problem(song, pack)
            old, t_old = timed(lambda: solve_varied(R, tr, rounds=24, repair=False, **kw), a.runs)
            new, t_new = timed(lambda: solve_varied(R, tr, **kw), a.runs)
            vo, vn = old.variety, new.variety
            total["old_over"] += vo["over"]
            total["new_over"] += vn["over"]
            total["old_s"] += t_old
            total["new_s"] += t_new
            total["worse"] += new.cost > old.cost + 1e-6
            print(f"{song.stem[:18]:18s} {pack.name[:12]:12s} | {vo['over']:5d} {old.cost:10.3f} {vo['rounds']:3d} "
                  f"{t_old:7.2f} s         | {vn['over']:5d} {new.cost:10.3f} {vn['rounds']:3d} + "
                  f"{vn.get('repair_solves', 0):5d} {t_new:6.2f} s")
    print(f"uses over the limit in all: rounds only {total['old_over']}, default {total['new_over']}; "
          f"time {total['old_s']:.2f} s against {total['new_s']:.2f} s "
          f"(default / rounds only {total['new_s'] / max(total['old_s'], 1e-9):.2f}x); "
          f"problems where the default's eq. 3 is higher: {total['worse']}")


if __name__ == "__main__":
    main()
