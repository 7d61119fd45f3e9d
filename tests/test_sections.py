"""Music sections: contiguous, covering, alike sections share a label."""
from __future__ import annotations

import numpy as np

from dancekit.sections import music_sections

SR = 22050


def _texture(kind: str, seconds: float, rng) -> np.ndarray:
    t = np.arange(int(seconds * SR)) / SR
    if kind == "clicks":
        y = 0.05 * rng.standard_normal(len(t))
        for b in np.arange(0, seconds, 0.5):
            a = int(b * SR)
            y[a:a + 400] += np.sin(2 * np.pi * 3000 * t[:400]) * np.exp(-t[:400] / 0.003)
        return y
    return 0.3 * (np.sin(2 * np.pi * 110 * t) + np.sin(2 * np.pi * 164.8 * t) + np.sin(2 * np.pi * 220 * t)) / 3


def test_sections_cover_the_song_and_repeat_their_labels():
    rng = np.random.default_rng(0)
    y = np.concatenate([_texture("clicks", 24, rng), _texture("chord", 24, rng), _texture("clicks", 24, rng)])
    beats = np.arange(0.0, 72.0, 0.5)
    bounds = np.stack([beats[:-1], beats[1:]], axis=1)
    secs = music_sections(y.astype(np.float32), SR, bounds)
    assert secs[0]["start"] == 0.0 and secs[-1]["end"] == bounds[-1, 1]
    assert all(a["end"] == b["start"] for a, b in zip(secs[:-1], secs[1:]))
    starts = np.array([s["start"] for s in secs])
    # the two texture changes are section boundaries (within a beat)
    for change in (24.0, 48.0):
        assert np.abs(starts - change).min() <= 0.5
    label_at = lambda t: next(s["label"] for s in secs if s["start"] <= t < s["end"])  # noqa: E731
    assert label_at(10.0) == label_at(60.0) != label_at(36.0)


def test_a_short_song_is_one_section():
    bounds = np.array([[0.0, 0.5], [0.5, 1.0], [1.0, 1.5]])
    secs = music_sections(np.zeros(int(1.5 * SR), np.float32), SR, bounds)
    assert len(secs) == 1 and secs[0]["label"] == "A"
