"""Feet on the floor: a level floor, foot contacts, foot locking and the figures that see them.

* :func:`floor_profile` / :func:`level_heights`: the capture's floor drifts
  slowly (DANCE_W_1's lowest joint rises 40 cm over the take); the floor under
  each frame is the low envelope of the lowest foot point (a rolling low
  percentile, smoothed), and it is removed so planted feet stand on y = 0.
* :func:`foot_contacts`: per foot, per frame, from the lowest foot point's
  height and the foot's floor speed, with hysteresis.
* :func:`lock_feet`: in an assembled dance, a foot in contact is pinned on the
  floor and the leg solved by two-bone IK (the knee's bending plane kept),
  blended in and out; the root drops where a leg cannot reach.
* :func:`foot_figures`: float height, both-feet-up and contact shares,
  skating (contact frames whose foot slides), slide per contact, penetration.

Positions are metres, y up; joint names are the canonical rig's.
"""
from __future__ import annotations

import numpy as np

from . import rotations as rot

#: Per side: (upper leg, lower leg, foot = ankle, toes).
LEGS = (("LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToes"),
        ("RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToes"))
#: Floor estimate: low percentile of the lowest foot point over a rolling window (a foot is
#: planted in a third or more of the frames, so the 10th percentile lies among the planted
#: ones, above their downward jitter) ...
FLOOR_WINDOW_S = 2.0
FLOOR_PERCENTILE = 10.0
#: ... then smoothed over this long (the drift is slow).
FLOOR_SMOOTH_S = 6.0
#: Contact starts below this lowest-foot-point height and floor speed ...
CONTACT_ON_M, CONTACT_ON_MPS = 0.05, 0.15
#: ... and ends above this height or speed (hysteresis).
CONTACT_OFF_M, CONTACT_OFF_MPS = 0.08, 0.35
#: Contacts shorter than this are dropped.
MIN_CONTACT_S = 0.1
#: A contact frame skates when its foot slides faster than this on the floor.
SKATE_MPS = 0.25
#: Two-bone IK: the last this share of a leg's length is reached softly.
SOFT_REACH = 0.04
#: Foot-lock blend in and out, seconds.
LOCK_BLEND_S = 0.25
#: The dance may have a foot planted in this much more of its frames than the library's
#: segments have on average (:func:`standing_limit`). On tang2018 cha-cha (leave one song
#: out; without the limit G 0.146, contact share 0.537, captures 0.479): 0.05 gave G 0.126
#: and 0.433, 0.08 G 0.142 and 0.473, 0.10 G 0.140 and 0.490.
STANDING_SLACK = 0.08


def _rolling_percentile(x: np.ndarray, width: int, q: float) -> np.ndarray:
    from numpy.lib.stride_tricks import sliding_window_view

    half = width // 2
    pad = np.pad(x, (half, width - half - 1), mode="edge")
    return np.percentile(sliding_window_view(pad, width), q, axis=1)


def floor_profile(lowest_m: np.ndarray, fps: float, window_s: float = FLOOR_WINDOW_S,
                  smooth_s: float = FLOOR_SMOOTH_S, q: float = FLOOR_PERCENTILE) -> np.ndarray:
    """Height of the floor under each frame ``(F,)`` metres, from the lowest foot
    point ``lowest_m (F,)``: its ``q``-th percentile over ``window_s``, smoothed
    by a ``smooth_s`` moving average (a dancer has a foot down within any couple
    of seconds; the capture's drift is slower than that)."""
    from .filters import uniform_filter1d

    x = np.asarray(lowest_m, dtype=float)
    if len(x) < 3:
        return np.full(len(x), float(np.min(x)) if len(x) else 0.0)
    w = int(np.clip(round(window_s * fps), 3, len(x)))
    low = _rolling_percentile(x, w, q)
    s = int(np.clip(round(smooth_s * fps), 1, len(x)))
    return uniform_filter1d(low, s)


