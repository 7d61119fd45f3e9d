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
        pack's float32; :meth:`sample_many` computes in float64)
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
        return cls.from_arrays(pack.library, float(pack.manifest["fps"]))

    @classmethod
    def from_arrays(cls, L, fps: float) -> "Library":
        """From a pack's :class:`dancekit.pack_arrays.LibraryArrays` ``L`` at ``fps``."""
        fc = L.foot_contacts.astype(bool) if L.foot_contacts is not None else None
        # kept as stored: a float64 copy of a 20,000-segment library is ~0.5 GB and 0.3 s
        return cls(L.rotations, L.root_translation, L.take_frame_start, L.segment_take, L.segment_frames, fps, fc)

    def frame_index(self, segment: int, u: np.ndarray) -> np.ndarray:
        """Nearest library frame ``(T,)`` (global row) at fractions ``u`` of a segment."""
        t = self.segment_take[segment]
        a, b = self.take_frame_start[t], self.take_frame_start[t + 1]
        f0, f1 = self.segment_frames[segment]
        return a + np.clip(np.rint(f0 + u * (f1 - f0)).astype(int), 0, b - a - 1)

    def sample_many(self, segments: np.ndarray, u: np.ndarray):
        """Rotations ``(M, J, 4)`` and root ``(M, 3)``, float64: sample ``k`` at fraction
        ``u[k]`` in [0, 1] of segment ``segments[k]`` (``(M,)`` each), interpolated
        between the two nearest frames of its take (slerp, linear)."""
        seg = np.asarray(segments, dtype=np.int64)
        t = self.segment_take[seg]
        a, b = self.take_frame_start[t], self.take_frame_start[t + 1]
        f0, f1 = self.segment_frames[seg, 0], self.segment_frames[seg, 1]
        last = b - a - 1
        f = np.clip(f0 + u * (f1 - f0), 0, last)
        i0 = np.floor(f).astype(np.int64)
        i1 = np.minimum(i0 + 1, last)
        w = f - i0
        q0, q1 = (np.asarray(self.rotations[a + i], dtype=np.float64) for i in (i0, i1))
        r0, r1 = (np.asarray(self.root_translation[a + i], dtype=np.float64) for i in (i0, i1))
        q = rot.slerp(q0, q1, w[:, None])
        r = r0 * (1 - w[:, None]) + r1 * w[:, None]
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


#: Output frames :func:`assemble` samples and blends at a time (bounds its temporaries: ~40 MB).
FRAME_BLOCK = 4096
#: Offsets (radians, metres) at or below this are rounding, not a jump (:func:`decaying_offset`).
NEGLIGIBLE_OFFSET = 1e-9


