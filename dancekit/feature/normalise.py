"""Corpus normalisers of per-window features (paper 3.2 and 3.3, METHOD.md steps 2-3).

The paper normalises each music and motion feature to [0, 1] by dividing by its
maximum over the training corpus. **dancekit** stores both the corpus minimum
and maximum of every feature, a ``(2, K)`` array, and maps ``[min, max]`` onto
``[0, 1]`` (shift, then scale). For a non-negative feature whose corpus
minimum is 0 this is the paper's division by the maximum; for signed features
(or features bounded away from 0, like kurtosis) it still lands in [0, 1].

The Pearson correlations built on these features (:mod:`dancekit.correlations`)
do not change under a per-feature shift and positive scale, so the choice only
matters where values are clipped: features of new music outside the corpus
range are clipped to [0, 1] (``clip=True``, the default).
"""
from __future__ import annotations

import numpy as np

from dancekit.errors import ArgumentError

__all__ = ["fit_normaliser", "normalise"]


def fit_normaliser(features: np.ndarray) -> np.ndarray:
    """Corpus minimum and maximum of every feature.

    Parameters
    ----------
    features : np.ndarray, shape (..., K)
        Raw features of the training corpus, e.g. ``(P, 6, 38)`` music or
        ``(P, 6, 132)`` motion features; every leading axis is pooled.

    Returns
    -------
    np.ndarray, shape (2, K), float64
        Row 0 the minimum, row 1 the maximum of each feature. Store it in the
        pack and pass it to :func:`normalise`.
    """
    f = np.asarray(features, dtype=np.float64)
    if f.ndim < 1 or f.shape[-1] == 0:
        raise ArgumentError("fit_normaliser needs features of shape (..., K) with K > 0")
    f = f.reshape(-1, f.shape[-1])
    if f.shape[0] == 0:
        raise ArgumentError("fit_normaliser got no feature rows; extract features from at least one window")
    if not np.all(np.isfinite(f)):
        raise ArgumentError("fit_normaliser got NaN or infinite features; check the feature extraction input")
    return np.stack([f.min(axis=0), f.max(axis=0)])


def normalise(features: np.ndarray, normaliser: np.ndarray, clip: bool = True) -> np.ndarray:
    """Map features onto [0, 1] with a stored corpus normaliser.

    Parameters
    ----------
    features : np.ndarray, shape (..., K)
        Raw features.
    normaliser : np.ndarray, shape (2, K)
        ``[minimum, maximum]`` from :func:`fit_normaliser`. A feature whose
        range is 0 (constant over the corpus) is divided by 1 instead, so it
        maps to 0.
    clip : bool
        Clip the result to [0, 1] (values of new music outside the corpus
        range). Default True.

    Returns
    -------
    np.ndarray, shape (..., K), float32
    """
    f = np.asarray(features, dtype=np.float64)
    nz = np.asarray(normaliser, dtype=np.float64)
    if nz.ndim != 2 or nz.shape[0] != 2 or nz.shape[1] != f.shape[-1]:
        raise ArgumentError(
            f"normaliser has shape {nz.shape}, features have K = {f.shape[-1]}: "
            "pass the (2, K) array fit_normaliser returned for the same kind of features")
    lo, hi = nz
    span = hi - lo
    span = np.where(span > 0, span, 1.0)
    out = (f - lo) / span
    if clip:
        out = np.clip(out, 0.0, 1.0)
    return out.astype(np.float32)
