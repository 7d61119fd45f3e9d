"""Distance between two motion segments (paper 4.4) and the labels it gives (eq. 1).

The frame distance follows Lee et al. 2002: a weighted sum over key joints of
squared position differences plus a weighted squared velocity difference. The
segment distance follows Kovar and Gleicher 2004: dynamic time warping over the
two segments' frames, so segments of different lengths compare. ``Dist_m`` is
the smaller of the distance to a segment and to its left-right mirror.

Units
-----
Positions are metres, velocities metres per second. The frame distance is a
weighted *mean* squared difference (joint weights are normalised to sum 1), in
square metres. :func:`dtw_distance` returns the mean frame cost along the best
warping path, and :func:`segment_distance` its square root: a root-mean-square
joint distance in **metres**. :func:`labels` turns metres into the matching
error of eq. 1.

Alignment
---------
Every segment is first put in its own root-relative frame (:func:`root_relative`):
translated on the floor plane so that the first frame's hips are above the
origin (heights are kept), and turned about +Y so that the first frame faces
+Z. Two segments therefore start at the same place facing the same way; the
travel and the turning *within* a segment still count.

Key joints and weights
----------------------
:data:`KEY_JOINTS` are the 11 joints of the motion features (root, shoulders,
elbows, hips, knees, ankles; on the canonical rig shoulders are ``*UpperArm``,
elbows ``*LowerArm``, hips ``*UpperLeg``, knees ``*LowerLeg``, ankles
``*Foot``) plus both hands and the head. Lee et al. 2002 gave weight 1 to the
pelvis, spine, shoulders, elbows, hips and knees and 0 to the rest, on joint
*angles*. With joint *positions* a distal joint already carries the motion of
the joints above it, so dancekit (its own choice; the optimised weights of Wang
and Bodenheimer 2003 are for angles and were not reproduced here) gives the
proximal joints weight 1 and hands, ankles and head weight 0.5
(:data:`KEY_JOINT_WEIGHTS`). The default velocity weight is 0.01 s^2: a
velocity difference of 1 m/s costs as much as a position difference of 0.1 m.
"""
from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np

from .errors import ArgumentError
from .skeleton import mirror_name

KEY_JOINTS: tuple[str, ...] = (
    "Hips",
    "LeftUpperArm", "RightUpperArm", "LeftLowerArm", "RightLowerArm",
    "LeftUpperLeg", "RightUpperLeg", "LeftLowerLeg", "RightLowerLeg",
    "LeftFoot", "RightFoot",
    "LeftHand", "RightHand", "Head",
)
"""Default key joints (canonical rig names), K = 14."""

KEY_JOINT_WEIGHTS: np.ndarray = np.array(
    [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.5, 0.5])
"""Default weights of :data:`KEY_JOINTS` (before normalisation to sum 1)."""

VELOCITY_WEIGHT_S2: float = 0.01
"""Default weight of the squared velocity difference, in s^2."""

LABEL_SCALE_M: float = 0.5
"""Default distance scale of eq. 1, metres: ``L = 1 - exp(-Dist_m / scale)``.

Measured on Tang et al.'s ballroom captures (25 fps, 17-frame segments, 5000
random same-genre pairs each of waltz, cha-cha and rumba), ``Dist_m`` with the
default joints and weights runs 0.20-0.65 m (5th-95th percentile, median
0.37-0.43 m). With a scale of 0.5 m the labels spread over about 0.33-0.73
(median about 0.55) instead of crowding near 1 (scale 0.1 m) or 0 (scale 5 m).
"""

MIRROR_VEC = np.array([-1.0, 1.0, 1.0])