def level_heights(lowest_m: np.ndarray, fps: float) -> tuple[np.ndarray, dict]:
    """The per-frame floor to subtract and a report: ``floor_m`` (median floor
    height), ``floor_drift_m`` (its range over the take, the drift removed)."""
    floor = floor_profile(lowest_m, fps)
    return floor, {"floor_m": float(np.median(floor)), "floor_drift_m": float(np.ptp(floor))}


def _indices(names, side) -> tuple[int, int, int, int]:
    names = list(names)
    return tuple(names.index(n) for n in LEGS[side])


def lowest_foot_heights(positions: np.ndarray, names) -> np.ndarray:
    """``(F, 2)`` height of each foot's lowest point (ankle or toes), left then right."""
    out = []
    for side in (0, 1):
        _, _, a, t = _indices(names, side)
        out.append(np.minimum(positions[:, a, 1], positions[:, t, 1]))
    return np.stack(out, axis=1)


def foot_floor_speeds(positions: np.ndarray, names, fps: float) -> np.ndarray:
    """``(F, 2)`` floor-plane speed (m/s) of each foot (mean of ankle and toes)."""
    out = []
    for side in (0, 1):
        _, _, a, t = _indices(names, side)
        p = 0.5 * (positions[:, a, :] + positions[:, t, :])[:, [0, 2]]
        v = np.gradient(p, axis=0) * fps if len(p) > 1 else np.zeros_like(p)
        out.append(np.linalg.norm(v, axis=1))
    return np.stack(out, axis=1)


def _hysteresis(on: np.ndarray, off: np.ndarray, min_len: int) -> np.ndarray:
    state = False
    out = np.zeros(len(on), dtype=bool)
    for i in range(len(on)):
        state = (not off[i]) if state else bool(on[i])
        out[i] = state
    # drop short runs
    if min_len > 1:
        for a, b in contact_runs(out):
            if b - a < min_len:
                out[a:b] = False
    return out


