"""The starter move library: hand-keyed dance moves on the canonical rig.

Each :class:`Move` is a set of keyframed *channels* placed at beat positions
(``0 .. beats``) and interpolated by cubic Hermite curves (Catmull-Rom
tangents inside, zero tangents at the two ends, so every move leaves and
reaches its ends at rest). Anticipation and overshoot are written as keys.
Channels:

* a joint name (``"LeftUpperArm"``, ``"Chest"``, ...): its local rotation as
  Euler angles in degrees ``(rx, ry, rz)`` -- *absolute*, not added to the
  base pose; joints a move does not key stay in :data:`BASE_POSE_DEG`. Arms,
  shoulders and hands use the order :data:`ARM_ORDER` (``ry`` = swing about
  +Y, ``rz`` = elevation, ``rx`` = twist about the bone), the rest
  :data:`BODY_ORDER` (``rx`` = bend forward, ``rz`` = bend to the right,
  ``ry`` = twist to the left).
* ``"root"``: ``(x, y, z)`` metres, the floor point under the hips in the
  move's frame (the frame the character stands in when the move starts,
  facing +Z), ``y`` added to the base hips drop :data:`BASE_DROP_M`.
* ``"yaw"``: ``(deg,)`` the Root's heading; positive turns to the left.
* ``"LeftFootPos"`` / ``"RightFootPos"``: ``(x, y, z)`` metres, the ankle's
  offset from its stance point at the start of the move (``y`` = lift).
* ``"LeftFootAngle"`` / ``"RightFootAngle"``: ``(rx, ry, rz)`` degrees, the
  foot's world orientation in the move frame (order ``"YXZ"``: heading
  ``ry``, then ``rx`` > 0 points the toes down).

The legs are not keyed: they are solved by analytic two-bone inverse
kinematics from the hips to the foot targets, knees toward the pelvis'
forward direction, so a planted foot (lift < 5 mm) stays where it is, and
the hips are lowered where a planted foot would be out of the leg's reach.

Energy ``e`` in [0, 1] scales every keyed deviation from the base pose by
:func:`amplitude` (0.64 at e = 0, 1.2 at e = 1) and sharpens the timing:
:func:`sharpen` warps each half beat so the pose dwells on the keys and
moves faster between them.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import rotations as rot
from ..errors import ArgumentError
from ..skeleton import CANONICAL_JOINTS, canonical_skeleton, mirror_name

#: Euler order of arm, shoulder and hand channels (``ry`` outermost).
ARM_ORDER = "YZX"
#: Euler order of the other joint channels (``rx`` outermost).
BODY_ORDER = "XZY"
#: Euler order of the foot orientation channels.
FOOT_ORDER = "YXZ"
#: Hips below their rest height in the base pose (soft knees), metres.
BASE_DROP_M = 0.02
#: Half the distance between the ankles in the base stance, metres.
STANCE_HALF_WIDTH_M = 0.10
#: A foot target lifted less than this is planted, metres.
PLANTED_LIFT_M = 0.005
#: Fraction of the full leg length the IK lets a planted leg reach.
MAX_REACH = 0.995

FAMILIES = ("groove", "arms", "travel", "power")

_ARM_JOINTS = {n for n in CANONICAL_JOINTS if any(k in n for k in ("Shoulder", "Arm", "Hand"))}
_FOOT_CHANNELS = ("LeftFootPos", "RightFootPos", "LeftFootAngle", "RightFootAngle")

#: The base pose: arms hang about 75 degrees below the T-pose, elbows soft.
BASE_POSE_DEG: dict[str, tuple[float, float, float]] = {
    "LeftUpperArm": (0.0, -8.0, -76.0),
    "LeftLowerArm": (0.0, -14.0, 0.0),
    "LeftHand": (0.0, 0.0, -6.0),
    "RightUpperArm": (0.0, 8.0, 76.0),
    "RightLowerArm": (0.0, 14.0, 0.0),
    "RightHand": (0.0, 0.0, 6.0),
    "Neck": (4.0, 0.0, 0.0),
    "Head": (-4.0, 0.0, 0.0),
}


def amplitude(energy: float) -> float:
    """Scale of keyed deviations from the base pose at ``energy`` in [0, 1]."""
    return 0.64 + 0.56 * float(energy)


def sharpen(u_beats: np.ndarray, energy: float) -> np.ndarray:
    """Warp beat positions so motion dwells on half-beat keys at high energy.

    Within each half beat the fraction ``f`` becomes ``(1 - s) f + s
    smoothstep(f)`` with ``s = 0.4 energy``; positions on half beats are fixed.
    """
    s = 0.4 * float(energy)
    h = 2.0 * np.asarray(u_beats, dtype=float)
    k = np.floor(h)
    f = h - k
    f = (1.0 - s) * f + s * f * f * (3.0 - 2.0 * f)
    return (k + f) / 2.0


def hermite(times: np.ndarray, values: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Cubic Hermite curve through keys, Catmull-Rom tangents, flat ends.

    A key equal to a neighbour (per component) gets a zero tangent, so a
    held value does not drift before or after the hold.

    Parameters
    ----------
    times : (K,) increasing key positions (beats), K >= 2
    values : (K, D) key values
    u : (T,) positions to evaluate, clamped to the keys' span

    Returns
    -------
    (T, D)
    """
    t = np.asarray(times, dtype=float)
    v = np.asarray(values, dtype=float)
    u = np.clip(np.asarray(u, dtype=float), t[0], t[-1])
    m = np.zeros_like(v)
    if len(t) > 2:
        m[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2])[:, None]
        # a key next to an equal one is a hold: flat there, so planted feet stay put
        hold = (v[1:-1] == v[:-2]) | (v[1:-1] == v[2:])
        m[1:-1][hold] = 0.0
    i = np.clip(np.searchsorted(t, u, side="right") - 1, 0, len(t) - 2)
    h = (t[i + 1] - t[i])[:, None]
    s = ((u - t[i])[:, None]) / h
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * v[i] + (s3 - 2 * s2 + s) * h * m[i]
            + (-2 * s3 + 3 * s2) * v[i + 1] + (s3 - s2) * h * m[i + 1])


