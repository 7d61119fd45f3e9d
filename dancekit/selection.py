"""Choosing the correlation coefficients the rating function sees (paper 4.2).

The 5016 music-motion correlation coefficients are continuous; mRMR (Peng,
Long and Ding 2005) works on discrete variables. So:

1. the label ``y`` in [0, 1] is cut into classes of equal frequency
   (:func:`discretise_target`; ties, such as the many positives at exactly 0,
   stay in one class);
2. every coefficient is discretised against those classes by Fayyad and
   Irani's (1993) recursive minimum-entropy split with the MDL stopping rule
   (:func:`mdl_discretise`, :func:`discretise`);
3. the coefficients are ranked greedily by mRMR's MID criterion, relevance
   ``I(x_k; y)`` minus the mean redundancy ``I(x_k; x_s)`` over the already
   chosen ``s`` (:func:`mrmr_order`); mutual information is in bits, from
   joint histograms built with ``np.bincount``;
4. the chosen set grows along that order 7 at a time while each step raises
   the learner's accuracy by at least 3 % relative (:func:`select_features`).
"""
from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np

from .errors import ArgumentError

PREFILTER: int = 500
"""mRMR's greedy redundancy loop only looks at this many most relevant features."""


# -- the target ------------------------------------------------------------
def discretise_target(y: np.ndarray, n_bins: int = 5) -> np.ndarray:
    """Equal-frequency class codes ``(N,)`` int of continuous labels ``y (N,)``.

    Bin edges are the ``1/n_bins, ..., (n_bins-1)/n_bins`` quantiles of ``y``,
    duplicates removed, so tied values (e.g. every positive example at 0)
    share one class and there may be fewer than ``n_bins`` classes. A value
    equal to an edge goes to the upper class.
    """
    y = np.asarray(y, dtype=float)
    if y.ndim != 1 or y.size == 0:
        raise ArgumentError(f"labels must be a non-empty (N,) array, got {y.shape}")
    if n_bins < 1:
        raise ArgumentError(f"n_bins must be at least 1, got {n_bins}")
    edges = np.unique(np.quantile(y, np.linspace(0, 1, n_bins + 1)[1:-1]))
    edges = edges[edges > y.min()]  # an edge at the minimum would leave class 0 empty
    return np.searchsorted(edges, y, side="right").astype(np.int64)


def _as_classes(y) -> np.ndarray:
    y = np.asarray(y)
    if y.ndim != 1 or y.size == 0:
        raise ArgumentError(f"labels must be a non-empty (N,) array, got {y.shape}")
    if np.issubdtype(y.dtype, np.floating):
        return discretise_target(y)
    if y.min() < 0:
        raise ArgumentError("class codes must be non-negative integers")
    return y.astype(np.int64)


# -- Fayyad-Irani MDL discretisation --------------------------------------
@numba.njit(cache=True)
def _entropy(counts, n):
    h = 0.0
    for c in counts:
        if c > 0:
            p = c / n
            h -= p * np.log2(p)
    return h


@numba.njit(cache=True)
def _nclasses(counts):
    k = 0
    for c in counts:
        if c > 0:
            k += 1
    return k


