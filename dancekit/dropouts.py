"""Capture faults in point tracks: find them, repair the short ones, name the rest.

Optical capture loses markers: a frame comes back all zeros (a dropout), a
point jumps to an absurd place or to NaN, or the whole pose collapses to a
few centimetres. Such frames break the rig solve (a singular frame matrix)
and poison every feature after it. Here a point is *bad* on a frame when

* it is not finite, or farther than :data:`MAX_ABS_M` from the origin;
* the whole frame is collapsed: the points' spread (median distance to their
  median) is under :data:`COLLAPSE_SHARE` of the take's median spread, or
  under :data:`MIN_SPREAD_M` (no body is that small);
* a bone to it (``bones``, parent -> child) is off its median length by more
  than :data:`BONE_TOLERANCE` of that length plus :data:`BONE_SLACK_M`: the
  child end is bad (it is the one that moved, when its parent is fine); a
  parent whose every bone (two or more) is off on a frame is bad itself.

Runs of bad frames of one point no longer than :data:`MAX_GAP_S` are filled
by linear interpolation between the good frames around them (held at the
ends); a longer run cannot be filled safely and is an error naming the
frame and the point.

Channel capture (BVH) loses frames differently: an exporter writes a lost
frame as every channel 0 (the root at the origin in the rest pose).
:func:`dropout_frames` finds those; :func:`repair_points` fills them the
same way, over the channel values (angles unwrapped first).
"""
from __future__ import annotations

import warnings

import numpy as np

from .errors import MotionFormatError

MAX_ABS_M = 1000.0
COLLAPSE_SHARE = 0.25
MIN_SPREAD_M = 0.05
BONE_TOLERANCE = 0.6
BONE_SLACK_M = 0.05
MAX_GAP_S = 0.25