@dataclass(frozen=True, eq=False)
class Move:
    """A keyed dance move.

    Parameters
    ----------
    name : str
    family : str, one of :data:`FAMILIES`
    beats : int, natural length in beats
    channels : dict, channel name -> (times (K,) beats, values (K, D)); see
        the module docstring. Keys at 0 and ``beats`` default to the base
        pose (no travel) when missing.
    turn_deg : float, heading change from start to end (yaw channel's end)
    scale_travel : bool, whether energy scales horizontal root and foot
        offsets (False for turns, whose foot paths follow the turn exactly)
    exact : tuple of str, joint channels energy does not scale (contact
        poses such as the hands meeting in a clap)
    """

    name: str
    family: str
    beats: int
    channels: dict = field(default_factory=dict)
    turn_deg: float = 0.0
    scale_travel: bool = True
    exact: tuple = ()

    def __post_init__(self):
        if self.family not in FAMILIES:
            raise ArgumentError(f"move {self.name!r}: family {self.family!r} is not one of {FAMILIES}")
        full = {}
        for ch, (t, v) in self.channels.items():
            t = np.asarray(t, dtype=float)
            v = np.asarray(v, dtype=float).reshape(len(t), -1)
            if t[0] > 0:
                t, v = np.r_[0.0, t], np.vstack([_channel_rest(ch, 0.0), v])
            if t[-1] < self.beats:
                t = np.r_[t, float(self.beats)]
                v = np.vstack([v, _channel_rest(ch, self.turn_deg)])
            full[ch] = (t, v)
        object.__setattr__(self, "channels", full)

    # -- evaluation ------------------------------------------------------
    def pose(self, u_beats: np.ndarray, energy: float = 0.5):
        """Pose at beat positions ``u_beats (T,)`` in ``[0, beats]``.

        Returns
        -------
        rotations : (T, J, 4) local unit quaternions on the canonical rig;
            joint 0 (Root) holds the yaw
        root_delta : (T, 3) metres, Root position in the move's frame
        yaw_delta : (T,) radians, Root heading in the move's frame
        """
        e = float(np.clip(energy, 0.0, 1.0))
        a = amplitude(e)
        u = sharpen(np.asarray(u_beats, dtype=float), e)
        T = len(u)
        ch = {name: hermite(t, v, u) for name, (t, v) in self.channels.items()}
        travel = np.array([a if self.scale_travel else 1.0, a, a if self.scale_travel else 1.0])

        root = ch.get("root", np.zeros((T, 3))) * travel
        root = root + np.array([0.0, -BASE_DROP_M, 0.0])
        yaw = np.deg2rad(ch.get("yaw", np.zeros((T, 1)))[:, 0])
        q = np.tile(rot.IDENTITY, (T, len(CANONICAL_JOINTS), 1))
        q[:, 0] = rot.about_y(yaw)
        for j, name in enumerate(CANONICAL_JOINTS[1:], start=1):
            base = np.asarray(BASE_POSE_DEG.get(name, (0.0, 0.0, 0.0)))
            if name in ch:
                deg = ch[name] if name in self.exact else base + a * (ch[name] - base)
            elif name in BASE_POSE_DEG:
                deg = np.broadcast_to(base, (T, 3))
            else:
                continue
            q[:, j] = _euler(name, deg)
        feet = {}
        for side in ("Left", "Right"):
            pos = ch.get(side + "FootPos", np.zeros((T, 3))) * travel
            pos[:, 1] = np.maximum(pos[:, 1], 0.0)  # no curve overshoot through the floor
            ang = ch.get(side + "FootAngle", np.zeros((T, 3))) * np.array([a, 1.0, a])
            feet[side] = (pos + _stance(side), rot.from_euler(FOOT_ORDER, np.deg2rad(ang[:, [1, 0, 2]])))
        root = solve_legs(q, root, feet)
        return rot.make_continuous(q, axis=0), root, yaw

    def __call__(self, beats: int | None = None, energy: float = 0.5, fps: float = 30.0,
                 beat_seconds: float = 0.5):
        """Sample the move at ``fps`` for a steady ``beat_seconds`` beat.

        ``beats`` stretches the move to that many beats (default: its own).
        Returns ``rotations (F, J, 4)``, ``root_delta (F, 3)`` metres and
        ``yaw_delta (F,)`` radians, F = floor(beats beat_seconds fps) + 1.
        """
        n = self.beats if beats is None else int(beats)
        if n < 1 or beat_seconds <= 0 or fps <= 0:
            raise ArgumentError(f"move {self.name!r}: need beats >= 1, beat_seconds > 0, fps > 0")
        F = int(np.floor(n * beat_seconds * fps + 1e-9)) + 1
        u = np.arange(F) / fps / beat_seconds * (self.beats / n)
        return self.pose(u, energy)

    def end_delta(self, energy: float = 0.5) -> tuple[float, float, float]:
        """Floor travel ``(dx, dz)`` metres and turn (radians) from start to end
        at ``energy``, in the move's frame (what :meth:`pose` gives at the end)."""
        scale = amplitude(float(np.clip(energy, 0.0, 1.0))) if self.scale_travel else 1.0
        r = self.channels["root"][1][-1] * scale if "root" in self.channels else np.zeros(3)
        return float(r[0]), float(r[2]), float(np.deg2rad(self.turn_deg))

    def mirrored(self, name: str) -> "Move":
        """The move with left and right swapped (x -> -x)."""
        chans = {}
        for ch, (t, v) in self.channels.items():
            v = v.copy()
            if ch == "yaw":
                v = -v
            elif ch in ("root",) or ch.endswith("FootPos"):
                v[:, 0] = -v[:, 0]
            else:  # Euler angles: rx stays, ry and rz change sign
                v[:, 1:] = -v[:, 1:]
            chans[mirror_name(ch)] = (t, v)
        return Move(name, self.family, self.beats, chans, -self.turn_deg, self.scale_travel,
                    tuple(mirror_name(c) for c in self.exact))


_RIG = canonical_skeleton()
_ANKLE_HEIGHT_M = float(_RIG.rest_positions()[_RIG.index("LeftFoot")][1])


def _stance(side: str) -> np.ndarray:
    """(3,) metres: the ankle's place in the base stance, move frame."""
    return np.array([STANCE_HALF_WIDTH_M * (1 if side == "Left" else -1), _ANKLE_HEIGHT_M, 0.0])


