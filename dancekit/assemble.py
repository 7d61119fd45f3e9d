"""Result synthesis (paper 5.3.3): warp, concatenate and blend chosen segments.

Each chosen library segment is time-warped linearly onto its music segment and
re-anchored so that it starts where the previous one ended (root position on
the floor and heading are continuous). The jump left at the seam, in every
joint rotation, the hip height and the root's floor velocity, is removed by
inertialization (Bollo, GDC 2018): an offset that starts at the jump, with
the difference of the two motions' velocities as its own velocity, and decays
to zero along a quintic over ``blend_seconds`` (value, velocity and
acceleration zero at the end; cut shorter per component where the velocity
already heads to zero fast, so it does not overshoot). Position and velocity
are so continuous across a seam.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import rotations as rot
from .motion import Motion
from .skeleton import Skeleton


@dataclass
class Library:
    """The motion library of a pack, as arrays.

    rotations : (N, J, 4) all takes' local rotations, concatenated (as stored: a
        pack's float32; :meth:`sample` computes in float64)
    root_translation : (N, 3) metres
    take_frame_start : (T + 1,) frame offsets of each take
    segment_take : (S,), segment_frames : (S, 2) frames within the take
    fps : float
    foot_contacts : (N, 2) bool per frame (left, right foot planted), or None
    """

    rotations: np.ndarray
    root_translation: np.ndarray
    take_frame_start: np.ndarray
    segment_take: np.ndarray
    segment_frames: np.ndarray
    fps: float
    foot_contacts: np.ndarray | None = None

    @classmethod
    def from_pack(cls, pack) -> "Library":
        L = pack.library
        fc = L.foot_contacts.astype(bool) if L.foot_contacts is not None else None
        # kept as stored: a float64 copy of a 20,000-segment library is ~0.5 GB and 0.3 s
        return cls(L.rotations, L.root_translation, L.take_frame_start, L.segment_take, L.segment_frames, float(pack.manifest["fps"]), fc)

    def frame_index(self, segment: int, u: np.ndarray) -> np.ndarray:
        """Nearest library frame ``(T,)`` (global row) at fractions ``u`` of a segment."""
        t = self.segment_take[segment]
        a, b = self.take_frame_start[t], self.take_frame_start[t + 1]
        f0, f1 = self.segment_frames[segment]
        return a + np.clip(np.rint(f0 + u * (f1 - f0)).astype(int), 0, b - a - 1)

    def sample(self, segment: int, u: np.ndarray):
        """Rotations ``(T, J, 4)`` and root ``(T, 3)`` at fractions ``u (T,)`` in [0, 1] of a segment."""
        t = self.segment_take[segment]
        a, b = self.take_frame_start[t], self.take_frame_start[t + 1]
        f0, f1 = self.segment_frames[segment]
        f = np.clip(f0 + u * (f1 - f0), 0, b - a - 1)
        i0 = np.floor(f).astype(int)
        i1 = np.minimum(i0 + 1, b - a - 1)
        w = (f - i0)[:, None]
        q0, q1 = (np.asarray(self.rotations[a + i], dtype=np.float64) for i in (i0, i1))
        r0, r1 = (np.asarray(self.root_translation[a + i], dtype=np.float64) for i in (i0, i1))
        q = rot.slerp(q0, q1, w)
        r = r0 * (1 - w) + r1 * w
        return q, r


def assembled_contacts(library: Library, path: np.ndarray, bounds_seconds: np.ndarray, fps: float,
                       n_frames: int) -> np.ndarray | None:
    """``(n_frames, 2)`` foot contacts of an assembled motion: each output frame
    takes the label of the library frame it was sampled from (as
    :func:`assemble` samples). None when the library has no contact labels."""
    if library.foot_contacts is None:
        return None
    times = bounds_seconds[0, 0] + np.arange(n_frames) / fps
    seg = np.clip(np.searchsorted(bounds_seconds[:, 1], times, side="right"), 0, len(path) - 1)
    out = np.zeros((n_frames, 2), dtype=bool)
    for j, s in enumerate(path):
        f = np.flatnonzero(seg == j)
        if len(f):
            a, b = bounds_seconds[j]
            out[f] = library.foot_contacts[library.frame_index(int(s), (times[f] - a) / max(b - a, 1e-9))]
    return out


def decaying_offset(x0: np.ndarray, v0: np.ndarray, tau: np.ndarray, duration: float) -> np.ndarray:
    """Inertialization offset ``(F, K)`` at times ``tau (F,)`` seconds after a seam.

    Per component ``k``: the quintic with value ``x0[k]``, velocity ``v0[k]`` (per
    second) and acceleration ``(-8 v0 t1 - 20 x0) / t1^2`` at ``tau = 0`` and value,
    velocity and acceleration 0 at ``t1`` (0 after). ``t1 = duration``, or
    ``-5 x0 / v0`` when shorter (the velocity heads to zero so fast that the
    quintic would overshoot), never under 1e-3 s.
    """
    x0 = np.asarray(x0, dtype=float).ravel()
    v0 = np.asarray(v0, dtype=float).ravel()
    sign = np.where(x0 < 0, -1.0, 1.0)
    x, v = x0 * sign, v0 * sign
    toward = (x > 0) & (v < 0)
    t1 = np.full_like(x, float(duration))
    t1[toward] = np.clip(-5.0 * x[toward] / v[toward], 1e-3, duration)
    a = (-8.0 * v * t1 - 20.0 * x) / t1 ** 2
    A = -(a * t1 ** 2 + 6.0 * v * t1 + 12.0 * x) / (2.0 * t1 ** 5)
    B = (3.0 * a * t1 ** 2 + 16.0 * v * t1 + 30.0 * x) / (2.0 * t1 ** 4)
    C = -(3.0 * a * t1 ** 2 + 12.0 * v * t1 + 20.0 * x) / (2.0 * t1 ** 3)
    t = np.minimum(np.asarray(tau, dtype=float)[:, None], t1)
    val = ((((A * t + B) * t + C) * t + 0.5 * a) * t + v) * t + x
    return val * sign


def _end_velocities(q3: np.ndarray, r3: np.ndarray, h: float):
    """Angular ``(J, 3)`` rad/s and root ``(3,)`` m/s velocity at the first of three poses.

    ``q3 (3, J, 4)``, ``r3 (3, 3)`` at times ``0, h, 2h`` (``h`` may be negative: the
    velocity at the last of three earlier poses, given newest first). Second-order
    one-sided differences of the rotation vectors relative to the first pose, so a
    motion sampled across a seam gives the same velocity from either side to O(h^2).
    """
    base = rot.conjugate(q3[0])
    d1 = rot.to_rotvec(rot.multiply(q3[1], base))
    d2 = rot.to_rotvec(rot.multiply(q3[2], base))
    w = (4.0 * d1 - d2) / (2.0 * h)
    v = (4.0 * (r3[1] - r3[0]) - (r3[2] - r3[0])) / (2.0 * h)
    return w, v


def assemble(library: Library, skeleton: Skeleton, path: np.ndarray, bounds_seconds: np.ndarray,
             fps: float = 30.0, blend_seconds: float = 0.5) -> tuple[Motion, dict]:
    """One smooth motion from the chosen segments.

    Parameters
    ----------
    path : (n,) library segment index for each music segment
    bounds_seconds : (n, 2) start and end of each music segment (seconds)
    fps : output frames per second
    blend_seconds : seconds over which each seam's jump (rotations, hip height, velocities) decays

    Returns
    -------
    motion : Motion starting at time ``bounds_seconds[0, 0]`` (frame 0)
    report : dict with ``seam_frames`` and seam vs inside-segment joint speed
        and acceleration maxima (m/s, m/s^2)
    """
    t0 = bounds_seconds[0, 0]
    total = bounds_seconds[-1, 1] - t0
    n_frames = int(np.floor(total * fps)) + 1
    times = t0 + np.arange(n_frames) / fps
    seg_of_frame = np.clip(np.searchsorted(bounds_seconds[:, 1], times, side="right"), 0, len(path) - 1)
    J = library.rotations.shape[1]
    out_q = np.empty((n_frames, J, 4))
    out_r = np.empty((n_frames, 3))
    prev_end_q = None
    prev_end_root = np.array([0.0, 0.0, 0.0])
    prev_end_yaw = 0.0
    prev_end_y = None
    prev_end_w = prev_end_v = None
    prev_seg = None
    seam_frames = []
    dt = 1.0 / fps
    for j, s in enumerate(path):
        frames = np.flatnonzero(seg_of_frame == j)
        if len(frames) == 0:
            continue
        a, b = bounds_seconds[j]
        length = max(b - a, 1e-9)
        u = (times[frames] - a) / length
        h = min(dt / length, 0.5)  # one output frame, as a fraction of the segment
        # The segment's frames, plus three poses at each end for the hand-over velocities.
        ends = np.array([0.0, h, 2 * h, 1.0, 1.0 - h, 1.0 - 2 * h])
        q, r = library.sample(int(s), np.concatenate([ends, u]))
        yaw_start = float(rot.yaw_of(q[0, 0]))
        turn = 0.0 if prev_end_q is None else prev_end_yaw - yaw_start
        shift_floor = np.array([r[0, 0], 0.0, r[0, 2]])
        anchor = np.zeros(3) if prev_end_q is None else prev_end_root
        Ry = rot.about_y(turn)
        # Turn and shift the whole segment onto the anchor.
        new_r = anchor + rot.apply(Ry, r - shift_floor)
        new_r[:, 1] = r[:, 1]
        new_q = q.copy()
        new_q[:, 0] = rot.multiply(Ry, q[:, 0])
        start_q, start_r, end_q, end_r = new_q[0], new_r[0], new_q[3], new_r[3]
        w_in, v_in = _end_velocities(new_q[0:3], new_r[0:3], h * length)
        w_end, v_end = _end_velocities(new_q[3:6], new_r[3:6], -h * length)
        new_q, new_r = new_q[6:], new_r[6:]
        offset = None
        if prev_end_q is not None:
            seam_frames.append(int(frames[0]))
            natural = (prev_seg is not None
                       and library.segment_take[prev_seg[0]] == library.segment_take[s]
                       and abs(library.segment_frames[prev_seg[0], 1] - library.segment_frames[s, 0]) < 1e-6
                       and abs(prev_seg[1] / length - 1.0) < 0.01)
            if not natural:  # a natural successor at the same speed continues as it is
                # The jump at the seam: in each rotation, the hip height and the velocities.
                x_rot = rot.to_rotvec(rot.multiply(prev_end_q, rot.conjugate(start_q)))  # (J, 3)
                x0 = np.concatenate([x_rot.ravel(), [0.0, prev_end_y - start_r[1], 0.0]])
                v0 = np.concatenate([(prev_end_w - w_in).ravel(), prev_end_v - v_in])

                def offset(t):
                    o = decaying_offset(x0, v0, np.atleast_1d(np.asarray(t, dtype=float)), blend_seconds)
                    return o[:, :3 * J].reshape(-1, J, 3), o[:, 3 * J:]

                o_rot, o_root = offset(times[frames] - a)
                new_q = rot.multiply(rot.from_rotvec(o_rot), new_q)
                new_r = new_r + o_root
        out_q[frames] = new_q
        out_r[frames] = new_r
        # Hand over the pose and velocity the output reaches at this segment's end: a
        # segment shorter than the blend still carries part of its offset there.
        if offset is not None:
            eps = min(1e-3, 0.5 * length)
            (e_rot, e_rot0), (e_root, e_root0) = offset([length, length - eps])
            end_q = rot.multiply(rot.from_rotvec(e_rot), end_q)
            end_r = end_r + e_root
            w_end = w_end + (e_rot - e_rot0) / eps
            v_end = v_end + (e_root - e_root0) / eps
        prev_end_q, prev_end_w, prev_end_v = end_q, w_end, v_end
        prev_end_root = np.array([end_r[0], 0.0, end_r[2]])
        prev_end_y = end_r[1]
        prev_end_yaw = float(rot.yaw_of(prev_end_q[0]))
        prev_seg = (int(s), length)
    motion = Motion(skeleton, fps, rot.make_continuous(out_q), out_r, {"synthesised": True})
    return motion, seam_report(motion, np.array(seam_frames, dtype=int))


def seam_report(motion: Motion, seam_frames: np.ndarray, radius: int = 2) -> dict:
    """Largest joint speed (m/s) and acceleration (m/s^2) at seams vs inside segments."""
    pos = motion.positions[:, 1:]  # without Root
    fps = motion.fps
    if len(pos) < 3:
        return {"seams": int(len(seam_frames))}
    vel = np.linalg.norm(np.diff(pos, axis=0), axis=-1) * fps  # (F-1, J)
    acc = np.linalg.norm(np.diff(pos, 2, axis=0), axis=-1) * fps * fps  # (F-2, J)
    near = np.zeros(len(pos), dtype=bool)
    for f in seam_frames:
        near[max(0, f - radius):f + radius + 1] = True
    v_seam = vel[near[1:]].max() if near[1:].any() else 0.0
    a_seam = acc[near[1:-1]].max() if near[1:-1].any() else 0.0
    v_in = vel[~near[1:]].max() if (~near[1:]).any() else 0.0
    a_in = acc[~near[1:-1]].max() if (~near[1:-1]).any() else 0.0
    return {
        "seams": int(len(seam_frames)),
        "seam_max_speed_mps": round(float(v_seam), 3), "inside_max_speed_mps": round(float(v_in), 3),
        "seam_max_accel_mps2": round(float(a_seam), 2), "inside_max_accel_mps2": round(float(a_in), 2),
        "seam_accel_p99_mps2": round(float(np.percentile(acc[near[1:-1]], 99)), 2) if near[1:-1].any() else 0.0,
        "inside_accel_p99_mps2": round(float(np.percentile(acc[~near[1:-1]], 99)), 2) if (~near[1:-1]).any() else 0.0,
    }
