"""The multi-threaded CPU solver: numba kernels, exact pruning of the dense step.

Dense step, bound and prune. Step ``k`` computes, for every target ``b``,
``min_a H[a] + L[a, b]`` and its lowest minimising ``a``. The targets are cut
into blocks of ``CHUNK``; the weighted ``[source, target]`` matrix is re-laid
out once (cached on the weighted transitions) as ``tiles (block, source,
target in block)`` so a block's row is 256 contiguous bytes, and with it
``row_floor[c, a]`` = the smallest cost from source ``a`` into block ``c``.

1. *Seeds*: about ``SEEDS`` sources with the smallest ``H`` (those within a
   margin of ``min H`` that adapts from step to step). Every block is relaxed
   from them first; that gives, per target, an upper bound of its minimum, and
   per block ``ceiling[c]`` = the largest of those bounds.
2. *Prune*: a source with ``H[a] + row_floor[c, a] > ceiling[c]`` cannot reach
   any target of block ``c`` at or below its minimum (float32 rounding is
   monotone: ``fl(H + L) >= fl(H + row_floor) > ceiling >= minimum``), not even
   as a tie, so it is skipped; a first cut with ``min_c row_floor`` against the
   largest ceiling leaves a short list of candidate sources for all blocks.
3. *Relax*: the surviving sources are merged into the seeds' minimum, a tie
   going to the lower source index, so the result is the lowest argmin exactly
   as ``np.argmin`` gives it.

The result is the full minimum, bit for bit, whatever the data; only the
amount of work depends on it. When the seeds bound poorly (the costs are
flat next to the spread of ``H``: more than ``DENSE_SCAN_ABOVE`` of the
(source, block) pairs survive), the kernel switches to a plain full scan for
``RESCAN_STEPS`` steps and then tries pruning again. The full scan takes
sources four at a time (a tournament among the four, earlier source wins
ties, then one strict ``<`` against the running best), blocks in parallel
(``prange``) in the threaded build. On uniform random costs (the benchmark,
n = 500, w = 1000) the seeds are 7 % of the sources and 0.6 % of the other
(source, block) pairs survive; on a waltz pack's costs (flat next to the
spread of the ratings) most pairs survive and the full scan runs.

Sparse step: one parallel iteration per target over its CSR in-edges, O(E)
per step.

The arithmetic is the reference's (float32, see :mod:`dancekit.solve`) and
``fastmath=False``, so paths and costs equal the numpy solver's bit for bit.
Kernels are compiled once and cached on disk (``cache=True``; set
``NUMBA_CACHE_DIR``); the first compile takes a few seconds.
"""
from __future__ import annotations

import os
import threading
import types

import numpy as np

from dancekit.hookspecs import hookimpl
from dancekit.plugins import ForwardPassSolver

try:
    import numba
    from numba import prange
except ImportError:  # pragma: no cover - numba comes with librosa
    numba = None

CHUNK = 64  # targets per block; its best/arg arrays (512 bytes) stay in L1
SEEDS = 48  # sources relaxed first to bound each block's minimum
DENSE_SCAN_ABOVE = 0.5  # share of (source, block) pairs surviving above which pruning stops
RESCAN_STEPS = 16  # full-scan steps before pruning is tried again

