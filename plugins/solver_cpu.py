"""The multi-threaded CPU solver: numba kernels, one thread team per relaxation step.

Dense step: the targets are cut into chunks of ``CHUNK`` and the chunks run in
parallel (``prange``); within a chunk the loop runs over sources ``a`` in
ascending order and, innermost, over the chunk's targets (SIMD
compare-and-select, strict ``<``, so the lowest source wins a tie exactly as
``np.argmin``). The weighted ``[source, target]`` matrix is re-laid out once
(cached on the weighted transitions) as blocks ``(chunk, source, target in
chunk)`` so that each task streams contiguous memory: reading ``L[a, b0:b1]``
row by row strides 4 KiB per row at w = 1000 and ran 2x slower (hardware
prefetchers stop at page boundaries). Sparse step:
one parallel iteration per target over its CSR in-edges, O(E) per step.

The arithmetic is the reference's (float32, see :mod:`dancekit.solve`) and
``fastmath=False``, so paths and costs equal the numpy solver's bit for bit.
Kernels are compiled once and cached on disk (``cache=True``; set
``NUMBA_CACHE_DIR``); the first compile takes a few seconds.
"""
from __future__ import annotations

import threading

import numpy as np

from dancekit.hookspecs import hookimpl
from dancekit.plugins import Solver
from dancekit.solve import solve_chain_with

try:
    import numba
    from numba import prange
except ImportError:  # pragma: no cover - numba comes with librosa
    numba = None

CHUNK = 64  # targets per parallel task; its best/arg arrays (512 bytes) stay in L1

if numba is not None:

    @numba.njit(parallel=True, fastmath=False, cache=True, nogil=True, boundscheck=False)
    def forward_dense(H0, tiles, R_steps, back):
        """``m`` dense relaxation steps on the tiled matrix; fills ``back (m, w)``; returns ``H (w,)``.

        ``tiles (nch, w, CHUNK)``: ``tiles[c, a, i] = L[a, c*CHUNK + i]`` (+inf padding), so
        each parallel task streams one contiguous block. Sources are taken four at a
        time: a tournament among the four (earlier source wins ties) and one strict
        ``<`` against the running best keep the lowest-index tie rule of ``np.argmin``.
        """
        m, w = R_steps.shape
        nch = tiles.shape[0]
        H = H0.copy()
        Hn = np.empty(w, np.float32)
        best = np.empty((nch, CHUNK), np.float32)
        arg = np.empty((nch, CHUNK), np.int32)
        inf = np.float32(np.inf)
        for k in range(m):
            for c in prange(nch):
                tile = tiles[c]
                bb = best[c]
                ag = arg[c]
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
                b0 = c * CHUNK
                for i in range(min(CHUNK, w - b0)):
                    Hn[b0 + i] = bb[i] + R_steps[k, b0 + i]
                    back[k, b0 + i] = ag[i]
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


    # The same kernels without a thread team: at small w a team's start-up and
    # barrier per step cost more than the step itself.
    forward_dense_serial = numba.njit(parallel=False, fastmath=False, cache=True, nogil=True,
                                      boundscheck=False)(forward_dense.py_func)
    forward_sparse_serial = numba.njit(parallel=False, fastmath=False, cache=True, nogil=True,
                                       boundscheck=False)(forward_sparse.py_func)

PARALLEL_MIN_WORK = 1 << 19  # per-step work (w^2 dense, E sparse) below which one thread is faster


def dense_tiles(weighted) -> np.ndarray:
    """``(nch, w, CHUNK)`` float32 blocks of the weighted ``[source, target]`` matrix, cached.

    Block ``c`` holds targets ``c*CHUNK .. c*CHUNK+CHUNK-1`` of every source row,
    contiguously, in the order a parallel task reads them (``+inf`` padding).
    """
    tiles = weighted.solver_cache.get("cpu_tiles")
    if tiles is None:
        L = weighted.matrix
        w = L.shape[0]
        nch = -(-w // CHUNK)
        P = np.full((w, nch * CHUNK), np.inf, dtype=np.float32)
        P[:, :w] = L
        tiles = np.ascontiguousarray(P.reshape(w, nch, CHUNK).transpose(1, 0, 2))
        weighted.solver_cache["cpu_tiles"] = tiles
    return tiles


_layer_lock = threading.Lock()


def forward_pass_cpu(H0, weighted, R_steps):
    """Numba forward relaxation with the signature of :func:`dancekit.solve.forward_pass_numpy`."""
    if numba is None:  # pragma: no cover
        from dancekit.errors import DancekitError

        raise DancekitError("the cpu solver needs numba: pip install numba (or use solver 'numpy')")
    R_steps = np.ascontiguousarray(R_steps, dtype=np.float32)
    H0 = np.ascontiguousarray(H0, dtype=np.float32)
    m, w = R_steps.shape
    back = np.zeros((m, w), dtype=np.int32)
    if m == 0:
        return H0.copy(), back

    work = weighted.n_edges if weighted.is_sparse else w * w
    parallel = work >= PARALLEL_MIN_WORK and numba.get_num_threads() > 1

    def run():
        if weighted.is_sparse:
            kernel = forward_sparse if parallel else forward_sparse_serial
            return kernel(H0, weighted.in_indptr, weighted.in_sources, weighted.in_costs, R_steps, back)
        kernel = forward_dense if parallel else forward_dense_serial
        return kernel(H0, dense_tiles(weighted), R_steps, back)

    # the 'workqueue' threading layer must not be entered by two threads at once
    if parallel and _threading_layer() == "workqueue":
        with _layer_lock:
            H = run()
    else:
        H = run()
    return H, back


def _threading_layer():
    try:
        return numba.threading_layer()
    except ValueError:  # no parallel region has run yet
        return "workqueue"


class CpuSolver(Solver):
    """Multi-threaded numba DP, dense O(n w^2) and sparse O(n E)."""

    name = "cpu"
    description = "multi-threaded numba dynamic programme (dense and sparse)"

    def solve_chain(self, scores, transitions, lam, start=None, end=None):
        return solve_chain_with(forward_pass_cpu, scores, transitions, lam, start=start, end=end)


@hookimpl
def dancekit_solvers():
    return [CpuSolver()]
