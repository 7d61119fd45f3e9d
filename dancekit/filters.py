"""One-dimensional moving-window filters over 1-D signals, edges held (``nearest``).

The three ``scipy.ndimage`` filters dancekit uses (``uniform_filter1d``,
``gaussian_filter1d``, ``maximum_filter1d`` with ``mode="nearest"``), in numpy:
the same windows, weights and edge rule, so results agree to rounding
(``tests/test_features.py`` checks them against scipy). Why: importing
scipy.ndimage costs ~0.4 s in a fresh process (scipy's array-API layer), paid
by every ``dancekit synth`` for a few short convolutions.
"""
from __future__ import annotations

import numpy as np


def _held(x: np.ndarray, before: int, after: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"a 1-D signal is needed, got shape {x.shape}")
    return np.pad(x, (before, after), mode="edge")


def _window_padded(x: np.ndarray, size: int) -> np.ndarray:
    """``x`` with its ends held so that output ``i`` reads the ``size`` samples
    ``i - size // 2 .. i - size // 2 + size - 1`` (scipy's window, origin 0)."""
    size = int(size)
    if size < 1:
        raise ValueError(f"size must be >= 1, got {size}")
    if np.size(x) == 0:
        return np.zeros(0)
    h = size // 2
    return _held(x, h, size - 1 - h)


def uniform_filter1d(x: np.ndarray, size: int) -> np.ndarray:
    """Mean over ``size`` samples ``i - size // 2 .. i - size // 2 + size - 1`` of each ``i``
    (ends held). ``x (N,)`` -> ``(N,)`` float."""
    p = _window_padded(x, size)
    if not len(p):
        return p
    size = int(size)
    c = np.concatenate(([0.0], np.cumsum(p)))
    return (c[size:] - c[:-size]) / size


def gaussian_filter1d(x: np.ndarray, sigma: float, truncate: float = 4.0) -> np.ndarray:
    """Gaussian smoothing, standard deviation ``sigma`` samples, kernel cut at
    ``truncate`` sigma (radius ``int(truncate sigma + 0.5)``), weights summing to 1
    (ends held). ``x (N,)`` -> ``(N,)`` float (an integer signal comes back as float,
    where scipy keeps its dtype)."""
    sigma = float(sigma)
    r = int(truncate * sigma + 0.5)
    if sigma <= 0 or r == 0 or np.size(x) == 0:
        return np.asarray(x, dtype=float).copy()
    k = np.exp(-0.5 / sigma ** 2 * np.arange(-r, r + 1) ** 2)
    k /= k.sum()
    return np.convolve(_held(x, r, r), k, mode="valid")


def maximum_filter1d(x: np.ndarray, size: int) -> np.ndarray:
    """Largest of the ``size`` samples ``i - size // 2 .. i - size // 2 + size - 1`` of each ``i``
    (ends held). ``x (N,)`` -> ``(N,)`` float."""
    p = _window_padded(x, size)
    if not len(p):
        return p
    return np.lib.stride_tricks.sliding_window_view(p, int(size)).max(axis=1)