def contact_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` frame ranges where ``mask (F,)`` is true."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def foot_contacts(positions: np.ndarray, names, fps: float) -> np.ndarray:
    """``(F, 2)`` bool: each foot on the floor (left, right).

    A contact starts where the foot's lowest point is below
    :data:`CONTACT_ON_M` and it moves slower than :data:`CONTACT_ON_MPS` on
    the floor, and lasts until it rises above :data:`CONTACT_OFF_M` or moves
    faster than :data:`CONTACT_OFF_MPS`; runs under :data:`MIN_CONTACT_S`
    are dropped. Heights are above y = 0 (a levelled floor).
    """
    h = lowest_foot_heights(positions, names)
    v = foot_floor_speeds(positions, names, fps)
    n = max(int(round(MIN_CONTACT_S * fps)), 1)
    return np.stack([_hysteresis((h[:, s] < CONTACT_ON_M) & (v[:, s] < CONTACT_ON_MPS),
                                 (h[:, s] > CONTACT_OFF_M) | (v[:, s] > CONTACT_OFF_MPS), n)
                     for s in (0, 1)], axis=1)


def foot_figures(positions: np.ndarray, names, fps: float, contacts: np.ndarray) -> dict:
    """Feet figures of a motion ``(F, J, 3)`` given its contact labels ``(F, 2)``.

    ``float_m``: median over frames of the lower foot's lowest point;
    ``both_up``: share of frames with both feet's lowest points above 10 cm;
    ``contact_share``: share of frames with a foot in contact;
    ``skating``: share of contact frames whose foot slides faster than
    :data:`SKATE_MPS`; ``slide_m``: mean floor distance a foot travels during
    one contact; ``penetration_m``: mean depth below the floor over frames
    with a foot point below it.
    """
    h = lowest_foot_heights(positions, names)
    v = foot_floor_speeds(positions, names, fps)
    c = np.asarray(contacts, dtype=bool)
    low = h.min(axis=1)
    slides = []
    for s in (0, 1):
        for a, b in contact_runs(c[:, s]):
            slides.append(float(v[a:b, s].sum() / fps))
    below = -np.minimum(low, 0.0)
    return {"float_m": float(np.median(low)), "both_up": float((h.min(axis=1) > 0.10).mean()),
            "contact_share": float(c.any(axis=1).mean()),
            "skating": float((v[c] > SKATE_MPS).mean()) if c.any() else 0.0,
            "slide_m": float(np.mean(slides)) if slides else 0.0,
            "penetration_m": float(below[below > 0].mean()) if (below > 0).any() else 0.0}


def _smooth(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)  # smoothstep: no velocity jump where a pin takes hold


def _blend_weights(n_frames: int, runs, blend: int) -> np.ndarray:
    """``(n_frames,)`` pin weights: 1 on each contact run ``(a, b)`` (frames ``a .. b-1``),
    easing to 0 over ``blend`` frames either side (the largest where ramps meet)."""
    w = np.zeros(n_frames)
    ramp = _smooth(1.0 - np.arange(1, blend + 1) / (blend + 1))  # k = 1 .. blend frames outside a run
    for a, b in runs:
        w[a:b] = 1.0
        before = np.arange(a - 1, max(a - blend, 0) - 1, -1)  # a-1, a-2, ... (k = 1, 2, ...)
        after = np.arange(b, min(b + blend, n_frames))
        w[before] = np.maximum(w[before], ramp[:len(before)])
        w[after] = np.maximum(w[after], ramp[:len(after)])
    return w


def _two_bone(hip, knee, ankle, target, forward):
    """New knee positions ``(F, 3)`` putting the ankle on ``target`` with the
    thigh and shin lengths kept; the knee bends toward ``forward (F, 3)`` (the
    thigh's own forward axis, stable when the leg is straight)."""
    l1 = np.linalg.norm(knee - hip, axis=1)
    l2 = np.linalg.norm(ankle - knee, axis=1)
    d_vec = target - hip
    # soft reach: near full extension the knee angle changes fastest; the last
    # SOFT_REACH of the leg's length is approached exponentially, never reached
    reach = l1 + l2
    soft = SOFT_REACH * reach
    d = np.linalg.norm(d_vec, axis=1)
    knee_in = reach - soft
    d = np.where(d > knee_in, knee_in + soft * (1.0 - np.exp(-(d - knee_in) / soft)), d)
    d = np.clip(d, np.abs(l1 - l2) + 1e-4, reach - 1e-4)
    u = d_vec / np.maximum(np.linalg.norm(d_vec, axis=1, keepdims=True), 1e-9)
    # the knee bends toward the thigh's forward axis: continuous with the thigh's turn,
    # where the knee's own offset from the hip-ankle line can cross zero (a straight leg)
    pole = forward - np.sum(forward * u, axis=1, keepdims=True) * u
    pole = pole / np.maximum(np.linalg.norm(pole, axis=1, keepdims=True), 1e-9)
    cos_a = np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2 * l1 * d), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a ** 2)
    return hip + l1[:, None] * (cos_a[:, None] * u + sin_a[:, None] * pole)


def _solve_legs(motion, targets, weights, foot_turns=None):
    """Both legs of ``motion`` solved by two-bone IK toward ankle ``targets`` (2 x (F, 3)),
    each frame's solution blended in by ``weights`` (2 x (F,), in [0, 1]). Each foot
    keeps its world orientation, turned about +Y by ``foot_turns`` (2 x (F,) radians,
    already weighted) where given."""
    names = motion.skeleton.names
    pos = motion.positions
    glob = motion.global_rotations
    parents = motion.skeleton.parents
    q_local = motion.rotations.copy()
    for side in (0, 1):
        iu, il, ia, _ = _indices(names, side)
        f = np.flatnonzero(weights[side] > 0)
        if len(f) == 0:
            continue
        hip, knee, ankle = pos[f, iu], pos[f, il], pos[f, ia]
        target = targets[side][f]
        fwd = rot.apply(glob[f, iu], np.array([0.0, 0.0, 1.0]))
        new_knee = _two_bone(hip, knee, ankle, target, fwd)
        # thigh: turn (knee - hip) onto (new_knee - hip)
        r1 = rot.from_two_vectors(knee - hip, new_knee - hip)
        g_up = rot.multiply(r1, glob[f, iu])
        # shin: after the thigh's turn, turn the moved ankle direction onto the target
        moved_ankle_dir = rot.apply(r1, ankle - knee)
        r2 = rot.from_two_vectors(moved_ankle_dir, target - new_knee)
        g_low = rot.multiply(r2, rot.multiply(r1, glob[f, il]))
        g_par = glob[f, parents[iu]]
        wf = weights[side][f]
        g_foot = glob[f, ia] if foot_turns is None else rot.multiply(rot.about_y(foot_turns[side][f]), glob[f, ia])
        # the solved leg, blended in by the same smooth weight as the target (continuous
        # at the blend's edges whatever the solver does there)
        for j, q_ik in ((iu, rot.multiply(rot.conjugate(g_par), g_up)),
                        (il, rot.multiply(rot.conjugate(g_up), g_low)),
                        (ia, rot.multiply(rot.conjugate(g_low), g_foot))):
            q_local[f, j] = rot.slerp(q_local[f, j], q_ik, wf)
    return motion.replace(rotations=rot.make_continuous(q_local, axis=0))


def _pins_over_runs(F: int, runs, blend: int, run_pins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(pin (F, d), weight (F,))`` of one foot's contact runs, from each run's pin
    ``run_pins (K, d)`` (any values that interpolate linearly).

    Inside a run its own pin holds alone (weight 1); outside, each run's pin
    fades in before it and out after it over ``blend`` frames (the weights of
    :func:`_blend_weights`). Where two neighbouring runs are closer than two
    blends, the pin moves from the first run's to the next run's along a
    smoothstep across the gap, weighted by the sum of their two blends, so it
    neither drags a planted foot toward the next contact nor jumps at a run's
    edge.
    """
    run_pins = np.asarray(run_pins, dtype=float)  # (K, d), K = 0 too
    pin = np.zeros((F, run_pins.shape[1]))
    weight = np.zeros(F)
    for (a, b), p in zip(runs, run_pins):
        pin[a:b] = p
        weight[a:b] = 1.0
    ends = [0] + [b for _, b in runs]
    starts = [a for a, _ in runs] + [F]
    for k, (g0, g1) in enumerate(zip(ends, starts)):  # gap k: after run k-1, before run k
        if g1 <= g0:
            continue
        i = np.arange(g0, g1)
        before = k - 1 if k > 0 else None
        after = k if k < len(runs) else None
        f_before = _smooth(1.0 - (i - g0 + 1) / (blend + 1)) if before is not None else np.zeros(len(i))
        f_after = _smooth(1.0 - (g1 - i) / (blend + 1)) if after is not None else np.zeros(len(i))
        weight[g0:g1] = np.minimum(f_before + f_after, 1.0)
        if before is not None and after is not None and g1 - g0 <= 2 * blend:
            s = _smooth((i - g0 + 1) / (g1 - g0 + 1))[:, None]
            pin[g0:g1] = (1 - s) * run_pins[before] + s * run_pins[after]
        else:  # each blend on its own (only one is non-zero on any frame)
            if before is not None:
                pin[g0:g1][f_before > 0] = run_pins[before]
            if after is not None:
                pin[g0:g1][f_after > 0] = run_pins[after]
    return pin, weight


def _foot_pins(ankle: np.ndarray, toes: np.ndarray, runs, blend: int):
    """Where one foot's ankle goes while it is planted, and how far the foot turns.

    Parameters
    ----------
    ankle, toes : (F, 3) metres, the foot's two points
    runs : the foot's contact runs ``[(start, stop), ...]`` (frames)
    blend : frames of blend in and out

    Returns
    -------
    pin : (F, 2) the ankle's floor (x, z) target where ``weight > 0``
    weight : (F,) in [0, 1]
    turn : (F,) radians about +Y for the foot, already weighted

    Each run holds the ankle at its mean floor position over the run and the
    foot's heading (ankle-to-toe on the floor) at its mean over the run, so
    the toes do not sweep round a pinned ankle while the body turns.
    (Pinning the toes instead, where the foot stands on its ball, kept them
    stiller but put the ankle on the foot's fast pitch at lift-off: cha-cha
    eval seam acceleration 0.389 -> 0.459.)
    """
    F = len(ankle)
    toe = (toes - ankle)[:, [0, 2]]  # (F, 2) the foot on the floor plane
    heading = np.arctan2(toe[:, 0], toe[:, 1])

    def wrap(x):
        return np.angle(np.exp(1j * np.asarray(x)))

    runs_xzh = []  # per run: the ankle's mean floor place and the foot's mean heading
    for a, b in runs:
        v = toe[a:b].sum(axis=0)  # longer (flatter) feet weigh more in a run's mean heading
        h = float(np.arctan2(v[0], v[1])) if np.linalg.norm(v) > 1e-9 else float(heading[(a + b - 1) // 2])
        if runs_xzh:  # on the branch nearest the previous run's, so the heading between them turns the short way
            h = runs_xzh[-1][2] + float(wrap(h - runs_xzh[-1][2]))
        x, z = ankle[a:b][:, [0, 2]].mean(axis=0)
        runs_xzh.append((x, z, h))
    held, w = _pins_over_runs(F, runs, blend, np.array(runs_xzh, dtype=float).reshape(-1, 3))
    # the short way round; where the foot's own heading passes opposite the held one inside a
    # blend the turn changes side (as any shortest-way blend of two angles): the weight is
    # small there, and continuing the turn instead spun the foot through a whole circle
    turn = w * wrap(held[:, 2] - heading)
    pin = held[:, :2]
    return pin, w, turn


def lock_feet(motion, contacts: np.ndarray, blend_s: float = LOCK_BLEND_S):
    """Pin each foot in contact on the floor and solve its leg by two-bone IK.

    For every contact run of a foot, the ankle is held at its mean floor
    position over the run, at the height that puts the foot's lowest point on
    y = 0 (so heel and toe roll are kept), and the foot's heading (the
    ankle-to-toe direction on the floor) at its mean over the run, so the toes
    do not sweep round a pinned ankle while the body turns; both are blended
    in and out over ``blend_s`` (:func:`_pins_over_runs`). The thigh and shin
    keep their lengths and the knee its bending plane; the foot keeps its
    world tilt (pitch and roll). Where a leg cannot
    reach its target the root is lowered (smoothly) by the shortfall; a foot
    then below the floor is lifted onto it the same way.

    Parameters
    ----------
    motion : :class:`dancekit.motion.Motion`
    contacts : (F, 2) bool, left and right foot

    Returns
    -------
    motion : the locked Motion
    report : dict ``pinned_frames`` (per foot), ``root_drop_max_m``
    """
    from .filters import gaussian_filter1d, maximum_filter1d

    names = motion.skeleton.names
    F = motion.n_frames
    c = np.asarray(contacts, dtype=bool)
    if c.shape != (F, 2):
        raise ValueError(f"contacts must be ({F}, 2), got {c.shape}")
    blend = max(int(round(blend_s * motion.fps)), 1)
    pos = motion.positions
    root = motion.root_translation.copy()
    low = lowest_foot_heights(pos, names)
    targets, weights, turns = [], [], []
    for side in (0, 1):
        _, _, ia, it = _indices(names, side)
        pin, w, turn = _foot_pins(pos[:, ia], pos[:, it], contact_runs(c[:, side]), blend)
        turns.append(turn)
        tgt = pos[:, ia, :].copy()
        tgt[:, 0] = (1 - w) * tgt[:, 0] + w * pin[:, 0]
        tgt[:, 2] = (1 - w) * tgt[:, 2] + w * pin[:, 1]
        tgt[:, 1] -= low[:, side] * w  # lowest point onto the floor where pinned
        targets.append(tgt)
        weights.append(w)
    # root drop where a leg cannot reach its target
    drop = np.zeros(F)
    for side in (0, 1):
        iu, il, ia, _ = _indices(names, side)
        reach = np.linalg.norm(pos[:, il] - pos[:, iu], axis=1) + np.linalg.norm(pos[:, ia] - pos[:, il], axis=1)
        dist = np.linalg.norm(targets[side] - pos[:, iu], axis=1)
        drop = np.maximum(drop, np.maximum(dist - 0.995 * reach, 0.0) * (weights[side] > 0))
    if drop.any():
        # widened then smoothed, so the root eases down and up (>= the shortfall nearly everywhere)
        drop = gaussian_filter1d(maximum_filter1d(drop, 4 * blend + 1), blend)
        root[:, 1] -= drop
        motion = motion.replace(root_translation=root)
        pos = motion.positions
    pinned = [int((w >= 1).sum()) for w in weights]
    locked = _solve_legs(motion, targets, weights, turns)
    # feet that the lowered root (or the capture) pushed through the floor are lifted onto it
    low = lowest_foot_heights(locked.positions, names)
    lift_t, lift_w = [], []
    for side in (0, 1):
        _, _, ia, _ = _indices(names, side)
        w = _blend_weights(F, contact_runs(low[:, side] < 0.0), blend)
        t = locked.positions[:, ia, :].copy()
        t[:, 1] += np.maximum(-low[:, side], 0.0)
        lift_t.append(t)
        lift_w.append(w)
    if any(w.any() for w in lift_w):
        locked = _solve_legs(locked, lift_t, lift_w)
    return locked, {"pinned_frames": pinned, "root_drop_max_m": float(drop.max()) if F else 0.0}


def standing_shares(library, segments) -> np.ndarray | None:
    """``(k,)`` share of frames with a foot planted in each of ``segments`` (library segment
    indices), over the frames assembly samples (the take's frames ``rint(f0)`` to
    ``rint(f1)``); None when the library has no contact labels.

    ``library``: a pack's library arrays (``foot_contacts (N, 2)``, ``take_frame_start``,
    ``segment_take``, ``segment_frames``)."""
    fc = getattr(library, "foot_contacts", None)
    if fc is None:
        return None
    planted = np.concatenate([[0], np.cumsum(np.asarray(fc, dtype=bool).any(axis=1))])
    segments = np.asarray(segments, dtype=np.int64)
    take = np.asarray(library.segment_take)[segments]
    start = np.asarray(library.take_frame_start)
    a0, a1 = start[take], start[take + 1]
    f = np.rint(np.asarray(library.segment_frames, dtype=float)[segments]).astype(np.int64)
    lo = np.clip(a0 + f[:, 0], a0, a1 - 1)
    hi = np.clip(a0 + f[:, 1] + 1, lo + 1, a1)
    return (planted[hi] - planted[lo]) / (hi - lo)


def standing_limit(library, nodes) -> tuple[np.ndarray, float] | None:
    """``(share (W,), limit)`` for :func:`dancekit.solve.solve_varied`'s ``standing``: each
    graph node's planted share (:func:`standing_shares`) and the most the dance may
    have, the nodes' mean plus :data:`STANDING_SLACK`; None without contact labels."""
    share = standing_shares(library, nodes)
    if share is None or not len(share):
        return None
    return share, float(share.mean() + STANDING_SLACK)

