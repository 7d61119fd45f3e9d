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
import time

import numpy as np

from dancekit.hookspecs import hookimpl
from dancekit.plugins import ForwardPassSolver

numba = None  # imported with the kernels (:func:`kernels`), on the first solve that needs them

CHUNK = 64  # targets per block; its best/arg arrays (512 bytes) stay in L1
SEEDS = 48  # sources relaxed first to bound each block's minimum
DENSE_SCAN_ABOVE = 0.5  # share of (source, block) pairs surviving above which pruning stops
RESCAN_STEPS = 16  # full-scan steps before pruning is tried again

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

#: A process's first solves run numpy's forward pass (the same paths and costs, bit for
#: bit: tests/test_solve.py) instead of loading numba, whose import and first kernel load
#: cost ~0.7 s once per process. The rule is the ski-rental one: numpy runs while the
#: seconds it has spent, plus this solve's predicted seconds, stay within what loading
#: numba costs; then the kernels load. A process that needs the kernels anyway loses at
#: most that much, and one that does not never pays for them (a use-limited dance,
#: ``solve_varied``, solves up to 8 rounds of one chain: a 3-min song with the starter pack
#: took 15 rounds before that cap, 0.31-0.34 s in all on numpy). The prediction is this solve's relaxations
#: (steps x w^2, or steps x edges) at the rate numpy has reached here so far (its passes
#: pooled with :data:`NUMPY_RATE_PRIOR`, see :data:`RATE_PRIOR_SECONDS`), kept apart for
#: dense and sparse graphs;
#: measured on a 2-core machine, numpy's dense pass relaxes 2.2-2.7e9 a second at
#: w <= 1000, 1.9e9 at w = 2000 and 1.4e9 at 4000, its sparse pass 1.5-2.0e8 edges a
#: second. ``0.0`` always loads the kernels.
NUMPY_FIRST_SECONDS = 0.7
NUMPY_RATE_PRIOR = {"dense": 1.5e9, "sparse": 1.5e8}
_numpy_done: dict = {}  # kind ("dense", "sparse") -> [relaxations, seconds] numpy has run in this process
_numpy_excess = 0.0  # seconds numpy has taken beyond what the kernels would have (KERNEL_RATE_PRIOR)
#: The prior rate counts as this many seconds of numpy measured: a first pass of a few
#: steps, mostly overhead, would otherwise set the rate (with the last pass's rate alone,
#: subcities' plan, which fits numpy, went to the kernels after 2 of its 344 passes: the
#: DP took 1.7 s, where numpy runs its 8 rounds in 0.8 s).
RATE_PRIOR_SECONDS = 0.05
_kernels = None
#: The work still planned for the problem at hand (:meth:`CpuSolver.plan`), or None. With a
#: plan, numpy runs on past the seconds budget while what it costs beyond the kernels
#: (:data:`KERNEL_RATE_PRIOR`), in this process so far and in all that is planned, stays
#: within loading them (the ski-rental rule again, its rent the excess over the kernels: a
#: batch worker that dances many songs loads them once the excess adds up); otherwise the
#: rule above holds. Without the plan, subcities
#: (462 s, 1041 beats) with the starter pack ran 7 of its 8 rounds on numpy (0.69 s) and
#: then loaded the kernels (0.63 s) for the last one; on that pack's 473 segments the
#: serial kernel relaxes only 1.07x as fast as numpy (measured 2.6e9 against 2.4e9 a
#: second). The plan does not load the kernels early: numpy's rate, read on small passes,
#: is mostly their overhead, and a choice made on it loaded the kernels (1.0 s) for a
#: kNN cha-cha pack's hacienda whose rounds all took 0.44 s on numpy.
_planned: float | None = None
#: Relaxations a second the kernels reach on real packs, for the plan's choice (2 cores,
#: measured: dense 2.6e9 serial at w = 473, 3.7-5.1e9 threaded at w = 623-643, where the
#: pruning rarely fires; sparse 6.8e8 edges a second on the 20,000-segment kNN graph,
#: numpy 1.7e8).
KERNEL_RATE_PRIOR = {"dense": 2.5e9, "sparse": 6e8}