def _channel_rest(ch: str, turn_deg: float) -> np.ndarray:
    """Value of channel ``ch`` in the base pose (after a turn of ``turn_deg``)."""
    if ch == "yaw":
        return np.array([turn_deg])
    if ch == "root":
        return np.zeros(3)
    if ch.endswith("FootPos"):
        s = _stance(ch[: -len("FootPos")])
        return rot.apply(rot.about_y(np.deg2rad(turn_deg)), s) - s
    if ch.endswith("FootAngle"):
        return np.array([0.0, turn_deg, 0.0])
    return np.asarray(BASE_POSE_DEG.get(ch, (0.0, 0.0, 0.0)), dtype=float)


def _euler(name: str, deg: np.ndarray) -> np.ndarray:
    r = np.deg2rad(np.asarray(deg, dtype=float))
    if name in _ARM_JOINTS:  # YZX: (ry, rz, rx)
        return rot.from_euler(ARM_ORDER, r[..., [1, 2, 0]])
    return rot.from_euler(BODY_ORDER, r[..., [0, 2, 1]])  # XZY: (rx, rz, ry)


def solve_legs(q: np.ndarray, root: np.ndarray, feet: dict) -> np.ndarray:
    """Set the leg rotations of ``q`` so the ankles reach their targets.

    Two-bone IK per leg; knees point along the pelvis' forward direction,
    turned 10 degrees outward. Where a planted target (lift below
    :data:`PLANTED_LIFT_M`) is out of reach, the hips are lowered until it
    is reachable.

    Parameters
    ----------
    q : (T, J, 4) local rotations; Root and Hips must be set; the
        UpperLeg, LowerLeg and Foot entries are overwritten in place
    root : (T, 3) metres, Root position
    feet : dict side -> (ankle target (T, 3) metres, foot orientation (T, 4))

    Returns
    -------
    root : (T, 3) metres, with the hips lowered where needed
    """
    sk = _RIG
    off = sk.offsets
    hips = sk.index("Hips")
    g_hips = rot.multiply(q[:, 0], q[:, hips])
    root = root.copy()
    legs = {}
    drop = np.zeros(len(root))
    for side in ("Left", "Right"):
        up, lo, ft = (sk.index(side + n) for n in ("UpperLeg", "LowerLeg", "Foot"))
        l1, l2 = np.linalg.norm(off[lo]), np.linalg.norm(off[ft])
        hip = root + off[hips] + rot.apply(g_hips, off[up])
        target, _ = feet[side]
        planted = target[:, 1] - _stance(side)[1] < PLANTED_LIFT_M
        horiz2 = np.sum((target - hip)[:, [0, 2]] ** 2, axis=1)
        reach = MAX_REACH * (l1 + l2)
        need = (hip[:, 1] - target[:, 1]) - np.sqrt(np.maximum(reach ** 2 - horiz2, 0.0))
        drop = np.maximum(drop, np.where(planted, np.maximum(need, 0.0), 0.0))
        legs[side] = (up, lo, ft, l1, l2, hip)
    root[:, 1] -= drop
    for side, (up, lo, ft, l1, l2, hip) in legs.items():
        hip = hip - drop[:, None] * np.array([0.0, 1.0, 0.0])
        target, foot_q = feet[side]
        fwd = rot.apply(g_hips, np.array([0.0, 0.0, 1.0]))
        out = rot.apply(g_hips, np.array([1.0 if side == "Left" else -1.0, 0.0, 0.0]))
        pole = fwd + np.tan(np.deg2rad(10.0)) * out
        q_thigh, q_shin = two_bone_ik(hip, target, pole, l1, l2)
        q[:, up] = rot.multiply(rot.conjugate(g_hips), q_thigh)
        q[:, lo] = rot.multiply(rot.conjugate(q_thigh), q_shin)
        q[:, ft] = rot.multiply(rot.conjugate(q_shin), foot_q)
    return root


def two_bone_ik(hip: np.ndarray, target: np.ndarray, pole: np.ndarray, l1: float, l2: float):
    """World rotations of a thigh and shin that put the ankle at ``target``.

    Rest bones point along -Y with +Z as the knee's forward side.

    Parameters
    ----------
    hip, target, pole : (T, 3); pole = direction the knee should point
    l1, l2 : float, thigh and shin lengths, metres

    Returns
    -------
    q_thigh, q_shin : (T, 4) world rotations
    """
    d_vec = target - hip
    dist = np.linalg.norm(d_vec, axis=1)
    dirn = d_vec / np.maximum(dist, 1e-9)[:, None]
    d = np.clip(dist, abs(l1 - l2) + 1e-3, (l1 + l2) * (1 - 1e-6))
    along = (l1 ** 2 - l2 ** 2 + d ** 2) / (2 * d)
    height = np.sqrt(np.maximum(l1 ** 2 - along ** 2, 0.0))
    perp = pole - np.sum(pole * dirn, axis=1, keepdims=True) * dirn
    perp = perp / np.maximum(np.linalg.norm(perp, axis=1, keepdims=True), 1e-9)
    knee = hip + dirn * along[:, None] + perp * height[:, None]
    ankle = hip + dirn * d[:, None]
    u = (knee - hip) / l1
    v = (ankle - knee) / l2
    hinge = np.cross(perp, dirn)

    def frame(bone):
        y = -bone
        z = np.cross(hinge, y)
        return rot.from_matrix(np.stack([hinge, y, z], axis=-1))

    return frame(u), frame(v)


# ---------------------------------------------------------------------------
# The library. Times are beats; joint values are absolute Euler degrees.

def _k(*pairs):
    """Keys from ``(time, value)`` pairs -> (times (K,), values (K, D))."""
    t = np.array([p[0] for p in pairs], dtype=float)
    v = np.array([np.atleast_1d(p[1]) for p in pairs], dtype=float)
    return t, v


_B = BASE_POSE_DEG
_LUA, _RUA = _B["LeftUpperArm"], _B["RightUpperArm"]
_LLA, _RLA = _B["LeftLowerArm"], _B["RightLowerArm"]


_ARMS = ("LeftUpperArm", "RightUpperArm", "LeftLowerArm", "RightLowerArm")


def _m(v):
    """Mirror Euler degrees of a left joint for the right one."""
    return (v[0], -v[1], -v[2])


def _bounce():
    return Move("bounce", "groove", 1, {
        "root": _k((0.0, (0, 0, 0)), (0.45, (0, -0.075, 0.0)), (0.62, (0, -0.07, 0)), (1.0, (0, 0, 0))),
        "Spine": _k((0.5, (5, 0, 0))),
        "Head": _k((0.2, (-6, 0, 0)), (0.6, (6, 0, 0))),
        "LeftLowerArm": _k((0.5, (0, -34, 0))),
        "RightLowerArm": _k((0.5, _m((0, -34, 0)))),
    })