if numba is not None:

    @numba.njit(fastmath=False, cache=True, nogil=True, boundscheck=False)
    def _spread_delta(H):
        """A first seed margin: the finite spread of ``H`` scaled so about ``SEEDS`` fall in it."""
        lo = np.float32(np.inf)
        hi = -np.float32(np.inf)
        for a in range(H.shape[0]):
            h = H[a]
            if h < np.inf:
                lo = h if h < lo else lo
                hi = h if h > hi else hi
        return np.float32((hi - lo) * SEEDS / H.shape[0]) if hi > lo else np.float32(0.0)

    @numba.njit(fastmath=False, cache=True, nogil=True, boundscheck=False)
    def _pick_seeds(H, seeds, delta):
        """Fill ``seeds`` with up to ``len(seeds)`` sources with ``H <= min(H) + delta``; returns the count.

        The source of ``min(H)`` is always among them (unless the buffer fills first).
        """
        w = H.shape[0]
        hmin = H[0]
        for a in range(1, w):
            hmin = H[a] if H[a] < hmin else hmin
        lim = hmin + delta
        cap = seeds.shape[0]
        s = 0
        for a in range(w):
            if s < cap:
                seeds[s] = a
                s += 1 if H[a] <= lim else 0
        return s

    @numba.njit(fastmath=False, cache=True, nogil=True, boundscheck=False)
    def _scan_block(tile, H, bb, ag):
        """Full scan of one block: ``bb, ag (CHUNK,)`` = minimum and lowest argmin over all sources."""
        w = H.shape[0]
        inf = np.float32(np.inf)
        for i in range(CHUNK):
            bb[i] = inf
            ag[i] = 0
        a = 0
        while a + 4 <= w:
            h0 = H[a]
            h1 = H[a + 1]
            h2 = H[a + 2]
            h3 = H[a + 3]
            r0 = tile[a]
            r1 = tile[a + 1]
            r2 = tile[a + 2]
            r3 = tile[a + 3]
            a0 = np.int32(a)
            a1 = np.int32(a + 1)
            a2 = np.int32(a + 2)
            a3 = np.int32(a + 3)
            for i in range(CHUNK):
                v0 = h0 + r0[i]
                v1 = h1 + r1[i]
                v2 = h2 + r2[i]
                v3 = h3 + r3[i]
                bt = v1 < v0
                m01 = v1 if bt else v0
                i01 = a1 if bt else a0
                bt = v3 < v2
                m23 = v3 if bt else v2
                i23 = a3 if bt else a2
                bt = m23 < m01
                mm = m23 if bt else m01
                im = i23 if bt else i01
                cur = bb[i]
                bt = mm < cur
                bb[i] = mm if bt else cur
                ag[i] = im if bt else ag[i]
            a += 4
        while a < w:
            h = H[a]
            r = tile[a]
            ai = np.int32(a)
            for i in range(CHUNK):
                v = h + r[i]
                cur = bb[i]
                bt = v < cur
                bb[i] = v if bt else cur
                ag[i] = ai if bt else ag[i]
            a += 1

    @numba.njit(fastmath=False, cache=True, nogil=True, boundscheck=False)
    def _seed_block(tile, H, seeds, s, bb, ag, nv):
        """Relax one block from the ``s`` seeds (ascending, strict ``<``) into ``bb, ag (CHUNK,)``.

        Returns the block's ceiling: the largest ``bb`` over its ``nv`` real targets, an
        upper bound of each of their minima."""
        inf = np.float32(np.inf)
        for i in range(CHUNK):
            bb[i] = inf
            ag[i] = 0
        for j in range(s):
            a = seeds[j]
            h = H[a]
            r = tile[a]
            for i in range(CHUNK):
                v = h + r[i]
                bt = v < bb[i]
                bb[i] = v if bt else bb[i]
                ag[i] = a if bt else ag[i]
        top = bb[0]
        for i in range(1, nv):
            top = bb[i] if bb[i] > top else top
        return top

    @numba.njit(fastmath=False, cache=True, nogil=True, boundscheck=False)
    def _merge_block(tile, floor, H, cand, nc, ceiling, bb, ag):
        """Relax the candidate sources that can reach the block's minimum into ``bb, ag``.

        The seeds are already in ``bb``, so a tie goes to the lower source explicitly.
        Returns the number of sources relaxed."""
        cnt = 0
        for q in range(nc):
            a = cand[q]
            h = H[a]
            if h + floor[a] <= ceiling:
                r = tile[a]
                ai = np.int32(a)
                for i in range(CHUNK):
                    v = h + r[i]
                    cur = bb[i]
                    bt = (v < cur) | ((v == cur) & (ai < ag[i]))
                    bb[i] = v if bt else cur
                    ag[i] = ai if bt else ag[i]
                cnt += 1
        return cnt

    @numba.njit(parallel=True, fastmath=False, cache=True, nogil=True, boundscheck=False)
    def forward_dense(H0, tiles, row_floor, source_floor, R_steps, back, stats, prune, n_parts):
        """``m`` dense relaxation steps; fills ``back (m, w)``; returns ``H (w,)``.

        ``tiles (nch, w, CHUNK)``: ``tiles[c, a, i] = L[a, c*CHUNK + i]`` (+inf padding);
        ``row_floor (nch, w)``: ``min_i tiles[c, a, i]``; ``source_floor (w,)``: ``min_c
        row_floor[c, a]``. ``stats (4,) int64`` accumulates: pruned steps, full-scan steps,
        (source, block) pairs relaxed in pruned steps, seed relaxations. ``prune=False``: every
        step is a full scan (for measuring the pruning). A pruned step runs as ``n_parts``
        parallel tasks, each over a run of blocks (one barrier per step).
        """
        m, w = R_steps.shape
        nch = tiles.shape[0]
        n_parts = max(1, min(n_parts, nch))
        H = H0.copy()
        Hn = np.empty(w, np.float32)
        best = np.empty((nch, CHUNK), np.float32)
        arg = np.empty((nch, CHUNK), np.int32)
        relaxed = np.zeros(nch, np.int64)
        ceilings = np.empty(nch, np.float32)
        seeds = np.empty(min(4 * SEEDS, w), np.int32)
        is_seed = np.zeros(w, np.bool_)
        cand = np.empty((n_parts, w), np.int32)
        delta = _spread_delta(H)
        rescan = 0 if prune else m
        for k in range(m):
            if rescan > 0:
                for c in prange(nch):
                    _scan_block(tiles[c], H, best[c], arg[c])
                    b0 = c * CHUNK
                    for i in range(min(CHUNK, w - b0)):
                        Hn[b0 + i] = best[c, i] + R_steps[k, b0 + i]
                        back[k, b0 + i] = arg[c, i]
                rescan -= 1
                stats[1] += 1
            else:
                s = _pick_seeds(H, seeds, delta)
                for j in range(s):
                    is_seed[seeds[j]] = True
                for p in prange(n_parts):
                    c0 = p * nch // n_parts
                    c1 = (p + 1) * nch // n_parts
                    top = -np.float32(np.inf)
                    for c in range(c0, c1):
                        ceil = _seed_block(tiles[c], H, seeds, s, best[c], arg[c], min(CHUNK, w - c * CHUNK))
                        ceilings[c] = ceil
                        top = ceil if ceil > top else top
                    cp = cand[p]
                    nc = 0
                    for a in range(w):
                        cp[nc] = a
                        nc += 1 if (H[a] + source_floor[a] <= top) and not is_seed[a] else 0
                    for c in range(c0, c1):
                        relaxed[c] = _merge_block(tiles[c], row_floor[c], H, cp, nc, ceilings[c],
                                                  best[c], arg[c])
                        b0 = c * CHUNK
                        for i in range(min(CHUNK, w - b0)):
                            Hn[b0 + i] = best[c, i] + R_steps[k, b0 + i]
                            back[k, b0 + i] = arg[c, i]
                for j in range(s):
                    is_seed[seeds[j]] = False
                total = relaxed.sum()
                stats[0] += 1
                stats[2] += total
                stats[3] += s * nch
                if total + s * nch > DENSE_SCAN_ABOVE * nch * w:
                    rescan = RESCAN_STEPS
                if s > 2 * SEEDS:
                    delta *= np.float32(0.5)
                elif 2 * s < SEEDS:
                    delta = delta * np.float32(2.0) if delta > 0 else _spread_delta(H)
            H, Hn = Hn, H
        return H

    @numba.njit(parallel=True, fastmath=False, cache=True, nogil=True, boundscheck=False)
    def forward_sparse(H0, indptr, sources, costs, R_steps, back):
        """``m`` sparse relaxation steps over CSR in-edges; returns ``H (w,)``."""
        m, w = R_steps.shape
        H = H0.copy()
        Hn = np.empty(w, np.float32)
        inf = np.float32(np.inf)
        for k in range(m):
            for b in prange(w):
                best = inf
                arg = np.int32(0)
                for e in range(indptr[b], indptr[b + 1]):
                    v = H[sources[e]] + costs[e]
                    if v < best:
                        best = v
                        arg = sources[e]
                Hn[b] = best + R_steps[k, b]
                back[k, b] = arg
            H, Hn = Hn, H
        return H


    def _single_threaded(kernel):
        """The same kernel compiled without a thread team, cached under its own name.

        (numba's on-disk cache is keyed by the function's qualified name and line,
        not by ``parallel``: a plain second ``njit`` of the same function would load
        whichever build was cached first.)
        """
        py = kernel.py_func
        name = py.__name__ + "_serial"
        fn = types.FunctionType(py.__code__, py.__globals__, name, py.__defaults__, py.__closure__)
        fn.__qualname__ = name
        fn.__doc__ = py.__doc__
        return numba.njit(parallel=False, fastmath=False, cache=True, nogil=True, boundscheck=False)(fn)

    # At small w a team's start-up and barrier per step cost more than the step itself.
    forward_dense_serial = _single_threaded(forward_dense)
    forward_sparse_serial = _single_threaded(forward_sparse)

