"""Feet on the floor (issue 13): floor levelling, contacts, foot locking, figures."""
from __future__ import annotations

import numpy as np
import pytest

from dancekit import rotations as rot
from dancekit.feet import (contact_runs, floor_profile, foot_contacts, foot_figures, foot_floor_speeds, lock_feet,
                           lowest_foot_heights)
from dancekit.motion import Motion
from dancekit.skeleton import canonical_skeleton
from dancekit.plugins import host


def test_floor_profile_follows_a_slow_drift_under_stepping_feet():
    fps = 30.0
    t = np.arange(int(60 * fps)) / fps
    drift = 0.05 + 0.4 * t / t[-1]  # 40 cm over a minute, as DANCE_W_1
    steps = 0.15 * np.clip(np.sin(2 * np.pi * t / 1.4), 0, None)  # the lower foot lifts half the time
    rng = np.random.default_rng(0)
    low = drift + steps + 0.003 * rng.standard_normal(len(t))
    floor = floor_profile(low, fps)
    inner = slice(int(4 * fps), -int(4 * fps))
    assert np.abs(floor - drift)[inner].max() < 0.015
    # a constant floor (the old 2nd percentile) misses the drift by up to 20 cm
    assert np.abs(np.percentile(low, 2) - drift).max() > 0.2


def _still_pose_motion(n_frames, fps=30.0, root_path=None):
    sk = canonical_skeleton()
    q = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (n_frames, sk.n_joints, 1))
    names = sk.names
    # bend both knees a little (thighs forward, shins back) so the IK has a plane to work in
    for side in ("Left", "Right"):
        q[:, names.index(f"{side}UpperLeg")] = rot.from_rotvec(np.array([-0.3, 0.0, 0.0]))
        q[:, names.index(f"{side}LowerLeg")] = rot.from_rotvec(np.array([0.6, 0.0, 0.0]))
        q[:, names.index(f"{side}Foot")] = rot.from_rotvec(np.array([-0.3, 0.0, 0.0]))
    r = np.zeros((n_frames, 3)) if root_path is None else root_path
    m = Motion(sk, fps, q, r, {})
    low = lowest_foot_heights(m.positions, names).min()
    m = m.replace(root_translation=r - np.array([0.0, low, 0.0]))  # feet on the floor
    return m


def test_contacts_start_low_and_slow_and_end_with_hysteresis():
    fps = 30.0
    m = _still_pose_motion(90, fps)
    pos = m.positions.copy()
    names = m.skeleton.names
    ia, it = names.index("LeftFoot"), names.index("LeftToes")
    lift = np.zeros(90)
    lift[40:60] = np.linspace(0, 0.2, 20)  # the left foot rises over frames 40-59
    lift[60:] = 0.2
    pos[:, [ia, it], 1] += lift[:, None]
    c = foot_contacts(pos, names, fps)
    assert c[:35, 0].all() and not c[60:, 0].any() and c[:, 1].all()
    h = lowest_foot_heights(pos, names)[:, 0]
    first_off = int(np.flatnonzero(~c[:, 0])[0])
    assert h[first_off] > 0.08 - 1e-9 and h[first_off - 1] <= 0.08 + 1e-9  # off above 8 cm, not at 5
    assert contact_runs(c[:, 0]) == [(0, first_off)]


def test_lock_feet_pins_sliding_feet_and_keeps_the_legs():
    fps = 30.0
    n = 60
    root = np.zeros((n, 3))
    root[:, 0] = np.linspace(0.0, 0.15, n)  # the whole body glides 15 cm: the feet skate
    m = _still_pose_motion(n, fps, root)
    names = m.skeleton.names
    contacts = np.ones((n, 2), dtype=bool)
    before = foot_figures(m.positions, names, fps, contacts)
    locked, report = lock_feet(m, contacts)
    after = foot_figures(locked.positions, names, fps, contacts)
    assert before["skating"] == 0.0 and before["slide_m"] > 0.1  # slow, but it slides
    assert after["slide_m"] < 0.2 * before["slide_m"]
    ia = names.index("LeftFoot")
    mid = slice(15, 45)  # past the blend-in
    assert np.ptp(locked.positions[mid, ia, 0]) < 0.01
    # bone lengths are the skeleton's (rotations only), the foot keeps its world turn
    iu, il = names.index("LeftUpperLeg"), names.index("LeftLowerLeg")
    for a, b in ((iu, il), (il, ia)):
        np.testing.assert_allclose(np.linalg.norm(locked.positions[:, b] - locked.positions[:, a], axis=1),
                                   np.linalg.norm(m.positions[:, b] - m.positions[:, a], axis=1), atol=1e-9)
    np.testing.assert_allclose(np.abs(np.sum(locked.global_rotations[:, ia] * m.global_rotations[:, ia], axis=1)),
                               1.0, atol=1e-6)
    # the knee still bends forward (+z), the lowest foot point stays on the floor
    assert (locked.positions[mid, il, 2] > locked.positions[mid, iu, 2] - 0.05).all()
    assert np.abs(lowest_foot_heights(locked.positions, names)[mid]).max() < 0.01
    assert report["pinned_frames"][0] > 0