@numba.njit(cache=True)
def _mdl_cuts_sorted(xs, ys, n_classes):
    """Cut indices i (cut between xs[i] and xs[i+1]) of sorted data, unsorted order."""
    n_total = xs.shape[0]
    cuts = np.empty(n_total, dtype=np.int64)
    n_cuts = 0
    stack = np.empty((n_total + 1, 2), dtype=np.int64)
    top = 0
    stack[0, 0] = 0
    stack[0, 1] = n_total
    top = 1
    total = np.zeros(n_classes)
    left = np.zeros(n_classes)
    best_left = np.zeros(n_classes)
    right = np.zeros(n_classes)
    while top > 0:
        top -= 1
        lo = stack[top, 0]
        hi = stack[top, 1]
        n = hi - lo
        if n < 2:
            continue
        total[:] = 0.0
        for i in range(lo, hi):
            total[ys[i]] += 1.0
        k = _nclasses(total)
        if k < 2:
            continue
        ent = _entropy(total, n)
        left[:] = 0.0
        best_e = np.inf
        best_i = -1
        for i in range(lo, hi - 1):
            left[ys[i]] += 1.0
            if xs[i] < xs[i + 1]:
                n1 = i - lo + 1
                n2 = n - n1
                for c in range(n_classes):
                    right[c] = total[c] - left[c]
                e = (n1 * _entropy(left, n1) + n2 * _entropy(right, n2)) / n
                if e < best_e:
                    best_e = e
                    best_i = i
                    best_left[:] = left
        if best_i < 0:
            continue
        n1 = best_i - lo + 1
        n2 = n - n1
        for c in range(n_classes):
            right[c] = total[c] - best_left[c]
        e1 = _entropy(best_left, n1)
        e2 = _entropy(right, n2)
        k1 = _nclasses(best_left)
        k2 = _nclasses(right)
        gain = ent - best_e
        delta = np.log2(3.0 ** k - 2.0) - (k * ent - k1 * e1 - k2 * e2)
        if gain > (np.log2(n - 1.0) + delta) / n:
            cuts[n_cuts] = best_i
            n_cuts += 1
            stack[top, 0] = lo
            stack[top, 1] = best_i + 1
            top += 1
            stack[top, 0] = best_i + 1
            stack[top, 1] = hi
            top += 1
    return cuts[:n_cuts]


def mdl_discretise(x: np.ndarray, y_classes: np.ndarray) -> np.ndarray:
    """Fayyad-Irani cut points of one continuous variable.

    Recursively splits the sorted values at the boundary of least class
    entropy and keeps a split only while its information gain exceeds
    ``(log2(n - 1) + Delta) / n`` with ``Delta = log2(3^k - 2) - (k Ent(S) -
    k1 Ent(S1) - k2 Ent(S2))`` (the MDL criterion; k classes in S).

    Parameters
    ----------
    x : ndarray, (N,)
    y_classes : ndarray, (N,) int, class codes (see :func:`discretise_target`)

    Returns
    -------
    ndarray, (C,), sorted cut points (midpoints between neighbouring values);
    empty when no split pays for itself.
    """
    x = np.asarray(x, dtype=float)
    y = _as_classes(y_classes)
    if x.shape != y.shape:
        raise ArgumentError(f"x {x.shape} and y_classes {y.shape} must have the same length")
    order = np.argsort(x, kind="stable")
    xs, ys = x[order], y[order]
    idx = np.sort(_mdl_cuts_sorted(xs, ys, int(y.max()) + 1))
    return (xs[idx] + xs[idx + 1]) / 2.0


@numba.njit(cache=True, parallel=True)
def _discretise_columns(X, y, n_classes):
    N, K = X.shape
    codes = np.zeros((N, K), dtype=np.int16)
    for k in numba.prange(K):
        col = X[:, k].copy()
        order = np.argsort(col)
        xs = col[order]
        ys = y[order]
        idx = np.sort(_mdl_cuts_sorted(xs, ys, n_classes))
        cut = (xs[idx] + xs[idx + 1]) / 2.0
        codes[:, k] = np.searchsorted(cut, col)
    return codes


