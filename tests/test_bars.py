"""Metre, the bar-level clock and bar cutting on real waltz capture (issue 12)."""
from __future__ import annotations

import numpy as np
import pytest

from dancekit.corpus import align_bars, analyse_path, bar_agreement, cut_bars, genre_meter
from dancekit.plugins import host
from tests.datapaths import data_dir

TAKES = ("DANCE_W_1", "DANCE_W_15", "DANCE_W_17", "DANCE_W_21", "DANCE_W_25", "DANCE_W_3")


@pytest.fixture(scope="module")
def waltz():
    root = data_dir("tang2018")
    paths = [root / t for t in TAKES]
    analyses = [analyse_path(p, host(), genre="waltz")[0] for p in paths]
    return paths, analyses


def test_waltz_music_is_in_three_and_the_dancers_repeat_every_bar(waltz):
    _, analyses = waltz
    assert sum(a.info["beats_per_bar"] == 3 for a in analyses) >= 5
    gm = genre_meter(analyses)
    assert gm["meter"] == 3
    assert abs(np.log(gm["motion_period_beats"] / 3.0)) < np.log(1.1)
    assert gm["bar_unit"] is True


def test_bar_clock_puts_every_dancers_bar_on_the_musics(waltz):
    paths, analyses = waltz
    before = bar_agreement(analyses)
    aligned, report = align_bars(analyses, paths, "waltz", plugins=host())
    after = bar_agreement(aligned)
    assert report["before"] == before
    assert after["meter"] == 3 and after["share"] >= before["share"]
    assert after["share"] >= 5 / 6
    for name, k in report["shifted"].items():
        a = next(x for x in aligned if x.name == name)
        assert abs(k) == 1 and a.info["sync"]["beat_shift"] == k
        assert a.info["bar"]["offset"] == after["offset"]
        old = next(x for x in analyses if x.name == name)
        period = float(np.median(np.diff(old.beat_times)))
        assert a.info["sync"]["offset_s"] - old.info["sync"]["offset_s"] == pytest.approx(k * period, abs=2e-3)


def test_cut_bars_makes_three_beat_segments_on_the_downbeats(waltz):
    _, analyses = waltz
    a = analyses[0]
    gm = genre_meter(analyses)
    bars = cut_bars(a, 3, gm["offset"])
    assert bars.info["unit"] == "bar" and bars.info["bar_source"] in ("motion", "music")
    s = a.info["sync"]
    music = s["offset_s"] + s["scale"] * bars.segment_frames / bars.motion.fps
    bt = a.beat_times
    # every bar starts and ends on a beat, three beats apart
    i0 = np.abs(music[:, 0:1] - bt[None, :]).argmin(axis=1)
    i1 = np.abs(music[:, 1:2] - bt[None, :]).argmin(axis=1)
    np.testing.assert_allclose(music[:, 0], bt[i0], atol=1e-6)
    assert np.all(i1 - i0 == 3)
    assert len(bars.segment_frames) >= len(a.segment_frames) // 3 - 2
    assert bars.music_raw.shape[0] == len(bars.segment_frames) == bars.motion_raw.shape[0]
    # music-only cutting (for held-out songs) follows the music's own downbeats
    held = cut_bars(a, 3, use_motion=False)
    assert held.info["bar_source"] == "music"
    h0 = np.abs((s["offset_s"] + s["scale"] * held.segment_frames[:, 0:1] / held.motion.fps) - bt[None, :]).argmin(axis=1)
    assert (h0 % 3 == int(a.info["downbeat_beats"][0]) % 3).all()


def test_the_dancers_bar_is_read_alike_in_both_halves_of_a_waltz_and_not_of_noise(waltz):
    """A waltz dancer's long step shows the same bar in each half of the take; a take whose
    motion is shuffled beat by beat (the same steps, no bar) does not, on most takes."""
    from dancekit.corpus import _motion_beat_frames, motion_phase_halves

    _, analyses = waltz
    assert sum(motion_phase_halves(a.motion.positions, a.motion.fps, _motion_beat_frames(a), 3)
               for a in analyses) >= 5
    rng = np.random.default_rng(0)
    shuffled = []
    for a in analyses:  # the same beat-long steps in a random order: no bar left to read
        pos, frames = a.motion.positions, _motion_beat_frames(a)
        f = np.clip(np.round(frames).astype(int), 0, len(pos))
        steps = [pos[x:y] for x, y in zip(f[:-1], f[1:]) if y > x]
        for _ in range(10):
            order = rng.permutation(len(steps))
            bounds = np.concatenate([[0], np.cumsum([len(steps[k]) for k in order])]).astype(float)
            shuffled.append(motion_phase_halves(np.concatenate([steps[k] for k in order]), a.motion.fps,
                                                bounds, 3))
    assert np.mean(shuffled) < 0.5  # chance: 1 in 3