def test_lock_feet_adds_no_acceleration_spike():
    fps = 30.0
    n = 120
    t = np.arange(n) / fps
    root = np.zeros((n, 3))
    root[:, 0] = 0.03 * np.sin(2 * np.pi * t / 2.0)  # a slow sway (<= 0.1 m/s), as planted feet drift
    m = _still_pose_motion(n, fps, root)
    contacts = np.zeros((n, 2), dtype=bool)
    contacts[20:50, 0] = contacts[55:100, 0] = True  # two runs, close: blends overlap
    contacts[30:90, 1] = True
    locked, _ = lock_feet(m, contacts)
    acc = lambda p: np.linalg.norm(np.diff(p, 2, axis=0), axis=-1).max() * fps ** 2  # noqa: E731
    # a pinned foot has to take up the sway over the blend (a few m/s^2); a one-frame jump of
    # 5 cm would read 45 m/s^2
    assert acc(locked.positions) < 6.0


def _floor(p):
    return p[..., [0, 2]]


def test_a_planted_foot_keeps_its_heading_while_the_body_turns():
    fps = 30.0
    n = 60
    m = _still_pose_motion(n, fps)
    q = m.rotations.copy()
    q[:, 0] = rot.about_y(np.linspace(0.0, 0.7, n))  # the dancer turns 40 degrees on planted feet
    m = m.replace(rotations=q)
    names = m.skeleton.names
    ia, it = names.index("LeftFoot"), names.index("LeftToes")
    locked, _ = lock_feet(m, np.ones((n, 2), dtype=bool))

    def heading(p):
        d = _floor(p[:, it] - p[:, ia])
        return np.unwrap(np.arctan2(d[:, 0], d[:, 1]))

    mid = slice(15, 45)
    assert np.ptp(heading(m.positions)[mid]) > 0.3  # unlocked, the toes sweep round
    assert np.ptp(heading(locked.positions)[mid]) < 1e-6
    assert np.ptp(_floor(locked.positions[mid, it]), axis=0).max() < 0.005  # toes still on the floor
    # only the heading changed: the foot's pitch (toe height against the ankle) is kept
    np.testing.assert_allclose(locked.positions[:, it, 1] - locked.positions[:, ia, 1],
                               m.positions[:, it, 1] - m.positions[:, ia, 1], atol=1e-9)


def test_inside_a_contact_its_own_pin_holds_alone():
    fps = 30.0
    n = 120
    root = np.zeros((n, 3))
    root[:, 0] = 0.1 * np.arange(n) / fps  # a steady glide: each contact's pin lies elsewhere
    m = _still_pose_motion(n, fps, root)
    names = m.skeleton.names
    ia = names.index("LeftFoot")
    contacts = np.zeros((n, 2), dtype=bool)
    contacts[20:50, 0] = contacts[55:100, 0] = True  # closer than two blends: the blends overlap
    locked, _ = lock_feet(m, contacts)
    for a, b in ((20, 50), (55, 100)):
        assert np.ptp(locked.positions[a:b, ia, 0]) < 0.002, (a, b)
    # across the gap the ankle goes from one pin to the next without a step back or a jump
    x = locked.positions[49:56, ia, 0]
    step = np.diff(x)
    assert (step > -1e-6).all() and step.max() < 0.5 * (x[-1] - x[0])


def test_foot_figures_count_both_up_float_and_penetration():
    fps = 30.0
    m = _still_pose_motion(30, fps)
    pos = m.positions.copy()
    names = m.skeleton.names
    pos[:10, :, 1] += 0.2   # both feet 20 cm up for 10 frames
    pos[10:15, :, 1] -= 0.02  # 2 cm into the floor for 5
    f = foot_figures(pos, names, fps, foot_contacts(pos, names, fps))
    assert f["both_up"] == pytest.approx(10 / 30)
    assert f["penetration_m"] == pytest.approx(0.02, abs=1e-6)
    assert f["float_m"] == pytest.approx(0.0, abs=1e-6)
    assert foot_floor_speeds(pos, names, fps).max() < 1e-9


def test_captures_stand_on_a_level_floor():
    from dancekit.take import read_takes
    from tests.datapaths import data_dir

    take = read_takes(data_dir("tang2018", "DANCE_W_1"), host(), with_audio=False)[0]
    rep = take.report["reconstruction"]
    assert rep["floor_drift_m"] > 0.2  # the drift the issue measured, removed
    m = take.motion
    h = lowest_foot_heights(m.positions, m.skeleton.names).min(axis=1)
    assert abs(np.median(h)) < 0.02
    # no slow drift left: the first and last minute's lower feet at the same height
    k = int(30 * m.fps)
    assert abs(np.percentile(h[:k], 10) - np.percentile(h[-k:], 10)) < 0.02


def test_the_held_heading_turns_the_short_way_between_close_contacts():
    from dancekit.feet import _foot_pins

    F = 40
    heading = np.where(np.arange(F) < 20, 3.0, -3.0)  # the foot points almost backwards, both sides of pi
    ankle = np.zeros((F, 3))
    toes = np.stack([0.15 * np.sin(heading), np.zeros(F), 0.15 * np.cos(heading)], axis=1)
    pin, w, turn = _foot_pins(ankle, toes, [(5, 18), (22, 35)], blend=8)
    gap = slice(18, 22)
    assert (w[gap] == 1).all()
    held = heading[gap] + turn[gap]
    # from 3.0 to -3.0 (= 3.28) through pi, not the long way through 0
    assert np.abs(np.angle(np.exp(1j * (held - np.pi)))).max() < 0.3
    np.testing.assert_allclose(turn[5:18], 0.0, atol=1e-12)  # each run holds its own heading
    np.testing.assert_allclose(pin[5:35], 0.0, atol=1e-12)
