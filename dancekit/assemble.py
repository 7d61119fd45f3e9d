"""Result synthesis (paper 5.3.3): warp, concatenate and blend chosen segments.

Each chosen library segment is time-warped linearly onto its music segment,
re-anchored so that it starts where the previous one ended (root position on
the floor and heading are continuous), and its joint rotations are blended
into the previous segment's end pose by a decaying offset (an
inertialization-style blend) over ``blend_seconds``.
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

    rotations : (N, J, 4) all takes' local rotations, concatenated
    root_translation : (N, 3) metres
    take_frame_start : (T + 1,) frame offsets of each take
    segment_take : (S,), segment_frames : (S, 2) frames within the take
    fps : float
    """

    rotations: np.ndarray
    root_translation: np.ndarray
    take_frame_start: np.ndarray
    segment_take: np.ndarray
    segment_frames: np.ndarray
    fps: float

    @classmethod
    def from_pack(cls, pack) -> "Library":
        L = pack.library
        return cls(L["rotations"].astype(np.float64), L["root_translation"].astype(np.float64),
                   L["take_frame_start"], L["segment_take"], L["segment_frames"], float(pack.manifest["fps"]))

    def sample(self, segment: int, u: np.ndarray):
        """Rotations ``(T, J, 4)`` and root ``(T, 3)`` at fractions ``u (T,)`` in [0, 1] of a segment."""
        t = self.segment_take[segment]
        a, b = self.take_frame_start[t], self.take_frame_start[t + 1]
        f0, f1 = self.segment_frames[segment]
        f = np.clip(f0 + u * (f1 - f0), 0, b - a - 1)
        i0 = np.floor(f).astype(int)
        i1 = np.minimum(i0 + 1, b - a - 1)
        w = (f - i0)[:, None]
        q = rot.slerp(self.rotations[a + i0], self.rotations[a + i1], w)
        r = self.root_translation[a + i0] * (1 - w) + self.root_translation[a + i1] * w
        return q, r


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)  # 1 at the seam, 0 after the blend


def assemble(library: Library, skeleton: Skeleton, path: np.ndarray, bounds_seconds: np.ndarray,
             fps: float = 30.0, blend_seconds: float = 0.25) -> tuple[Motion, dict]:
    """One smooth motion from the chosen segments.

    Parameters
    ----------
    path : (n,) library segment index for each music segment
    bounds_seconds : (n, 2) start and end of each music segment (seconds)
    fps : output frames per second
    blend_seconds : length of the rotation blend after each seam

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
    seam_frames = []
    blend_frames = max(1, int(round(blend_seconds * fps)))
    for j, s in enumerate(path):
        frames = np.flatnonzero(seg_of_frame == j)
        if len(frames) == 0:
            continue
        a, b = bounds_seconds[j]
        u = (times[frames] - a) / max(b - a, 1e-9)
        # Sample the segment at its start and end too, to anchor and hand over.
        q, r = library.sample(int(s), np.concatenate([[0.0], u, [1.0]]))
        q_start, q_end = q[0], q[-1]
        r_start, r_end = r[0], r[-1]
        q, r = q[1:-1], r[1:-1]
        yaw_start = float(rot.yaw_of(q_start[0]))
        if prev_end_q is None:
            turn = 0.0
            shift_floor = np.array([r_start[0], 0.0, r_start[2]])
            anchor = np.zeros(3)
        else:
            turn = prev_end_yaw - yaw_start
            shift_floor = np.array([r_start[0], 0.0, r_start[2]])
            anchor = prev_end_root
        Ry = rot.about_y(turn)
        rel = r - shift_floor
        new_r = anchor + rot.apply(Ry, rel)
        new_r[:, 1] = r[:, 1]
        new_q = q.copy()
        new_q[:, 0] = rot.multiply(Ry, q[:, 0])
        delta, dy = None, 0.0
        if prev_end_q is not None:
            # Decaying offset from this segment's start pose to the previous end pose.
            start_pose = q_start.copy()
            start_pose[0] = rot.multiply(Ry, q_start[0])
            delta = rot.multiply(prev_end_q, rot.conjugate(start_pose))
            delta = np.where(delta[..., 3:4] < 0, -delta, delta)
            k = np.arange(len(frames)) / blend_frames
            wgt = _smoothstep(k)
            active = wgt > 0
            dy = prev_end_y - r_start[1]
            if np.any(active):
                d = rot.slerp(np.broadcast_to(rot.IDENTITY, (active.sum(), J, 4)),
                              np.broadcast_to(delta, (active.sum(), J, 4)), wgt[active][:, None])
                new_q[active] = rot.multiply(d, new_q[active])
                new_r[active, 1] += dy * wgt[active]
            seam_frames.append(int(frames[0]))
        out_q[frames] = new_q
        out_r[frames] = new_r
        end_floor = anchor + rot.apply(Ry, r_end - shift_floor)
        prev_end_root = np.array([end_floor[0], 0.0, end_floor[2]])
        # Hand over the pose the output reaches at this segment's end: a segment
        # shorter than the blend still carries part of its offset there.
        prev_end_q = q_end.copy()
        prev_end_q[0] = rot.multiply(Ry, q_end[0])
        prev_end_y = r_end[1]
        if delta is not None:
            w_end = float(_smoothstep((b - a) * fps / blend_frames))
            if w_end > 0:
                d_end = rot.slerp(np.broadcast_to(rot.IDENTITY, (J, 4)), delta, np.full(J, w_end))
                prev_end_q = rot.multiply(d_end, prev_end_q)
                prev_end_y = prev_end_y + dy * w_end
        prev_end_yaw = float(rot.yaw_of(prev_end_q[0]))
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
