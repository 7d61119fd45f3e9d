"""Cutting music and motion into beat pairs and their six windows (3.1).

A *pair* is one beat (or one bar) of music and the motion danced to it. Each
pair is split into ``n_windows`` overlapping windows on which features are
computed: with the paper's 6, each window is 2/7 of the pair long and
overlaps its neighbours by 50 %.
"""
from __future__ import annotations

import numpy as np

from .errors import ArgumentError


def pairs_from_beats(beat_times, unit: str = "beat", downbeats=None,
                     beats_per_bar: int | None = None) -> np.ndarray:
    """Start and end of each beat (or bar) interval.

    Parameters
    ----------
    beat_times : array_like, (B,) seconds, increasing
    unit : "beat" or "bar"
        ``beat``: consecutive beats; ``bar``: consecutive downbeats.
    downbeats : array_like of int, (D,), indices into ``beat_times`` of the
        first beat of each bar (``Beats.downbeats``); needed for ``bar``
    beats_per_bar : int, optional
        With ``bar`` and no ``downbeats``: every ``beats_per_bar``-th beat
        from the first is taken as a downbeat.

    Returns
    -------
    ndarray, (P, 2) seconds, ``[start, end)`` of each pair

    Raises
    ------
    ArgumentError
        Unknown unit, unsorted beats, or ``bar`` without downbeats.
    """
    t = np.asarray(beat_times, dtype=np.float64).ravel()
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ArgumentError("beat times must be strictly increasing seconds")
    if unit == "beat":
        marks = t
    elif unit == "bar":
        if downbeats is not None and len(downbeats) > 0:
            idx = np.asarray(downbeats, dtype=int).ravel()
            if idx.min() < 0 or idx.max() >= t.size:
                raise ArgumentError(f"downbeat indices must lie in 0..{t.size - 1}")
            marks = t[np.unique(idx)]
        elif beats_per_bar:
            marks = t[:: int(beats_per_bar)]
        else:
            raise ArgumentError(
                "unit='bar' needs downbeats, but none were estimated for this music; "
                "cut pairs with unit='beat' or give beats_per_bar")
    else:
        raise ArgumentError(f"unknown pair unit {unit!r}; use 'beat' or 'bar'")
    return np.stack([marks[:-1], marks[1:]], axis=1) if marks.size > 1 else np.zeros((0, 2))


def windows(pair_bounds, n_windows: int = 6) -> np.ndarray:
    """The overlapping analysis windows of each pair.

    With ``n = n_windows`` the pair of length ``L`` is divided into ``n + 1``
    steps of ``L / (n + 1)``; window ``k`` starts at ``start + k L / (n + 1)``
    and lasts ``2 L / (n + 1)`` (for 6: 2/7 of the pair, 50 % overlap, the
    first starting at the pair start and the last ending at the pair end).

    Parameters
    ----------
    pair_bounds : array_like, (P, 2) seconds (or frames)
    n_windows : int, >= 1

    Returns
    -------
    ndarray, (P, n_windows, 2) start and end of each window, same unit
    """
    b = np.asarray(pair_bounds, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 2:
        raise ArgumentError(f"pair bounds must be (pairs, 2), got shape {b.shape}")
    if n_windows < 1:
        raise ArgumentError("n_windows must be at least 1")
    step = (b[:, 1] - b[:, 0]) / (n_windows + 1)
    k = np.arange(n_windows)
    start = b[:, :1] + k[None, :] * step[:, None]
    return np.stack([start, start + 2 * step[:, None]], axis=2)


def motion_frames_for(pair_bounds_music_seconds, time_offset: float, time_scale: float,
                      fps: float) -> np.ndarray:
    """Motion frames (fractional) of music intervals, by the inverse clock.

    ``motion_seconds = (music_seconds - time_offset) / time_scale`` (see
    :mod:`dancekit.sync`), ``frames = motion_seconds * fps``.

    Parameters
    ----------
    pair_bounds_music_seconds : array_like, (P, 2) (or any shape) seconds
    time_offset : float, seconds
    time_scale : float, > 0
    fps : float, motion frames per second

    Returns
    -------
    ndarray, same shape, float frames (not rounded, not clipped)
    """
    if not time_scale > 0 or not fps > 0:
        raise ArgumentError("time_scale and fps must be positive")
    b = np.asarray(pair_bounds_music_seconds, dtype=np.float64)
    return (b - time_offset) / time_scale * fps
