"""Solve canonical-rig rotations from joint positions.

Position-only capture (the Tang 2018 layout) and BVH files on foreign
skeletons both come here: world positions of the canonical joints become a
:class:`~dancekit.motion.Motion` on the canonical rig. Each joint's world
orientation is the rotation that takes its rest frame to an observed frame
built from two directions: the *swing* from the bone direction (joint to its
primary child) and the *twist* from a neighbouring direction (the shoulder or
hip line for the torso, the bend of the limb, the thumb, the foot). Bone
lengths are constant per take: every rest offset is the median over frames of
the child's position in its parent's solved frame.

Left and right are decided from the data: the body's left is ``up x forward``
(Y up, +Z forward), with forward taken from the feet (heel to toe); if the
caller's "Left" joints lie on the right, every side is swapped and the report
says so.
"""
from __future__ import annotations

import numpy as np

from . import rotations as rot
from .errors import MotionFormatError, RigError
from .motion import Motion
from .skeleton import CANONICAL_JOINTS, canonical_skeleton, mirror_name

REQUIRED = (
    "Hips", "Neck", "Head",
    "LeftUpperArm", "LeftLowerArm", "LeftHand", "RightUpperArm", "RightLowerArm", "RightHand",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToes",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToes",
)
AUX_POINTS = ("LeftHandTip", "RightHandTip", "LeftThumb", "RightThumb",
              "HeadTip", "HeadLeft", "HeadRight", "LeftHeel", "RightHeel")

_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])
# Joint of each aux point: its offset is fitted in that joint's frame.
_AUX_JOINT = {"LeftHandTip": "LeftHand", "RightHandTip": "RightHand", "LeftThumb": "LeftHand",
              "RightThumb": "RightHand", "HeadTip": "Head", "HeadLeft": "Head", "HeadRight": "Head",
              "LeftHeel": "LeftFoot", "RightHeel": "RightFoot"}


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n < 1e-12, 1.0, n)


