"""Pairs and windows geometry, and the inverse clock."""
from __future__ import annotations

import numpy as np
import pytest

from dancekit.errors import ArgumentError
from dancekit.pairs import motion_frames_for, pairs_from_beats, windows


def test_beat_pairs_are_consecutive_beats():
    t = np.cumsum(np.random.default_rng(0).uniform(0.4, 0.8, 12))
    p = pairs_from_beats(t)
    assert p.shape == (11, 2)
    np.testing.assert_array_equal(p[:, 0], t[:-1])
    np.testing.assert_array_equal(p[:, 1], t[1:])


def test_bar_pairs_from_downbeats():
    t = 0.25 + 0.5 * np.arange(14)
    p = pairs_from_beats(t, unit="bar", downbeats=np.arange(2, 14, 3))
    np.testing.assert_allclose(p[:, 0], t[[2, 5, 8]])
    np.testing.assert_allclose(p[:, 1], t[[5, 8, 11]])
    np.testing.assert_allclose(p[:, 1] - p[:, 0], 1.5)
    # beats_per_bar without downbeats counts from the first beat
    q = pairs_from_beats(t, unit="bar", beats_per_bar=4)
    np.testing.assert_allclose(q, np.stack([t[[0, 4, 8]], t[[4, 8, 12]]], axis=1))


def test_bar_pairs_without_downbeats_is_a_clear_error():
    with pytest.raises(ArgumentError, match="needs downbeats"):
        pairs_from_beats(np.arange(8.0), unit="bar", downbeats=np.zeros(0, int))
    with pytest.raises(ArgumentError, match="unknown pair unit"):
        pairs_from_beats(np.arange(8.0), unit="phrase")
    with pytest.raises(ArgumentError, match="increasing"):
        pairs_from_beats([0.0, 1.0, 0.5])


def test_windows_geometry():
    b = np.array([[1.0, 1.7], [1.7, 2.6], [10.0, 10.35]])
    w = windows(b)
    assert w.shape == (3, 6, 2)
    L = (b[:, 1] - b[:, 0])[:, None]
    lengths = w[:, :, 1] - w[:, :, 0]
    np.testing.assert_allclose(lengths, np.broadcast_to(2 * L / 7, (3, 6)))  # 2/7 long
    np.testing.assert_allclose(w[:, 0, 0], b[:, 0])                       # first at start
    np.testing.assert_allclose(w[:, -1, 1], b[:, 1])                      # last at end
    overlap = w[:, :-1, 1] - w[:, 1:, 0]
    np.testing.assert_allclose(overlap, (w[:, :-1, 1] - w[:, :-1, 0]) / 2)  # 50 % overlap
    # brute force against the definition, window k starts at start + k L / 7
    for p in range(3):
        for k in range(6):
            s = b[p, 0] + k * (b[p, 1] - b[p, 0]) / 7
            np.testing.assert_allclose(w[p, k], [s, s + 2 * (b[p, 1] - b[p, 0]) / 7])


def test_windows_rejects_bad_shapes():
    with pytest.raises(ArgumentError):
        windows(np.zeros(4))


def test_motion_frames_inverts_the_clock():
    motion_s = np.array([[0.0, 0.7], [0.7, 1.45], [30.0, 30.66]])
    offset, scale, fps = 3.2, 1.013, 25.0
    music = offset + scale * motion_s
    frames = motion_frames_for(music, offset, scale, fps)
    np.testing.assert_allclose(frames, motion_s * fps)
    assert frames.shape == (3, 2)
    with pytest.raises(ArgumentError):
        motion_frames_for(music, offset, 0.0, fps)