def kernels():
    """The numba kernels (:mod:`dancekit_plugins.cpu_kernels`), imported on first use."""
    global _kernels, numba
    if _kernels is None:
        try:
            import numba as nb

            from . import cpu_kernels
        except ImportError:  # pragma: no cover
            from dancekit.errors import DancekitError

            raise DancekitError("the cpu solver needs numba: pip install numba (or use solver 'numpy')") from None
        numba, _kernels = nb, cpu_kernels
    return _kernels


def numpy_seconds() -> float:
    """Seconds numpy's forward passes have taken in this process."""
    return sum(seconds for _, seconds in _numpy_done.values())


def numpy_rate(kind: str) -> float:
    """Relaxations a second numpy has reached here on ``kind`` graphs: all its passes so far,
    and :data:`NUMPY_RATE_PRIOR` as if it were :data:`RATE_PRIOR_SECONDS` more of them."""
    work, seconds = _numpy_done.get(kind, (0.0, 0.0))
    return (RATE_PRIOR_SECONDS * NUMPY_RATE_PRIOR[kind] + work) / (RATE_PRIOR_SECONDS + seconds)


def _numpy_work(weighted, m: int, w: int) -> float | None:
    """The relaxations of this solve when it should run on numpy (see
    :data:`NUMPY_FIRST_SECONDS`), else None."""
    if _kernels is not None:
        return None
    work = float(m) * (weighted.n_edges if weighted.is_sparse else float(w) * w)
    kind = "sparse" if weighted.is_sparse else "dense"
    rate = numpy_rate(kind)
    if _planned is not None and _planned >= work and \
            _numpy_excess + _planned / rate - _planned / KERNEL_RATE_PRIOR[kind] <= NUMPY_FIRST_SECONDS:
        return work  # what numpy costs over the kernels, in this process so far and still to come, fits the load
    if numpy_seconds() + work / rate > NUMPY_FIRST_SECONDS:
        return None
    return work


def _forward_numpy_timed(H0, weighted, R_steps, work: float):
    """numpy's forward pass, its work and seconds kept for the next :func:`_numpy_work`."""
    global _planned, _numpy_excess
    from dancekit.solve import forward_pass_numpy

    t = time.perf_counter()
    out = forward_pass_numpy(H0, weighted, R_steps)
    spent = time.perf_counter() - t
    kind = "sparse" if weighted.is_sparse else "dense"
    _numpy_excess += spent - work / KERNEL_RATE_PRIOR[kind]
    if _planned is not None:
        _planned -= work
    if spent > 0:
        done = _numpy_done.setdefault(kind, [0.0, 0.0])
        done[0] += work
        done[1] += spent
    return out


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
    R_steps = np.ascontiguousarray(R_steps, dtype=np.float32)
    H0 = np.ascontiguousarray(H0, dtype=np.float32)
    m, w = R_steps.shape
    back = np.zeros((m, w), dtype=np.int32)
    if m == 0:
        return H0.copy(), back
    work = _numpy_work(weighted, m, w) if stats is None and prune else None
    if work is not None:
        return _forward_numpy_timed(H0, weighted, R_steps, work)
    k = kernels()

    if weighted.is_sparse:
        parallel = weighted.n_edges >= PARALLEL_MIN_EDGES
    else:
        parallel = w * w >= PARALLEL_MIN_DENSE
    threads = solver_threads() if parallel else 1
    parallel = parallel and threads > 1

    def run():
        if weighted.is_sparse:
            kernel = k.forward_sparse if parallel else k.forward_sparse_serial
            return kernel(H0, weighted.in_indptr, weighted.in_sources, weighted.in_costs, R_steps, back)
        kernel = k.forward_dense if parallel else k.forward_dense_serial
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

    def plan(self, relaxations):
        """Keep the work still to come (:data:`_planned`) for the numpy-or-kernels choice."""
        global _planned
        _planned = None if relaxations is None else float(relaxations)


@hookimpl
def dancekit_solvers():
    return [CpuSolver()]