def _perp(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Component of ``v (F, 3)`` orthogonal to unit ``axis (F, 3)``."""
    return v - np.sum(v * axis, axis=-1, keepdims=True) * axis


def _frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """(F, 3, 3) orthonormal frames with columns (e1, e2, e3) from two directions."""
    e1 = _unit(primary)
    e2 = _unit(_perp(secondary, e1))
    e3 = np.cross(e1, e2)
    return np.stack([e1, e2, e3], axis=-1)


def _swap_sides(d: dict) -> dict:
    return {mirror_name(k) if k.startswith(("Left", "Right")) else k: v for k, v in d.items()}


def _complete_torso(p: dict) -> dict:
    """Fill Spine, Chest, UpperChest and shoulders by interpolation if absent."""
    p = dict(p)
    hips, neck = p["Hips"], p["Neck"]
    if "Spine" not in p:
        p["Spine"] = hips + 0.25 * (neck - hips)
    spine = p["Spine"]
    if "Chest" not in p:
        p["Chest"] = spine + (neck - spine) / 3.0 if "UpperChest" not in p else 0.5 * (spine + p["UpperChest"])
    if "UpperChest" not in p:
        p["UpperChest"] = p["Chest"] + 0.5 * (neck - p["Chest"])
    for side in ("Left", "Right"):
        if side + "Shoulder" not in p:
            p[side + "Shoulder"] = neck + 0.2 * (p[side + "UpperArm"] - neck)
    return p


def sides_are_swapped(points: dict) -> bool:
    """True when the joints named Left lie on the body's right.

    The body's left is ``up x forward``: up from hips to neck, forward the
    horizontal heel-to-toe direction (median over frames).
    """
    up = points["Neck"] - points["Hips"]
    fwd = (points["LeftToes"] - points["LeftFoot"]) + (points["RightToes"] - points["RightFoot"])
    fwd = fwd * np.array([1.0, 0.0, 1.0])
    left = np.cross(up, fwd)
    lateral = (points["LeftUpperLeg"] - points["RightUpperLeg"]) + (points["LeftUpperArm"] - points["RightUpperArm"])
    return float(np.median(np.sum(left * lateral, axis=-1))) < 0


def motion_from_points(points: dict, fps: float, aux: dict | None = None, source: dict | None = None,
                       derived: tuple[str, ...] = ()) -> tuple[Motion, dict]:
    """Canonical-rig Motion whose forward kinematics follows the given points.

    Parameters
    ----------
    points : dict of str -> ndarray (F, 3), metres, world, Y up
        Canonical joint positions; the keys in ``REQUIRED`` must be present,
        ``Spine``, ``Chest``, ``UpperChest``, ``LeftShoulder`` and
        ``RightShoulder`` are interpolated when absent.
    fps : float
    aux : dict of str -> ndarray (F, 3), optional
        Extra points that fix twists: ``AUX_POINTS``.
    source : dict
        Provenance stored on the Motion.
    derived : tuple of str
        Joints in ``points`` that the caller interpolated rather than
        observed; they are left out of the reconstruction error.

    Returns
    -------
    motion : Motion on the canonical rig (per-take bone lengths)
    report : dict
        ``mean_error_m``, ``p99_error_m``, ``max_error_m`` over the observed
        points (joints and aux), ``per_point_mean_m``, ``sides_swapped``,
        ``floor_m`` (median height removed so the feet stand on Y = 0),
        ``floor_drift_m`` (the range of the per-frame floor removed with it).
    """
    aux = dict(aux or {})
    missing = [k for k in REQUIRED if k not in points]
    if missing:
        raise RigError(f"cannot solve the canonical rig: no source joint for {', '.join(missing)}; "
                       "rename those joints or pass a joint mapping")
    F = len(points["Hips"])
    for k, v in list(points.items()) + list(aux.items()):
        v = np.asarray(v, dtype=float)
        if v.shape != (F, 3):
            raise RigError(f"point {k!r} has shape {v.shape}, expected ({F}, 3)")
        if not np.all(np.isfinite(v)):
            raise RigError(f"point {k!r} contains NaN or infinite values")
    points = {k: np.asarray(v, dtype=float) for k, v in points.items()}
    aux = {k: np.asarray(v, dtype=float) for k, v in aux.items()}
    swapped = sides_are_swapped(points)
    observed = set(points) - set(derived)
    if swapped:
        points, aux = _swap_sides(points), _swap_sides(aux)
        observed = {mirror_name(k) for k in observed}
    # Feet on Y = 0 in every frame: the floor under each frame (the low envelope of the
    # lowest toe/foot/heel point, dancekit.feet.floor_profile) is removed, with its drift.
    from .feet import level_heights

    low = np.minimum.reduce([points[k][:, 1] for k in ("LeftToes", "RightToes", "LeftFoot", "RightFoot")]
                            + [aux[k][:, 1] for k in ("LeftHeel", "RightHeel") if k in aux])
    floor_t, floor_report = level_heights(low, fps)
    shift = np.zeros((F, 3))
    shift[:, 1] = floor_t
    points = {k: v - shift for k, v in points.items()}
    aux = {k: v - shift for k, v in aux.items()}
    floor = floor_report["floor_m"]
    p = _complete_torso(points)

    rest = canonical_skeleton()
    rest_pos = rest.rest_positions()
    ri = {n: i for i, n in enumerate(CANONICAL_JOINTS)}

    def rest_dir(a, b):
        return _unit(rest_pos[ri[b]] - rest_pos[ri[a]])

    hips_lat = p["LeftUpperLeg"] - p["RightUpperLeg"]
    sh_lat = p["LeftUpperArm"] - p["RightUpperArm"]
    head_lat = aux["HeadLeft"] - aux["HeadRight"] if ("HeadLeft" in aux and "HeadRight" in aux) else sh_lat
    eps = 0.05  # weight of the fallback twist direction for nearly straight limbs
    W: dict[str, np.ndarray] = {}  # world rotation matrices (F, 3, 3)

    def axis_of(joint, v):
        return W[joint] @ v

    def left_right(s):
        return _X if s == "Left" else -_X

    # Per joint: (aim point or None, twist direction in the world, rest aim, rest twist).
    # The aim is taken from the *reconstructed* joint, so errors do not pile up
    # along a chain; twists are evaluated lazily because they read parent frames.
    table = {
        "Hips": ("Spine", lambda: hips_lat, _X),
        "Spine": ("Chest", lambda: 0.67 * _unit(hips_lat) + 0.33 * _unit(sh_lat), _X),
        "Chest": ("UpperChest", lambda: 0.33 * _unit(hips_lat) + 0.67 * _unit(sh_lat), _X),
        "UpperChest": ("Neck", lambda: sh_lat, _X),
        "Neck": ("Head", lambda: 0.5 * _unit(sh_lat) + 0.5 * _unit(head_lat), _X),
        "Head": ("HeadTip", lambda: head_lat, _X),
    }
    for s in ("Left", "Right"):
        table.update({
            s + "Shoulder": (s + "UpperArm", lambda: axis_of("UpperChest", _Z), _Z),
            s + "UpperArm": (s + "LowerArm", lambda s=s: _unit(p[s + "Hand"] - p[s + "LowerArm"])
                             + eps * axis_of("UpperChest", _Z), _Z),
            s + "LowerArm": (s + "Hand", lambda s=s: (_unit(aux[s + "Thumb"] - p[s + "Hand"])
                                                       if s + "Thumb" in aux else 0.0)
                             + eps * axis_of(s + "UpperArm", _Z), _Z),
            s + "Hand": (s + "HandTip", lambda s=s: (aux[s + "Thumb"] - p[s + "Hand"]) if s + "Thumb" in aux
                         else axis_of(s + "LowerArm", _Z), _Z),
            s + "UpperLeg": (s + "LowerLeg", lambda s=s: _unit(p[s + "Foot"] - p[s + "LowerLeg"])
                             - 0.3 * _unit(p[s + "Toes"] - p[s + "Foot"]) - eps * axis_of("Hips", _Z), -_Z),
            s + "LowerLeg": (s + "Foot", lambda s=s: -_unit(p[s + "Toes"] - p[s + "Foot"])
                             - eps * axis_of(s + "UpperLeg", _Z), -_Z),
            s + "Foot": (s + "Toes", lambda s=s: axis_of(s + "LowerLeg", _X), _X),
            s + "Toes": (None, None, None),
        })

    names = CANONICAL_JOINTS
    parents = rest.parents
    offsets = np.zeros((len(names), 3))
    recon: dict[str, np.ndarray] = {}
    hips_height = float(np.median(p["Hips"][:, 1]))
    for j in range(1, len(names)):
        n = names[j]
        if n == "Hips":
            offsets[j] = (0.0, hips_height, 0.0)
            recon[n] = p[n]
        else:
            par = names[parents[j]]
            offsets[j] = np.median(np.einsum("fji,fj->fi", W[par], p[n] - recon[par]), axis=0)
            recon[n] = recon[par] + W[par] @ offsets[j]
        aim, twist, rest_twist = table[n]
        if twist is None:  # a leaf that follows its parent
            W[n] = W[names[parents[j]]]
            continue
        if aim is None:  # a leaf aimed like its parent, turned by its own twist
            target_dir = W[names[parents[j]]] @ rest_dir(names[parents[j]], n)
            rest_aim = rest_dir(names[parents[j]], n)
        else:
            target = p[aim] if aim in p else aux.get(aim)
            if target is None:  # no aim point (e.g. no hand tip): keep the parent's bone line
                target_dir = W[names[parents[j]]] @ rest_dir(names[parents[j]], n)
                rest_aim = rest_dir(names[parents[j]], n)
            else:
                target_dir = target - recon[n]
                if aim in ri:
                    rest_aim = rest_dir(n, aim)
                elif aim == "HeadTip":
                    rest_aim = _Y
                else:  # hand tips continue the arm line
                    rest_aim = left_right("Left" if n.startswith("Left") else "Right")
        B_obs = _frame(target_dir, np.broadcast_to(twist(), target_dir.shape))
        B_rest = _frame(rest_aim[None], rest_twist[None])[0]
        W[n] = B_obs @ B_rest.T

    # Root: on the floor under the hips, turned to the hips' heading.
    hips_fwd = axis_of("Hips", _Z)
    yaw = np.arctan2(hips_fwd[:, 0], hips_fwd[:, 2])
    q_root = rot.about_y(yaw)
    W["Root"] = rot.to_matrix(q_root)
    skeleton = rest.with_offsets(offsets)

    for n in names:  # a degenerate pose gives a singular frame: name it rather than let scipy fail
        det = np.linalg.det(W[n])
        wrong = np.flatnonzero(~(det > 0.5))
        if len(wrong):
            raise MotionFormatError(f"{(source or {}).get('file', 'capture')}: the {n} joint cannot be solved on frame "
                                    f"{int(wrong[0])} ({len(wrong)} frames in all): its points are collapsed or "
                                    "coincide; fix those frames of the capture")
    q_world = {n: rot.from_matrix(W[n]) for n in names}
    local_q = np.empty((F, len(names), 4))
    local_q[:, 0] = q_root
    for j in range(1, len(names)):
        n, par = names[j], names[parents[j]]
        local_q[:, j] = rot.multiply(rot.conjugate(q_world[par]), q_world[n])
    local_q = rot.make_continuous(local_q, axis=0)
    root_translation = p["Hips"] - np.array([0.0, hips_height, 0.0])
    motion = Motion(skeleton, fps, local_q, root_translation, dict(source or {}))

    # Reconstruction error over observed points (joints, then aux points).
    fk_pos, fk_rot = motion.positions, motion.global_rotations
    per_point = {}
    errs = []
    for n in names:
        if n in observed:
            e = np.linalg.norm(fk_pos[:, ri[n]] - p[n], axis=-1)
            per_point[n] = e
    for k, v in aux.items():
        jn = _AUX_JOINT.get(k)
        if jn is None:
            continue
        j = ri[jn]
        off = np.median(np.einsum("fji,fj->fi", W[jn], v - p[jn]), axis=0)
        recon = fk_pos[:, j] + rot.apply(fk_rot[:, j], off)
        per_point[k] = np.linalg.norm(recon - v, axis=-1)
    errs = np.concatenate(list(per_point.values()))
    # The floor that constant bone lengths impose: how far observed bone
    # lengths stray from their per-take median (observed parent-child pairs).
    jitter = {}
    for j in range(2, len(names)):
        n, par = names[j], names[parents[j]]
        if n in observed and par in observed:
            length = np.linalg.norm(p[n] - p[par], axis=-1)
            jitter[n] = np.abs(length - np.median(length))
    report = {
        "mean_error_m": float(errs.mean()),
        "p99_error_m": float(np.percentile(errs, 99)),
        "max_error_m": float(errs.max()),
        "per_point_mean_m": {k: round(float(v.mean()), 5) for k, v in per_point.items()},
        "points": len(per_point),
        "sides_swapped": bool(swapped),
        "bone_length_jitter_mean_m": float(np.mean(np.concatenate(list(jitter.values())))) if jitter else 0.0,
        "bone_length_jitter_p99_m": float(max(np.percentile(v, 99) for v in jitter.values())) if jitter else 0.0,
        "floor_m": floor,
        "floor_drift_m": floor_report["floor_drift_m"],
    }
    return motion, report
