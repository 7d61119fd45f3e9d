"""Unit quaternions as numpy arrays, scalar last: ``(..., 4)`` = (x, y, z, w).

The same order as glTF and :class:`scipy.spatial.transform.Rotation`, so
arrays pass to either without reordering. All functions broadcast over
leading axes. The conversions a synth needs (matrix, rotation vector) are
numpy; matrix-to-quaternion and Euler angles use scipy, imported when first
called (scipy.spatial costs ~0.5 s to import in every fresh process).
"""
from __future__ import annotations

import numpy as np

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def norm(v: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """Euclidean length over the last axis: ``np.linalg.norm(v, axis=-1)``'s arithmetic
    (the sum of squares, then its root), without its per-call overhead."""
    v = np.asarray(v)
    if not np.issubdtype(v.dtype, np.inexact):  # as numpy does: integers would overflow squared
        v = v.astype(float)
    return np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=keepdims))


def normalize(q: np.ndarray) -> np.ndarray:
    """Scale quaternions ``(..., 4)`` to unit length."""
    n = norm(q, keepdims=True)
    return q / np.where(n == 0, 1.0, n)


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a, b = np.asarray(a), np.asarray(b)
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of unit quaternions ``(..., 4)``."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of 3-vectors ``(..., 3)`` (broadcast), the same arithmetic without its
    axis bookkeeping, which dominates on the small arrays assembly passes per seam."""
    a, b = np.asarray(a), np.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def apply(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``."""
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def from_two_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Shortest-arc rotation taking direction ``a (..., 3)`` to ``b (..., 3)``."""
    a = a / norm(a, keepdims=True)
    b = b / norm(b, keepdims=True)
    d = np.sum(a * b, axis=-1, keepdims=True)
    c = cross(a, b)
    q = np.concatenate([c, 1.0 + d], axis=-1)
    # Opposite vectors: rotate by pi about any axis orthogonal to a.
    opposite = (1.0 + d[..., 0]) < 1e-9
    if np.any(opposite):
        ortho = cross(a[opposite], np.array([1.0, 0.0, 0.0]))
        weak = norm(ortho) < 1e-6
        ortho[weak] = cross(a[opposite][weak], np.array([0.0, 1.0, 0.0]))
        q[opposite] = np.concatenate([ortho, np.zeros(ortho.shape[:-1] + (1,))], axis=-1)
    return normalize(q)


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Quaternions ``(..., 4)`` from rotation matrices ``(..., 3, 3)``."""
    from scipy.spatial.transform import Rotation

    shape = m.shape[:-2]
    q = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat()
    return q.reshape(shape + (4,))


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from quaternions ``(..., 4)`` (normalised first)."""
    x, y, z, w = np.moveaxis(normalize(np.asarray(q, dtype=float)), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def from_euler(order: str, angles_radians: np.ndarray) -> np.ndarray:
    """Quaternions from intrinsic Euler angles ``(..., 3)`` applied in ``order``.

    ``order`` is e.g. ``"ZXY"``: the rotation is Rz @ Rx @ Ry as BVH means it
    (the first named axis is outermost).
    """
    from scipy.spatial.transform import Rotation

    shape = angles_radians.shape[:-1]
    q = Rotation.from_euler(order.upper(), angles_radians.reshape(-1, 3)).as_quat()
    return q.reshape(shape + (4,))


def to_euler(order: str, q: np.ndarray) -> np.ndarray:
    """Intrinsic Euler angles ``(..., 3)`` radians in ``order`` (see from_euler)."""
    from scipy.spatial.transform import Rotation

    shape = q.shape[:-1]
    return Rotation.from_quat(q.reshape(-1, 4)).as_euler(order.upper()).reshape(shape + (3,))


def make_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` so consecutive quaternions have dot >= 0."""
    q = np.moveaxis(np.array(q, dtype=float), axis, 0)
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    q[1:] *= flips[..., None]
    return np.moveaxis(q, 0, axis)


def angle(q: np.ndarray) -> np.ndarray:
    """Rotation angle in radians, in [0, pi], of quaternions ``(..., 4)``."""
    w = np.clip(np.abs(q[..., 3]), 0.0, 1.0)
    return 2.0 * np.arccos(w)


def slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation from ``a`` to ``b`` by ``t`` (broadcast)."""
    t = np.asarray(t, dtype=float)[..., None]
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    near = s < 1e-6
    s_safe = np.where(near, 1.0, s)
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / s_safe)
    wb = np.where(near, t, np.sin(t * theta) / s_safe)
    return normalize(wa * a + wb * b)


def yaw_of(q: np.ndarray) -> np.ndarray:
    """Heading angle about +Y in radians of orientations ``(..., 4)``.

    Measured as the angle of the rotated +Z axis projected on the XZ plane.
    """
    fwd = apply(q, np.array([0.0, 0.0, 1.0]))
    return np.arctan2(fwd[..., 0], fwd[..., 2])


def about_y(yaw_radians: np.ndarray) -> np.ndarray:
    """Quaternions ``(..., 4)`` rotating by ``yaw_radians`` about +Y."""
    h = 0.5 * np.asarray(yaw_radians, dtype=float)
    z = np.zeros_like(h)
    return np.stack([z, np.sin(h), z, np.cos(h)], axis=-1)


def to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` (axis times angle in radians, angle <= pi) of quaternions ``(..., 4)``."""
    q = normalize(np.asarray(q, dtype=float))
    q = np.where(q[..., 3:] < 0, -q, q)  # the short way round: angle <= pi
    v, w = q[..., :3], q[..., 3]
    sin_half = norm(v)
    a = 2.0 * np.arctan2(sin_half, w)
    small = a <= 1e-3
    # a / sin(a/2), by its series where the angle is tiny
    scale = np.where(small, 2.0 + a ** 2 / 12.0 + 7.0 * a ** 4 / 2880.0,
                     a / np.where(small, 1.0, np.sin(a / 2.0)))
    return scale[..., None] * v


def from_rotvec(v: np.ndarray) -> np.ndarray:
    """Quaternions ``(..., 4)`` of rotation vectors ``(..., 3)`` (radians)."""
    v = np.asarray(v, dtype=float)
    a = norm(v)
    small = a <= 1e-3
    # sin(a/2) / a, by its series where the angle is tiny
    scale = np.where(small, 0.5 - a ** 2 / 48.0 + a ** 4 / 3840.0, np.sin(a / 2.0) / np.where(small, 1.0, a))
    return np.concatenate([scale[..., None] * v, np.cos(a / 2.0)[..., None]], axis=-1)
