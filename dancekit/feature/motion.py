"""Per-window motion features, 132 per window (paper 3.3, METHOD.md step 3).

Eleven key joints (:data:`FEATURE_JOINTS`): shoulders, elbows, hips, knees,
ankles and the root. Per frame and joint two signals:

- ``dist``: distance (metres) from the joint to the body centroid, the mean
  position of *all* J joints of the skeleton in that frame;
- ``speed``: norm of the joint's velocity (m/s), ``numpy.gradient`` of the
  positions over frames times ``fps`` (central differences inside, one-sided
  at the first and last frame).

Per window and signal six statistics: mean, median and variance (population,
``ddof=0``) of the signal, and mean, median and variance of its first forward
difference expressed as a rate (signal units per second). 11 x 2 x 6 = 132,
ordered joint-major, then signal, then statistic: index
``(j * 2 + s) * 6 + k`` for joint j of :data:`FEATURE_JOINTS`, signal s in
(dist, speed), statistic k in :data:`MOTION_STATISTICS`.

Sampling (vectorised over windows): window ``[a, b]`` (frames, floats) is
sampled at ``L`` equally spaced times ``a + (b - a) i / (L - 1)``,
``i = 0..L-1`` (``L = 16`` by default), by linear interpolation of the
per-frame signals; the forward difference of the samples is divided by the
sample spacing ``(b - a) / ((L - 1) fps)`` seconds. A gather of shape
``(P, 6, L)`` replaces any loop over windows. A window of zero length
samples one instant: its signal variance and all difference statistics are 0.
A joint at rest, or moving at constant speed, gives zero variances, never NaN.
"""
from __future__ import annotations

import numpy as np

from dancekit.errors import ArgumentError, RigError
from dancekit.feature.normalise import fit_normaliser, normalise

__all__ = [
    "FEATURE_JOINTS", "MOTION_SIGNALS", "MOTION_STATISTICS", "MOTION_FEATURE_NAMES",
    "feature_joint_indices", "frame_signals", "motion_features", "fit_normaliser", "normalise",
]

FEATURE_JOINTS: tuple[str, ...] = (
    "LeftUpperArm", "RightUpperArm",   # shoulders
    "LeftLowerArm", "RightLowerArm",   # elbows
    "LeftUpperLeg", "RightUpperLeg",   # hips
    "LeftLowerLeg", "RightLowerLeg",   # knees
    "LeftFoot", "RightFoot",           # ankles
    "Hips",                            # root
)
MOTION_SIGNALS: tuple[str, ...] = ("dist", "speed")
MOTION_STATISTICS: tuple[str, ...] = ("mean", "median", "var", "diff_mean", "diff_median", "diff_var")
MOTION_FEATURE_NAMES: tuple[str, ...] = tuple(
    f"{j}_{s}_{k}" for j in FEATURE_JOINTS for s in MOTION_SIGNALS for k in MOTION_STATISTICS)

DEFAULT_SAMPLES_PER_WINDOW = 16


def feature_joint_indices(joint_names) -> np.ndarray:
    """Indices of :data:`FEATURE_JOINTS` in a skeleton's joint names.

    Parameters
    ----------
    joint_names : sequence of str, length J
        E.g. ``motion.skeleton.names`` of a canonical-rig motion.

    Returns
    -------
    np.ndarray of int, shape (11,)

    Raises
    ------
    RigError
        A feature joint is missing (the motion is not on the canonical rig).
    """
    names = list(joint_names)
    missing = [n for n in FEATURE_JOINTS if n not in names]
    if missing:
        raise RigError(f"skeleton lacks the feature joints {missing}; retarget the motion "
                       "onto the canonical rig first")
    return np.array([names.index(n) for n in FEATURE_JOINTS], dtype=np.int64)


