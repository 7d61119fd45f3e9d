"""The descriptor rating: how well a library segment suits a music segment,
from per-segment descriptors instead of the paper's correlation coefficients.

Measured on tang2018 (leave one song out), the paper's 5016 correlation
coefficients carry no usable signal: the learned rating's Spearman
correlation with the true ``Dist_m`` is 0.01-0.06 and its eq.-2 accuracy is
below a constant. What does carry signal is how *typical* a library segment
is of the genre: its mean ``Dist_m`` to the segments other dancers danced
(the motion prior, Spearman about 0.55-0.59 with the held-out ``Dist_m``).
The rating here is a regression of the eq.-1 label on a few descriptors of a
(music segment, library segment) pair, :data:`DESCRIPTOR_NAMES`:

``motion_prior``
    The library segment's mean ``Dist_m`` (metres) to the reference music
    segments of *other* takes, standardised over the library.
``intensity_mismatch``
    ``|I_music(j) - I_motion(u)|``: the music segment's loudness rank within
    its song against the library segment's kinetic-intensity rank (mean joint
    speed) within the library, both in [0, 1].
``tempo_mismatch``
    ``|log(d_music / d_motion)|``: how far the segment must be time-warped.
``bar_phase_mismatch``
    1 when both segments' positions in the bar are known and differ, 0 when
    they agree, 0.5 when either is unknown.
``music_neighbours``
    The library segment's mean ``Dist_m`` to the motions that were danced to
    the :data:`NEIGHBOURS` (or the pack's chosen number, :func:`choose_music_metric`)
    training music segments most like this one (music features, standardised within
    each song, compared under the pack's :func:`music_metric`), standardised like the
    prior: music that sounds alike asks for motion alike.

A learner plugin fits the label on these (by default ``ridge_nonneg``, a ridge regression
whose weights are all at least zero: each descriptor is a distance or a mismatch, so none may
rate a pair better the further apart it lies; :data:`dancekit.defaults.DEFAULT_LEARNERS`); the synthesis
rating adds ``music_weight * intensity_mismatch`` on top (chosen at build
time, see :mod:`dancekit.balance`), so the dance's intensity follows the
music's even where the captures' own per-beat link is weak.
"""
from __future__ import annotations

import numpy as np

from .defaults import DEFAULT_BEAT_WEIGHT
from .errors import ArgumentError

DESCRIPTOR_NAMES = ("motion_prior", "intensity_mismatch", "tempo_mismatch", "bar_phase_mismatch",
                    "music_neighbours")
#: Music neighbours per music segment for the ``music_neighbours`` descriptor.
NEIGHBOURS = 24
#: The descriptors the rating's learner sees: all five. The motion prior is alone
#: the best single predictor of ``Dist_m`` (held-out Spearman 0.59 on waltz), and
#: on its own a rating built on it dances the same few "average" segments to any
#: music (9 distinct segments in a 211-beat song); it was left out while nothing
#: else stopped that. The use limit (:func:`dancekit.solve.solve_varied`) now does,
#: and with the prior beside the music neighbours, leave-one-song-out with the
#: limit (4 uses), W / G went 0.6476 / 0.216 -> 0.6140 / 0.264 on waltz,
#: 0.3360 / 0.116 -> 0.3314 / 0.136 on cha-cha and stayed 0.333 / 0.17 on rumba;
#: held-out Spearman 0.416 -> 0.455, 0.459 -> 0.467, 0.495 -> 0.558 (balance rule
#: ``w``; with rule ``follow``, the default, G is 0.258, 0.146 and 0.171).
RATING_DESCRIPTORS = DESCRIPTOR_NAMES


def descriptor_columns(names=RATING_DESCRIPTORS) -> np.ndarray:
    """Column indices of ``names`` in :func:`pair_descriptors`' output."""
    unknown = [n for n in names if n not in DESCRIPTOR_NAMES]
    if unknown or not names:
        raise ArgumentError(f"unknown rating descriptors {unknown}; use some of {', '.join(DESCRIPTOR_NAMES)}")
    return np.array([DESCRIPTOR_NAMES.index(n) for n in names], dtype=np.int64)
#: At most this many reference music segments enter the motion prior (a
#: seeded sample beyond it), so the prior costs O(S) distances per segment.
PRIOR_REFERENCES = 1200


