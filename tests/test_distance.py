"""Motion distance: DTW against brute force, mirror, identity, symmetry, batching."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dancekit import distance as D
from dancekit.errors import ArgumentError
from dancekit.skeleton import CANONICAL_JOINTS, canonical_skeleton


def brute_force_dtw(cost):
    """Every monotone path enumerated: least summed cost / that path's length."""
    Fa, Fb = cost.shape
    best = (np.inf, 0)

    def walk(i, j, total, length):
        nonlocal best
        total += cost[i, j]
        length += 1
        if i == Fa - 1 and j == Fb - 1:
            if total < best[0]:
                best = (total, length)
            return
        if i + 1 < Fa:
            walk(i + 1, j, total, length)
        if j + 1 < Fb:
            walk(i, j + 1, total, length)
        if i + 1 < Fa and j + 1 < Fb:
            walk(i + 1, j + 1, total, length)

    walk(0, 0, 0.0, 0)
    return best[0] / best[1]


@pytest.mark.parametrize("shape", [(1, 1), (1, 4), (3, 1), (3, 3), (4, 5), (5, 3), (5, 5)])
def test_dtw_matches_exhaustive_search(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(5):
        cost = rng.random(shape)
        assert D.dtw_distance(cost) == pytest.approx(brute_force_dtw(cost), rel=1e-12)


def test_dtw_normalises_by_path_length():
    # Zero cost on the diagonal: length-5 path, mean 0; shift the cheap cells
    # off the diagonal and the path bends to pick them up.
    cost = np.ones((5, 5)) - np.eye(5)
    assert D.dtw_distance(cost) == 0.0
    cost = np.full((2, 2), 4.0)
    assert D.dtw_distance(cost) == pytest.approx(4.0)  # diagonal: (4 + 4) / 2


def random_motion(rng, F=20, K=14):
    """A smooth random root-relative key-joint trajectory (F, K, 3), metres."""
    base = rng.normal(0, 0.4, (K, 3))
    t = np.arange(F)[:, None, None] / 25.0
    freq = rng.uniform(0.5, 2.0, (1, K, 3))
    phase = rng.uniform(0, 2 * np.pi, (1, K, 3))
    return base + 0.2 * np.sin(2 * np.pi * freq * t + phase)


def test_mirror_distance_of_exact_mirror_is_zero():
    rng = np.random.default_rng(1)
    mi = D.key_mirror_indices()
    a = random_motion(rng)
    b = D.mirror_positions(a, mi)
    assert D.segment_distance(a, b, 25) > 0.05
    assert D.motion_distance(a, b, 25, mi) == pytest.approx(0.0, abs=1e-9)
    # the mirror of the mirror is the motion itself
    np.testing.assert_allclose(D.mirror_positions(b, mi), a)


def test_self_distance_zero_and_symmetric():
    rng = np.random.default_rng(2)
    mi = D.key_mirror_indices()
    a, b = random_motion(rng, 18), random_motion(rng, 25)
    assert D.segment_distance(a, a, 25) == 0.0
    d_ab = D.segment_distance(a, b, 25)
    assert d_ab > 0
    assert d_ab == pytest.approx(D.segment_distance(b, a, 25), rel=1e-12)
    assert D.motion_distance(a, b, 25, mi) == pytest.approx(D.motion_distance(b, a, 25, mi), rel=1e-12)
    assert D.motion_distance(a, b, 25, mi) <= d_ab


def test_frame_distance_matrix_against_loop():
    rng = np.random.default_rng(3)
    a, b = random_motion(rng, 6, 4), random_motion(rng, 7, 4)
    w = np.array([1.0, 2.0, 0.5, 0.0])
    got = D.frame_distance_matrix(a, b, 30, w, velocity_weight=0.02)
    va, vb = np.gradient(a, axis=0) * 30, np.gradient(b, axis=0) * 30
    wn = w / w.sum()
    for i in range(6):
        for j in range(7):
            want = sum(wn[k] * (np.sum((a[i, k] - b[j, k]) ** 2) + 0.02 * np.sum((va[i, k] - vb[j, k]) ** 2))
                       for k in range(4))
            assert got[i, j] == pytest.approx(want, rel=1e-12)


def test_time_warp_of_same_motion_is_close():
    # the same movement played at two speeds is nearer than a different movement
    rng = np.random.default_rng(4)
    a = random_motion(rng, 30)
    slow = np.stack([np.interp(np.linspace(0, 29, 40), np.arange(30), a[:, k, d])
                     for k in range(14) for d in range(3)], axis=1).reshape(40, 14, 3)
    other = random_motion(rng, 30)
    assert D.segment_distance(a, slow, 25, velocity_weight=0.0) < 0.3 * D.segment_distance(a, other, 25, velocity_weight=0.0)


def test_batched_equals_single():
    rng = np.random.default_rng(5)
    mi = D.key_mirror_indices()
    segs = [random_motion(rng, int(F)) for F in rng.integers(12, 31, 9)]
    segs[3] = D.mirror_positions(segs[1], mi)
    ia = np.array([0, 1, 3, 2, 8, 5, 5, 1])
    ib = np.array([1, 3, 1, 2, 0, 7, 6, 1])
    plain = D.pair_distances(segs, segs, ia, ib, 25)
    both = D.pair_distances(segs, segs, ia, ib, 25, mirror_indices=mi)
    for n in range(len(ia)):
        a, b = segs[ia[n]], segs[ib[n]]
        assert plain[n] == pytest.approx(D.segment_distance(a, b, 25), rel=1e-9, abs=1e-12)
        assert both[n] == pytest.approx(D.motion_distance(a, b, 25, mi), rel=1e-9, abs=1e-12)
    assert both[1] == pytest.approx(0.0, abs=1e-9) and plain[1] > 0.05
    # two different lists
    other = D.pair_distances(segs[:4], segs[4:], np.array([0, 3]), np.array([4, 0]), 25)
    assert other[0] == pytest.approx(D.segment_distance(segs[0], segs[8], 25), rel=1e-9)
    assert other[1] == pytest.approx(D.segment_distance(segs[3], segs[4], 25), rel=1e-9)


def test_root_relative_aligns_position_and_facing():
    rng = np.random.default_rng(6)
    sk = canonical_skeleton()
    rest = sk.rest_positions()
    F = 10
    walk = rest[None] + rng.normal(0, 0.02, (F, len(CANONICAL_JOINTS), 3))
    theta = 1.1
    c, s = np.cos(theta), np.sin(theta)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # heading +theta
    moved = walk @ R.T + np.array([3.0, 0.0, -2.0])
    names = list(CANONICAL_JOINTS)
    a = D.segment_key_positions(walk, names)
    b = D.segment_key_positions(moved, names)
    np.testing.assert_allclose(a, b, atol=1e-9)
    hips = names.index("Hips")
    rel = D.root_relative(moved, hips, facing=theta)
    np.testing.assert_allclose(rel[0, hips, [0, 2]], 0.0, atol=1e-12)
    np.testing.assert_allclose(rel[..., 1], moved[..., 1])
    # the rest pose faces +Z
    L, Rr = names.index("LeftUpperLeg"), names.index("RightUpperLeg")
    assert D.facing_angle(rest[L], rest[Rr]) == pytest.approx(0.0)
    assert D.facing_angle(moved[0, L], moved[0, Rr]) == pytest.approx(theta, abs=0.1)


def test_labels_eq1():
    assert D.labels(0.0) == 0.0
    assert D.labels(D.LABEL_SCALE_M) == pytest.approx(1 - np.exp(-1))
    d = np.array([0.1, 0.5, 2.0])
    np.testing.assert_allclose(D.labels(d, scale=1.0), 1 - np.exp(-d))
    assert np.all(np.diff(D.labels(d)) > 0)
    with pytest.raises(ArgumentError):
        D.labels(d, scale=0.0)


def test_bad_input_is_a_dancekit_error():
    with pytest.raises(ArgumentError):
        D.frame_distance_matrix(np.zeros((3, 4, 3)), np.zeros((3, 5, 3)), 25)
    with pytest.raises(ArgumentError):
        D.key_joint_indices(["Hips"])
    with pytest.raises(ArgumentError):
        D.pair_distances([np.zeros((3, 2, 3))], [np.zeros((3, 2, 3))], np.array([0]), np.array([1]), 25)


def test_labels_of_real_same_genre_pairs_spread():
    """On captured waltz, random pairs get labels spread over (0, 1), not all ~1."""
    from tests.datapaths import data_dir

    take = data_dir("tang2018", "DANCE_W_1", "skeletons.json")
    d = json.loads(take.read_text())
    p = (np.array(d["skeletons"]) + np.array(d["center"])[:, None]) / 100.0
    # Tang layout: pelvis 2; shoulders 3/12, elbows 4/13, hips 7/16, knees 8/17,
    # ankles 9/18, wrists 5/14, head 0 (sides as they come; mirror pairs them).
    key = [2, 3, 12, 4, 13, 7, 16, 8, 17, 9, 18, 5, 14, 0]
    segs = [D.root_relative(p[s:s + 17], 2, left_index=7, right_index=16)[:, key]
            for s in range(0, min(len(p), 17 * 120) - 17, 17)]
    rng = np.random.default_rng(0)
    ia = rng.integers(0, len(segs), 2000)
    ib = rng.integers(0, len(segs), 2000)
    keep = ia != ib
    lab = D.labels(D.pair_distances(segs, segs, ia[keep], ib[keep], 25, mirror_indices=D.key_mirror_indices()))
    lo, hi = np.percentile(lab, [10, 90])
    assert 0.05 < lo and hi < 0.95 and hi - lo > 0.15
