"""The cpu solver's numba kernels (see :mod:`dancekit_plugins.solver_cpu` for the
method). A module of their own so that loading the solver plugin does not import
numba: :func:`dancekit_plugins.solver_cpu.kernels` imports this on the first solve
that needs it (numba's import and its first kernel load cost ~0.9 s a process).
"""
from __future__ import annotations

import types

import numba
import numpy as np
from numba import prange

from .solver_cpu import CHUNK, DENSE_SCAN_ABOVE, RESCAN_STEPS, SEEDS  # noqa: F401 (frozen into the kernels)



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