def mean_ranks(x) -> np.ndarray:
    """Ranks 1..N of ``x (N,)``, ties sharing their mean rank (``scipy.stats.rankdata``,
    without importing scipy.stats, 0.7 s per fresh process)."""
    x = np.asarray(x, dtype=float)
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    first = np.flatnonzero(np.r_[True, xs[1:] != xs[:-1]])
    last = np.r_[first[1:], len(x)] - 1
    group = np.cumsum(np.r_[True, xs[1:] != xs[:-1]]) - 1
    ranks = np.empty(len(x))
    ranks[order] = 0.5 * (first + last)[group] + 1.0
    return ranks


def normalised_rank(x) -> np.ndarray:
    """Ranks of ``x (N,)`` scaled to [0, 1] (ties share their mean rank; 0.5 for N < 2)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return np.full(len(x), 0.5)
    return (mean_ranks(x) - 1.0) / (len(x) - 1.0)


def music_intensity(music_raw: np.ndarray) -> np.ndarray:
    """Loudness rank ``(P,)`` in [0, 1] of each segment of one song.

    ``music_raw (P, 6, 38)`` raw music features of the song's segments; the
    loudness is the RMS-energy feature, mean over the six windows.
    """
    from .feature.music import MUSIC_FEATURE_NAMES

    m = np.asarray(music_raw, dtype=float)
    if m.ndim != 3 or m.shape[2] != len(MUSIC_FEATURE_NAMES):
        raise ArgumentError(f"music features must be (P, windows, {len(MUSIC_FEATURE_NAMES)}), got {m.shape}")
    return normalised_rank(m[:, :, MUSIC_FEATURE_NAMES.index("rms_energy")].mean(axis=1))


def motion_prior(distances: np.ndarray, segment_take: np.ndarray, reference_take: np.ndarray) -> np.ndarray:
    """Mean ``Dist_m`` of each library segment to the references of other takes.

    Parameters
    ----------
    distances : (S, R) metres, ``Dist_m`` of library segment s to reference r
    segment_take : (S,) int, take of each library segment
    reference_take : (R,) int, take of each reference segment

    Returns
    -------
    (S,) metres; a segment whose take holds every reference gets the mean
    over all references.
    """
    D = np.asarray(distances, dtype=float)
    st = np.asarray(segment_take, dtype=np.int64)
    rt = np.asarray(reference_take, dtype=np.int64)
    if D.shape != (len(st), len(rt)):
        raise ArgumentError(f"distances must be (S, R) = ({len(st)}, {len(rt)}), got {D.shape}")
    takes = np.unique(np.concatenate([st, rt]))
    per_take_sum = np.stack([D[:, rt == t].sum(axis=1) for t in takes], axis=1)  # (S, T)
    per_take_n = np.array([(rt == t).sum() for t in takes], dtype=float)
    own = np.searchsorted(takes, st)
    total, n = per_take_sum.sum(axis=1), per_take_n.sum()
    rest_n = n - per_take_n[own]
    rest = total - per_take_sum[np.arange(len(st)), own]
    return np.where(rest_n > 0, rest / np.maximum(rest_n, 1), total / max(n, 1))


def song_music_vectors(music_raw: np.ndarray) -> np.ndarray:
    """Per-segment music vectors ``(P, 38)`` of one song: window means, standardised within the song."""
    m = np.asarray(music_raw, dtype=float).mean(axis=1)
    sd = m.std(axis=0)
    return (m - m.mean(axis=0)) / np.where(sd > 1e-12, sd, 1.0)


#: Segments either side whose music joins a segment's own in the music-neighbours search
#: (:func:`music_context`): the dance to a bar depends on the phrase around it.
MUSIC_CONTEXT = 1


def music_context(vectors: np.ndarray, context: int = MUSIC_CONTEXT) -> np.ndarray:
    """``(P, F (1 + context))`` each segment's music vector ``(P, F)`` followed, for each
    distance ``d`` = 1..context, by the mean of the vectors ``d`` segments before and after
    it (the song's first and last segments stand in beyond its ends). ``context`` 0 is the
    vector itself (packs from before the context)."""
    v = np.asarray(vectors, dtype=float)
    if context <= 0:
        return v
    if len(v) == 0:
        return np.zeros((0, v.shape[1] * (1 + context)))
    idx = np.arange(len(v))
    parts = [v] + [0.5 * (v[np.clip(idx - d, 0, len(v) - 1)] + v[np.clip(idx + d, 0, len(v) - 1)])
                   for d in range(1, context + 1)]
    return np.concatenate(parts, axis=1)


#: Pairs of reference music segments (from different takes) the music metric is fitted on.
METRIC_PAIRS = 60000


def music_metric(music_vectors: np.ndarray, motion_distances: np.ndarray, take: np.ndarray,
                 rng: np.random.Generator, pairs: int = METRIC_PAIRS) -> np.ndarray:
    """Per-feature weights ``(F,)`` >= 0 of the music distance the neighbours are found with.

    Music that sounds alike asks for motion alike only for the features that
    carry the dance: the weights are the non-negative least-squares fit of
    ``Dist_m(M_a, M_b)`` (metres, the motions danced to music segments ``a``
    and ``b``) on ``(x_a - x_b)^2`` per feature plus an intercept, over
    ``pairs`` random pairs of segments from different takes, scaled to mean 1.
    All ones (the plain Euclidean distance) when no pair or no positive weight
    is found.

    Parameters
    ----------
    music_vectors : (R, F) per-segment music vectors (:func:`song_music_vectors`)
    motion_distances : (R, R) metres, ``Dist_m`` between the motions danced to them
    take : (R,) int, take of each segment
    """
    from scipy.optimize import nnls

    x = np.asarray(music_vectors, dtype=float)
    D = np.asarray(motion_distances, dtype=float)
    t = np.asarray(take)
    R, F = x.shape
    if D.shape != (R, R) or t.shape != (R,):
        raise ArgumentError(f"music metric needs (R, F) vectors, (R, R) distances and (R,) takes; "
                            f"got {x.shape}, {D.shape}, {t.shape}")
    flat = np.ones(F)
    if R < 2:
        return flat
    a = rng.integers(0, R, pairs)
    b = rng.integers(0, R, pairs)
    ok = (t[a] != t[b]) & np.isfinite(D[a, b])
    a, b = a[ok], b[ok]
    if len(a) < 2 * F:
        return flat
    A = np.column_stack([(x[a] - x[b]) ** 2, np.ones(len(a))])
    w = nnls(A, D[a, b], maxiter=50 * A.shape[1])[0][:F]
    return w / w.mean() if w.sum() > 0 else flat


#: References whose neighbour ranking :func:`choose_music_metric` checks (a seeded sample beyond it).
METRIC_CHECK_REFERENCES = 600
#: How much better (Spearman) the plain distance's neighbours must rank the held-out music for
#: :func:`choose_music_metric` to leave the fit. On tang2018's leave-one-song-out folds the
#: difference lies between -0.025 and +0.015 with no steady sign within a genre (taking the plain
#: distance wherever it was ahead cost rumba seed 0 G 0.225 -> 0.217 and gave cha-cha seed 1
#: 0.144 -> 0.167); on the starter songs, where a bar cue decides the move, it is +0.032 to +0.045
#: on the folds and +0.019 on the built-in pack.
METRIC_MARGIN = 0.01


def neighbour_rank_quality(music_vectors: np.ndarray, motion_distances: np.ndarray, take: np.ndarray,
                           segment_take: np.ndarray, weights: np.ndarray, rng: np.random.Generator,
                           counts=(NEIGHBOURS,), check: int = METRIC_CHECK_REFERENCES) -> dict:
    """How well music neighbours found under ``weights`` rank the library for a reference's music.

    For each checked reference ``r`` (all, or a seeded sample of ``check``): its ``k``
    nearest references of other takes under the weighted music distance, their mean
    ``Dist_m`` to every library segment of another take than ``r``'s (the
    ``music_neighbours`` descriptor, :func:`neighbour_weights`), and the Spearman
    correlation of that with the library segments' true ``Dist_m`` to ``r``'s own
    motion (:func:`dancekit.rating.row_spearman`). Returns ``{k: mean over the checked
    references}`` for each ``k`` of ``counts`` (NaN when no reference has two library
    segments of other takes); the music distances are computed once for all counts.

    Parameters
    ----------
    music_vectors : (R, F) the references' music vectors
    motion_distances : (S, R) metres, ``Dist_m`` of each library segment to each reference
    take : (R,) int, take of each reference; segment_take : (S,) int, take of each library segment
    weights : (F,) >= 0, per-feature weights of the squared music distance
    """
    from .rating import row_spearman

    x = np.asarray(music_vectors, dtype=float) * np.sqrt(np.asarray(weights, dtype=float))
    D = np.asarray(motion_distances)
    t = np.asarray(take)
    st = np.asarray(segment_take)
    R = len(x)
    rows = np.arange(R) if R <= check else np.sort(rng.choice(R, size=check, replace=False))
    d = euclidean_distances(x[rows], x)
    d[t[rows][:, None] == t[None, :]] = np.inf  # neighbours of other takes only
    out = {}
    for k in counts:
        nb = nearest_weights(d, int(k))
        total, n = 0.0, 0
        for tk in np.unique(t[rows]):  # a reference is ranked over the library segments of other takes
            mine, other = np.flatnonzero(t[rows] == tk), np.flatnonzero(st != tk)
            if len(other) < 2:
                continue
            truth = np.asarray(D[np.ix_(other, rows[mine])], dtype=float).T
            total += row_spearman(neighbour_means(nb[mine], D, other), truth) * len(mine)
            n += len(mine)
        out[int(k)] = total / n if n else float("nan")
    return out


#: Numbers of music neighbours :func:`choose_music_metric` tries, under the chosen distance;
#: :data:`NEIGHBOURS` is kept unless another ranks the held-out music better by more than
#: :data:`METRIC_MARGIN`. Fewer neighbours follow a cue that decides the dance where it
#: matches (one starter fold, plain distance, Spearman k 24 / 8 / 3: 0.893 / 0.928 / 0.937; the
#: segment the neighbours alone rate best was of the scripted family for 0.65 / 0.83 / 0.81 of the
#: held-out beats); more average out music that only loosely predicts the dance (tang2018
#: cha-cha, seed 0, the four folds: k 4 / 8 / 16 / 24: 0.44 / 0.49 / 0.52 / 0.54).
NEIGHBOUR_CHOICES = (4, 8, 16, NEIGHBOURS)


def choose_music_metric(music_vectors: np.ndarray, motion_distances: np.ndarray, refs: np.ndarray,
                        take: np.ndarray, segment_take: np.ndarray, rng: np.random.Generator,
                        check_seed: int = 0, margin: float = METRIC_MARGIN,
                        neighbour_choices=NEIGHBOUR_CHOICES) -> tuple[np.ndarray, dict]:
    """The music distance's weights ``(F,)``, chosen between :func:`music_metric`'s fit and the
    plain Euclidean distance by :func:`neighbour_rank_quality` (leave one take out), and the
    number of music neighbours, chosen under that distance from ``neighbour_choices``.

    The fit regresses motion distance on per-feature music differences over random
    pairs, a linear model that can miss a cue which decides the dance only where it
    matches (the starter songs' bar cues: on one leave-one-song-out fold the fitted
    distance's neighbours chose a segment of the scripted family for 0.54 of the
    held-out beats, the plain distance's for 0.65). The fit is kept unless the plain
    distance ranks better by more than ``margin`` (:data:`METRIC_MARGIN`); then
    :data:`NEIGHBOURS` is kept unless another count ranks better by more than ``margin``
    (the best such count). Returns the weights and a report ``{"fitted": q, "euclidean": q,
    "chosen": "fitted"|"euclidean", "neighbours": k, "by_neighbours": {k: q}}`` (the
    first two at :data:`NEIGHBOURS`).

    Parameters
    ----------
    music_vectors : (R, F) the references' music vectors
    motion_distances : (S, R) metres, ``Dist_m`` of each library segment to each reference
    refs : (R,) int, the library segment each reference is
    take : (R,) int, take of each reference; segment_take : (S,) int, take of each library segment
    rng : the fit's generator (:func:`music_metric`); check_seed : the checked references' sample
    margin : Spearman by which the plain distance (another count) must rank better
    neighbour_choices : the counts tried (each >= 1)
    """
    x = np.asarray(music_vectors, dtype=float)
    D = np.asarray(motion_distances, dtype=float)
    fitted = music_metric(x, D[np.asarray(refs)], take, rng)
    flat = np.ones(x.shape[1])

    def quality(w, counts):
        return neighbour_rank_quality(x, D, take, segment_take, w, np.random.default_rng(check_seed), counts=counts)

    q_fit, q_flat = quality(fitted, (NEIGHBOURS,))[NEIGHBOURS], quality(flat, (NEIGHBOURS,))[NEIGHBOURS]
    keep_fit = not (q_flat > q_fit + margin)  # NaN keeps the fit
    weights = fitted if keep_fit else flat
    by_k = {NEIGHBOURS: q_fit if keep_fit else q_flat,
            **quality(weights, sorted(set(int(k) for k in neighbour_choices) - {NEIGHBOURS}))}
    better = [k for k, q in by_k.items() if q > by_k[NEIGHBOURS] + margin]  # NaN is never better
    k_chosen = max(better, key=lambda k: by_k[k]) if better else NEIGHBOURS
    return weights, {"fitted": q_fit, "euclidean": q_flat, "chosen": "fitted" if keep_fit else "euclidean",
                     "neighbours": int(k_chosen), "by_neighbours": {int(k): by_k[k] for k in sorted(by_k)}}


def euclidean_distances(a: np.ndarray, b: np.ndarray, block_bytes: int = 1 << 26) -> np.ndarray:
    """``(n, m)`` Euclidean distances between the rows of ``a (n, d)`` and ``b (m, d)``, from
    the differences themselves (``scipy.spatial.distance.cdist``'s arithmetic, not the
    cancelling ``|a|^2 + |b|^2 - 2 a.b``), in blocks of ``a``'s rows."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    out = np.empty((len(a), len(b)))
    step = max(1, block_bytes // max(8 * b.size, 1))
    for s in range(0, len(a), step):
        diff = a[s:s + step, None, :] - b[None, :, :]
        out[s:s + step] = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    return out


def music_neighbours(manifest: dict) -> int:
    """The number of music neighbours a descriptor pack's rating uses (chosen at build time,
    :func:`choose_music_metric`; packs built before the choice: :data:`NEIGHBOURS`)."""
    mm = (manifest.get("rating") or {}).get("music_metric")
    return int(mm.get("neighbours", NEIGHBOURS)) if isinstance(mm, dict) else NEIGHBOURS


def neighbour_weights(query: np.ndarray, references: np.ndarray, k: int = NEIGHBOURS,
                      exclude: np.ndarray | None = None) -> np.ndarray:
    """``(n, R)`` averaging weights over each query's ``k`` nearest references (Euclidean).

    ``exclude (n, R)`` bool, optional: references a query may not use (its own take).
    """
    d = euclidean_distances(query, references)
    if exclude is not None:
        d[exclude] = np.inf
    return nearest_weights(d, k)


def nearest_weights(distances: np.ndarray, k: int) -> np.ndarray:
    """``(n, R)`` averaging weights over each row's ``k`` smallest of ``distances (n, R)``
    (``inf``: a reference the row may not use)."""
    d = np.asarray(distances, dtype=float)
    k = int(min(k, d.shape[1]))
    idx = np.argpartition(d, k - 1, axis=1)[:, :k]
    W = np.zeros_like(d)
    rows = np.arange(len(d))[:, None]
    ok = np.isfinite(d[rows, idx])
    W[rows, idx] = ok
    return W / np.maximum(W.sum(axis=1, keepdims=True), 1)


def neighbour_means(weights: np.ndarray, reference_distances: np.ndarray, nodes: np.ndarray,
                    block: int = 2048) -> np.ndarray:
    """``(n, W)`` float64: ``weights @ reference_distances[nodes].T``, from each row's non-zero weights.

    Parameters
    ----------
    weights : (n, R) averaging weights of each music segment over the references
        (:func:`dancekit.descriptors.neighbour_weights`: ``k`` non-zero per row)
    reference_distances : (S, R) metres, the pack's ``Dist_m`` of each library
        segment to each reference (float16 or float32 in a pack)
    nodes : (W,) library segment of each graph node

    Works on blocks of ``block`` nodes, each cast to float64 and laid out
    reference by reference, and sums only the ``k`` references a row uses:
    at W = 20,000 and R = 1,200 that is ``n * k * W`` products instead of the
    dense product's ``n * R * W``, and no float64 copy of the whole table.
    """
    weights = np.asarray(weights, dtype=np.float64)
    out = np.empty((len(weights), len(nodes)))
    used = [np.flatnonzero(w) for w in weights]
    for s in range(0, len(nodes), block):
        by_reference = np.ascontiguousarray(reference_distances[nodes[s:s + block]].T, dtype=np.float64)  # (R, b)
        for j, cols in enumerate(used):
            out[j, s:s + block] = weights[j, cols] @ by_reference[cols]
    return out


def pair_descriptors(motion_prior_z: np.ndarray, motion_intensity_rank: np.ndarray,
                     motion_duration_s: np.ndarray, motion_bar_phase: np.ndarray,
                     music_intensity_rank: np.ndarray, music_duration_s: np.ndarray,
                     music_bar_phase: np.ndarray, music_idx: np.ndarray, motion_idx: np.ndarray,
                     neighbours_z: np.ndarray | None = None) -> np.ndarray:
    """Descriptor rows ``(N, 4)`` of pairs (music segment ``music_idx[k]``, library segment ``motion_idx[k]``).

    Parameters
    ----------
    motion_prior_z, motion_intensity_rank, motion_duration_s, motion_bar_phase : (W,)
        per library segment (bar phase: beat index in the bar, -1 unknown)
    music_intensity_rank, music_duration_s, music_bar_phase : (n,) per music segment
    music_idx, motion_idx : (N,) int
    neighbours_z : (n, W) standardised music-neighbour distances (0 when None)

    Returns
    -------
    (N, 5) float64 in the order of :data:`DESCRIPTOR_NAMES`
    """
    j = np.asarray(music_idx, dtype=np.int64)
    u = np.asarray(motion_idx, dtype=np.int64)
    pm, pu = np.asarray(music_bar_phase)[j], np.asarray(motion_bar_phase)[u]
    known = (pm >= 0) & (pu >= 0)
    phase = np.where(known, (pm != pu).astype(float), 0.5)
    dm = np.maximum(np.asarray(music_duration_s, dtype=float)[j], 1e-3)
    du = np.maximum(np.asarray(motion_duration_s, dtype=float)[u], 1e-3)
    return np.column_stack([np.asarray(motion_prior_z, dtype=float)[u],
                            np.abs(np.asarray(music_intensity_rank, dtype=float)[j]
                                   - np.asarray(motion_intensity_rank, dtype=float)[u]),
                            np.abs(np.log(dm / du)), phase,
                            np.zeros(len(j)) if neighbours_z is None else np.asarray(neighbours_z)[j, u]])


def descriptor_scores(model, motion: dict, music: dict, music_weight: float = 0.0,
                      chunk: int = 64, columns=None, beat_weight: float = 0.0) -> np.ndarray:
    """The rating ``R (n, W)`` float32 of every music segment against every library segment.

    Parameters
    ----------
    model : a fitted learner on :data:`DESCRIPTOR_NAMES` (``predict(X (N, 4))``)
    motion : dict of (W,) arrays ``prior_z``, ``intensity_rank``, ``duration_s``, ``bar_phase``
    music : dict of (n,) arrays ``intensity_rank``, ``duration_s``, ``bar_phase`` and
        ``neighbours_z (n, W)``
    music_weight : float, added weight on ``intensity_mismatch``
    columns : the descriptor columns the model takes (default :data:`RATING_DESCRIPTORS`)
    beat_weight : weight of ``1 - motion["beat_alignment"]`` (if given)

    Returns
    -------
    (n, W) float32, clipped to [0, 1]; lower is a better match

    Raises ArgumentError where a rating is not finite (a NaN or inf descriptor).
    """
    use = descriptor_columns() if columns is None else np.asarray(columns, dtype=np.int64)
    linear = getattr(model, "linear_coefficients", None)
    linear = linear() if callable(linear) else None
    if linear is not None:
        R = _linear_descriptor_scores(linear, use, motion, music, music_weight, beat_weight, chunk)
    else:
        R = _table_descriptor_scores(model, use, motion, music, music_weight, beat_weight, chunk)
    if not np.isfinite(R).all():  # either path: a NaN rating would reach the solver
        raise ArgumentError("the descriptor rating got non-finite descriptors (NaN or inf in the music or "
                            "library segments' values); rebuild the pack or check the music")
    return np.clip(R, 0.0, 1.0)


def _table_descriptor_scores(model, use: np.ndarray, motion: dict, music: dict, music_weight: float,
                             beat_weight: float, chunk: int) -> np.ndarray:
    """:func:`descriptor_scores` for any learner: the ``(chunk * W, 5)`` descriptor table
    of :func:`pair_descriptors` through ``model.predict``, unclipped ``(n, W)`` float32."""
    W = len(motion["prior_z"])
    n = len(music["intensity_rank"])
    R = np.empty((n, W), dtype=np.float32)
    cols = np.arange(W)
    for s in range(0, n, chunk):
        rows = np.arange(s, min(n, s + chunk))
        jj = np.repeat(rows, W)
        uu = np.tile(cols, len(rows))
        X = pair_descriptors(motion["prior_z"], motion["intensity_rank"], motion["duration_s"], motion["bar_phase"],
                             music["intensity_rank"], music["duration_s"], music["bar_phase"], jj, uu,
                             music.get("neighbours_z"))
        r = model.predict(X[:, use]) + music_weight * X[:, 1]
        if beat_weight and "beat_alignment" in motion:
            r = r + beat_weight * (1.0 - np.asarray(motion["beat_alignment"], dtype=float)[uu])
        R[rows] = r.reshape(len(rows), W)
    return R


def _linear_descriptor_scores(linear, use: np.ndarray, motion: dict, music: dict, music_weight: float,
                              beat_weight: float, chunk: int) -> np.ndarray:
    """:func:`descriptor_scores` for a learner linear in the descriptors, in closed form
    (unclipped ``(n, W)`` float32).

    ``linear = (coef (K,), intercept)`` over the descriptor columns ``use (K,)``.
    Each descriptor of :func:`pair_descriptors` is a function of one music
    segment's and one library segment's values, so the rating is a sum of
    ``(chunk, W)`` broadcasts in float64: no ``(n * W, 5)`` table. The terms
    are added in another order than ``X @ coef`` (and ``log a - log b`` for
    ``log(a / b)``), so the float64 sums differ in the last bits; the float32
    ratings agree with the table path to within 2e-7, and were identical on
    the packs measured (``bench/bench_rating.py``).
    """
    coef, intercept = linear
    coef = np.asarray(coef, dtype=float).ravel()
    if coef.shape != use.shape:
        raise ArgumentError(f"the learner has {coef.size} linear coefficients for {use.size} descriptor columns")
    c = np.zeros(len(DESCRIPTOR_NAMES))
    np.add.at(c, use, coef)  # a column given twice adds its coefficients, as X[:, use] @ coef does
    W = len(motion["prior_z"])
    n = len(music["intensity_rank"])
    u_prior = np.asarray(motion["prior_z"], dtype=float)
    u_int = np.asarray(motion["intensity_rank"], dtype=float)
    u_logd = np.log(np.maximum(np.asarray(motion["duration_s"], dtype=float), 1e-3))
    u_phase = np.asarray(motion["bar_phase"])
    j_int = np.asarray(music["intensity_rank"], dtype=float)
    j_logd = np.log(np.maximum(np.asarray(music["duration_s"], dtype=float), 1e-3))
    j_phase = np.asarray(music["bar_phase"])
    nb = music.get("neighbours_z")
    per_u = float(intercept) + c[0] * u_prior  # (W,) the terms of the library segment alone
    if beat_weight and "beat_alignment" in motion:
        per_u = per_u + beat_weight * (1.0 - np.asarray(motion["beat_alignment"], dtype=float))
    R = np.empty((n, W), dtype=np.float32)
    for s in range(0, n, chunk):
        j = slice(s, min(n, s + chunk))
        r = np.broadcast_to(per_u, (j.stop - s, W)).copy()
        if c[1] or music_weight:
            r += (c[1] + music_weight) * np.abs(j_int[j, None] - u_int[None, :])
        if c[2]:
            r += c[2] * np.abs(j_logd[j, None] - u_logd[None, :])
        if c[3]:
            known = (j_phase[j, None] >= 0) & (u_phase[None, :] >= 0)
            r += c[3] * np.where(known, (j_phase[j, None] != u_phase[None, :]).astype(float), 0.5)
        if c[4] and nb is not None:
            r += c[4] * np.asarray(nb[j], dtype=float)
        R[j] = r
    return R


#: Weight (label units) of ``1 - a(u)``, the library segment's own beat alignment
#: (:func:`segment_beat_alignment`), added to the rating: a segment whose
#: dancer does not slow at its boundaries puts no motion beat on the music's beat.
#: Measured on 6 held-out waltz songs: weight 0 -> BAS 0.064, G 0.229; 0.02 ->
#: 0.105, 0.224; 0.05 -> 0.224, 0.212 (the captures' BAS on those songs 0.149).
#: ``build-pack --beat-weight`` fixes another, or (``auto``, the default) has the balance choose
#: it (:data:`dancekit.balance.BEAT_WEIGHT_GRID`, the smallest whose held-out dances are on the
#: beat as their dancers are, within :data:`dancekit.balance.BEAT_TOLERANCE` of the held-out W
#: at this weight; the grid is solved at this weight). Over random pairs
#: on tang2018 the term does not predict ``Dist_m`` (its coefficient beside the motion
#: prior in a fit of the label: cha-cha 0.001, waltz -0.007 label units), but in the
#: solved dance it does on waltz: leave one song out at seed 0, the 12 folds whose
#: ``auto`` weight was below 0.05 danced 0.027 m further from the captures.
BEAT_WEIGHT = DEFAULT_BEAT_WEIGHT
BEAT_ALIGN_SIGMA_S = 0.1


def segment_beat_alignment(positions: np.ndarray, fps: float, segment_frames: np.ndarray) -> np.ndarray:
    """``a(u) (S,)`` in [0, 1]: how close each segment's two boundaries lie to the take's kinetic minima.

    Mean over both ends of ``exp(-d^2 / (2 sigma^2))``, ``d`` seconds from the
    boundary to the nearest local minimum of the take's smoothed mean joint
    speed (sigma :data:`BEAT_ALIGN_SIGMA_S`).

    Parameters
    ----------
    positions : (F, J, 3) metres, the take
    fps : frames per second
    segment_frames : (S, 2) boundary frames
    """
    from .filters import gaussian_filter1d

    p = np.asarray(positions, dtype=float)
    v = np.linalg.norm(np.gradient(p, axis=0), axis=-1).mean(axis=1) * fps if len(p) > 1 else np.zeros(len(p))
    v = gaussian_filter1d(v, 2.5) if len(v) > 2 else v
    m = np.flatnonzero((v[1:-1] < v[:-2]) & (v[1:-1] <= v[2:])) + 1 if len(v) > 2 else np.zeros(0, int)
    f = np.asarray(segment_frames, dtype=float)
    if m.size == 0:
        return np.zeros(len(f))
    d = np.abs(f[..., None] - m[None, None, :].astype(float)).min(axis=-1) / fps
    return np.exp(-0.5 * (d / BEAT_ALIGN_SIGMA_S) ** 2).mean(axis=1)


def segment_bar_phase(bounds_start_s: np.ndarray, beat_times: np.ndarray, downbeats, beats_per_bar) -> np.ndarray:
    """Beat index within the bar ``(P,)`` of each segment's first beat, -1 where unknown.

    Parameters
    ----------
    bounds_start_s : (P,) seconds, segment starts (on beats)
    beat_times : (B,) seconds
    downbeats : indices into ``beat_times`` of bar starts, or None (every ``beats_per_bar``
        beats, or moved where a song changes tempo off a bar line)
    beats_per_bar : int or None
    """
    s = np.asarray(bounds_start_s, dtype=float)
    if downbeats is None or len(downbeats) == 0 or not beats_per_bar:
        return np.full(len(s), -1, dtype=np.int64)
    bt = np.asarray(beat_times, dtype=float)
    idx = np.clip(np.searchsorted(bt, s - 1e-6), 0, max(len(bt) - 1, 0))
    d = np.sort(np.asarray(downbeats, dtype=np.int64))
    last = np.searchsorted(d, idx, side="right") - 1  # the bar each beat is in (a song that changes
    ref = d[np.maximum(last, 0)]                       # tempo can move its bar); before the first, its phase
    return ((idx - ref) % int(beats_per_bar)).astype(np.int64)
