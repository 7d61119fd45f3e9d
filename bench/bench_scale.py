"""The motion graph and the choreography DP against library size: dense w^2 against
sparse k-nearest transitions (issue 16, item 4).

    python bench/bench_scale.py [--sizes 2000,5000,10000,20000] [--dense-up-to 10000]

The library: every tang2018 take in ../shared/data (waltz, rumba, cha-cha, tango; their
beat segments as build-pack cuts them, analysis cached), each as captured and mirrored
(left and right swapped, ``Motion.mirrored``), each of those at five tempi (x0.9, 0.95,
1, 1.05, 1.1: the same boundary poses, angular velocities scaled by the tempo): 10
variants per captured segment, ~40k segments in all. A library of size S is the first S
segments of the variants in a fixed shuffled order of (take, variant) blocks, so it
holds whole takes with their natural successors.

Per size, each stage's wall time and its peak resident memory (the process's high-water
mark, reset before the stage through /proc/self/clear_refs):

* ``dense``: :func:`dancekit.graph.transition_costs` (W, W), the dense build-pack's
  costs (its :func:`build_graph` runs after, untimed), up to ``--dense-up-to`` segments;
* ``knn``: :func:`dancekit.graph.knn_transitions` (faiss HNSW, 48 out and 12 in per
  segment, exact costs) and :func:`build_sparse_graph`;
* ``dp sparse``: the cpu solver over the kNN graph for a 211-segment song (subsea's
  length) with random ratings; ``dp dense`` the same over the dense costs.

and, where the dense costs exist, the kNN's recall (the share of each segment's 48
cheapest transitions it found) and the DP's cost on the kNN graph over its cost on the
dense graph (same ratings, lambda 0.3; >= 1, 1 = no loss).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".cache" / "numba"))
DATA = Path(os.environ.get("DANCEKIT_DATA", REPO.parent / "shared" / "data"))
sys.path.insert(0, str(REPO))

TEMPI = (0.9, 0.95, 1.0, 1.05, 1.1)
SONG_SEGMENTS = 211
LAM = 0.3


def peak_reset():
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def peak_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def stage(rows, size, name, fn):
    peak_reset()
    t = time.perf_counter()
    out = fn()
    rows.append((size, name, time.perf_counter() - t, peak_mib()))
    print(f"  {name:10s} {rows[-1][2]:8.2f} s  peak {rows[-1][3]:7.0f} MiB", flush=True)
    return out


def library(plugins):
    """Boundary states of every variant block: list of (end_pose, end_omega, start_pose, start_omega, successors)."""
    from dancekit.corpus import PACK_FPS, analyse_path
    from dancekit.graph import boundary_states

    blocks = []
    takes = sorted(p for p in (DATA / "tang2018").iterdir() if p.is_dir())
    for i, take in enumerate(takes):
        print(f"\ranalysing {i + 1}/{len(takes)} {take.name}   ", end="", flush=True)
        for a in analyse_path(take, plugins):
            f = a.segment_frames
            nxt = np.where(np.r_[np.abs(f[1:, 0] - f[:-1, 1]) < 0.5, False], np.arange(1, len(f) + 1), -1)
            for motion in (a.motion, a.motion.mirrored()):
                r = motion.rotations
                ep, eo = boundary_states(r, PACK_FPS, f[:, 1])
                sp, so = boundary_states(r, PACK_FPS, f[:, 0])
                for tempo in TEMPI:
                    blocks.append((ep, eo / tempo, sp, so / tempo, nxt))
    print()
    rng = np.random.default_rng(0)
    return [blocks[i] for i in rng.permutation(len(blocks))]


def subset(blocks, size):
    parts, n = [], 0
    for b in blocks:
        parts.append(b)
        n += len(b[0])
        if n >= size:
            break
    offs = np.cumsum([0] + [len(b[0]) for b in parts])
    cat = [np.concatenate([b[i] for b in parts])[:size] for i in range(4)]
    succ = np.concatenate([np.where(b[4] >= 0, b[4] + o, -1) for b, o in zip(parts, offs)])[:size]
    succ[succ >= size] = -1
    return (*cat, succ)


def warm_up(solver, solve, Transitions) -> None:
    """Compile the solver's kernels (numba) on a tiny dense and a tiny sparse problem, so
    that no stage below times compilation."""
    r = np.random.default_rng(0)
    w = 40
    R = r.random((8, w), dtype=np.float32)
    T = r.random((w, w), dtype=np.float32)
    np.fill_diagonal(T, np.inf)
    solve(R, Transitions.dense(T), lam=LAM, solver=solver, g=None)
    src = np.repeat(np.arange(w), 4)
    dst = (src + np.tile(np.arange(1, 5), w)) % w
    solve(R, Transitions.sparse(src, dst, r.random(len(src)), w), lam=LAM, solver=solver, g=None)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="2000,5000,10000,20000")
    ap.add_argument("--dense-up-to", type=int, default=10000)
    a = ap.parse_args()
    from dancekit.graph import build_graph, build_sparse_graph, knn_transitions, transition_costs
    from dancekit.plugins import host
    from dancekit.solve import Transitions, solve
    from dancekit_plugins import solver_cpu

    solver_cpu.NUMPY_FIRST_SECONDS = 0.0  # time the numba kernels
    plugins = host()
    blocks = library(plugins)
    total = sum(len(b[0]) for b in blocks)
    print(f"library: {len(blocks)} variant blocks, {total} segments")
    cpu = plugins.get("solver", "cpu")
    warm_up(cpu, solve, Transitions)
    rows, extra = [], []
    rng = np.random.default_rng(1)
    for size in [int(s) for s in a.sizes.split(",")]:
        if size > total:
            print(f"size {size}: more than the {total} segments made; skipped")
            continue
        ep, eo, sp, so, succ = subset(blocks, size)
        print(f"size {size}")
        g = stage(rows, size, "knn", lambda: build_sparse_graph(
            *knn_transitions(ep, eo, sp, so, successors=succ), size))
        W = len(g.nodes)
        R = rng.random((SONG_SEGMENTS, W), dtype=np.float32) * 0.3
        sparse = Transitions.sparse(g.edge_sources, g.edge_targets, g.edge_costs, W)
        res_s = stage(rows, size, "dp sparse", lambda: solve(R, sparse, lam=LAM, solver=cpu, g=None))
        line = {"size": size, "kept": W, "edges_per_node": round(len(g.edge_sources) / W, 1)}
        if size <= a.dense_up_to:
            T = stage(rows, size, "dense", lambda: transition_costs(ep, eo, sp, so))
            dg = build_graph(T, succ)
            off = T.copy()
            np.fill_diagonal(off, np.inf)
            best = np.argpartition(off, 47, axis=1)[:, :48]
            found = np.zeros_like(off, dtype=bool)
            found[g.nodes[g.edge_sources], g.nodes[g.edge_targets]] = True
            line["recall_48"] = round(float(found[np.arange(size)[:, None], best][g.nodes].mean()), 4)
            sub = off[np.ix_(g.nodes, g.nodes)]
            dense = Transitions.dense(np.ascontiguousarray(sub))
            res_d = stage(rows, size, "dp dense", lambda: solve(R, dense, lam=LAM, solver=cpu, g=None))
            line["dp_cost_ratio"] = round(float(res_s.cost / res_d.cost), 5)
            line["dense_graph_nodes"] = int(len(dg.nodes))
            del T, off, sub, dense, found
        extra.append(line)
        print("  " + ", ".join(f"{k} {v}" for k, v in line.items()), flush=True)
    print("\n| segments | stage | seconds | peak MiB |\n|---|---|---|---|")
    for size, name, sec, mib in rows:
        print(f"| {size} | {name} | {sec:.2f} | {mib:.0f} |")
    print("\n| segments | kept (kNN graph) | edges per node | recall of the 48 cheapest | DP cost kNN / dense |"
          "\n|---|---|---|---|---|")
    for e in extra:
        print(f"| {e['size']} | {e['kept']} | {e['edges_per_node']} | {e.get('recall_48', '-')} | "
              f"{e.get('dp_cost_ratio', '-')} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