def discretise(X: np.ndarray, y) -> np.ndarray:
    """MDL-discretised codes of every column of ``X``.

    Parameters
    ----------
    X : ndarray, (N, K)
        Continuous features (correlation coefficients). NaN is not allowed.
    y : ndarray, (N,)
        Class codes (int), or continuous labels (float), which are first
        turned into classes by :func:`discretise_target`.

    Returns
    -------
    ndarray, (N, K) int16
        Code ``c`` of a value means it lies between cut ``c-1`` and cut ``c``
        of its column; a column with no cut is all 0.
    """
    X = np.ascontiguousarray(X, dtype=np.float64)
    yc = _as_classes(y)
    if X.ndim != 2 or X.shape[0] != yc.shape[0]:
        raise ArgumentError(f"X must be (N, K) with N = len(y) = {yc.shape[0]}, got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ArgumentError("X holds NaN or infinite values; define constant-signal correlations (e.g. 0) first")
    return _discretise_columns(X, yc, int(yc.max()) + 1)


# -- mutual information and mRMR ------------------------------------------
def _mutual_information(a: np.ndarray, b: np.ndarray, la: int, lb: int) -> np.ndarray:
    """I(a_k; b_k) in bits for columns ``a (N, P)`` and ``b (N,)`` or ``(N, P)``."""
    N, P = a.shape
    b2 = b[:, None] if b.ndim == 1 else b
    flat = (np.arange(P, dtype=np.int64)[None, :] * la + a) * lb + b2
    joint = np.bincount(flat.ravel(), minlength=P * la * lb).reshape(P, la, lb) / N
    pa = joint.sum(2, keepdims=True)
    pb = joint.sum(1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = joint * np.log2(joint / (pa * pb))
    return np.nansum(terms, axis=(1, 2))


def relevance(codes: np.ndarray, y_codes: np.ndarray, chunk: int = 256) -> np.ndarray:
    """``I(x_k; y)`` in bits for every column of ``codes (N, K)``; returns ``(K,)``."""
    codes = np.asarray(codes)
    y = _as_classes(y_codes)
    ly = int(y.max()) + 1
    out = np.empty(codes.shape[1])
    for s in range(0, codes.shape[1], chunk):  # chunks of columns bound the memory
        block = codes[:, s:s + chunk].astype(np.int64)
        out[s:s + chunk] = _mutual_information(block, y, int(block.max()) + 1, ly)
    return out


def mrmr_order(codes: np.ndarray, y_codes: np.ndarray, max_features: int | None = None,
               prefilter: int = PREFILTER) -> np.ndarray:
    """Features ranked by mRMR's MID criterion.

    The first is the most relevant; each next one maximises
    ``I(x_k; y) - mean_{s chosen} I(x_k; x_s)``.

    Parameters
    ----------
    codes : ndarray, (N, K) int
        Discretised features (:func:`discretise`).
    y_codes : ndarray, (N,) int
        Discretised target.
    max_features : int, optional
        Length of the ranking (default: all candidates).
    prefilter : int
        Only the ``prefilter`` most relevant features enter the greedy loop
        (Peng et al. do the same); the ranking has at most that many entries.

    Returns
    -------
    ndarray, (M,) int, column indices, best first.
    """
    codes = np.asarray(codes)
    if codes.ndim != 2:
        raise ArgumentError(f"codes must be (N, K), got {codes.shape}")
    N, K = codes.shape
    rel = relevance(codes, y_codes)
    n_cand = min(K, max(1, int(prefilter)))
    M = n_cand if max_features is None else min(int(max_features), n_cand)
    if M < 1:
        return np.empty(0, dtype=np.int64)
    cand = np.argsort(-rel, kind="stable")[:n_cand]
    sub = codes[:, cand].astype(np.int64)
    lx = int(sub.max()) + 1
    rel_c = rel[cand]
    redundancy = np.zeros(n_cand)
    free = np.ones(n_cand, dtype=bool)
    order = [0]  # cand is sorted by relevance: the first is the most relevant
    free[0] = False
    for step in range(1, M):
        s = order[-1]
        idx = np.flatnonzero(free)
        redundancy[idx] += _mutual_information(sub[:, idx], sub[:, s], lx, lx)
        score = rel_c[idx] - redundancy[idx] / step
        pick = int(idx[np.argmax(score)])
        order.append(pick)
        free[pick] = False
    return cand[np.array(order)]


# -- growing the selected set ---------------------------------------------
def select_features(X: np.ndarray, y: np.ndarray, evaluate: Callable[[np.ndarray], float],
                    step: int = 7, min_gain: float = 0.03, max_features: int | None = None,
                    n_target_bins: int = 5, prefilter: int = PREFILTER,
                    order: np.ndarray | None = None):
    """Grow a feature set along the mRMR order until it stops paying (paper 4.2).

    Starting from the first ``step`` features of the ranking, admit ``step``
    more at a time. Admission stops when the relative accuracy gain
    ``(acc_new - acc_old) / acc_old`` is below ``min_gain`` (the paper: 7
    coefficients, 3 %); the features of that last step are not admitted. If
    ``acc_old <= 0`` the step is admitted whenever ``acc_new > acc_old``.

    Parameters
    ----------
    X : ndarray, (N, K)
        Continuous features.
    y : ndarray, (N,)
        Labels in [0, 1] (discretised into ``n_target_bins`` equal-frequency
        classes for the ranking) or int class codes.
    evaluate : callable(indices (M,) int) -> float
        Accuracy of the learner trained on ``X[:, indices]`` (the paper: the
        cross-validated eq. 2 accuracy of the boosted learner).
    max_features : int, optional
        Upper bound on the set size (default: the ranking's length).
    order : ndarray (M,) int, optional
        A precomputed ranking; skips discretisation and mRMR.

    Returns
    -------
    selected : ndarray, (M,) int
    history : list of (int, float)
        Every (feature count, accuracy) evaluated, in order, including the
        step that was refused.
    """
    if step < 1:
        raise ArgumentError(f"step must be at least 1, got {step}")
    if order is None:
        y_arr = np.asarray(y)
        yc = discretise_target(y_arr, n_target_bins) if np.issubdtype(y_arr.dtype, np.floating) else _as_classes(y_arr)
        codes = discretise(X, yc)
        order = mrmr_order(codes, yc, max_features, prefilter)
    order = np.asarray(order, dtype=np.int64)
    limit = len(order) if max_features is None else min(len(order), int(max_features))
    if limit < 1:
        raise ArgumentError("no features to select from")
    history: list[tuple[int, float]] = []
    count = min(step, limit)
    acc = float(evaluate(order[:count]))
    history.append((count, acc))
    while count < limit:
        new_count = min(count + step, limit)
        new_acc = float(evaluate(order[:new_count]))
        history.append((new_count, new_acc))
        gain_ok = ((new_acc - acc) / acc >= min_gain) if acc > 0 else (new_acc > acc)
        if not gain_ok:
            break
        count, acc = new_count, new_acc
    return order[:count].copy(), history


def selection_order(X: np.ndarray, y: np.ndarray, n_target_bins: int = 5,
                    prefilter: int = PREFILTER) -> tuple[np.ndarray, str]:
    """The order to grow the feature set along, and how it was made.

    mRMR on MDL-discretised coefficients (``"mrmr"``). When the MDL criterion
    admits no cut in any coefficient (every relevance is 0, so mRMR would
    only return index order), dancekit falls back to ranking by absolute
    Spearman correlation with the label (``"spearman-fallback"``) and says so.
    """
    from scipy.stats import rankdata

    y_arr = np.asarray(y, dtype=float)
    yc = discretise_target(y_arr, n_target_bins)
    codes = discretise(X, yc)
    if relevance(codes, yc).max() > 0:
        return mrmr_order(codes, yc, None, prefilter), "mrmr"
    ry = rankdata(y_arr)
    ry = (ry - ry.mean()) / (np.linalg.norm(ry - ry.mean()) + 1e-12)
    rx = np.apply_along_axis(rankdata, 0, np.asarray(X, dtype=float))
    rx -= rx.mean(axis=0)
    norms = np.linalg.norm(rx, axis=0)
    rho = np.where(norms > 0, (rx.T @ ry) / np.where(norms > 0, norms, 1.0), 0.0)
    return np.argsort(-np.abs(rho), kind="stable"), "spearman-fallback"
