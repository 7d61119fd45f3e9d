"""The choreography dynamic programme (paper sections 5.2-5.3).

For music segments ``j = 0..n-1`` choose motion segments ``u_j`` in
``0..w-1`` minimising (eq. 3)::

    F(u) = sum_j R[j, u_j] + lam * sum_{j>=1} T[u_{j-1}, u_j]

exactly. ``R (n, w)`` is the rating (lower is better), ``T (w, w)`` the
transition cost from motion segment ``a`` to ``b`` (``np.inf`` = no edge).

:func:`solve` fixes the division segments (5.3.1) and the user's pins, cuts
the music into parts between fixed points, solves the parts in a thread pool
with a :class:`~dancekit.plugins.Solver` and stitches the path. A part with
both ends fixed is solved by the two-way DP (5.3.2, eqs. 4-8): a forward
pass from the start and a backward pass from the end that meet at ``tau``;
a part with one end or no end fixed by the one-way Viterbi DP.

Arithmetic, shared by every solver so that paths agree bit for bit
------------------------------------------------------------------
* The weighted costs ``L = float32(lam) * T`` are computed once, in float32,
  by :meth:`Transitions.weighted` (forbidden edges stay ``inf`` even for
  ``lam = 0``). Kernels never multiply, so no fused multiply-add can change a
  rounding.
* The accumulated cost ``H`` is float32. One relaxation step is
  ``H'[b] = (min_a H[a] + L[a, b]) + R[k, b]``: one float32 add per edge, a
  strict ``<`` scan over sources in ascending order (the lowest source index
  wins a tie, as ``np.argmin``) and one float32 add of the rating.
* Back-pointers are int32; for a state no finite path reaches they are
  unspecified (never followed).
* The objective returned by :func:`solve` is recomputed from ``R`` and ``T``
  in float64 by :func:`objective`; the solvers' float32 DP values agree with
  it to float32 rounding.
"""
from __future__ import annotations

import itertools
import os
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .defaults import DEFAULT_GAP, DEFAULT_LAMBDA
from .errors import ArgumentError, DancekitError, SynthesisError

__all__ = [
    "Transitions", "SolveResult", "divisions", "solve", "objective", "brute_force",
    "solve_chain_with", "forward_pass_numpy", "DEFAULT_LAMBDA", "DEFAULT_GAP",
]


# -- transitions -----------------------------------------------------------------
class Transitions:
    """Transition costs between motion segments, dense or sparse.

    Build with :meth:`dense`, :meth:`sparse` or :meth:`from_dense`.

    Dense storage: ``matrix (w, w)`` float32, C-contiguous, indexed
    ``[source, target]``. The forward relaxation of every solver runs its
    inner loop over *targets* for a fixed source (``H[a] + matrix[a, b0:b1]``,
    one work-item per target on OpenCL, whose neighbours read neighbouring
    addresses), so rows are read contiguously. The backward pass uses
    :meth:`reversed`, which holds the transposed copy, C-contiguous too.

    Sparse storage: the in-edges of each target, CSR: ``in_indptr (w+1,)``
    int64, ``in_sources (E,)`` int32 ascending within each target, and
    ``in_costs (E,)`` float32. Only finite edges are kept.
    """

    def __init__(self, w: int, matrix=None, in_indptr=None, in_sources=None, in_costs=None):
        self.w = int(w)
        self.matrix = matrix
        self.in_indptr = in_indptr
        self.in_sources = in_sources
        self.in_costs = in_costs
        self._weighted: dict = {}
        self._reversed: Transitions | None = None
        #: solver-owned caches (e.g. device buffers), keyed by the solver
        self.solver_cache: dict = {}

    # construction
    @classmethod
    def dense(cls, T) -> "Transitions":
        """Dense transitions from ``T (w, w)`` (``inf`` = forbidden edge)."""
        T = np.asarray(T)
        if T.ndim != 2 or T.shape[0] != T.shape[1] or T.shape[0] == 0:
            raise ArgumentError(f"transition matrix must be square (w, w) with w >= 1, got shape {T.shape}")
        T = np.ascontiguousarray(T, dtype=np.float32)
        _check_costs(T, "transition matrix")
        return cls(T.shape[0], matrix=T)

    @classmethod
    def sparse(cls, sources, targets, costs, w: int) -> "Transitions":
        """Sparse transitions from edge lists ``sources, targets, costs (E,)``.

        ``inf`` costs are dropped (no edge); a duplicated edge is an error.
        """
        w = int(w)
        if w < 1:
            raise ArgumentError(f"number of motion segments w must be >= 1, got {w}")
        src = np.asarray(sources).astype(np.int64, copy=False).ravel()
        dst = np.asarray(targets).astype(np.int64, copy=False).ravel()
        c = np.asarray(costs, dtype=np.float32).ravel()
        if not (src.shape == dst.shape == c.shape):
            raise ArgumentError(f"sources, targets and costs must have the same length, got "
                                f"{src.shape[0]}, {dst.shape[0]}, {c.shape[0]}")
        if src.size and (src.min() < 0 or src.max() >= w or dst.min() < 0 or dst.max() >= w):
            raise ArgumentError(f"edge endpoints must lie in [0, {w}); fix the edge list")
        _check_costs(c, "edge costs")
        keep = np.isfinite(c)
        src, dst, c = src[keep], dst[keep], c[keep]
        key = dst * w + src
        order = np.argsort(key, kind="stable")
        key, src, dst, c = key[order], src[order], dst[order], c[order]
        if key.size > 1 and np.any(key[1:] == key[:-1]):
            i = int(np.flatnonzero(key[1:] == key[:-1])[0])
            raise ArgumentError(f"edge {src[i]} -> {dst[i]} is given twice; keep one cost per edge")
        indptr = np.zeros(w + 1, dtype=np.int64)
        np.cumsum(np.bincount(dst, minlength=w), out=indptr[1:])
        return cls(w, in_indptr=indptr, in_sources=src.astype(np.int32),
                   in_costs=np.ascontiguousarray(c, dtype=np.float32))

    @classmethod
    def from_dense(cls, T, keep=None) -> "Transitions":
        """Sparse transitions holding the edges of ``T`` where ``keep (w, w)`` bool.

        By default every finite edge is kept.
        """
        Tm = cls.dense(T).matrix
        mask = np.isfinite(Tm) if keep is None else (np.asarray(keep, dtype=bool) & np.isfinite(Tm))
        if mask.shape != Tm.shape:
            raise ArgumentError(f"keep mask must have shape {Tm.shape}, got {mask.shape}")
        a, b = np.nonzero(mask)
        return cls.sparse(a, b, Tm[a, b], Tm.shape[0])

    # properties
    @property
    def is_sparse(self) -> bool:
        return self.matrix is None

    @property
    def n_edges(self) -> int:
        """Number of finite (allowed) edges."""
        if self.is_sparse:
            return int(self.in_sources.shape[0])
        return int(np.count_nonzero(np.isfinite(self.matrix)))

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        return f"Transitions({kind}, w={self.w}, n_edges={self.n_edges})"

    def cost(self, a, b) -> np.ndarray:
        """Cost of the edges ``a -> b`` (broadcast int arrays); ``inf`` where absent."""
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        if not self.is_sparse:
            return self.matrix[a, b]
        a, b = np.broadcast_arrays(a, b)
        key = b * self.w + a
        keys = self._in_keys()
        pos = np.searchsorted(keys, key)
        pos_c = np.minimum(pos, max(keys.size - 1, 0))
        found = (pos < keys.size) & (keys[pos_c] == key) if keys.size else np.zeros(key.shape, bool)
        out = np.full(key.shape, np.inf, dtype=np.float32)
        out[found] = self.in_costs[pos_c[found]]
        return out

    def submatrix(self, nodes) -> np.ndarray:
        """``(C, C)`` float32 costs among ``nodes (C,)`` (distinct ints), ``[i, j]`` the edge
        ``nodes[i] -> nodes[j]``, ``inf`` where absent: for a sparse graph from the nodes'
        own in-edges (a few hundred nodes of a 20,000-segment graph in well under 1 ms,
        where :meth:`cost` over every pair searches all its edges)."""
        nodes = np.asarray(nodes, dtype=np.int64)
        if not self.is_sparse:
            return self.matrix[np.ix_(nodes, nodes)]
        C = nodes.size
        out = np.full((C, C), np.inf, dtype=np.float32)
        pos = np.full(self.w, -1, dtype=np.int64)
        pos[nodes] = np.arange(C)
        starts, ends = self.in_indptr[nodes], self.in_indptr[nodes + 1]
        counts = ends - starts
        edge = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))
        col = np.repeat(np.arange(C), counts)
        row = pos[self.in_sources[edge]]
        inside = row >= 0
        out[row[inside], col[inside]] = self.in_costs[edge[inside]]
        return out

    def cheapest_before(self, node: int, k: int) -> np.ndarray:
        """The (at most) ``k`` sources of the cheapest edges into ``node``, int64."""
        if self.is_sparse:
            lo, hi = self.in_indptr[node], self.in_indptr[node + 1]
            return _cheapest(self.in_sources[lo:hi], self.in_costs[lo:hi], k)
        return _cheapest(np.arange(self.w), self.matrix[:, node], k)

    def cheapest_after(self, node: int, k: int) -> np.ndarray:
        """The (at most) ``k`` targets of the cheapest edges out of ``node``, int64."""
        if self.is_sparse:
            return self.reversed().cheapest_before(node, k)
        return _cheapest(np.arange(self.w), self.matrix[node], k)

    def _in_keys(self) -> np.ndarray:
        if "_keys" not in self.solver_cache:
            tgt = np.repeat(np.arange(self.w, dtype=np.int64), np.diff(self.in_indptr))
            self.solver_cache["_keys"] = tgt * self.w + self.in_sources
        return self.solver_cache["_keys"]

    def to_dense(self) -> np.ndarray:
        """The ``(w, w)`` float32 matrix ``[source, target]``, ``inf`` where no edge."""
        if not self.is_sparse:
            return self.matrix
        T = np.full((self.w, self.w), np.inf, dtype=np.float32)
        tgt = np.repeat(np.arange(self.w), np.diff(self.in_indptr))
        T[self.in_sources, tgt] = self.in_costs
        return T

    def weighted(self, lam: float) -> "Transitions":
        """The same graph with costs ``float32(lam) * T`` (``inf`` kept), cached."""
        key = float(np.float32(lam))
        got = self._weighted.get(key)
        if got is None:
            lam32 = np.float32(lam)
            if self.is_sparse:
                got = Transitions(self.w, in_indptr=self.in_indptr, in_sources=self.in_sources,
                                  in_costs=np.multiply(self.in_costs, lam32, dtype=np.float32))
            else:
                with np.errstate(invalid="ignore"):
                    L = np.multiply(self.matrix, lam32, dtype=np.float32)
                L[np.isinf(self.matrix)] = np.inf  # 0 * inf must stay forbidden
                got = Transitions(self.w, matrix=L)
            self._weighted[key] = got
        return got

    def reversed(self) -> "Transitions":
        """The graph with every edge turned round (``T.T``), cached."""
        if self._reversed is None:
            if self.is_sparse:
                tgt = np.repeat(np.arange(self.w, dtype=np.int64), np.diff(self.in_indptr))
                r = Transitions.sparse(tgt, self.in_sources, self.in_costs, self.w)
            else:
                r = Transitions(self.w, matrix=np.ascontiguousarray(self.matrix.T))
            r._reversed = self
            self._reversed = r
        return self._reversed