def frame_signals(positions: np.ndarray, fps: float, joint_indices) -> np.ndarray:
    """Per-frame centroid distance and speed of the feature joints.

    Parameters
    ----------
    positions : np.ndarray, shape (F, J, 3), metres
    fps : float
        Frames per second.
    joint_indices : array of int, shape (11,)
        Rows of ``positions`` for :data:`FEATURE_JOINTS`, in that order.

    Returns
    -------
    np.ndarray, shape (F, 11, 2), float64
        ``[..., 0]`` distance to the body centroid (m), ``[..., 1]`` speed (m/s).
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 1:
        raise ArgumentError(f"positions has shape {pos.shape}; expected (F, J, 3) metres with F >= 1")
    if not np.all(np.isfinite(pos)):
        raise ArgumentError("positions hold NaN or infinite values; repair the capture first")
    if not (np.isfinite(fps) and fps > 0):
        raise ArgumentError(f"fps {fps} must be a positive number of frames per second")
    idx = np.asarray(joint_indices, dtype=np.int64)
    if idx.ndim != 1 or np.any(idx < 0) or np.any(idx >= pos.shape[1]):
        raise ArgumentError(f"joint_indices {idx.tolist()} do not index the {pos.shape[1]} joints")
    centroid = pos.mean(axis=1, keepdims=True)
    sel = pos[:, idx]
    dist = np.linalg.norm(sel - centroid, axis=2)
    if pos.shape[0] > 1:
        vel = np.gradient(sel, axis=0) * float(fps)
        speed = np.linalg.norm(vel, axis=2)
    else:
        speed = np.zeros_like(dist)
    return np.stack([dist, speed], axis=2)


def motion_features(positions: np.ndarray, fps: float, joint_indices, window_bounds: np.ndarray,
                    samples_per_window: int = DEFAULT_SAMPLES_PER_WINDOW) -> np.ndarray:
    """Raw (un-normalised) motion features of every window.

    Parameters
    ----------
    positions : np.ndarray, shape (F, J, 3), metres
    fps : float
        Frames per second.
    joint_indices : array of int, shape (11,)
        Rows of ``positions`` for :data:`FEATURE_JOINTS` (see
        :func:`feature_joint_indices`).
    window_bounds : np.ndarray, shape (P, 6, 2) (any ``(..., 2)``)
        Start and end of each window in frames (floats, fractional allowed),
        within ``[0, F - 1]`` (up to one frame beyond is held at the ends).
    samples_per_window : int
        ``L``, the samples taken per window (>= 2). Default 16.

    Returns
    -------
    np.ndarray, shape (P, 6, 132), float32
        In the order of :data:`MOTION_FEATURE_NAMES`.
    """
    idx = np.asarray(joint_indices, dtype=np.int64)
    if idx.shape != (len(FEATURE_JOINTS),):
        raise ArgumentError(f"joint_indices has shape {idx.shape}; expected ({len(FEATURE_JOINTS)},), "
                            "one per FEATURE_JOINTS entry")
    sig = frame_signals(positions, fps, idx)           # (F, 11, 2)
    F = sig.shape[0]
    sig = sig.reshape(F, -1)                            # (F, 22)
    wb = np.asarray(window_bounds, dtype=np.float64)
    if wb.ndim < 1 or wb.shape[-1] != 2:
        raise ArgumentError(f"window_bounds has shape {wb.shape}; expected (P, 6, 2) frames")
    lead = wb.shape[:-1]
    wb = wb.reshape(-1, 2)
    L = int(samples_per_window)
    if L < 2:
        raise ArgumentError("samples_per_window must be at least 2")
    nfeat = len(MOTION_FEATURE_NAMES)
    if wb.shape[0] == 0:
        return np.zeros(lead + (nfeat,), dtype=np.float32)
    if not np.all(np.isfinite(wb)) or np.any(wb[:, 1] < wb[:, 0]):
        raise ArgumentError("window_bounds must be finite with end >= start (frames)")
    if wb.min() < -1.0 or wb.max() > F:
        raise ArgumentError(f"windows span frames {wb.min():.2f}..{wb.max():.2f} but the motion has "
                            f"{F} frames; cut windows from this motion's own beats")

    u = np.linspace(0.0, 1.0, L)
    t = wb[:, :1] + (wb[:, 1:] - wb[:, :1]) * u[None, :]      # (M, L) frames
    t = np.clip(t, 0.0, F - 1.0)
    i0 = np.minimum(np.floor(t).astype(np.int64), max(F - 2, 0))
    i1 = np.minimum(i0 + 1, F - 1)
    frac = (t - i0)[..., None]
    s = sig[i0] * (1.0 - frac) + sig[i1] * frac              # (M, L, 22)

    dt = (wb[:, 1] - wb[:, 0]) / ((L - 1) * float(fps))        # (M,) seconds per sample
    d = np.diff(s, axis=1) / np.where(dt > 0, dt, 1.0)[:, None, None]
    d[dt <= 0] = 0.0

    stats = np.stack([
        s.mean(axis=1), np.median(s, axis=1), s.var(axis=1),
        d.mean(axis=1), np.median(d, axis=1), d.var(axis=1),
    ], axis=2)                                                   # (M, 22, 6)
    return stats.reshape(lead + (nfeat,)).astype(np.float32)