def _sway():
    return Move("sway", "groove", 2, {
        "root": _k((0.0, (0, 0, 0)), (0.5, (0.065, -0.01, 0)), (1.0, (0, -0.025, 0)),
                   (1.5, (-0.065, -0.01, 0)), (2.0, (0, 0, 0))),
        "Hips": _k((0.5, (0, 0, -6)), (1.0, (0, 0, 0)), (1.5, (0, 0, 6))),
        "Chest": _k((0.6, (0, 0, 5)), (1.0, (0, 0, 0)), (1.6, (0, 0, -5))),
        "Head": _k((0.7, (-4, 0, -5)), (1.7, (-4, 0, 5))),
        "LeftUpperArm": _k((0.5, (0, -16, -70)), (1.5, (0, 2, -80))),
        "RightUpperArm": _k((0.5, (0, -2, 80)), (1.5, (0, 16, 70))),
    })


def _step_touch():
    s = 0.22
    return Move("step_touch_L", "groove", 2, {
        "LeftFootPos": _k((0.0, (0, 0, 0)), (0.45, (s * 0.5, 0.07, 0)), (0.9, (s, 0, 0)), (2.0, (s, 0, 0))),
        "LeftFootAngle": _k((0.45, (18, 0, 0)), (0.9, (0, 0, 0))),
        "RightFootPos": _k((0.0, (0, 0, 0)), (1.0, (0, 0, 0)), (1.45, (s * 0.55, 0.06, 0)),
                           (1.9, (s, 0.0, 0)), (2.0, (s, 0, 0))),
        "RightFootAngle": _k((1.0, (0, 0, 0)), (1.45, (25, 0, 0)), (1.9, (0, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (1.0, (s * 0.85, -0.045, 0)), (1.6, (s * 0.95, -0.02, 0)),
                   (2.0, (s, 0, 0))),
        "Hips": _k((1.0, (0, 0, -5))),
        "LeftUpperArm": _k((1.0, (0, -30, -62))),
        "RightUpperArm": _k((1.0, (0, -10, 72))),
        "LeftLowerArm": _k((1.0, (0, -60, 0))),
        "RightLowerArm": _k((1.0, (0, 50, 0))),
        "Head": _k((1.0, (-6, 8, 0))),
    })


def _hip_roll():
    r = 0.055
    return Move("hip_roll", "groove", 2, {
        "root": _k((0.0, (0, 0, 0)), (0.4, (r, -0.02, 0)), (0.8, (0, -0.04, -r)), (1.2, (-r, -0.02, 0)),
                   (1.6, (0, -0.01, r * 0.7)), (2.0, (0, 0, 0))),
        "Hips": _k((0.4, (0, 0, -7)), (0.8, (-7, 0, 0)), (1.2, (0, 0, 7)), (1.6, (6, 0, 0))),
        "Spine": _k((0.4, (0, 0, 4)), (0.8, (5, 0, 0)), (1.2, (0, 0, -4)), (1.6, (-4, 0, 0))),
        "LeftUpperArm": _k((0.6, (0, -25, -60)), (1.4, (0, -20, -66))),
        "RightUpperArm": _k((0.6, (0, 20, 66)), (1.4, (0, 25, 60))),
        "LeftLowerArm": _k((0.6, (0, -70, 0)), (1.4, (0, -70, 0))),
        "RightLowerArm": _k((0.6, (0, 70, 0)), (1.4, (0, 70, 0))),
    })


def _nod_groove():
    return Move("nod_groove", "groove", 1, {
        "Head": _k((0.25, (-5, 0, 0)), (0.55, (14, 0, 0)), (0.8, (4, 0, 0))),
        "Neck": _k((0.55, (10, 0, 0))),
        "Chest": _k((0.5, (6, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.5, (0, -0.04, 0.01)), (1.0, (0, 0, 0))),
        "LeftShoulder": _k((0.5, (0, 0, 8))),
        "RightShoulder": _k((0.5, _m((0, 0, 8)))),
    })


def _march():
    lift = 0.14
    return Move("march", "groove", 2, {
        "LeftFootPos": _k((0.0, (0, 0, 0)), (0.45, (0, lift, 0.1)), (0.9, (0, 0, 0)), (2.0, (0, 0, 0))),
        "LeftFootAngle": _k((0.45, (30, 0, 0)), (0.9, (0, 0, 0))),
        "RightFootPos": _k((0.0, (0, 0, 0)), (1.0, (0, 0, 0)), (1.45, (0, lift, 0.1)), (1.9, (0, 0, 0)),
                           (2.0, (0, 0, 0))),
        "RightFootAngle": _k((1.0, (0, 0, 0)), (1.45, (30, 0, 0)), (1.9, (0, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.45, (-0.03, 0.0, 0)), (1.0, (0, -0.03, 0)), (1.45, (0.03, 0.0, 0)),
                   (2.0, (0, 0, 0))),
        "LeftUpperArm": _k((0.45, (0, 30, -72)), (1.45, (0, -45, -70))),
        "RightUpperArm": _k((0.45, (0, 45, 70)), (1.45, (0, -30, 72))),
        "LeftLowerArm": _k((0.45, (0, -40, 0)), (1.45, (0, -80, 0))),
        "RightLowerArm": _k((0.45, (0, 80, 0)), (1.45, (0, 40, 0))),
        "Chest": _k((0.45, (0, 6, 0)), (1.45, (0, -6, 0))),
    })


def _arm_wave():
    return Move("arm_wave_L", "arms", 2, {
        "LeftShoulder": _k((0.4, (0, 0, 4)), (1.0, (0, 0, 12)), (1.5, (0, 0, 4))),
        "LeftUpperArm": _k((0.0, _LUA), (0.35, (0, -10, -40)), (0.8, (0, -5, 20)), (1.1, (10, -5, 48)),
                           (1.5, (0, -8, 20)), (2.0, _LUA)),
        "LeftLowerArm": _k((0.0, _LLA), (0.35, (0, 0, 30)), (0.8, (0, 0, -25)), (1.1, (0, 0, 25)),
                           (1.5, (0, 0, -20)), (2.0, _LLA)),
        "LeftHand": _k((0.45, (0, 0, 35)), (0.9, (0, 0, -30)), (1.25, (0, 0, 30)), (1.65, (0, 0, -25))),
        "Chest": _k((1.0, (0, 0, 6))),
        "Head": _k((1.0, (-4, 12, 4))),
        "root": _k((0.0, (0, 0, 0)), (1.0, (-0.03, -0.02, 0)), (2.0, (0, 0, 0))),
    })


def _wave_overhead():
    # a four-beat rainbow: arms up, sway left, sway right, down
    up = (0, -5, 80)
    out_, over = (0, -5, 50), (0, -5, 100)
    return Move("wave_overhead", "arms", 4, {
        "LeftUpperArm": _k((0.0, _LUA), (0.5, (0, -10, -20)), (1.0, up), (1.9, out_), (2.9, over),
                           (3.3, (0, -5, 40)), (4.0, _LUA)),
        "RightUpperArm": _k((0.0, _RUA), (0.5, _m((0, -10, -20))), (1.0, _m(up)), (1.9, _m(over)),
                            (2.9, _m(out_)), (3.3, _m((0, -5, 40))), (4.0, _RUA)),
        "LeftLowerArm": _k((1.0, (0, 0, 10)), (1.9, (0, 0, 18)), (2.9, (0, 0, 4))),
        "RightLowerArm": _k((1.0, _m((0, 0, 10))), (1.9, _m((0, 0, 4))), (2.9, _m((0, 0, 18)))),
        "Chest": _k((1.0, (-3, 0, 0)), (1.9, (-3, 0, -9)), (2.9, (-3, 0, 9))),
        "root": _k((0.0, (0, 0, 0)), (1.0, (0, -0.03, 0)), (1.9, (0.06, -0.02, 0)), (2.4, (0, -0.04, 0)),
                   (2.9, (-0.06, -0.02, 0)), (4.0, (0, 0, 0))),
        "Hips": _k((1.9, (0, 0, -6)), (2.9, (0, 0, 6))),
        "Head": _k((1.0, (-12, 0, 0)), (1.9, (-10, 0, -6)), (2.9, (-10, 0, 6))),
    })


def _clap():
    # hands meet in front of the chest on the middle of the beat
    arm = (0, -67, -48)  # wrists 7 cm apart in front of the chest (tuned by FK)
    fore = (0, -68, 0)
    open_ = (0, -35, -42)
    return Move("clap", "arms", 1, {
        "LeftUpperArm": _k((0.0, _LUA), (0.3, open_), (0.5, arm), (0.62, (0, -55, -40)), (1.0, _LUA)),
        "RightUpperArm": _k((0.0, _RUA), (0.3, _m(open_)), (0.5, _m(arm)), (0.62, _m((0, -55, -40))),
                            (1.0, _RUA)),
        "LeftLowerArm": _k((0.3, (0, -60, 0)), (0.5, fore), (1.0, _LLA)),
        "RightLowerArm": _k((0.3, _m((0, -60, 0))), (0.5, _m(fore)), (1.0, _RLA)),
        "Chest": _k((0.5, (6, 0, 0))),
        "Head": _k((0.55, (8, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.5, (0, -0.05, 0)), (1.0, (0, 0, 0))),
    }, exact=_ARMS)


def _clap_high():
    arm = (0, 7, 105)  # wrists 7 cm apart above the head (tuned by FK)
    fore = (0, -25, 0)
    return Move("clap_high", "arms", 2, {
        "LeftUpperArm": _k((0.0, _LUA), (0.5, (0, 10, 10)), (0.85, (0, 5, 85)), (1.0, arm), (1.2, (0, 5, 95)),
                           (2.0, _LUA)),
        "RightUpperArm": _k((0.0, _RUA), (0.5, _m((0, 10, 10))), (0.85, _m((0, 5, 85))), (1.0, _m(arm)),
                            (1.2, _m((0, 5, 95))), (2.0, _RUA)),
        "LeftLowerArm": _k((1.0, fore)),
        "RightLowerArm": _k((1.0, _m(fore))),
        "Chest": _k((0.6, (4, 0, 0)), (1.0, (-6, 0, 0))),
        "Head": _k((1.0, (-12, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.6, (0, -0.06, 0)), (1.0, (0, 0.0, 0)), (1.3, (0, -0.04, 0)),
                   (2.0, (0, 0, 0))),
    }, exact=_ARMS)


def _point_up():
    return Move("point_up_L", "arms", 2, {
        "LeftUpperArm": _k((0.0, _LUA), (0.5, (0, -30, -20)), (0.9, (0, -30, 58)), (1.05, (0, -32, 52)),
                           (1.5, (0, -30, 40)), (2.0, _LUA)),
        "LeftLowerArm": _k((0.5, (0, -70, 0)), (0.9, (0, 0, 0)), (1.5, (0, -20, 0))),
        "RightUpperArm": _k((0.5, (0, 30, 60)), (1.0, (0, 40, 55)), (1.5, (0, 30, 60))),
        "RightLowerArm": _k((0.5, (0, 90, 0)), (1.0, (0, 100, 0)), (1.5, (0, 90, 0))),
        "Hips": _k((0.9, (0, 0, 8))),
        "Chest": _k((0.9, (0, 0, -8))),
        "Head": _k((0.9, (-14, 10, -6))),
        "root": _k((0.0, (0, 0, 0)), (0.9, (-0.06, -0.03, 0)), (1.5, (-0.04, -0.02, 0)), (2.0, (0, 0, 0))),
    })


def _arm_roll():
    a, b = (0, -50, -40), (0, -45, -22)
    fa, fb = (0, -100, 12), (0, -70, -12)
    return Move("arm_roll", "arms", 2, {
        "LeftUpperArm": _k((0.0, _LUA), (0.25, a), (0.5, b), (0.75, a), (1.0, b), (1.25, a), (1.5, b),
                           (2.0, _LUA)),
        "RightUpperArm": _k((0.0, _RUA), (0.25, _m(b)), (0.5, _m(a)), (0.75, _m(b)), (1.0, _m(a)),
                            (1.25, _m(b)), (1.5, _m(a)), (2.0, _RUA)),
        "LeftLowerArm": _k((0.25, fa), (0.5, fb), (0.75, fa), (1.0, fb), (1.25, fa), (1.5, fb)),
        "RightLowerArm": _k((0.25, _m(fb)), (0.5, _m(fa)), (0.75, _m(fb)), (1.0, _m(fa)), (1.25, _m(fb)),
                            (1.5, _m(fa))),
        "Chest": _k((0.5, (5, 0, 0)), (1.5, (5, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.5, (0, -0.04, 0)), (1.0, (0, -0.015, 0)), (1.5, (0, -0.04, 0)),
                   (2.0, (0, 0, 0))),
    })


def _side_step():
    s = 0.34
    return Move("side_step_L", "travel", 2, {
        "LeftFootPos": _k((0.0, (0, 0, 0)), (0.15, (0, 0.02, 0)), (0.5, (s * 0.55, 0.1, 0)), (0.95, (s, 0, 0)),
                          (2.0, (s, 0, 0))),
        "LeftFootAngle": _k((0.5, (20, 0, 0)), (0.95, (0, 0, 0))),
        "RightFootPos": _k((0.0, (0, 0, 0)), (1.05, (0, 0, 0)), (1.2, (0.02, 0.02, 0)),
                           (1.55, (s * 0.6, 0.08, 0)), (1.92, (s, 0.0, 0)), (2.0, (s, 0, 0))),
        "RightFootAngle": _k((1.05, (0, 0, 0)), (1.55, (22, 0, 0)), (1.92, (0, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.25, (-0.02, -0.03, 0)), (1.0, (s * 0.8, -0.06, 0)),
                   (1.55, (s * 0.92, -0.02, 0)), (2.0, (s, 0, 0))),
        "Hips": _k((0.3, (0, 0, 4)), (1.0, (0, 0, -6))),
        "Chest": _k((1.0, (3, 0, 5))),
        "LeftUpperArm": _k((0.0, _LUA), (0.6, (0, -10, -20)), (1.0, (0, -8, -8)), (1.6, (0, -10, -50)),
                           (2.0, _LUA)),
        "RightUpperArm": _k((0.0, _RUA), (0.6, _m((0, -10, -20))), (1.0, _m((0, -8, -8))),
                            (1.6, _m((0, -10, -50))), (2.0, _RUA)),
        "LeftLowerArm": _k((1.0, (0, -40, 0))),
        "RightLowerArm": _k((1.0, _m((0, -40, 0)))),
        "Head": _k((0.9, (-4, 12, 0))),
    })


def _step_forward():
    s = 0.3
    return Move("step_forward", "travel", 2, {
        "LeftFootPos": _k((0.0, (0, 0, 0)), (0.5, (0, 0.09, s * 0.55)), (0.95, (0, 0, s)), (2.0, (0, 0, s))),
        "LeftFootAngle": _k((0.5, (25, 0, 0)), (0.95, (0, 0, 0))),
        "RightFootPos": _k((0.0, (0, 0, 0)), (1.05, (0, 0, 0)), (1.55, (0, 0.08, s * 0.6)),
                           (1.92, (0, 0, s)), (2.0, (0, 0, s))),
        "RightFootAngle": _k((1.05, (0, 0, 0)), (1.55, (25, 0, 0)), (1.92, (0, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.3, (0.0, -0.02, -0.01)), (1.0, (0, -0.05, s * 0.75)),
                   (1.5, (0, -0.02, s * 0.9)), (2.0, (0, 0, s))),
        "Chest": _k((1.0, (8, -8, 0)), (1.7, (2, 0, 0))),
        "LeftUpperArm": _k((0.5, (0, 30, -70)), (1.0, (0, 25, -70)), (1.5, (0, -40, -68))),
        "RightUpperArm": _k((0.5, (0, 50, 68)), (1.0, (0, 40, 70)), (1.5, (0, -25, 70))),
        "LeftLowerArm": _k((0.5, (0, -30, 0)), (1.5, (0, -80, 0))),
        "RightLowerArm": _k((0.5, (0, 80, 0)), (1.5, (0, 30, 0))),
        "Head": _k((1.0, (6, 0, 0))),
    })


def _step_back():
    s = -0.28
    return Move("step_back", "travel", 2, {
        "RightFootPos": _k((0.0, (0, 0, 0)), (0.5, (0, 0.07, s * 0.55)), (0.95, (0, 0, s)), (2.0, (0, 0, s))),
        "RightFootAngle": _k((0.5, (-12, 0, 0)), (0.95, (0, 0, 0))),
        "LeftFootPos": _k((0.0, (0, 0, 0)), (1.05, (0, 0, 0)), (1.55, (0, 0.07, s * 0.6)),
                          (1.92, (0, 0, s)), (2.0, (0, 0, s))),
        "LeftFootAngle": _k((1.05, (0, 0, 0)), (1.55, (-12, 0, 0)), (1.92, (0, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.3, (0.0, -0.02, 0.01)), (1.0, (0, -0.05, s * 0.75)),
                   (1.5, (0, -0.02, s * 0.9)), (2.0, (0, 0, s))),
        "Chest": _k((1.0, (-6, 6, 0))),
        "Head": _k((1.0, (-8, 0, 0))),
        "LeftUpperArm": _k((1.0, (0, -30, -40)), (1.5, (0, -20, -60))),
        "RightUpperArm": _k((1.0, (0, 30, 40)), (1.5, (0, 20, 60))),
        "LeftLowerArm": _k((1.0, (0, -70, 0))),
        "RightLowerArm": _k((1.0, (0, 70, 0))),
    })


def _grapevine():
    s = 0.3
    w = 2 * STANCE_HALF_WIDTH_M
    return Move("grapevine_L", "travel", 4, {
        # L side, R crosses behind, L side, R closes
        "LeftFootPos": _k((0.0, (0, 0, 0)), (0.5, (s * 0.5, 0.08, 0)), (0.95, (s, 0, 0)), (2.0, (s, 0, 0)),
                          (2.5, (s * 1.5 + w / 2, 0.08, 0)), (2.95, (2 * s, 0, 0)), (4.0, (2 * s, 0, 0))),
        "RightFootPos": _k((0.0, (0, 0, 0)), (1.0, (0, 0, 0)), (1.5, (s * 0.5 + w / 2, 0.07, -0.12)),
                           (1.95, (s + w, 0, -0.14)), (3.0, (s + w, 0, -0.14)), (3.5, (s * 2 - w / 4, 0.07, -0.06)),
                           (3.92, (2 * s, 0, 0)), (4.0, (2 * s, 0, 0))),
        "LeftFootAngle": _k((0.5, (18, 0, 0)), (0.95, (0, 0, 0)), (2.0, (0, 0, 0)), (2.5, (18, 0, 0)),
                            (2.95, (0, 0, 0))),
        "RightFootAngle": _k((1.0, (0, 0, 0)), (1.5, (20, 10, 0)), (1.95, (0, 12, 0)), (3.0, (0, 12, 0)),
                             (3.5, (20, 5, 0)), (3.92, (0, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (1.0, (s * 0.8, -0.05, 0)), (2.0, (s + w * 0.5, -0.06, -0.05)),
                   (3.0, (2 * s * 0.9 + w * 0.2, -0.05, -0.02)), (4.0, (2 * s, 0, 0))),
        "Hips": _k((1.0, (0, 10, -4)), (2.0, (0, 16, 0)), (3.0, (0, 6, -4))),
        "Chest": _k((1.0, (0, -10, 3)), (2.0, (0, -14, 0)), (3.0, (0, -6, 3))),
        "LeftUpperArm": _k((1.0, (0, -20, -30)), (2.0, (0, 10, -50)), (3.0, (0, -20, -30))),
        "RightUpperArm": _k((1.0, (0, -20, 30)), (2.0, (0, 10, 50)), (3.0, (0, -20, 30))),
        "LeftLowerArm": _k((1.0, (0, -30, 0)), (2.0, (0, -60, 0)), (3.0, (0, -30, 0))),
        "RightLowerArm": _k((1.0, (0, 30, 0)), (2.0, (0, 60, 0)), (3.0, (0, 30, 0))),
        "Head": _k((1.0, (-4, 15, 0)), (3.0, (-4, 15, 0))),
    })


def _turn(name: str, turn: float, beats: int = 2):
    """Pivot turn to the left by ``turn`` degrees in two weight changes."""
    sl, sr = _stance("Left"), _stance("Right")

    def at(side, yaw_deg):
        s = sl if side == "Left" else sr
        return rot.apply(rot.about_y(np.deg2rad(yaw_deg)), s) - s

    half = 0.5 * turn
    lift = np.array([0.0, 0.07, 0.0])
    return Move(name, "travel", beats, {
        "yaw": _k((0.0, 0.0), (0.25, -0.06 * turn), (0.75, half), (1.4, 0.9 * turn), (1.85, 1.02 * turn),
                  (2.0, turn)),
        # right foot steps half way round, the left foot all the way, the right closes
        "RightFootPos": _k((0.0, at("Right", 0)), (0.15, at("Right", 0)), (0.45, at("Right", half * 0.5) + lift),
                           (0.75, at("Right", half)), (1.45, at("Right", half)),
                           (1.7, at("Right", 0.5 * (half + turn)) + 0.6 * lift), (1.95, at("Right", turn)),
                           (2.0, at("Right", turn))),
        "RightFootAngle": _k((0.0, (0, 0, 0)), (0.15, (0, 0, 0)), (0.45, (25, half * 0.5, 0)),
                             (0.75, (0, half, 0)), (1.45, (0, half, 0)), (1.7, (15, 0.5 * (half + turn), 0)),
                             (1.95, (0, turn, 0)), (2.0, (0, turn, 0))),
        "LeftFootPos": _k((0.0, at("Left", 0)), (0.8, at("Left", 0)), (1.1, at("Left", turn * 0.6) + lift),
                          (1.4, at("Left", turn)), (2.0, at("Left", turn))),
        "LeftFootAngle": _k((0.0, (0, 0, 0)), (0.8, (0, 0, 0)), (1.1, (25, turn * 0.6, 0)),
                            (1.4, (0, turn, 0)), (2.0, (0, turn, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.25, (0, -0.04, 0)), (1.0, (0, -0.05, 0)), (1.5, (0, -0.01, 0)),
                   (2.0, (0, 0, 0))),
        "Hips": _k((0.25, (0, -6, 0)), (1.0, (0, 4, 0))),
        "Chest": _k((0.25, (0, -8, 0)), (1.0, (0, 10, 0)), (1.5, (0, 4, 0))),
        "Head": _k((0.25, (0, -6, 0)), (0.8, (0, 25, 0)), (1.5, (0, 10, 0))),
        "LeftUpperArm": _k((0.5, (0, -20, -45)), (1.0, (0, 10, -35)), (1.5, (0, -10, -55))),
        "RightUpperArm": _k((0.5, (0, -20, 45)), (1.0, (0, 10, 35)), (1.5, (0, -10, 55))),
        "LeftLowerArm": _k((0.5, (0, -80, 0)), (1.0, (0, -60, 0))),
        "RightLowerArm": _k((0.5, (0, 80, 0)), (1.0, (0, 60, 0))),
    }, turn_deg=turn, scale_travel=False)


def _kick():
    return Move("kick_L", "power", 2, {
        "LeftFootPos": _k((0.0, (0, 0, 0)), (0.2, (0, 0.01, -0.02)), (0.6, (0.0, 0.28, 0.12)),
                          (1.0, (0.0, 0.40, 0.50)), (1.3, (0, 0.26, 0.12)), (1.8, (0, 0.02, 0.0)),
                          (2.0, (0, 0, 0))),
        "LeftFootAngle": _k((0.6, (30, 0, 0)), (1.0, (55, 0, 0)), (1.3, (25, 0, 0)), (1.8, (0, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.3, (-0.04, -0.05, 0)), (1.0, (-0.06, -0.04, -0.05)),
                   (1.5, (-0.05, -0.05, 0)), (2.0, (0, 0, 0))),
        "Hips": _k((1.0, (-10, 0, 0))),
        "Spine": _k((0.4, (6, 0, 0)), (1.0, (-8, 0, 0))),
        "LeftUpperArm": _k((0.6, (0, 35, -55)), (1.0, (0, 50, -40)), (1.4, (0, 20, -60))),
        "RightUpperArm": _k((0.6, (0, -40, 40)), (1.0, (0, -60, 25)), (1.4, (0, -30, 50))),
        "LeftLowerArm": _k((1.0, (0, -50, 0))),
        "RightLowerArm": _k((1.0, (0, 60, 0))),
        "Head": _k((1.0, (8, 0, 0))),
    })


def _jump():
    return Move("jump", "power", 2, {
        "root": _k((0.0, (0, 0, 0)), (0.55, (0, -0.12, 0.01)), (0.85, (0, 0.06, 0)), (1.0, (0, 0.1, 0)),
                   (1.15, (0, 0.06, 0)), (1.45, (0, -0.12, 0)), (2.0, (0, 0, 0))),
        "LeftFootPos": _k((0.0, (0, 0, 0)), (0.8, (0, 0, 0)), (1.0, (0, 0.09, 0)), (1.3, (0, 0, 0)),
                          (2.0, (0, 0, 0))),
        "RightFootPos": _k((0.0, (0, 0, 0)), (0.8, (0, 0, 0)), (1.0, (0, 0.09, 0)), (1.3, (0, 0, 0)),
                           (2.0, (0, 0, 0))),
        "LeftFootAngle": _k((0.8, (0, 0, 0)), (1.0, (22, 0, 0)), (1.3, (0, 0, 0))),
        "RightFootAngle": _k((0.8, (0, 0, 0)), (1.0, (22, 0, 0)), (1.3, (0, 0, 0))),
        "Spine": _k((0.55, (14, 0, 0)), (1.0, (-4, 0, 0)), (1.45, (12, 0, 0))),
        "LeftUpperArm": _k((0.0, _LUA), (0.55, (0, 30, -70)), (1.0, (0, -40, 15)), (1.45, (0, -10, -40)),
                           (2.0, _LUA)),
        "RightUpperArm": _k((0.0, _RUA), (0.55, _m((0, 30, -70))), (1.0, _m((0, -40, 15))),
                            (1.45, _m((0, -10, -40))), (2.0, _RUA)),
        "LeftLowerArm": _k((0.55, (0, -20, 0)), (1.0, (0, -10, 0))),
        "RightLowerArm": _k((0.55, _m((0, -20, 0))), (1.0, _m((0, -10, 0)))),
        "Head": _k((0.55, (10, 0, 0)), (1.0, (-12, 0, 0))),
    })


def _shimmy():
    keys_chest = [(0.25 * i, (6, 12 * (-1) ** i, 0)) for i in range(1, 8)]
    keys_ls = [(0.25 * i, (0, -12 * (-1) ** i, 4)) for i in range(1, 8)]
    keys_rs = [(0.25 * i, (0, -12 * (-1) ** i, -4)) for i in range(1, 8)]
    return Move("shimmy", "power", 2, {
        "UpperChest": _k(*keys_chest),
        "LeftShoulder": _k(*keys_ls),
        "RightShoulder": _k(*keys_rs),
        "Spine": _k((0.5, (10, 0, 0)), (1.5, (10, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.5, (0, -0.09, 0)), (1.5, (0, -0.09, 0)), (2.0, (0, 0, 0))),
        "LeftUpperArm": _k((0.5, (0, 0, -50)), (1.5, (0, 0, -50))),
        "RightUpperArm": _k((0.5, (0, 0, 50)), (1.5, (0, 0, 50))),
        "LeftLowerArm": _k((0.5, (0, -40, 0)), (1.5, (0, -40, 0))),
        "RightLowerArm": _k((0.5, (0, 40, 0)), (1.5, (0, 40, 0))),
        "Head": _k((0.5, (-10, 0, 0)), (1.5, (-10, 0, 0))),
    })


def _punch():
    guard_l, guard_r = (0, -42, -55), _m((0, -42, -55))
    hit_l, hit_r = (0, -88, -5), _m((0, -88, -5))
    return Move("punch", "power", 2, {
        "LeftUpperArm": _k((0.0, _LUA), (0.3, guard_l), (0.5, hit_l), (0.8, guard_l), (1.3, guard_l),
                           (1.5, (0, -65, -40)), (2.0, _LUA)),
        "RightUpperArm": _k((0.0, _RUA), (0.3, guard_r), (0.5, _m((0, -65, -40))), (1.3, guard_r),
                            (1.5, hit_r), (1.8, guard_r), (2.0, _RUA)),
        "LeftLowerArm": _k((0.3, (0, -120, 0)), (0.5, (0, -5, 0)), (0.8, (0, -120, 0)), (1.5, (0, -125, 0))),
        "RightLowerArm": _k((0.3, (0, 120, 0)), (0.5, (0, 125, 0)), (1.3, (0, 120, 0)), (1.5, (0, 5, 0)),
                            (1.8, (0, 120, 0))),
        "Chest": _k((0.5, (4, -18, 0)), (1.0, (3, 0, 0)), (1.5, (4, 18, 0))),
        "Hips": _k((0.5, (0, 8, 0)), (1.5, (0, -8, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.5, (0, -0.06, 0.02)), (1.0, (0, -0.03, 0)), (1.5, (0, -0.06, 0.02)),
                   (2.0, (0, 0, 0))),
    })


def _knee_lift():
    return Move("knee_lift_L", "power", 1, {
        "LeftFootPos": _k((0.0, (0, 0, 0)), (0.45, (0.0, 0.3, 0.14)), (0.9, (0, 0, 0)), (1.0, (0, 0, 0))),
        "LeftFootAngle": _k((0.45, (35, 0, 0)), (0.9, (0, 0, 0))),
        "root": _k((0.0, (0, 0, 0)), (0.45, (-0.05, -0.01, 0)), (1.0, (0, 0, 0))),
        "Spine": _k((0.45, (8, 0, 0))),
        "LeftUpperArm": _k((0.45, (0, -50, -25))),
        "RightUpperArm": _k((0.45, (0, 50, 25))),
        "LeftLowerArm": _k((0.45, (0, -90, 0))),
        "RightLowerArm": _k((0.45, (0, 90, 0))),
    })


def _library() -> dict[str, Move]:
    moves = [_bounce(), _sway(), _hip_roll(), _nod_groove(), _march(), _arm_wave(), _wave_overhead(),
             _clap(), _clap_high(), _point_up(), _arm_roll(), _step_touch(), _side_step(), _step_forward(),
             _step_back(), _grapevine(), _turn("quarter_turn_L", 90.0), _turn("half_turn_L", 180.0),
             _kick(), _jump(), _shimmy(), _punch(), _knee_lift()]
    out = {}
    for m in moves:
        out[m.name] = m
        if m.name.endswith("_L"):
            twin = m.name[:-2] + "_R"
            out[twin] = m.mirrored(twin)
    return out


#: Every starter move by name.
MOVES: dict[str, Move] = _library()


def moves_in(family: str) -> list[str]:
    """Names of the moves of ``family``, sorted."""
    if family not in FAMILIES:
        raise ArgumentError(f"unknown move family {family!r}; use one of {FAMILIES}")
    return sorted(n for n, m in MOVES.items() if m.family == family)


def base_pose() -> np.ndarray:
    """(J, 4) local rotations of the base pose (Root unturned)."""
    return MOVES["bounce"].pose(np.zeros(1), 0.0)[0][0]