# -- preparing segments ----------------------------------------------------
def key_joint_indices(names: Sequence[str], key_joints: Sequence[str] = KEY_JOINTS) -> np.ndarray:
    """Indices ``(K,)`` of ``key_joints`` in a skeleton's joint ``names``.

    Raises
    ------
    ArgumentError
        If a key joint is not among ``names``.
    """
    index = {n: i for i, n in enumerate(names)}
    missing = [k for k in key_joints if k not in index]
    if missing:
        raise ArgumentError(f"key joints {missing} are not in the skeleton; map the motion "
                            "onto the canonical rig first or pass key_joints that exist")
    return np.array([index[k] for k in key_joints], dtype=np.int64)


def key_mirror_indices(key_joints: Sequence[str] = KEY_JOINTS) -> np.ndarray:
    """``(K,)`` index, within ``key_joints``, of each key joint's left-right partner."""
    index = {n: i for i, n in enumerate(key_joints)}
    try:
        return np.array([index[mirror_name(n)] for n in key_joints], dtype=np.int64)
    except KeyError as e:
        raise ArgumentError(f"key joint {e.args[0]!r} is listed without its other side; "
                            "list left and right joints in pairs") from None


def facing_angle(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Heading about +Y, radians, of a body whose left/right joints are given.

    Parameters
    ----------
    left, right : ndarray, (..., 3), metres
        A left and a right joint (hips or shoulders). The body faces
        ``cross(left - right, +Y)``; 0 means facing +Z, pi/2 facing +X.

    Returns
    -------
    ndarray, (...,), radians
    """
    across = np.asarray(left, dtype=float) - np.asarray(right, dtype=float)
    # forward = across x Y = (-across_z, 0, across_x)
    return np.arctan2(-across[..., 2], across[..., 0])


def root_relative(positions: np.ndarray, hips_index: int, facing=None,
                  left_index: int | None = None, right_index: int | None = None) -> np.ndarray:
    """A segment moved to its own root-relative frame.

    Translates on the floor plane so that the first frame's hips are above the
    origin (Y is kept) and rotates about +Y so that the first frame faces +Z.

    Parameters
    ----------
    positions : ndarray, (F, J, 3), metres
    hips_index : int
        The joint whose first-frame floor position becomes the origin.
    facing : float or ndarray (F,), radians, optional
        Heading of each frame (0 = facing +Z, see :func:`facing_angle`); only
        the first frame's is used. If omitted it is computed from the joints
        ``left_index`` and ``right_index`` (e.g. the two upper legs).

    Returns
    -------
    ndarray, (F, J, 3), metres
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[0] == 0:
        raise ArgumentError(f"positions must be (F, J, 3) with F >= 1, got {p.shape}")
    if facing is None:
        if left_index is None or right_index is None:
            raise ArgumentError("root_relative needs facing angles or left_index and right_index")
        theta = float(facing_angle(p[0, left_index], p[0, right_index]))
    else:
        theta = float(np.ravel(np.asarray(facing, dtype=float))[0])
    origin = p[0, hips_index] * np.array([1.0, 0.0, 1.0])
    q = p - origin
    # rotate by -theta about +Y: a heading theta becomes 0.
    c, s = np.cos(-theta), np.sin(-theta)
    x = c * q[..., 0] + s * q[..., 2]
    z = -s * q[..., 0] + c * q[..., 2]
    return np.stack([x, q[..., 1], z], axis=-1)


def segment_key_positions(positions: np.ndarray, names: Sequence[str],
                          key_joints: Sequence[str] = KEY_JOINTS) -> np.ndarray:
    """Root-relative key-joint positions ``(F, K, 3)`` metres of a segment.

    ``positions (F, J, 3)`` of a canonical-rig segment; facing from the upper legs.
    """
    j = key_joint_indices(names, ("Hips", "LeftUpperLeg", "RightUpperLeg"))
    rel = root_relative(positions, int(j[0]), left_index=int(j[1]), right_index=int(j[2]))
    return rel[:, key_joint_indices(names, key_joints)]


def mirror_positions(positions: np.ndarray, mirror_indices: np.ndarray) -> np.ndarray:
    """Left-right mirror ``(F, K, 3)``: x -> -x and each joint swapped with its partner."""
    p = np.asarray(positions, dtype=float)
    return p[:, np.asarray(mirror_indices)] * MIRROR_VEC


def velocities(positions: np.ndarray, fps: float) -> np.ndarray:
    """Joint velocities ``(F, K, 3)`` m/s: central differences, one-sided at the ends.

    A one-frame segment has zero velocity.
    """
    p = np.asarray(positions, dtype=float)
    if p.shape[0] < 2:
        return np.zeros_like(p)
    return np.gradient(p, axis=0) * float(fps)


def _weights(joint_weights, K: int) -> np.ndarray:
    if joint_weights is None:
        if K != len(KEY_JOINT_WEIGHTS):
            w = np.ones(K)
        else:
            w = KEY_JOINT_WEIGHTS.astype(float)
    else:
        w = np.asarray(joint_weights, dtype=float)
    if w.shape != (K,) or np.any(w < 0) or not np.any(w > 0):
        raise ArgumentError(f"joint_weights must be {K} non-negative numbers, not all 0; got shape {w.shape}")
    return w / w.sum()


# -- frame and segment distances -------------------------------------------
def frame_distance_matrix(a_pos: np.ndarray, b_pos: np.ndarray, fps: float,
                          joint_weights: np.ndarray | None = None,
                          velocity_weight: float = VELOCITY_WEIGHT_S2) -> np.ndarray:
    """Frame-to-frame distances between two root-relative segments.

    ``d[i, j] = sum_k w_k (|a_ik - b_jk|^2 + velocity_weight |va_ik - vb_jk|^2)``
    with ``w`` normalised to sum 1.

    Parameters
    ----------
    a_pos : ndarray, (Fa, K, 3), metres
    b_pos : ndarray, (Fb, K, 3), metres
    fps : float
        Frame rate of both segments (for the velocities).
    joint_weights : ndarray, (K,), optional
        Default :data:`KEY_JOINT_WEIGHTS` when K = 14, else uniform.
    velocity_weight : float, s^2

    Returns
    -------
    ndarray, (Fa, Fb), square metres
    """
    a = np.asarray(a_pos, dtype=float)
    b = np.asarray(b_pos, dtype=float)
    if a.ndim != 3 or b.ndim != 3 or a.shape[1:] != b.shape[1:] or a.shape[2] != 3:
        raise ArgumentError(f"segments must be (F, K, 3) with the same K, got {a.shape} and {b.shape}")
    w = _weights(joint_weights, a.shape[1])
    va, vb = velocities(a, fps), velocities(b, fps)
    dp = ((a[:, None] - b[None]) ** 2).sum(-1)
    dv = ((va[:, None] - vb[None]) ** 2).sum(-1)
    return (dp + float(velocity_weight) * dv) @ w


@numba.njit(cache=True, inline="always")
def _dtw_cell(D, L, cur, prv, i, j, cost):
    """One DTW cell on two rolling rows: ``D`` cost sums, ``L`` path lengths.

    Predecessors (1,1), (1,0), (0,1), first strictly smaller wins.
    """
    if i == 0 and j == 0:
        D[cur, j] = cost
        L[cur, j] = 1.0
        return
    best = np.inf
    bl = 0.0
    if i > 0 and j > 0 and D[prv, j - 1] < best:
        best = D[prv, j - 1]
        bl = L[prv, j - 1]
    if i > 0 and D[prv, j] < best:
        best = D[prv, j]
        bl = L[prv, j]
    if j > 0 and D[cur, j - 1] < best:
        best = D[cur, j - 1]
        bl = L[cur, j - 1]
    D[cur, j] = best + cost
    L[cur, j] = bl + 1.0


@numba.njit(cache=True)
def _dtw(cost):
    Fa, Fb = cost.shape
    D = np.empty((2, Fb))
    L = np.empty((2, Fb))
    for i in range(Fa):
        for j in range(Fb):
            _dtw_cell(D, L, i % 2, 1 - i % 2, i, j, cost[i, j])
    last = (Fa - 1) % 2
    return D[last, Fb - 1] / L[last, Fb - 1]


def dtw_distance(cost: np.ndarray) -> float:
    """Dynamic time warping cost, normalised by the warping path's length.

    Finds the monotone path from ``(0, 0)`` to ``(Fa-1, Fb-1)`` with steps
    (1, 0), (0, 1), (1, 1) whose *summed* cost is least (classic DTW), and
    returns that sum divided by the number of cells on the path (between
    ``max(Fa, Fb)`` and ``Fa + Fb - 1``): the mean frame cost along the
    alignment, in the units of ``cost``. Among equal sums the diagonal step
    is preferred.

    Parameters
    ----------
    cost : ndarray, (Fa, Fb)
    """
    c = np.ascontiguousarray(cost, dtype=np.float64)
    if c.ndim != 2 or c.size == 0:
        raise ArgumentError(f"cost must be a non-empty (Fa, Fb) matrix, got {c.shape}")
    return float(_dtw(c))


def segment_distance(a: np.ndarray, b: np.ndarray, fps: float,
                     joint_weights: np.ndarray | None = None,
                     velocity_weight: float = VELOCITY_WEIGHT_S2) -> float:
    """DTW distance of two root-relative segments ``(Fa, K, 3)``, ``(Fb, K, 3)``, metres RMS."""
    cost = frame_distance_matrix(a, b, fps, joint_weights, velocity_weight)
    return float(np.sqrt(dtw_distance(cost)))


def motion_distance(a: np.ndarray, b: np.ndarray, fps: float, mirror_indices: np.ndarray,
                    joint_weights: np.ndarray | None = None,
                    velocity_weight: float = VELOCITY_WEIGHT_S2) -> float:
    """``Dist_m(a, b)``: the smaller of the distance to ``b`` and to ``b``'s mirror, metres.

    Parameters
    ----------
    a, b : ndarray, (Fa, K, 3), (Fb, K, 3), metres, root-relative
    mirror_indices : ndarray, (K,)
        Each key joint's left-right partner (:func:`key_mirror_indices`).
    """
    plain = segment_distance(a, b, fps, joint_weights, velocity_weight)
    mirror = segment_distance(a, mirror_positions(b, mirror_indices), fps, joint_weights, velocity_weight)
    return min(plain, mirror)


# -- many pairs at once ----------------------------------------------------
@numba.njit(cache=True, parallel=True)
def _pair_distances(pa, va, la, pb, vb, lb, ia, ib, w, vw, mirror, use_mirror):
    N = ia.shape[0]
    K = w.shape[0]
    out = np.empty(N)
    for n in numba.prange(N):
        sa, sb = ia[n], ib[n]
        Fa, Fb = la[sa], lb[sb]
        Dp = np.empty((2, Fb))
        Lp = np.empty((2, Fb))
        Dm = np.empty((2, Fb))
        Lm = np.empty((2, Fb))
        for i in range(Fa):
            cur = i % 2
            prv = 1 - cur
            for j in range(Fb):
                cp = 0.0
                cm = 0.0
                for k in range(K):
                    sp = 0.0
                    sv = 0.0
                    for d in range(3):
                        e = pa[sa, i, k, d] - pb[sb, j, k, d]
                        sp += e * e
                        e = va[sa, i, k, d] - vb[sb, j, k, d]
                        sv += e * e
                    cp += w[k] * (sp + vw * sv)
                    if use_mirror:
                        m = mirror[k]
                        sp = 0.0
                        sv = 0.0
                        for d in range(3):
                            s = -1.0 if d == 0 else 1.0
                            e = pa[sa, i, k, d] - s * pb[sb, j, m, d]
                            sp += e * e
                            e = va[sa, i, k, d] - s * vb[sb, j, m, d]
                            sv += e * e
                        cm += w[k] * (sp + vw * sv)
                _dtw_cell(Dp, Lp, cur, prv, i, j, cp)
                if use_mirror:
                    _dtw_cell(Dm, Lm, cur, prv, i, j, cm)
        last = (Fa - 1) % 2
        d = Dp[last, Fb - 1] / Lp[last, Fb - 1]
        if use_mirror:
            dm = Dm[last, Fb - 1] / Lm[last, Fb - 1]
            if dm < d:
                d = dm
        out[n] = np.sqrt(max(d, 0.0))
    return out


def padded_segments(segments: Sequence[np.ndarray], fps: float):
    """Pad segments into arrays for :func:`pair_distances`.

    Parameters
    ----------
    segments : list of ndarray, each (F_i, K, 3), metres, root-relative

    Returns
    -------
    positions : ndarray, (S, Fmax, K, 3), metres (zero padded)
    velocities : ndarray, (S, Fmax, K, 3), m/s
    lengths : ndarray, (S,) int, frames
    """
    if len(segments) == 0:
        raise ArgumentError("no segments given")
    shapes = {np.shape(s)[1:] for s in segments}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2 or next(iter(shapes))[1] != 3:
        raise ArgumentError(f"segments must all be (F_i, K, 3) with one K; got trailing shapes {sorted(shapes)}")
    K = next(iter(shapes))[0]
    lengths = np.array([len(s) for s in segments], dtype=np.int64)
    if lengths.min() < 1:
        raise ArgumentError("a segment has no frames")
    P = np.zeros((len(segments), lengths.max(), K, 3))
    V = np.zeros_like(P)
    for s, seg in enumerate(segments):  # one pass over segments, not over pairs
        P[s, :lengths[s]] = seg
        V[s, :lengths[s]] = velocities(seg, fps)
    return P, V, lengths


def pair_distances(segments_a: Sequence[np.ndarray], segments_b: Sequence[np.ndarray],
                   idx_a: np.ndarray, idx_b: np.ndarray, fps: float,
                   joint_weights: np.ndarray | None = None,
                   velocity_weight: float = VELOCITY_WEIGHT_S2,
                   mirror_indices: np.ndarray | None = None) -> np.ndarray:
    """Distances of many segment pairs ``(segments_a[idx_a[n]], segments_b[idx_b[n]])``.

    Equal to :func:`segment_distance` per pair, or to :func:`motion_distance`
    (``Dist_m``, the mirror of the *b* segment also tried) when
    ``mirror_indices (K,)`` is given. Compiled with numba and run in parallel
    over pairs.

    Parameters
    ----------
    segments_a, segments_b : list of ndarray, each (F_i, K, 3), metres, root-relative
        May be the same list.
    idx_a, idx_b : ndarray, (N,) int

    Returns
    -------
    ndarray, (N,), metres RMS
    """
    ia = np.ascontiguousarray(idx_a, dtype=np.int64)
    ib = np.ascontiguousarray(idx_b, dtype=np.int64)
    if ia.shape != ib.shape or ia.ndim != 1:
        raise ArgumentError(f"idx_a and idx_b must be (N,) of equal length, got {ia.shape}, {ib.shape}")
    pa, va, la = padded_segments(segments_a, fps)
    if segments_b is segments_a:
        pb, vb, lb = pa, va, la
    else:
        pb, vb, lb = padded_segments(segments_b, fps)
    if pa.shape[2] != pb.shape[2]:
        raise ArgumentError(f"segments_a have K={pa.shape[2]} joints, segments_b K={pb.shape[2]}")
    if ia.size and (ia.min() < 0 or ia.max() >= len(la) or ib.min() < 0 or ib.max() >= len(lb)):
        raise ArgumentError("idx_a or idx_b points outside the segment lists")
    K = pa.shape[2]
    w = _weights(joint_weights, K)
    use_mirror = mirror_indices is not None
    m = np.asarray(mirror_indices if use_mirror else np.arange(K), dtype=np.int64)
    if m.shape != (K,):
        raise ArgumentError(f"mirror_indices must be ({K},), got {m.shape}")
    return _pair_distances(pa, va, la, pb, vb, lb, ia, ib, w, float(velocity_weight), m, use_mirror)


def labels(dist, scale: float = LABEL_SCALE_M) -> np.ndarray:
    """Matching error of eq. 1, ``L = 1 - exp(-Dist_m / scale)``, in [0, 1).

    Parameters
    ----------
    dist : array_like, metres (RMS key-joint distance, :func:`motion_distance`)
    scale : float, metres
        The distance that gives ``L = 1 - 1/e``; the paper's eq. 1 is
        ``scale = 1`` in its own (unstated) units. Default :data:`LABEL_SCALE_M`.
    """
    if not scale > 0:
        raise ArgumentError(f"label scale must be positive metres, got {scale}")
    return 1.0 - np.exp(-np.asarray(dist, dtype=float) / float(scale))


class SegmentDistanceTable:
    """``Dist_m`` between every two segments of a fixed set of takes, computed once.

    For leave-one-song-out evaluation, where every fold's pack needs
    distances between segments of the same takes: the table is filled once
    (the upper triangle, in parallel) and each fold reads it through
    :meth:`__call__`, the signature :func:`dancekit.build.build_pack` takes as
    ``segment_distances``.

    Parameters
    ----------
    analyses : list of :class:`dancekit.corpus.TakeAnalysis` (names unique)
    fps : frames per second of their motions
    """

    def __init__(self, analyses, fps: float):
        names = [a.name for a in analyses]
        if len(set(names)) != len(names):
            raise ArgumentError("segment distance table: take names must be unique")
        self.start, self.frames = {}, {}
        n = 0
        for a in analyses:
            self.start[a.name] = n
            self.frames[a.name] = np.asarray(a.segment_frames, dtype=float).copy()
            n += len(a.segment_frames)
        segs = segment_positions(analyses)
        ia, ib = np.triu_indices(n)
        d = pair_distances(segs, segs, ia, ib, fps, mirror_indices=key_mirror_indices(KEY_JOINTS))
        self.table = np.zeros((n, n), dtype=np.float64)
        self.table[ia, ib] = d
        self.table[ib, ia] = d

    def covers(self, library) -> bool:
        """Whether every take of ``library`` is in the table with the same segments."""
        return all(a.name in self.frames and self.frames[a.name].shape == np.shape(a.segment_frames)
                   and np.array_equal(self.frames[a.name], a.segment_frames) for a in library)

    def global_index(self, library) -> np.ndarray:
        """Global row of every segment of ``library`` (takes in the table), ``(S,)``."""
        if not self.covers(library):
            raise ArgumentError("the library holds takes (or segmentations) the segment distance table lacks")
        return np.concatenate([self.start[a.name] + np.arange(len(a.segment_frames)) for a in library])

    def __call__(self, library, idx_a: np.ndarray, idx_b: np.ndarray) -> np.ndarray:
        """``Dist_m (N,)`` between library segments ``idx_a[k]`` and ``idx_b[k]``; None when not covered."""
        if not self.covers(library):
            return None
        g = self.global_index(library)
        return self.table[g[np.asarray(idx_a)], g[np.asarray(idx_b)]]


def segment_positions(analyses: list) -> list[np.ndarray]:
    """Root-relative key-joint positions ``(F_s, K, 3)`` of every segment of ``analyses``
    (:class:`dancekit.corpus.TakeAnalysis`), in order."""
    out = []
    for a in analyses:
        pos = a.motion.positions
        names = a.motion.skeleton.names
        for f0, f1 in a.segment_frames:
            i0, i1 = int(np.floor(f0)), int(np.ceil(f1)) + 1
            out.append(segment_key_positions(pos[i0:min(i1, len(pos))], names))
    return out
