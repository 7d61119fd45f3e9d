"""Training examples and accuracy of the rating function (paper 4.3, 4.5).

The rating ``S(A, M)`` is a learner's prediction of the matching error of
music segment ``A`` and motion segment ``M`` from their correlation
coefficients. Its training examples are the captured pairs (error 0) and
random same-genre mismatches labelled by motion distance (eq. 1); its
accuracy is eq. 2, ``1 - mean |S - L|``, under k-fold cross-validation.
This module is learner-agnostic: learners come from plugins as factories.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from .distance import LABEL_SCALE_M, labels as distance_labels
from .errors import ArgumentError


def training_set(n_pairs: int, pair_genre, dist_fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
                 negative_ratio: float = 1.0, seed: int = 0, label_scale: float = LABEL_SCALE_M):
    """Positive and negative (motion, music) examples with their labels.

    Captured pair ``i`` is motion segment ``i`` danced to music segment ``i``.

    - Positives: every pair ``(i, i)``, label 0.
    - Negatives: ``round(negative_ratio * n_pairs)`` draws of a music segment
      ``j`` (uniform over pairs whose genre has at least two pairs) and a
      motion segment ``i != j`` of the same genre (uniform), label
      ``L = 1 - exp(-Dist_m(M_j, M_i) / label_scale)`` (eq. 1), ``M_j`` being
      the motion really danced to music ``j``. Draws may repeat.

    Parameters
    ----------
    n_pairs : int
    pair_genre : array_like, (n_pairs,)
        Genre of each pair (any hashable labels).
    dist_fn : callable(a (N,) int, b (N,) int) -> (N,) float, metres
        ``Dist_m`` of motion segments ``a[n]`` and ``b[n]``, e.g. a closure
        over :func:`dancekit.distance.pair_distances` with ``mirror_indices``.
    negative_ratio : float
        Negatives per positive.
    seed : int
        The same seed gives the same examples.
    label_scale : float, metres

    Returns
    -------
    motion_idx : ndarray, (N,) int
    music_idx : ndarray, (N,) int
    labels : ndarray, (N,) float in [0, 1)
        Positives first, then negatives.
    """
    n = int(n_pairs)
    genre = np.asarray(pair_genre)
    if n < 1 or genre.shape != (n,):
        raise ArgumentError(f"pair_genre must have one genre per pair ({n}), got shape {genre.shape}")
    if negative_ratio < 0:
        raise ArgumentError(f"negative_ratio must be >= 0, got {negative_ratio}")
    rng = np.random.default_rng(seed)
    pos = np.arange(n)
    _, g = np.unique(genre, return_inverse=True)
    g = g.ravel()
    size = np.bincount(g)
    by_genre = np.argsort(g, kind="stable")        # pairs grouped by genre
    start = np.concatenate([[0], np.cumsum(size)[:-1]])
    rank = np.empty(n, dtype=np.int64)
    rank[by_genre] = np.arange(n) - start[g[by_genre]]  # position of each pair in its group
    eligible = np.flatnonzero(size[g] >= 2)
    n_neg = int(round(negative_ratio * n))
    if n_neg and eligible.size == 0:
        raise ArgumentError("no genre has two pairs or more, so there are no same-genre negatives; "
                            "add takes or set negative_ratio=0")
    music = eligible[rng.integers(0, eligible.size, n_neg)] if n_neg else np.empty(0, dtype=np.int64)
    gm = g[music]
    r = (rng.random(n_neg) * (size[gm] - 1)).astype(np.int64)  # uniform over the other n_g - 1
    r = np.minimum(r, size[gm] - 2)
    r = r + (r >= rank[music])                                 # skip music's own motion
    motion = by_genre[start[gm] + r]
    if n_neg:
        dist = np.asarray(dist_fn(music, motion), dtype=float)
        if dist.shape != (n_neg,) or not np.all(np.isfinite(dist)) or np.any(dist < 0):
            raise ArgumentError("dist_fn must return one finite non-negative distance per pair")
        neg_labels = distance_labels(dist, label_scale)
    else:
        neg_labels = np.empty(0)
    return (np.concatenate([pos, motion]).astype(np.int64),
            np.concatenate([pos, music]).astype(np.int64),
            np.concatenate([np.zeros(n), neg_labels]))


#: What the descriptor rating's learner is fitted to (``build-pack --objective``):
#:
#: ``label`` (the default, :data:`dancekit.defaults.DEFAULT_OBJECTIVE`)
#:     the eq.-1 label of every training row as it is.
#: ``rank``
#:     how the candidates for one music segment differ from each other: each
#:     reference music segment's rows have their mean label (and, for a linear
#:     learner, their mean descriptors) replaced by the overall mean
#:     (:func:`within_groups`). The rating is only used to choose among the
#:     candidates for a music segment, and the pointwise fit lets differences
#:     *between* music segments set the coefficients: on tang2018 it gives the tempo
#:     mismatch a negative weight (waltz -0.052: a segment that must be time-warped
#:     more is rated better); within segments the weight is -0.009.
#:
#: Measured on tang2018, leave one song out (``dancekit eval --objective``), label -> rank:
#: held-out Spearman of the rating with ``Dist_m`` waltz 0.424 -> 0.451, cha-cha
#: 0.490 -> 0.498, rumba 0.575 -> 0.578; G waltz 0.258 -> 0.246, cha-cha 0.143 -> 0.114,
#: rumba 0.189 -> 0.210, and the dance followed the waltz music's loudness far less
#: (intensity correlation 0.180 -> 0.048, captures 0.057): the balance's
#: cross-validation chose smaller music weights. Choosing the objective per pack by
#: the balance's held-out ``W`` was no better (waltz G 0.254, cha-cha 0.135, rumba
#: 0.194). These G differences are within what the evaluation's seed alone moves
#: (waltz, label: 0.258 at seed 0, 0.231 at seed 1). So ``label`` stays the default.
OBJECTIVES = ("label", "rank")


def check_objective(objective: str, rating: str = "descriptors") -> str:
    """``objective`` if it is one of :data:`OBJECTIVES` and ``rating`` can use it, else
    :class:`ArgumentError` (the paper's rating has no objective to choose)."""
    if objective not in OBJECTIVES:
        raise ArgumentError(f"--objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    if rating == "paper" and objective != "label":
        raise ArgumentError(f"--objective {objective} is for the descriptor rating; the paper's rating "
                            f"(--rating paper) fits its labels as they are: leave --objective out")
    return objective


def within_groups(X, y, groups, features: bool = True):
    """Rows with each group's mean moved onto the overall mean (the *within* transform).

    For a linear learner with an intercept, fitting ``X'`` to ``y'`` gives the
    fixed-effects estimate: the coefficients of how rows of one group differ,
    with nothing learnt from how the groups' means differ; its intercept keeps
    predictions on the labels' scale. ``features=False`` moves the labels only
    (for a learner that is not linear, whose splits must see the descriptors as
    they are).

    Parameters
    ----------
    X : (N, K) float, descriptors
    y : (N,) float, labels
    groups : (N,) int, the group of each row (its reference music segment)

    Returns
    -------
    X' (N, K), y' (N,) float64
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    g = np.asarray(groups)
    if X.ndim != 2 or y.shape != (len(X),) or g.shape != (len(X),):
        raise ArgumentError(f"within_groups needs X (N, K), y (N,) and groups (N,), got {X.shape}, {y.shape}, "
                            f"{g.shape}")
    if len(y) == 0:
        return X.copy(), y.copy()
    _, gi = np.unique(g, return_inverse=True)
    gi = gi.ravel()
    n = np.bincount(gi).astype(float)
    y_out = y - (np.bincount(gi, y) / n)[gi] + y.mean()
    if not features:
        return X.copy(), y_out
    means = np.stack([np.bincount(gi, X[:, c], minlength=len(n)) / n for c in range(X.shape[1])], axis=1) \
        if X.shape[1] else np.zeros((len(n), 0))
    return X - means[gi] + X.mean(axis=0), y_out


def fold_assignment(n: int, folds: int = 10, seed: int = 0) -> np.ndarray:
    """Fold number ``(n,)`` of each example: a seeded shuffle cut into ``folds`` near-equal parts."""
    if folds < 2 or folds > n:
        raise ArgumentError(f"folds must be between 2 and the number of examples ({n}), got {folds}")
    f = np.empty(n, dtype=np.int64)
    f[np.random.default_rng(seed).permutation(n)] = np.arange(n) % folds
    return f


def accuracy(scores, labels) -> float:
    """Eq. 2: ``1 - mean |S - L|`` with scores clipped to [0, 1] (the labels' range)."""
    s = np.clip(np.asarray(scores, dtype=float), 0.0, 1.0)
    return float(1.0 - np.mean(np.abs(s - np.asarray(labels, dtype=float))))


def cross_validated_predictions(learner_factory: Callable[[], object], X, y, folds: int = 10,
                                seed: int = 0, groups=None) -> np.ndarray:
    """Out-of-fold predictions ``(N,)`` of fresh learners from ``learner_factory()``.

    ``groups (N,)``, when given, keeps examples of a group in one fold (e.g.
    all examples that share a music segment); folds then split the groups.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    if X.ndim != 2 or y.shape != (X.shape[0],):
        raise ArgumentError(f"X must be (N, K) and y (N,), got {X.shape} and {y.shape}")
    if groups is None:
        fold = fold_assignment(len(y), folds, seed)
    else:
        _, gi = np.unique(np.asarray(groups), return_inverse=True)
        fold = fold_assignment(int(gi.max()) + 1, folds, seed)[gi.ravel()]
    pred = np.empty(len(y))
    for k in range(folds):  # one fit per fold
        test = fold == k
        model = learner_factory().fit(X[~test], y[~test])
        pred[test] = model.predict(X[test])
    return pred


def cross_validated_accuracy(learner_factory: Callable[[], object], X, y, folds: int = 10,
                             seed: int = 0, groups=None) -> float:
    """Eq. 2 accuracy of out-of-fold predictions under ``folds``-fold cross-validation.

    All test examples are pooled (``T`` in eq. 2 is the number of examples).
    Deterministic for a seed if the learners are.
    """
    return accuracy(cross_validated_predictions(learner_factory, X, y, folds, seed, groups), y)


def accuracy_table(learner_factories: Mapping[str, Callable[[], object]], X, y, folds: int = 10,
                   seed: int = 0, groups=None) -> dict[str, float]:
    """Cross-validated eq. 2 accuracy of each learner, on the same folds.

    Parameters
    ----------
    learner_factories : mapping name -> factory
        E.g. the boosted learner's ``base_factories()`` plus ``{"boosted": ...}``.

    Returns
    -------
    dict name -> accuracy
    """
    return {name: cross_validated_accuracy(f, X, y, folds, seed, groups)
            for name, f in learner_factories.items()}


def row_spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over rows of the Spearman correlation between ``a`` and ``b`` (n, w)."""
    from scipy.stats import rankdata

    ra = rankdata(a, axis=1)
    rb = rankdata(b, axis=1)
    ra -= ra.mean(1, keepdims=True)
    rb -= rb.mean(1, keepdims=True)
    den = np.sqrt((ra * ra).sum(1) * (rb * rb).sum(1))
    r = np.where(den > 0, (ra * rb).sum(1) / np.where(den > 0, den, 1), 0.0)
    return float(r.mean())