# Per-step work below which one thread is faster than two (OpenMP, 2 cores, n = 300:
# dense w = 500 full scan 7.7 ms serial vs 4.6 ms threaded, pruned 3.1 vs 3.4; sparse
# E = 25k edges 10.0 vs 6.3 ms, E = 1.6k 0.6 vs 1.0 ms).
PARALLEL_MIN_DENSE = 1 << 18  # w^2
PARALLEL_MIN_EDGES = 1 << 13  # E


def dense_tiles(weighted):
    """``(tiles, row_floor, source_floor)`` of the weighted ``[source, target]`` matrix, cached.

    ``tiles (nch, w, CHUNK)`` float32: block ``c`` holds targets ``c*CHUNK ..
    c*CHUNK+CHUNK-1`` of every source row, contiguously, in the order a task
    reads them (``+inf`` padding). ``row_floor (nch, w)``: each source's
    cheapest cost into each block; ``source_floor (w,)``: into any target.
    """
    cached = weighted.solver_cache.get("cpu_tiles")
    if cached is None:
        L = weighted.matrix
        w = L.shape[0]
        nch = -(-w // CHUNK)
        P = np.full((w, nch * CHUNK), np.inf, dtype=np.float32)
        P[:, :w] = L
        tiles = np.ascontiguousarray(P.reshape(w, nch, CHUNK).transpose(1, 0, 2))
        row_floor = np.ascontiguousarray(tiles.min(axis=2))
        source_floor = np.ascontiguousarray(row_floor.min(axis=0))
        cached = (tiles, row_floor, source_floor)
        weighted.solver_cache["cpu_tiles"] = cached
    return cached


_layer_lock = threading.Lock()

#: ``DANCEKIT_SOLVER_THREADS``: ``auto`` (default: the cores other processes leave free,
#: read when a solve starts) or a number of threads.
THREADS_ENV = "DANCEKIT_SOLVER_THREADS"


def _own_running() -> int:
    """This process's threads that are running or runnable (``/proc/self/task/*/stat``),
    the reading one included: numba's team spins for a while after a parallel step."""
    n = 0
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return 1
    for t in tasks:
        try:
            with open(f"/proc/self/task/{t}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        n += state == "R"
    return max(n, 1)


def runnable_others() -> int | None:
    """Threads of *other* processes running or ready to run on this machine now
    (``/proc/loadavg`` less this process's own), or None where that is not known."""
    try:
        with open("/proc/loadavg") as f:
            running = int(f.read().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return None
    return max(0, running - _own_running())


def solver_threads() -> int:
    """Threads for a threaded kernel: ``DANCEKIT_SOLVER_THREADS``, else numba's pool
    narrowed to the cores that other processes leave free (at least 1).

    A threaded step waits at a barrier for its slowest thread; with another
    process on a core, that thread runs at a fraction of the speed and the
    whole team waits (measured here: the threaded dense DP slowed 2-8x beside
    one busy process, one thread at most 1.6x). So threads are only used
    where cores are idle.
    """
    pool = numba.get_num_threads()
    want = os.environ.get(THREADS_ENV, "auto").strip().lower()
    if want not in ("", "auto"):
        try:
            return max(1, min(pool, int(want)))
        except ValueError:
            from dancekit.errors import ArgumentError

            raise ArgumentError(f"{THREADS_ENV}={want!r}: give auto or a number of threads") from None
    others = runnable_others()
    if others is None:
        return pool
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(pool, cores - others))


def forward_pass_cpu(H0, weighted, R_steps, stats=None, prune: bool = True):
    """Numba forward relaxation with the signature of :func:`dancekit.solve.forward_pass_numpy`.

    ``stats``: optional ``(4,) int64`` array the dense kernel adds its work counts to
    (pruned steps, full-scan steps, (source, block) pairs relaxed, seed relaxations);
    ``prune=False`` scans every dense step in full (same result, for benchmarks).
    """
    if numba is None:  # pragma: no cover
        from dancekit.errors import DancekitError

        raise DancekitError("the cpu solver needs numba: pip install numba (or use solver 'numpy')")
    R_steps = np.ascontiguousarray(R_steps, dtype=np.float32)
    H0 = np.ascontiguousarray(H0, dtype=np.float32)
    m, w = R_steps.shape
    back = np.zeros((m, w), dtype=np.int32)
    if m == 0:
        return H0.copy(), back

    if weighted.is_sparse:
        parallel = weighted.n_edges >= PARALLEL_MIN_EDGES
    else:
        parallel = w * w >= PARALLEL_MIN_DENSE
    threads = solver_threads() if parallel else 1
    parallel = parallel and threads > 1

    def run():
        if weighted.is_sparse:
            kernel = forward_sparse if parallel else forward_sparse_serial
            return kernel(H0, weighted.in_indptr, weighted.in_sources, weighted.in_costs, R_steps, back)
        kernel = forward_dense if parallel else forward_dense_serial
        tiles, row_floor, source_floor = dense_tiles(weighted)
        counts = np.zeros(4, np.int64) if stats is None else stats
        n_parts = threads if parallel else 1
        return kernel(H0, tiles, row_floor, source_floor, R_steps, back, counts, prune, n_parts)

    previous = numba.get_num_threads()
    if parallel:
        numba.set_num_threads(threads)  # this thread's team size (numba keeps it per thread)
    try:
        # the 'workqueue' threading layer must not be entered by two threads at once
        if parallel and _threading_layer() == "workqueue":
            with _layer_lock:
                H = run()
        else:
            H = run()
    finally:
        if parallel:
            numba.set_num_threads(previous)
    return H, back


def _threading_layer():
    try:
        return numba.threading_layer()
    except ValueError:  # no parallel region has run yet
        return "workqueue"


class CpuSolver(ForwardPassSolver):
    """Multi-threaded numba DP, dense O(n w^2) with exact pruning, and sparse O(n E)."""

    name = "cpu"
    description = "multi-threaded numba dynamic programme (dense and sparse)"
    forward_pass = staticmethod(forward_pass_cpu)


@hookimpl
def dancekit_solvers():
    return [CpuSolver()]
