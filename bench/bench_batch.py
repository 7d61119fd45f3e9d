"""Batch synth against separate CLI calls: songs per hour, both measured in this run.

    python bench/bench_batch.py [--pack starter] [--runs 3] [--jobs 2] [SONG ...]

Default songs: the four shared songs (../shared/data/music/**/*.ogg). Each
run times (a) one fresh ``dancekit synth SONG`` process per song, one after
the other, as a build script without batch support would call it, (b) one
``dancekit synth SONG... `` batch process (``--jobs 1``), and (c) the batch
with ``--jobs N`` (this process and N - 1 worker processes), and (d) with ``--dask``, the batch on a Dask
LocalCluster of N workers (``--scheduler local``). Outputs go to fresh
temporary folders (nothing is skipped). Prints the median wall time of each
over ``--runs`` runs, songs per hour, and the ratios against the separate
calls and (Dask) against the one-process batch; checks that every batch's
clips equal the separate calls' byte for byte.

``--baseline DIR`` (a copy of another version's source tree, e.g. from
``git worktree add DIR COMMIT``) also times (a) and (c) with that version in
every run, in alternating order, and prints both versions' ratios: on a
shared, noisy machine only runs interleaved like this compare two versions.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".cache" / "numba"))
DATA = Path(os.environ.get("DANCEKIT_DATA", REPO.parent / "shared" / "data"))
CLI = [sys.executable, "-c", "import sys; from dancekit.cli import main; sys.exit(main(sys.argv[1:]))"]


def _import_path(tree: Path) -> str:
    """PYTHONPATH that imports ``tree``'s dancekit and its plugins (``plugins/`` installs as
    ``dancekit_plugins``: a link to it in a folder of its own)."""
    import hashlib

    shim = Path(tempfile.gettempdir()) / f"dancekit-baseline-{hashlib.sha256(str(tree).encode()).hexdigest()[:12]}"
    shim.mkdir(exist_ok=True)
    link = shim / "dancekit_plugins"
    if not link.is_symlink():
        link.symlink_to(tree / "plugins", target_is_directory=True)
    return os.pathsep.join([str(tree), str(shim)])


def timed(cmd, tree: Path | None = None) -> float:
    """Wall seconds of ``cmd``; with ``tree``, run with that source tree's dancekit (imported
    from it: PYTHONPATH, from a folder outside this checkout, its own numba cache)."""
    env = cwd = None
    if tree is not None:
        env = {**os.environ, "PYTHONPATH": _import_path(tree), "NUMBA_CACHE_DIR": str(tree / ".cache" / "numba")}
        cwd = tempfile.gettempdir()
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    if r.returncode != 0:
        sys.exit(f"failed ({r.returncode}): {' '.join(map(str, cmd))}\n{r.stderr[-2000:]}")
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("songs", nargs="*")
    ap.add_argument("--pack", default="starter")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--dask", action="store_true", help="also time the batch on a Dask LocalCluster")
    ap.add_argument("--baseline", type=Path, help="another version's source tree, timed in every run too")
    a = ap.parse_args()
    songs = [Path(s).resolve() for s in a.songs] or sorted((DATA / "music").rglob("*.ogg"))
    if not songs:
        sys.exit(f"no songs given and none under {DATA / 'music'}")
    print(f"{len(songs)} songs, pack {a.pack}, {a.runs} runs, {os.cpu_count()} CPUs")
    timed(CLI + ["synth", str(songs[0]), "--pack", a.pack, "--out", tempfile.mkdtemp()])  # warm the caches
    base = a.baseline.resolve() if a.baseline else None
    if Path(a.pack).exists():  # a pack folder: the baseline runs from another folder
        a.pack = str(Path(a.pack).resolve())
    if base is not None:
        timed(CLI + ["synth", str(songs[0]), "--pack", a.pack, "--out", tempfile.mkdtemp()], base)
    sep, one, many, dsk = [], [], [], []
    b_sep, b_many = [], []

    def baseline_run(tmp: Path, k: int):
        b_sep.append(sum(timed(CLI + ["synth", str(s), "--pack", a.pack, "--out", str(tmp / "b-sep")], base)
                         for s in songs))
        b_many.append(timed(CLI + ["synth", *map(str, songs), "--pack", a.pack, "--out", str(tmp / "b-jobs"),
                                   "--jobs", str(a.jobs)], base))
        print(f"run {k + 1}, baseline: separate {b_sep[-1]:.1f} s, batch --jobs {a.jobs} {b_many[-1]:.1f} s "
              f"({b_sep[-1] / b_many[-1]:.2f}x)")

    for k in range(a.runs):
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            if base is not None and k % 2 == 0:
                baseline_run(tmp, k)
            sep.append(sum(timed(CLI + ["synth", str(s), "--pack", a.pack, "--out", str(tmp / "sep")]) for s in songs))
            one.append(timed(CLI + ["synth", *map(str, songs), "--pack", a.pack, "--out", str(tmp / "batch")]))
            many.append(timed(CLI + ["synth", *map(str, songs), "--pack", a.pack, "--out", str(tmp / "jobs"),
                                     "--jobs", str(a.jobs)]))
            outs = ["batch", "jobs"]
            if a.dask:
                dsk.append(timed(CLI + ["synth", *map(str, songs), "--pack", a.pack, "--out", str(tmp / "dask"),
                                        "--scheduler", "local", "--jobs", str(a.jobs)]))
                outs.append("dask")
            same = all((tmp / "sep" / f"{s.stem}{x}").read_bytes() == (tmp / d / f"{s.stem}{x}").read_bytes()
                       for s in songs for d in outs for x in (".glb", ".npz", ".beats.json"))
            print(f"run {k + 1}: separate {sep[-1]:.1f} s, batch {one[-1]:.1f} s, batch --jobs {a.jobs} {many[-1]:.1f} s"
                  + (f", Dask {a.jobs} workers {dsk[-1]:.1f} s" if a.dask else "") + f", clips identical: {same}")
            if not same:
                sys.exit("the batch's clips differ from the separate calls'")
            if base is not None and k % 2 == 1:
                baseline_run(tmp, k)
    ms, mo, mm = statistics.median(sep), statistics.median(one), statistics.median(many)
    per_h = lambda t: 3600.0 * len(songs) / t  # noqa: E731
    print(f"median wall: separate calls {ms:.1f} s ({per_h(ms):.0f} songs/h), batch {mo:.1f} s ({per_h(mo):.0f} songs/h),"
          f" batch --jobs {a.jobs} {mm:.1f} s ({per_h(mm):.0f} songs/h)")
    print(f"songs per hour, batch / separate: {ms / mo:.2f}x; batch --jobs {a.jobs} / separate: {ms / mm:.2f}x")
    if base is not None:
        ratios = [x / y for x, y in zip(sep, many)]
        b_ratios = [x / y for x, y in zip(b_sep, b_many)]
        print(f"baseline {base}: median separate {statistics.median(b_sep):.1f} s, --jobs {a.jobs} "
              f"{statistics.median(b_many):.1f} s; --jobs {a.jobs} / separate, median of the runs' ratios: this "
              f"{statistics.median(ratios):.2f}x ({', '.join(f'{r:.2f}' for r in ratios)}), baseline "
              f"{statistics.median(b_ratios):.2f}x ({', '.join(f'{r:.2f}' for r in b_ratios)})")
    if a.dask:
        md = statistics.median(dsk)
        print(f"Dask LocalCluster, {a.jobs} workers: {md:.1f} s ({per_h(md):.0f} songs/h); / separate: {ms / md:.2f}x,"
              f" / one-process batch: {mo / md:.2f}x")


if __name__ == "__main__":
    main()