def bad_points(pos: np.ndarray, bones=()) -> np.ndarray:
    """Mask ``(F, P)`` of bad points (see the module docstring).

    Parameters
    ----------
    pos : (F, P, 3) metres, any values (NaN and inf allowed)
    bones : iterable of (parent, child) point indices
    """
    pos = np.asarray(pos, dtype=np.float64)
    F, P, _ = pos.shape
    with np.errstate(invalid="ignore", over="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN frames: their spread is NaN, so collapsed
        bad = ~np.isfinite(pos).all(axis=-1) | (np.abs(np.nan_to_num(pos, nan=0.0, posinf=np.inf)) > MAX_ABS_M).any(axis=-1)
        clean = np.where(bad[..., None], np.nan, pos)
        centre = np.nanmedian(clean, axis=1, keepdims=True) if P else clean
        spread = np.nanmedian(np.linalg.norm(clean - centre, axis=-1), axis=1)  # (F,)
    good_spread = spread[np.isfinite(spread)]
    floor = max(COLLAPSE_SHARE * float(np.median(good_spread)) if good_spread.size else 0.0, MIN_SPREAD_M)
    bad |= ~(spread >= floor)[:, None]  # NaN spread (no good point) is collapsed too
    bones = list(bones)
    off_as_parent = np.zeros((F, P), dtype=np.int64)
    as_parent = np.zeros(P, dtype=np.int64)
    for a, b in bones:
        with np.errstate(invalid="ignore"):
            length = np.linalg.norm(np.where(bad[:, [a, b]].any(axis=1)[:, None], np.nan, pos[:, a] - pos[:, b]),
                                    axis=-1)
        ok = np.isfinite(length)
        if ok.sum() < 2:
            continue
        med = np.median(length[ok])
        off = ok & (np.abs(length - med) > BONE_TOLERANCE * med + BONE_SLACK_M)
        bad[off, b] = True
        off_as_parent[off, a] += 1
        as_parent[a] += 1
    # a parent whose every bone (two or more) is off on a frame moved itself: it is bad too
    moved = (as_parent >= 2)[None, :] & (off_as_parent == as_parent[None, :])
    bad |= moved
    return bad


def repair_points(pos: np.ndarray, bad: np.ndarray, fps: float, names=None, where: str = "capture",
                  max_gap_s: float = MAX_GAP_S) -> tuple[np.ndarray, dict]:
    """Fill short runs of bad points by linear interpolation over time.

    Parameters
    ----------
    pos : (F, P, K), e.g. (F, P, 3) metres, or (F, 1, C) channel values
    bad : (F, P) bool, from :func:`bad_points` (or :func:`dropout_frames`)
    fps : frames per second
    names : P point names for messages (default their indices)
    where : the take, for messages

    Returns
    -------
    ``(pos (F, P, 3) repaired copy, report)``; report: ``frames`` (frames with
    a repaired point), ``points`` (repaired point-frames), ``spans`` (up to 10
    ``[first, last]`` frame runs), ``max_gap_frames``

    Raises
    ------
    MotionFormatError
        a run longer than ``max_gap_s``, or a point with no good frame
    """
    pos = np.array(pos, dtype=np.float64)
    bad = np.asarray(bad, dtype=bool)
    F, P, _ = pos.shape
    max_gap = max(1, int(round(max_gap_s * fps)))
    label = (lambda p: names[p]) if names is not None else (lambda p: f"point {p}")  # noqa: E731
    longest = 0
    for p in range(P):
        b = bad[:, p]
        if not b.any():
            continue
        if b.all():
            raise MotionFormatError(f"{where}: {label(p)} is missing or broken on every frame; "
                                    "the capture cannot be repaired, re-export it with the point tracked")
        edges = np.flatnonzero(np.diff(np.r_[0, b.astype(np.int8), 0]))
        for s, e in zip(edges[::2], edges[1::2]):  # runs [s, e)
            longest = max(longest, e - s)
            if e - s > max_gap:
                raise MotionFormatError(
                    f"{where}: {label(p)} is missing or broken on frames {s}-{e - 1} ({(e - s) / fps:.2f} s, "
                    f"longer than the {max_gap_s:g} s that can be filled safely); fix the capture or cut the take there")
        good = np.flatnonzero(~b)
        for k in range(pos.shape[2]):
            pos[b, p, k] = np.interp(np.flatnonzero(b), good, pos[good, p, k])
    rows = bad.any(axis=1)
    edges = np.flatnonzero(np.diff(np.r_[0, rows.astype(np.int8), 0]))
    spans = [[int(s), int(e - 1)] for s, e in zip(edges[::2], edges[1::2])]
    return pos, {"frames": int(rows.sum()), "points": int(bad.sum()), "spans": spans[:10],
                 "max_gap_frames": int(longest)}


def dropout_frames(values: np.ndarray) -> np.ndarray:
    """``(F,)`` bool: frames of channel data ``values (F, C)`` whose every channel is 0.

    A take whose every frame is 0 (a file holding only the rest pose) has none.
    """
    v = np.asarray(values, dtype=float)
    zero = ~np.any(v != 0.0, axis=1) if v.ndim == 2 and v.shape[1] else np.zeros(len(v), dtype=bool)
    return zero if not zero.all() else np.zeros(len(v), dtype=bool)


def repair_channels(values: np.ndarray, bad: np.ndarray, fps: float, angle_columns: np.ndarray,
                    where: str = "capture") -> tuple[np.ndarray, dict]:
    """Fill the dropout frames ``bad (F,)`` of channel data ``values (F, C)``.

    Angles (``angle_columns (C,)`` bool, degrees) are unwrapped over the good
    frames first, so a gap across +-180 degrees is bridged the short way.
    Returns ``(values (F, C) repaired copy, report)`` as :func:`repair_points`.
    """
    v = np.array(values, dtype=np.float64)
    good = ~np.asarray(bad, dtype=bool)
    ang = np.asarray(angle_columns, dtype=bool)
    if good.any() and ang.any():
        v[np.ix_(good, ang)] = np.rad2deg(np.unwrap(np.deg2rad(v[np.ix_(good, ang)]), axis=0))
    fixed, report = repair_points(v[:, None, :], ~good[:, None], fps,
                                  names=["every channel (frames written as all zeros: dropouts)"], where=where)
    return fixed[:, 0, :], report