def decaying_offset(x0: np.ndarray, v0: np.ndarray, tau: np.ndarray, duration: float) -> np.ndarray:
    """Inertialization offset ``(F, K)`` at times ``tau (F,)`` seconds after a seam.

    Per component ``k``: the quintic with value ``x0[k]``, velocity ``v0[k]`` (per
    second) and acceleration ``(-8 v0 t1 - 20 x0) / t1^2`` at ``tau = 0`` and value,
    velocity and acceleration 0 at ``t1`` (0 after). ``t1 = duration``, or
    ``-5 x0 / v0`` when shorter (the velocity heads to zero so fast that the
    quintic would overshoot), never under 1e-3 s; ``duration`` where ``|x0[k]|`` is
    at most :data:`NEGLIGIBLE_OFFSET`.

    ``x0`` and ``v0`` are ``(K,)`` (one seam), or ``(F, K)``: each time its own seam.
    """
    x0 = np.asarray(x0, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    if x0.ndim < 2:
        x0, v0 = x0.ravel(), v0.ravel()
    neg = x0 < 0
    x, v = np.abs(x0), np.where(neg, -v0, v0)  # the offset made positive
    # an offset of rounding size (a heading the anchoring matched) has no side to head
    # towards: its velocity is blended over the whole duration, whatever its sign
    toward = (x > NEGLIGIBLE_OFFSET) & (v < 0)
    d = float(duration)
    t1 = np.where(toward, np.minimum(np.maximum(-5.0 * x / np.where(toward, v, -1.0), 1e-3), d), d)
    a = (-8.0 * v * t1 - 20.0 * x) / t1 ** 2
    A = -(a * t1 ** 2 + 6.0 * v * t1 + 12.0 * x) / (2.0 * t1 ** 5)
    B = (3.0 * a * t1 ** 2 + 16.0 * v * t1 + 30.0 * x) / (2.0 * t1 ** 4)
    C = -(3.0 * a * t1 ** 2 + 12.0 * v * t1 + 20.0 * x) / (2.0 * t1 ** 3)
    t = np.minimum(np.asarray(tau, dtype=float)[:, None], t1)
    val = ((((A * t + B) * t + C) * t + 0.5 * a) * t + v) * t + x
    return np.where(neg, -val, val)


def _end_velocities(q3: np.ndarray, r3: np.ndarray, h):
    """Angular ``(..., J, 3)`` rad/s and root ``(..., 3)`` m/s velocity at the first of three poses.

    ``q3 (..., 3, J, 4)``, ``r3 (..., 3, 3)`` at times ``0, h, 2h`` (``h``, seconds, a
    number or ``(...)``, may be negative: the velocity at the last of three earlier
    poses, given newest first). Second-order one-sided differences of the rotation
    vectors relative to the first pose, so a motion sampled across a seam gives the
    same velocity from either side to O(h^2).
    """
    h = np.asarray(h, dtype=float)
    base = rot.conjugate(q3[..., 0, :, :])
    d1 = rot.to_rotvec(rot.multiply(q3[..., 1, :, :], base))
    d2 = rot.to_rotvec(rot.multiply(q3[..., 2, :, :], base))
    w = (4.0 * d1 - d2) / (2.0 * h[..., None, None])
    v = (4.0 * (r3[..., 1, :] - r3[..., 0, :]) - (r3[..., 2, :] - r3[..., 0, :])) / (2.0 * h[..., None])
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

    Every segment's end poses are sampled and its end velocities taken in one
    batch; only the hand-over from one segment to the next (where it starts,
    its heading, the seam's jump and what is left of it at the segment's end)
    runs segment by segment, on the end poses alone; the frames are then
    sampled, turned, shifted and blended :data:`FRAME_BLOCK` frames at a time.
    """
    path = np.asarray(path, dtype=np.int64)
    t0 = bounds_seconds[0, 0]
    total = bounds_seconds[-1, 1] - t0
    n_frames = int(np.floor(total * fps)) + 1
    times = t0 + np.arange(n_frames) / fps
    seg_of_frame = np.clip(np.searchsorted(bounds_seconds[:, 1], times, side="right"), 0, len(path) - 1)
    J = library.rotations.shape[1]
    dt = 1.0 / fps
    # the segments that own frames, in order (seg_of_frame never decreases)
    lo = np.searchsorted(seg_of_frame, np.arange(len(path)), side="left")
    hi = np.searchsorted(seg_of_frame, np.arange(len(path)), side="right")
    used = np.flatnonzero(hi > lo)
    a_s, b_s = bounds_seconds[used, 0], bounds_seconds[used, 1]
    length = np.maximum(b_s - a_s, 1e-9)
    h = np.minimum(dt / length, 0.5)  # one output frame, as a fraction of the segment
    # Three poses at each end of every segment, for the hand-over velocities.
    ends = np.stack([np.zeros_like(h), h, 2 * h, np.ones_like(h), 1.0 - h, 1.0 - 2 * h], axis=1)  # (m, 6)
    eq, er = library.sample_many(np.repeat(path[used], 6), ends.ravel())
    eq, er = eq.reshape(len(used), 6, J, 4), er.reshape(len(used), 6, 3)
    w_in_all, v_in_all = _end_velocities(eq[:, 0:3], er[:, 0:3], h * length)      # un-turned
    w_end_all, v_end_all = _end_velocities(eq[:, 3:6], er[:, 3:6], -h * length)
    yaw_start = rot.yaw_of(eq[:, 0, 0])
    seg_take, seg_frames = library.segment_take, library.segment_frames

    turn = np.zeros(len(used))
    anchor = np.zeros((len(used), 3))
    blend_x0 = np.zeros((len(used), 3 * J + 3))
    blend_v0 = np.zeros((len(used), 3 * J + 3))
    blended = np.zeros(len(used), dtype=bool)
    seam_frames = []
    prev = None  # (end pose (J, 4), floor root (3,), hip height, heading, w (J, 3), v (3,), segment, length)
    for k, j in enumerate(used):
        s = int(path[j])
        L = float(length[k])
        if prev is not None:
            end_q0, end_root, end_y, end_yaw, end_w, end_v, prev_s, prev_len = prev
            turn[k] = end_yaw - yaw_start[k]
            anchor[k] = end_root
        Ry = rot.about_y(turn[k])
        # this segment's end poses turned and shifted onto its anchor (only the root turns)
        start_q, end_q = eq[k, 0].copy(), eq[k, 3].copy()
        start_q[0], end_q[0] = rot.multiply(Ry, eq[k, [0, 3], 0])
        ev = rot.apply(Ry, np.stack([w_in_all[k, 0], v_in_all[k], w_end_all[k, 0], v_end_all[k]]))
        w_in, w_end = w_in_all[k].copy(), w_end_all[k].copy()
        w_in[0], v_in, w_end[0], v_end = ev
        end_r = anchor[k] + rot.apply(Ry, er[k, 3] - np.array([er[k, 0, 0], 0.0, er[k, 0, 2]]))
        end_r[1] = er[k, 3, 1]
        if prev is not None:
            seam_frames.append(int(lo[j]))
            natural = (seg_take[prev_s] == seg_take[s] and abs(seg_frames[prev_s, 1] - seg_frames[s, 0]) < 1e-6
                       and abs(prev_len / L - 1.0) < 0.01)
            if not natural:  # a natural successor at the same speed continues as it is
                # The jump at the seam: in each rotation, the hip height and the velocities.
                x_rot = rot.to_rotvec(rot.multiply(end_q0, rot.conjugate(start_q)))  # (J, 3)
                blend_x0[k] = np.concatenate([x_rot.ravel(), [0.0, end_y - er[k, 0, 1], 0.0]])
                blend_v0[k] = np.concatenate([(end_w - w_in).ravel(), end_v - v_in])
                blended[k] = True
                # Hand over the pose and velocity the output reaches at this segment's end: a
                # segment shorter than the blend still carries part of its offset there.
                eps = min(1e-3, 0.5 * L)
                o = decaying_offset(blend_x0[k], blend_v0[k], np.array([L, L - eps]), blend_seconds)
                e_rot, e_root = o[:, :3 * J].reshape(2, J, 3), o[:, 3 * J:]
                end_q = rot.multiply(rot.from_rotvec(e_rot[0]), end_q)
                end_r = end_r + e_root[0]
                w_end = w_end + (e_rot[0] - e_rot[1]) / eps
                v_end = v_end + (e_root[0] - e_root[1]) / eps
        prev = (end_q, np.array([end_r[0], 0.0, end_r[2]]), float(end_r[1]), float(rot.yaw_of(end_q[0])),
                w_end, v_end, s, L)

    # The frames, a block at a time (bounded memory): sampled, turned and shifted onto their
    # anchors, then blended.
    out_q = np.empty((n_frames, J, 4))
    out_r = np.empty((n_frames, 3))
    for lo_f in range(0, n_frames, FRAME_BLOCK):
        fr = slice(lo_f, min(n_frames, lo_f + FRAME_BLOCK))
        k_of_frame = np.searchsorted(used, seg_of_frame[fr])   # every frame's segment owns frames
        u = (times[fr] - a_s[k_of_frame]) / length[k_of_frame]
        q, r = library.sample_many(path[used[k_of_frame]], u)
        Ry = rot.about_y(turn[k_of_frame])
        shift = np.stack([er[k_of_frame, 0, 0], np.zeros(len(u)), er[k_of_frame, 0, 2]], axis=1)
        rr = anchor[k_of_frame] + rot.apply(Ry, r - shift)
        rr[:, 1] = r[:, 1]
        q[:, 0] = rot.multiply(Ry, q[:, 0])
        f = np.flatnonzero(blended[k_of_frame])
        if len(f):
            kf = k_of_frame[f]
            o = decaying_offset(blend_x0[kf], blend_v0[kf], times[fr][f] - a_s[kf], blend_seconds)
            q[f] = rot.multiply(rot.from_rotvec(o[:, :3 * J].reshape(-1, J, 3)), q[f])
            rr[f] += o[:, 3 * J:]
        out_q[fr], out_r[fr] = q, rr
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