def _cheapest(ids: np.ndarray, costs: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` of ``ids`` with the lowest finite ``costs`` (ties in ``ids`` order), int64."""
    ok = np.isfinite(costs)
    ids, costs = ids[ok], costs[ok]
    return ids[np.argsort(costs, kind="stable")[:k]].astype(np.int64)


def _check_costs(c: np.ndarray, what: str) -> None:
    if np.isnan(c).any():
        raise ArgumentError(f"{what} contains NaN; use np.inf for a forbidden transition")
    if np.isneginf(c).any():
        raise ArgumentError(f"{what} contains -inf; costs must be finite or +inf (forbidden)")


def as_transitions(transitions) -> Transitions:
    """A :class:`Transitions` from itself or a dense ``(w, w)`` array."""
    if isinstance(transitions, Transitions):
        return transitions
    return Transitions.dense(transitions)


# -- objective, divisions, brute force --------------------------------------------
def objective(R, transitions, lam: float, path, phrase_starts=(), phrase_transitions=None) -> float:
    """Eq. 3 for ``path (n,)``, in float64: ``sum R[j, u_j] + lam sum T[u_{j-1}, u_j]``.

    At the music segments ``j`` in ``phrase_starts`` the transition into
    ``j`` costs ``phrase_transitions``' ``T'[u_{j-1}, u_j]`` instead.
    A forbidden transition makes it ``inf`` (also for ``lam = 0``).
    """
    R = np.asarray(R)
    tr = as_transitions(transitions)
    path = np.asarray(path, dtype=np.int64)
    rating = R[np.arange(path.shape[0]), path].astype(np.float64).sum()
    t = tr.cost(path[:-1], path[1:]).astype(np.float64)
    if phrase_transitions is not None and len(path) > 1:
        j = np.asarray([k for k in phrase_starts if 1 <= k < len(path)], dtype=np.int64)
        if j.size:
            t[j - 1] = as_transitions(phrase_transitions).cost(path[j - 1], path[j])
    if np.isinf(t).any():
        return float("inf")
    return float(rating + float(lam) * t.sum())


def divisions(R, g: float = DEFAULT_GAP) -> list[int]:
    """Division segments (5.3.1): music segments with one clearly best motion.

    Parameters
    ----------
    R : ndarray (n, w)
        Rating, lower is better.
    g : float
        A music segment ``j`` is a division segment when its second-best rating
        exceeds its best by more than ``g`` (``second - best > g``).

    Returns
    -------
    list of int
        Ascending ``j``; each is to be fixed to ``argmin R[j]``.
    """
    R = np.asarray(R, dtype=np.float32)
    if R.ndim != 2 or R.shape[1] < 2:
        return []
    two = np.partition(R, 1, axis=1)[:, :2]
    with np.errstate(invalid="ignore"):
        gap = two[:, 1].astype(np.float64) - two[:, 0].astype(np.float64)
    return [int(j) for j in np.flatnonzero(gap > g)]


def brute_force(R, T, lam: float = DEFAULT_LAMBDA, pins: dict | None = None, phrase_starts=(),
                phrase_transitions=None):
    """Exhaustive minimum of eq. 3 over all ``w**n`` paths (tests only), with
    ``phrase_transitions`` into the ``phrase_starts`` as :func:`solve`.

    Returns ``(path (n,) int64, cost float)``; ``(None, inf)`` when no path is
    feasible. Costs are float64.
    """
    R = np.asarray(R, dtype=np.float64)
    n, w = R.shape
    Td = as_transitions(T).to_dense().astype(np.float64)
    if w ** n > 5_000_000:
        raise ArgumentError(f"brute force over {w}**{n} paths is too large")
    paths = np.array(list(itertools.product(range(w), repeat=n)), dtype=np.int64).reshape(-1, n)
    cost = R[np.arange(n), paths].sum(axis=1)
    if n > 1:
        t = Td[paths[:, :-1], paths[:, 1:]]
        if phrase_transitions is not None:
            Ta = as_transitions(phrase_transitions).to_dense().astype(np.float64)
            for j in phrase_starts:
                t[:, j - 1] = Ta[paths[:, j - 1], paths[:, j]]
        tsum = np.where(np.isinf(t), np.inf, float(lam) * np.where(np.isinf(t), 0.0, t)).sum(axis=1)
        cost = cost + tsum
    for j, u in (pins or {}).items():
        cost = np.where(paths[:, j] == u, cost, np.inf)
    k = int(np.argmin(cost))
    if not np.isfinite(cost[k]):
        return None, float("inf")
    return paths[k], float(cost[k])


# -- the chain driver shared by all solvers ---------------------------------------
ForwardPass = Callable[[np.ndarray, Transitions, np.ndarray], "tuple[np.ndarray, np.ndarray]"]


def forward_pass_numpy(H0: np.ndarray, weighted: Transitions, R_steps: np.ndarray):
    """Reference forward relaxation, numpy, vectorised over ``w`` per step.

    Parameters
    ----------
    H0 : ndarray (w,) float32
        Accumulated cost before the first step (``inf`` = unreachable).
    weighted : Transitions
        ``transitions.weighted(lam)``.
    R_steps : ndarray (m, w) float32
        The rating added at each step.

    Returns
    -------
    H : ndarray (w,) float32
        ``H_k[b] = min_a(H_{k-1}[a] + L[a, b]) + R_steps[k-1, b]`` after ``m`` steps.
    back : ndarray (m, w) int32
        ``back[k, b]`` = the minimising ``a`` of step ``k`` (lowest on ties).
    """
    m, w = R_steps.shape
    H = np.asarray(H0, dtype=np.float32).copy()
    back = np.zeros((m, w), dtype=np.int32)
    if not weighted.is_sparse:
        # One row per target over its sources, so the argmin runs along contiguous memory:
        # one transposed copy per pass (not kept: the graph's weighted copies are cached per
        # lambda, and a kept transpose would double them) and one reused buffer. Over
        # ``H[:, None] + L`` and an argmin down the columns (which numpy copies into a
        # transposed array each step) this halves a 3-min song's solve with the starter pack
        # (w = 473: 0.041 -> 0.019 s a round on a 2-core machine).
        LT = np.ascontiguousarray(weighted.matrix.T)  # (target b, source a)
        M = np.empty((w, w), dtype=np.float32)
        targets = np.arange(w)
        for k in range(m):
            np.add(LT, H, out=M)
            a = M.argmin(axis=1)
            back[k] = a
            H = M[targets, a] + R_steps[k]
        return H, back
    indptr, src, c = weighted.in_indptr, weighted.in_sources, weighted.in_costs
    counts = np.diff(indptr)
    nonempty = np.flatnonzero(counts)
    starts = indptr[:-1][nonempty]
    seg = np.repeat(np.arange(w), counts)
    big = np.int32(np.iinfo(np.int32).max)
    for k in range(m):
        Hn = np.full(w, np.inf, dtype=np.float32)
        a = np.zeros(w, dtype=np.int32)
        if src.size:
            vals = H[src] + c
            mins = np.minimum.reduceat(vals, starts)
            Hn[nonempty] = mins
            cand = np.where(vals == Hn[seg], src, big)
            a[nonempty] = np.minimum.reduceat(cand, starts)
            a[a == big] = 0
        back[k] = a
        H = Hn + R_steps[k]
    return H, back


def _backtrack(back: np.ndarray, last: int) -> np.ndarray:
    """States ``s_0..s_m`` from back-pointers ``back (m, w)`` and ``s_m = last``."""
    m = back.shape[0]
    states = np.empty(m + 1, dtype=np.int64)
    states[m] = last
    for k in range(m - 1, -1, -1):
        states[k] = back[k, states[k + 1]]
    return states


def _masked(row: np.ndarray, fixed: int | None) -> np.ndarray:
    h = np.array(row, dtype=np.float32)
    if fixed is not None:
        keep = h[fixed]
        h[:] = np.inf
        h[fixed] = keep
    return h


def _relax(forward_pass: ForwardPass, H0, L: Transitions, R_steps, alt: Transitions | None = None, alt_rows=()):
    """``forward_pass(H0, L, R_steps)``, except that the steps ``alt_rows``
    (rows of ``R_steps``) relax over the weighted graph ``alt``: the pass is
    cut at those rows, so any solver's kernel runs them unchanged."""
    rows = sorted({int(r) for r in alt_rows if 0 <= int(r) < len(R_steps)})
    if alt is None or not rows:
        return forward_pass(H0, L, R_steps)
    H, backs, i = H0, [], 0
    for r in rows:
        if r > i:
            H, b = forward_pass(H, L, R_steps[i:r])
            backs.append(b)
        H, b = forward_pass(H, alt, R_steps[r:r + 1])
        backs.append(b)
        i = r + 1
    if i < len(R_steps):
        H, b = forward_pass(H, L, R_steps[i:])
        backs.append(b)
    return H, np.concatenate(backs)


def solve_chain_with(forward_pass: ForwardPass, R, transitions, lam: float,
                     start: int | None = None, end: int | None = None, concurrent: bool = False,
                     phrase_starts=(), phrase_transitions: Transitions | None = None):
    """Solve one part with a solver's forward relaxation.

    Both ends fixed: the two-way DP (eqs. 4-8). The forward pass ``H_F`` runs
    from ``start`` over segments ``0..tau``; the backward pass runs from
    ``end`` over ``n-1..tau+1`` on the reversed graph and one more step
    without rating gives ``H_B(tau, u)`` = the cheapest completion after
    ``u`` at ``tau`` (``R[tau]`` is counted once, in ``H_F``); ``F_min =
    min_u H_F(tau, u) + H_B(tau, u)``. Any ``tau`` gives the same optimum;
    dancekit meets in the middle, ``tau = (n-1) // 2``, so the two passes
    (run concurrently when ``concurrent``) do half the steps each.

    Otherwise the one-way Viterbi DP, from the start (or from the end on the
    reversed graph when only the end is fixed).

    ``phrase_starts`` (music segments ``1..n-1``) enter over the graph
    ``phrase_transitions`` (same edges, other costs) instead of ``transitions``:
    a phrase's first segment may cost its natural successor more, so that the
    dance changes move where the music starts a phrase.

    Returns ``(path (n,) int64, cost float)``; raises :class:`SynthesisError`
    when no finite path exists.
    """
    R = np.ascontiguousarray(R, dtype=np.float32)
    n, w = R.shape
    tr = as_transitions(transitions)
    L = tr.weighted(lam)
    alt = None if phrase_transitions is None else as_transitions(phrase_transitions)
    starts = [int(j) for j in phrase_starts if 1 <= int(j) < n] if alt is not None else []
    if n == 0:
        return np.zeros(0, dtype=np.int64), 0.0
    if start is None and end is not None:
        path, cost = solve_chain_with(forward_pass, R[::-1], tr.reversed(), lam, start=end,
                                      phrase_starts=[n - j for j in starts],
                                      phrase_transitions=None if alt is None else alt.reversed())
        return path[::-1].copy(), cost
    A = alt.weighted(lam) if starts else None
    if end is None or n == 1:
        H0 = _masked(R[0], start)
        if n == 1 and end is not None:
            H0 = _masked(H0, end)
        H, back = _relax(forward_pass, H0, L, R[1:], A, [j - 1 for j in starts])
        last = int(np.argmin(H))
        cost = float(H[last])
        if not np.isfinite(cost):
            raise SynthesisError(_no_path(n, start, end))
        return _backtrack(back, last), cost

    tau = (n - 1) // 2
    HF0 = _masked(R[0], start)
    RF = R[1:tau + 1]
    C0 = _masked(R[n - 1], end)
    RB = np.concatenate([R[tau + 1:n - 1][::-1], np.zeros((1, w), np.float32)])
    LB = tr.reversed().weighted(lam)
    AB = alt.reversed().weighted(lam) if starts else None
    rows_f = [j - 1 for j in starts if j <= tau]      # RF[k] enters segment k + 1
    rows_b = [n - 1 - j for j in starts if j > tau]   # RB[k] is the step into segment n - 1 - k
    if concurrent:
        with ThreadPoolExecutor(2) as ex:
            fut_f = ex.submit(_relax, forward_pass, HF0, L, RF, A, rows_f)
            HB, back_b = _relax(forward_pass, C0, LB, RB, AB, rows_b)
            HF, back_f = fut_f.result()
    else:
        HF, back_f = _relax(forward_pass, HF0, L, RF, A, rows_f)
        HB, back_b = _relax(forward_pass, C0, LB, RB, AB, rows_b)
    total = HF + HB
    u_tau = int(np.argmin(total))
    cost = float(total[u_tau])
    if not np.isfinite(cost):
        raise SynthesisError(_no_path(n, start, end))
    path = np.empty(n, dtype=np.int64)
    path[:tau + 1] = _backtrack(back_f, u_tau)
    # back_b[k] maps a state at segment n-2-k to its successor at n-1-k
    path[tau:] = _backtrack(back_b, u_tau)[::-1]
    return path, cost


def _no_path(n, start, end) -> str:
    ends = []
    if start is not None:
        ends.append(f"starting at motion segment {start}")
    if end is not None:
        ends.append(f"ending at motion segment {end}")
    how = " and ".join(ends) or "at all"
    return (f"no feasible motion path of {n} segments {how}: the transition graph has no such path "
            f"of allowed edges; move or remove the pin, or allow more transitions")


# -- the whole problem --------------------------------------------------------------
@dataclass
class SolveResult:
    """The optimal motion-segment path for a piece of music.

    Attributes
    ----------
    path : ndarray (n,) int64
        Motion segment of each music segment.
    cost : float
        Eq. 3 of ``path``, recomputed in float64 by :func:`objective`.
    parts : list of tuple (j0, j1, kind)
        The solved parts, inclusive music-segment ranges; ``kind`` is
        ``"two-way"``, ``"one-way"`` or ``"fixed"``.
    fixed : dict int -> int
        Every fixed music segment (pins and division segments) -> motion segment.
    timings : dict str -> float
        Seconds: ``"divisions"`` (input checks and fixed points), ``"dp"``
        (the parts), ``"total"`` (both plus stitching and the objective).
    """

    path: np.ndarray
    cost: float
    parts: list = field(default_factory=list)
    fixed: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    #: :func:`solve_varied`'s figures (``use_limit``, ``most_uses``, ``over``, ``rounds``), else empty
    variety: dict = field(default_factory=dict)


def _get_solver(solver):
    if callable(getattr(solver, "solve_chain", None)):
        return solver
    if isinstance(solver, str):
        raise ArgumentError(f"solver {solver!r} is a name: pass the Solver object "
                            f"(dancekit.plugins.PluginHost.get('solver', {solver!r})); solve looks up no plugin")
    raise ArgumentError(f"solver must be a Solver object (with solve_chain), got {type(solver).__name__}")


def _check_inputs(R, tr: Transitions, lam, pins):
    R = np.asarray(R)
    if R.ndim != 2 or R.shape[0] == 0 or R.shape[1] == 0:
        raise ArgumentError(f"score matrix R must have shape (n, w) with n, w >= 1, got {R.shape}")
    if not np.issubdtype(R.dtype, np.number):
        raise ArgumentError(f"score matrix R must be numeric, got dtype {R.dtype}")
    R = np.ascontiguousarray(R, dtype=np.float32)
    if np.isnan(R).any():
        j = int(np.flatnonzero(np.isnan(R).any(axis=1))[0])
        raise ArgumentError(f"score matrix R has NaN (first in music segment {j}); rate every pair")
    if np.isneginf(R).any():
        raise ArgumentError("score matrix R has -inf; scores must be finite (or +inf = never)")
    n, w = R.shape
    if tr.w != w:
        raise ArgumentError(f"R has {w} motion segments but the transitions have {tr.w}; "
                            f"use the score matrix and motion graph of the same pack")
    try:
        lam_f = float(lam)
    except (TypeError, ValueError):
        raise ArgumentError(f"lambda must be a number, got {lam!r}") from None
    if not np.isfinite(lam_f) or lam_f < 0:
        raise ArgumentError(f"lambda must be finite and >= 0, got {lam!r}")
    clean = {}
    for j, u in (pins or {}).items():
        try:
            jj, uu = int(j), int(u)
        except (TypeError, ValueError):
            raise ArgumentError(f"pin {j!r} -> {u!r}: music and motion segments are integers") from None
        if jj != j or uu != u:
            raise ArgumentError(f"pin {j!r} -> {u!r}: music and motion segments are integers")
        if not 0 <= jj < n:
            raise ArgumentError(f"pin at music segment {jj} is out of range: the music has segments 0..{n - 1}")
        if not 0 <= uu < w:
            raise ArgumentError(f"pin of music segment {jj} to motion segment {uu} is out of range: "
                                f"the library has motion segments 0..{w - 1}")
        if not np.isfinite(R[jj, uu]):
            raise SynthesisError(f"pin of music segment {jj} to motion segment {uu} has no feasible path: "
                                 f"its score is infinite; pin another motion segment")
        clean[jj] = uu
    js = np.array(sorted(clean), dtype=np.int64)
    if js.size > 1:
        adj = np.flatnonzero(np.diff(js) == 1)
        if adj.size:
            a = np.array([clean[int(j)] for j in js[adj]])
            b = np.array([clean[int(j)] for j in js[adj + 1]])
            bad = np.flatnonzero(~np.isfinite(tr.cost(a, b)))
            if bad.size:
                j = int(js[adj[bad[0]]])
                raise ArgumentError(f"contradictory pins: music segments {j} and {j + 1} are pinned to motion "
                                    f"segments {clean[j]} and {clean[j + 1]}, but the transition "
                                    f"{clean[j]} -> {clean[j + 1]} is forbidden; remove one of the pins")
    return R, lam_f, clean


def _check_phrases(solver, tr: Transitions, n: int, phrase_starts, phrase_transitions):
    """Sorted phrase starts ``[int]`` in ``1..n-1`` and their Transitions (or ``[], None``)."""
    if phrase_transitions is None or phrase_starts is None:
        return [], None
    alt = as_transitions(phrase_transitions)
    if alt.w != tr.w or alt.n_edges != tr.n_edges:
        raise ArgumentError(f"phrase transitions must have the same {tr.w} motion segments and "
                            f"{tr.n_edges} edges as the transitions, got {alt.w} and {alt.n_edges}")
    try:
        starts = sorted({int(j) for j in phrase_starts})
    except (TypeError, ValueError):
        raise ArgumentError("phrase starts must be music segment indices (integers)") from None
    if starts and (starts[0] < 1 or starts[-1] > n - 1):
        raise ArgumentError(f"phrase starts must lie in 1..{n - 1} (the music has {n} segments), "
                            f"got {starts[0]}..{starts[-1]}")
    import inspect

    try:
        params = inspect.signature(solver.solve_chain).parameters
    except (TypeError, ValueError):
        params = {}
    if starts and "phrase_starts" not in params and not any(p.kind == p.VAR_KEYWORD for p in params.values()):
        raise ArgumentError(f"solver {getattr(solver, 'name', solver)!r} does not take phrase starts; "
                            f"use a built-in solver or turn phrase seams off (--phrase-seams 0)")
    return starts, alt


def _fixed_points(R, tr: Transitions, pins: dict, g):
    """Pins plus the division segments that do not contradict a neighbour."""
    fixed = dict(pins)
    if g is None:
        return fixed
    best = np.argmin(R, axis=1)
    for j in divisions(R, g):
        if j in fixed:
            continue
        u = int(best[j])
        ok = True
        for nb, forward in ((j - 1, True), (j + 1, False)):
            if nb in fixed:
                c = tr.cost(fixed[nb], u) if forward else tr.cost(u, fixed[nb])
                ok &= bool(np.isfinite(c))
        if ok:
            fixed[j] = u
    return fixed


def _parts(n: int, fixed: dict) -> list[tuple[int, int, int | None, int | None]]:
    """Inclusive ranges ``(j0, j1, start, end)`` between the fixed points."""
    F = sorted(fixed)
    if not F:
        return [(0, n - 1, None, None)]
    out = []
    if F[0] > 0:
        out.append((0, F[0], None, fixed[F[0]]))
    for a, b in zip(F[:-1], F[1:]):
        out.append((a, b, fixed[a], fixed[b]))
    if F[-1] < n - 1:
        out.append((F[-1], n - 1, fixed[F[-1]], None))
    if len(F) == 1 and n == 1:
        out.append((0, 0, fixed[0], fixed[0]))
    return out


def solve(R, transitions, lam: float = DEFAULT_LAMBDA, pins: dict[int, int] | None = None,
          solver=None, g: float | None = DEFAULT_GAP, jobs: int | None = None,
          phrase_starts=None, phrase_transitions=None) -> SolveResult:
    """Minimise eq. 3 exactly, with pins and division segments.

    Parameters
    ----------
    R : ndarray (n, w)
        Rating of music segment ``j`` danced with motion segment ``u`` (lower
        is better; +inf = never).
    transitions : Transitions or ndarray (w, w)
        Transition costs ``T[a, b]`` (``inf`` = forbidden).
    lam : float
        Weight of the transition costs, >= 0.
    pins : dict int -> int, optional
        User-specified points: music segment -> motion segment.
    solver : Solver
        The solver object (:class:`dancekit.plugins.Solver`), resolved by the
        caller (``PluginHost.get("solver", name)``); solve looks up no plugin.
    g : float or None
        Division-segment gap (5.3.1); None fixes no division segments. Fixing
        them is the paper's heuristic: the result is optimal given them.
    jobs : int, optional
        Threads for solving parts in parallel (default: CPU count).
    phrase_starts : sequence of int, optional
        Music segments (``1..n-1``) that start a phrase: the transition into
        each costs ``phrase_transitions`` instead of ``transitions``.
    phrase_transitions : Transitions or ndarray (w, w), optional
        The costs at phrase starts: the same edges as ``transitions`` (e.g.
        the natural successors made dearer, so the dance changes move there).

    Returns
    -------
    SolveResult

    Raises
    ------
    ArgumentError
        Bad shapes, NaN scores, negative lambda, out-of-range or contradictory pins.
    SynthesisError
        No feasible path (e.g. a pin the transition graph cannot reach).
    """
    solver = _get_solver(solver)
    t0 = time.perf_counter()
    tr = as_transitions(transitions)
    R, lam, pins = _check_inputs(R, tr, lam, pins)
    n, w = R.shape
    phrase, alt = _check_phrases(solver, tr, n, phrase_starts, phrase_transitions)
    fixed = _fixed_points(R, tr, pins, g)
    t1 = time.perf_counter()
    parts = _parts(n, fixed)

    def run(part):
        j0, j1, s, e = part
        if j1 - j0 == 1 and s is not None and e is not None:
            return np.array([s, e], dtype=np.int64), "fixed"
        if j0 == j1 and (s is not None or e is not None):
            return np.array([s if s is not None else e], dtype=np.int64), "fixed"
        local = [j - j0 for j in phrase if j0 < j <= j1]
        more = {"phrase_starts": local, "phrase_transitions": alt} if local else {}
        try:
            p, _ = solver.solve_chain(R[j0:j1 + 1], tr, lam, start=s, end=e, **more)
        except SynthesisError as err:
            pinned = [j for j in (j0, j1) if j in fixed]
            why = ("pins" if all(j in pins for j in pinned) else "division segments; try g=None")
            raise SynthesisError(f"music segments {j0}..{j1}: {err} (ends fixed by {why})") from None
        return np.asarray(p, dtype=np.int64), ("two-way" if s is not None and e is not None else "one-way")

    jobs = jobs or os.cpu_count() or 1
    if jobs > 1 and len(parts) > 1:
        with ThreadPoolExecutor(min(jobs, len(parts))) as ex:
            results = list(ex.map(run, parts))
    else:
        results = [run(p) for p in parts]
    t2 = time.perf_counter()

    path = np.empty(n, dtype=np.int64)
    out_parts = []
    for (j0, j1, _, _), (p, kind) in zip(parts, results):
        path[j0:j1 + 1] = p
        out_parts.append((j0, j1, kind))
    for j, u in fixed.items():
        if path[j] != u:  # a solver that ignores a fixed end is broken
            raise DancekitError(f"solver {getattr(solver, 'name', solver)!r} did not keep music segment {j} "
                                f"at motion segment {u}")
    cost = objective(R, tr, lam, path, phrase, alt)
    if not np.isfinite(cost):
        raise SynthesisError("no feasible motion path: every path uses a forbidden transition or an "
                             "infinite score; allow more transitions or remove pins")
    t3 = time.perf_counter()
    return SolveResult(path=path, cost=cost, parts=out_parts, fixed=dict(sorted(fixed.items())),
                       timings={"divisions": t1 - t0, "dp": t2 - t1, "total": t3 - t0})


#: Largest number of solves of :func:`solve_varied` for the use limit (:func:`repair_uses`
#: moves what they leave over it: 24 rounds without it).
VARIETY_ROUNDS = 8
#: :func:`solve_varied` stops once the uses over the limit are at most this share of the
#: counted music segments (the rounds settle slowly near the limit: a 20,000-segment pack,
#: whose mirrored and stretched copies of a segment take its place, still had 2-10 over
#: from the 9th to the 40th round).
VARIETY_SLACK = 0.03
#: Added to a segment's price rise above the rating gap (:func:`_price_rise`), rating
#: units (the descriptor and paper ratings lie in [0, 1]).
VARIETY_STEP = 0.002
#: Each round a segment ends over the limit multiplies its step by this (1.5 measured
#: worse: cha-cha leave-one-song-out G 0.136 -> 0.129 with the motion prior in the rating).
VARIETY_GROWTH = 2.0
#: :func:`solve_varied`'s standing limit: the first price on planted feet, rating units per
#: unit of planted share, and its growth in each round the dance ends over the limit ...
STAND_PRICE = 1e-4
STAND_GROWTH = 1.5
#: ... in at most this many rounds more than the use limit's (so 36 in all, as when the
#: use limit had 24 rounds: a salsa pack whose transitions dominate needs 23).
STAND_ROUNDS = 28


def check_max_uses(max_uses) -> int:
    """``max_uses`` as an int, or ArgumentError: a whole number from 0 (no limit) to 10000."""
    if isinstance(max_uses, bool) or not isinstance(max_uses, (int, np.integer)) or not (0 <= max_uses <= 10000):
        raise ArgumentError(f"--max-uses must be a whole number from 0 (no limit) to 10000, got {max_uses!r}")
    return int(max_uses)


def use_limit(max_uses: int, n: int, w: int) -> int:
    """Most times one motion segment may be danced in ``n`` music segments from ``w`` nodes:
    ``max_uses``, or ``max_uses`` times the even share ``n / w`` when that is more (a small
    library dancing a long song)."""
    return int(max(max_uses, np.ceil(max_uses * n / max(w, 1))))


def _price_rise(priced: np.ndarray, path: np.ndarray, uses: np.ndarray, limit: int, step) -> np.ndarray:
    """``(w,)`` float32: how much each overused segment's price rises after a round.

    ``priced (n, w)`` is the rating with this round's prices, ``path (n,)`` the
    round's path (-1 at the music segments that do not count), ``uses (w,)``
    the counted uses, ``step`` one number or one per segment. A segment used
    ``c > limit`` times rises by the
    ``(c - limit)``-th smallest rating gap, over its music segments, between
    it and the next-best segment of that music segment, plus ``step``: about
    what makes ``c - limit`` of them prefer another segment, were the
    transitions free (they are not, hence the rounds). Gaps to no allowed
    segment (``inf``) are left out, so a price stays finite.
    """
    rise = np.zeros(len(uses), dtype=np.float32)
    steps = np.broadcast_to(np.asarray(step, dtype=np.float64), uses.shape)
    for u in np.flatnonzero(uses > limit):
        j = np.flatnonzero(path == u)
        others = priced[j].copy()
        others[:, u] = np.inf
        gaps = np.sort(others.min(axis=1) - priced[j, u])
        gaps = gaps[np.isfinite(gaps)]  # a music segment with no other allowed segment moves nowhere
        need = min(int(uses[u] - limit), len(gaps))
        rise[u] = (max(float(gaps[need - 1]), 0.0) if need else 0.0) + steps[u]
    return rise


def _row_prices(R: np.ndarray, rows: np.ndarray, limit: int, step: float, rounds: int = 200) -> np.ndarray:
    """``(w,)`` float32 starting prices: those under which each counted music segment's own
    best segment (its row's minimum, the transitions left out) is used at most ``limit``
    times, by the same price rise (:func:`_price_rise`) on the rows alone, at most
    ``rounds`` times (each ``n * w``, no DP)."""
    sub = np.ascontiguousarray(R[rows], dtype=np.float32)
    price = np.zeros(R.shape[1], dtype=np.float32)
    for _ in range(rounds):
        priced = sub + price[None, :]
        pick = np.argmin(priced, axis=1)
        uses = np.bincount(pick, minlength=R.shape[1])
        if uses.max(initial=0) <= limit:
            break
        price += _price_rise(priced, pick, uses, limit, step)
    return price


#: :func:`repair_uses` re-solves this many music segments either side of a use to move
#: (then the wider window for what the first leaves over) ...
REPAIR_HALOS = (3, 8)
#: ... over this many best-rated segments of each music segment (and the path's own) ...
REPAIR_CANDIDATES = 48
#: ... and the ends' this many cheapest ways in and out (the candidates above need not
#: join the fixed ends on a sparse graph) ...
REPAIR_WAYS = 8
#: ... forbidding, at most this many times, a segment the move pushed over the limit.
REPAIR_TRIES = 8
#: On a sparse graph, what the windows leave over is tried once more (the wider window)
#: with the cheapest :data:`REPAIR_WAYS` ways in and out of each of the path's own segments
#: in it as candidates too: the best-rated segments of a 20,000-segment kNN graph seldom
#: join up (subsea with such a pack: 23 uses over a limit of 4 without them, 0 with them).
#: Tried as a second try of every failing window instead, it spent the solve budget on
#: random sparse problems and left more over there (24 -> 42).
REPAIR_NEIGHBOURS = True


def _window_path(R, T, lam: float, pins: dict, alt=None, alt_rows=()):
    """``(m,)`` int64 path minimising eq. 3 over ``R (m, C)`` and ``T (C, C)``
    (``alt (C, C)`` into the rows ``alt_rows``), with ``pins`` (row -> column)
    kept, or None when every path is forbidden: the exact DP of a small window
    in numpy, float64, ties to the lowest index (:func:`repair_uses`)."""
    m, C = R.shape
    W = np.asarray(R, dtype=np.float64).copy()
    for k, u in pins.items():
        keep = W[k, u]
        W[k] = np.inf
        W[k, u] = keep

    def weighted(t):  # lam * t, a forbidden transition staying inf for lam = 0 too
        t = np.asarray(t, dtype=np.float64)
        out = np.full(t.shape, np.inf)
        ok = np.isfinite(t)
        out[ok] = float(lam) * t[ok]
        return out

    lt = weighted(T)
    la = None if alt is None else weighted(alt)
    rows_alt = set(alt_rows)
    back = np.zeros((m, C), dtype=np.int64)
    v = W[0]
    cols = np.arange(C)
    for k in range(1, m):
        M = v[:, None] + (la if (la is not None and k in rows_alt) else lt)
        back[k] = np.argmin(M, axis=0)
        v = M[back[k], cols] + W[k]
    e = int(np.argmin(v))
    if not np.isfinite(v[e]):
        return None
    path = np.empty(m, dtype=np.int64)
    path[-1] = e
    for k in range(m - 1, 0, -1):
        path[k - 1] = back[k, path[k]]
    return path


def repair_uses(R, transitions, lam: float, path, counted, limit: int, pins=None,
                phrase_starts=None, phrase_transitions=None, share=None, stand_limit: float = np.inf,
                max_solves: int | None = None):
    """``(path (n,) int64, solves)``: ``path`` with its uses over ``limit`` moved
    to other segments, cheapest move first, each by an exact local re-solve.

    The use limit's price rounds (:func:`solve_varied`) can end with uses over
    the limit where the transitions, which their prices leave out, outweigh the
    rating's spread (a 155-segment salsa pack still danced one segment 31
    times with a limit of 6 after 24 rounds). A move of the use of an overused
    segment ``s`` at counted music segment ``j``: the window of
    ``REPAIR_HALOS[0]`` music segments either side of ``j`` (clipped to the
    song) is solved exactly for eq. 3 of the unpriced ``R`` (with
    ``phrase_starts``; :func:`_window_path`), the segments just outside it and
    the ``pins`` kept, among each row's :data:`REPAIR_CANDIDATES` best-rated
    segments and the path's own, with ``s`` and every segment that has no use
    to spare outside the window forbidden on its counted rows; a segment the
    window's answer pushes over the limit (a window may loop two segments) is
    forbidden too and the window solved again, at most
    :data:`REPAIR_TRIES` times. The move's price is the window's change of
    eq. 3, which can be negative: the rounds' path is optimal for the priced
    rating, not for ``R``.

    Every move is priced on the path as it is, the cheapest taken first (a
    move whose price rose since is re-queued), and kept only if it lowers the
    uses over the limit and keeps the mean planted ``share`` of the counted
    rows within ``stand_limit`` (or does not raise it where it is over). What
    is left over is tried again with the wider window ``REPAIR_HALOS[1]``.
    It stops when no use is over the limit, no move is left, or after
    ``max_solves`` window solves (default ``5 * n``; a window is not started past it).

    ``R (n, w)``, ``counted (n,)`` bool, ``share (w,)`` optional. A move keeps
    every transition allowed, so the result is a path of the same graph.
    Measured (8 rounds, then this): subcities with a cha-cha pack 145 -> 0
    over in 3397 window solves (about 1 s); with the starter pack 50 -> 0 in
    915; the salsa pack 0 over. Uses can still be left over: a move must keep
    every other segment within the limit (no chains of swaps), stay inside a
    window of at most 8 music segments either side, among its candidates, and
    within the solve budget; pins and a sparse graph narrow the moves.
    """
    import heapq

    R = np.asarray(R, dtype=np.float32)
    n, w = R.shape
    path = np.array(path, dtype=np.int64)
    rows = np.asarray(counted, dtype=bool)
    pins = {int(k): int(u) for k, u in (pins or {}).items()}
    starts = sorted(int(k) for k in (() if phrase_starts is None else phrase_starts))
    transitions = as_transitions(transitions)
    alt = None if phrase_transitions is None else as_transitions(phrase_transitions)
    max_solves = 5 * n if max_solves is None else int(max_solves)
    sh = None if share is None else np.asarray(share, dtype=np.float64)
    n_rows = max(int(rows.sum()), 1)

    def uses_of(p):
        return np.bincount(p[rows], minlength=w)

    def standing(p):
        return float(sh[p[rows]].sum() / n_rows) if sh is not None else 0.0

    solves = 0

    def move(p, uses, s, j, halo, widen=False):
        """(new path, eq.-3 rise) of moving the use of ``s`` at ``j``, or None."""
        nonlocal solves
        a, b = max(0, j - halo), min(n - 1, j + halo)
        lo, hi = max(0, a - 1), min(n - 1, b + 1)
        sub = R[lo:hi + 1].copy()
        inside = np.zeros(hi - lo + 1, dtype=bool)
        inside[a - lo:b - lo + 1] = rows[a:b + 1]
        free = inside.copy()  # the counted rows a pin does not hold
        outside = uses - np.bincount(p[lo:hi + 1][inside], minlength=w)  # counted uses outside the window
        full = outside >= limit  # no use to spare outside the window
        full[s] = True
        local = {k - lo: u for k, u in pins.items() if lo <= k <= hi}
        free[list(local)] = False
        if lo < a:
            local[0] = int(p[lo])
        if hi > b:
            local[hi - lo] = int(p[hi])
        ph = [k - lo for k in starts if lo < k <= hi]
        more = {"phrase_starts": ph, "phrase_transitions": alt} if ph and alt is not None else {}
        ways = np.concatenate([transitions.cheapest_after(int(p[lo]), REPAIR_WAYS) if lo < a else [],
                               transitions.cheapest_before(int(p[hi]), REPAIR_WAYS) if hi > b else []])
        if widen:  # the best-rated seldom join up on a sparse graph: the path's own neighbours too
            ways = np.concatenate([ways] + [f(int(x), REPAIR_WAYS) for x in np.unique(p[lo:hi + 1])
                                            for f in (transitions.cheapest_after, transitions.cheapest_before)])
        for _ in range(REPAIR_TRIES):
            if solves >= max_solves:
                return None
            sub[np.ix_(free, full)] = np.inf
            cand = np.unique(np.concatenate([
                np.argpartition(sub, min(REPAIR_CANDIDATES, w) - 1, axis=1)[:, :REPAIR_CANDIDATES].ravel(),
                p[lo:hi + 1], np.fromiter(local.values(), dtype=np.int64), ways]).astype(np.int64))
            pos = np.full(w, -1, dtype=np.int64)
            pos[cand] = np.arange(len(cand))
            tsub = transitions.submatrix(cand)
            asub = alt.submatrix(cand) if more else None
            solves += 1
            rp = _window_path(sub[:, cand], tsub, lam, {k: int(pos[u]) for k, u in local.items()},
                              asub, ph)
            if rp is None:
                return None
            rp = cand[np.asarray(rp, dtype=np.int64)]
            new = objective(R[lo:hi + 1], transitions, lam, rp, **more)
            if not np.isfinite(new):
                return None
            after = outside + np.bincount(rp[inside], minlength=w)
            grown = (after > limit) & (after > uses)  # a segment pushed over the limit: forbid it, solve again
            if not grown.any():
                q = p.copy()
                q[lo:hi + 1] = rp
                return q, float(new - objective(R[lo:hi + 1], transitions, lam, p[lo:hi + 1], **more))
            full |= grown
        return None

    uses = uses_of(path)
    over = int(np.maximum(uses - limit, 0).sum())
    stages = [(halo, False) for halo in REPAIR_HALOS]  # a wider window where the narrow one found no move
    if transitions.is_sparse and REPAIR_NEIGHBOURS:
        stages.append((REPAIR_HALOS[-1], True))
    for halo, widen in stages:
        heap = []
        for s in np.flatnonzero(uses > limit):
            for j in np.flatnonzero((path == s) & rows):
                if int(j) in pins or solves >= max_solves:
                    continue
                m = move(path, uses, int(s), int(j), halo, widen)
                if m is not None:
                    heapq.heappush(heap, (m[1], int(j), int(s)))
        while heap and over > 0 and solves < max_solves:
            _, j, s = heapq.heappop(heap)
            if path[j] != s or uses[s] <= limit:
                continue
            m = move(path, uses, s, j, halo, widen)  # on the path as it is now
            if m is None:
                continue
            q, rise = m
            if heap and rise > heap[0][0] + 1e-6:  # dearer than it was: back in line
                heapq.heappush(heap, (rise, j, s))
                continue
            u2 = uses_of(q)
            over2 = int(np.maximum(u2 - limit, 0).sum())
            st, st2 = standing(path), standing(q)
            if over2 >= over or (st2 > stand_limit and st2 > st):
                continue
            path, uses, over = q, u2, over2
        if over == 0:
            break
    return path, solves


@contextmanager
def _work_plan(solver, per_solve: float, solves: int):
    """Tell ``solver`` (:meth:`dancekit.plugins.Solver.plan`) the most work a problem may still
    ask: ``solves`` solves of ``per_solve`` relaxations now; yields ``plan(solves)`` for the
    solves still to come; says None when the problem is done, however it ends."""
    def plan(k):
        if hasattr(solver, "plan"):
            solver.plan(None if k is None else k * per_solve)

    plan(solves)
    try:
        yield plan
    finally:
        plan(None)


def solve_varied(R, transitions, lam: float = DEFAULT_LAMBDA, max_uses: int = 0, counted=None,
                 rounds: int = VARIETY_ROUNDS, step: float = VARIETY_STEP, standing=None,
                 repair: bool = True, **kwargs) -> SolveResult:
    """:func:`solve`, with no motion segment danced more than :func:`use_limit` times.

    Eq. 3 alone lets a few "hub" segments, calm ones that lie near every dance
    and so are rated well for every beat, loop for a whole song: on tang2018
    (leave one song out) the plain optimum dances 9-24 distinct segments to a
    120-171-beat song, at a third of the dancers' kinetic energy, with a foot
    planted in 80 % of frames on cha-cha (captures 48 %).

    The limit is a constraint on the path; it is relaxed with a price per
    segment, ``mu_u``, added to its rating. The prices start where each music
    segment's own best segment, the transitions left out, is used at most
    ``limit`` times (:func:`_row_prices`: no DP, and it halves the solves:
    starter pack 24 -> 10, cha-cha 20 -> 9). After each exact solve the price
    of every segment used over the limit rises by about what moves its
    uses over the limit to other segments (:func:`_price_rise`; the rating
    gaps leave the transitions out, so a segment's extra ``step`` doubles
    with each round it ends over the limit), and no price falls (with falling prices, the subgradient step of the Lagrangian, the
    overuse moved from segment to segment without settling), until the uses
    over the limit are at most :data:`VARIETY_SLACK` of the counted music
    segments, for at most ``rounds`` solves. Each round is the exact optimum
    of eq. 3 with the priced rating; the best round is the one with the
    fewest uses over the limit (then the lowest eq.-3 cost of the unpriced
    ``R``). Where it still has uses over the limit, ``repair`` (default on)
    moves them by local exact re-solves (:func:`repair_uses`), which keep the
    limit on every problem measured (below), though not by proof. ``max_uses = 0`` is the plain
    optimum (the paper's DP).

    The rounds alone did not keep the limit where the transitions outweigh the
    rating's spread, since their prices leave the transitions out: after 24
    rounds, subcities (1041 beats) with a cha-cha pack kept 122 uses over a
    limit of 7, a salsa pack of 155 segments danced one segment 31 times with
    a limit of 6 (20 distinct segments). Eight rounds and the repair keep the
    limit on both (0 over) at a lower eq.-3 cost of ``R`` (subcities with
    the cha-cha pack 528.9 -> 513.9, with the starter pack 253.4 -> 243.4),
    and take 19 -> 8 solves on subcities with the starter pack.

    Measured on tang2018 cha-cha (leave one song out, 4 songs, 2 walks): a
    fixed price step (0.002 a round per use over) gave G 0.107, a step growing
    1.5x a round G 0.050, this rise G 0.126 from zero prices and 0.129 from
    :func:`_row_prices`, 0.117 with the doubling step (which keeps the limit:
    a rumba pack at lambda 0.1 danced segments 7-16 times with a limit of 4
    without it).

    ``counted (n,)`` bool, optional: the music segments whose uses count (and
    whose ratings are priced); synth leaves out the idle ones, which dance
    the pack's calmest motion on purpose. The limit is that of the counted
    segments' number.

    ``standing``: ``(share (w,), limit)``, optional: each segment's share of
    frames with a foot planted, and the most the dance may have, mean over the
    counted music segments (synth: the library's own mean plus
    :data:`dancekit.feet.STANDING_SLACK`). The hub segments the use limit
    spreads are the calm ones, so with the limit alone the dance still stands
    more than its dancers (cha-cha pack on the shared songs: a foot planted in
    up to 62 % of frames, its captures 48 %). While a round's dance stands
    more, a price ``nu * share`` on every counted row, on top of the use prices,
    grows (from :data:`STAND_PRICE`, :data:`STAND_GROWTH` a round, for at most
    :data:`STAND_ROUNDS` rounds past ``rounds``; a Lagrange multiplier, as the
    use prices are), and the result is the best round that keeps the limit
    (then fewest uses over, then lowest cost). The limit applies only with a
    use limit. ``variety`` then also holds ``standing`` (the path's mean
    share), ``standing_limit`` and ``standing_price``.

    ``kwargs`` go to :func:`solve` (``pins``, ``solver``, ``g``, ``jobs``,
    phrase starts). Returns a :class:`SolveResult` whose ``cost`` is eq. 3 of
    ``R`` and whose ``variety`` holds ``use_limit``, ``most_uses``, ``over``
    (uses over the limit, summed), ``rounds`` (solves run) and
    ``repair_solves`` (the repair's window solves).
    """
    max_uses = check_max_uses(max_uses)
    tr = as_transitions(transitions)
    with _work_plan(kwargs.get("solver"), float(np.shape(R)[0]) * (tr.n_edges if tr.is_sparse else float(tr.w) ** 2),
                    rounds if max_uses else 1) as plan:
        res = solve(R, transitions, lam=lam, **kwargs)
        if not max_uses:
            return res
        R = np.asarray(R, dtype=np.float32)
        n, w = R.shape
        rows = np.ones(n, dtype=bool) if counted is None else np.asarray(counted, dtype=bool)
        if rows.shape != (n,):
            raise ArgumentError(f"counted must be one bool per music segment ({n}), got shape {rows.shape}")
        limit = use_limit(max_uses, int(rows.sum()), w)
        phrase = {k: kwargs[k] for k in ("phrase_starts", "phrase_transitions") if kwargs.get(k) is not None}

        def excess(path):
            uses = np.bincount(path[rows], minlength=w)
            return uses, int(np.maximum(uses - limit, 0).sum())

        t0 = time.perf_counter()
        slack = int(VARIETY_SLACK * rows.sum())

        share, stand_limit = None, np.inf
        if standing is not None:
            share, stand_limit = np.asarray(standing[0], dtype=np.float32), float(standing[1])
            if share.shape != (w,) or not np.isfinite(share).all() or not np.isfinite(stand_limit):
                raise ArgumentError(f"standing needs one finite share per motion segment ({w}) and a finite limit")

        def stands(path):
            return float(share[path[rows]].mean()) if share is not None and rows.any() else 0.0

        price = np.zeros(w, dtype=np.float32)
        uses, over = excess(res.path)
        if over > slack:
            price = _row_prices(R, rows, limit, step)
        r, stood, nu, k = res, stands(res.path), 0.0, 1
        # the best round: keeping the standing limit first, then the fewest uses over, then eq. 3 of R
        best, best_key, best_nu = res, (stood > stand_limit, over, res.cost), 0.0
        stuck = np.zeros(w)  # rounds each segment has ended over the limit: its step doubles with each
        priced = np.where(rows[:, None], R + price[None, :], R)
        while (over > slack and k < rounds) or (stood > stand_limit and k < rounds + STAND_ROUNDS):
            if over > slack:
                price = price + _price_rise(priced, np.where(rows, r.path, -1), uses, limit,
                                            step * VARIETY_GROWTH ** stuck)
                stuck += uses > limit
            if stood > stand_limit:  # the price on planted feet grows while the dance stands too much
                nu = nu * STAND_GROWTH if nu else STAND_PRICE
            priced = np.where(rows[:, None], R + price[None, :] + (np.float32(nu) * share[None, :] if nu else 0), R)
            plan((rounds if stood <= stand_limit else rounds + STAND_ROUNDS) - k)
            r = solve(priced, transitions, lam=lam, **kwargs)
            k += 1
            uses, over = excess(r.path)
            stood = stands(r.path)
            r.cost = objective(R, transitions, lam, r.path, **phrase)
            if (stood > stand_limit, over, r.cost) < best_key:
                best, best_key, best_nu = r, (stood > stand_limit, over, r.cost), nu
        best_over, moved = best_key[1], 0
        if best_over and repair:
            path, moved = repair_uses(R, transitions, lam, best.path, rows, limit, pins=kwargs.get("pins"),
                                      share=share, stand_limit=stand_limit, **phrase)
            cost, left = objective(R, transitions, lam, path, **phrase), excess(path)[1]
            if left < best_over and np.isfinite(cost):
                best.path, best.cost, best_over = path, cost, left
                best.fixed = {j: u for j, u in best.fixed.items() if path[j] == u}  # a moved division segment is not fixed
        stand_report = {} if share is None else {
            "standing": round(stands(best.path), 4), "standing_limit": round(stand_limit, 4), "standing_price": best_nu}
        best.variety = {"use_limit": limit, "most_uses": int(excess(best.path)[0].max(initial=0)),
                        "over": best_over, "rounds": k, "repair_solves": moved, **stand_report}
        best.timings = dict(best.timings, variety=time.perf_counter() - t0)
        return best
