"""Motion-to-music clock: synthetic known answers and real tang2018 takes."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dancekit.errors import ArgumentError
from dancekit.sync import (SyncResult, estimate_sync, kinetic_envelope, motion_accent,
                           motion_periods)

RATE = 22050 / 512  # onset frames per second
FPS = 25.0


def synthetic_onsets(seconds, seed=0):
    """Onset envelope with an irregular 0.5 s-ish pulse and random extra hits."""
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE)
    env = 0.05 * rng.random(n)
    beats = np.cumsum(rng.uniform(0.42, 0.58, int(seconds / 0.42)))
    extra = rng.uniform(0, seconds, int(seconds))
    for t, a in [(beats, 1.0), (extra, 0.6)]:
        i = np.round(t * RATE).astype(int)
        i = i[i < n]
        np.add.at(env, i, a * rng.uniform(0.5, 1.0, len(i)))
    return env


def music_to_motion(env, scale, offset, motion_seconds):
    """Music-envelope value heard at each motion frame under the clock."""
    m = np.arange(int(motion_seconds * FPS)) / FPS
    return np.interp(offset + scale * m, np.arange(len(env)) / RATE, env)


@pytest.mark.parametrize("feature", ["speed", "rise"])
def test_estimate_sync_recovers_known_scale_and_offset(feature):
    rng = np.random.default_rng(1)
    env = synthetic_onsets(80.0, seed=2)
    true_scale, true_offset = 1.015, 0.3
    heard = music_to_motion(env, true_scale, true_offset, 60.0)
    if feature == "speed":
        kin = heard
    else:  # the rise of this kinetic envelope is the heard onset envelope
        kin = np.cumsum(heard) / FPS
    noise = 0.3 * np.std(np.diff(kin) if feature == "rise" else kin)
    kin = kin + noise * rng.standard_normal(len(kin))
    r = estimate_sync(kin, FPS, env, RATE, feature=feature)
    assert isinstance(r, SyncResult)
    assert abs(r.scale - true_scale) < 0.002
    assert abs(r.offset - true_offset) < 0.04
    assert r.score > r.score_identity + 0.1
    assert not r.at_limit
    np.testing.assert_allclose(r.motion_time(r.music_time([0.0, 10.0])), [0.0, 10.0])


def test_estimate_sync_searches_around_the_initial_offset():
    env = synthetic_onsets(100.0, seed=5)
    kin = music_to_motion(env, 0.985, 12.6, 50.0)
    r = estimate_sync(kin, FPS, env, RATE, initial_offset=12.0, feature="speed")
    assert abs(r.scale - 0.985) < 0.002 and abs(r.offset - 12.6) < 0.04
    # outside the +-1 s window the true offset cannot be found
    far = estimate_sync(kin, FPS, env, RATE, initial_offset=10.0, feature="speed")
    assert abs(far.offset - 10.0) <= 1.0 + 1e-9 and far.score < r.score
    assert not r.at_limit and far.at_limit


def test_estimate_sync_identity_when_aligned():
    env = synthetic_onsets(60.0, seed=9)
    kin = music_to_motion(env, 1.0, 0.0, 50.0)
    r = estimate_sync(kin, FPS, env, RATE, feature="speed")
    assert abs(r.scale - 1.0) < 0.001 and abs(r.offset) < 0.03
    assert r.score == pytest.approx(r.score_identity, abs=0.05)


def test_estimate_sync_rejects_bad_arguments():
    with pytest.raises(ArgumentError):
        estimate_sync(np.ones(3), FPS, np.ones(100), RATE)
    with pytest.raises(ArgumentError):
        motion_accent(np.ones(10), FPS, feature="jerk")


def test_kinetic_envelope_of_constant_velocity():
    f, j = 50, 4
    vel = np.array([[0.3, 0.0, 0.4], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [-0.6, 0.8, 0.0]])  # m/frame
    pos = np.arange(f)[:, None, None] * vel[None] + np.random.default_rng(0).random((1, j, 3))
    k = kinetic_envelope(pos, FPS, smooth_seconds=0)
    np.testing.assert_allclose(k, (0.5 + 1.0 + 0.0 + 1.0) * FPS)
    np.testing.assert_allclose(kinetic_envelope(pos, FPS), k)  # smoothing a constant


def test_motion_periods_finds_the_step_period():
    t = np.arange(int(40 * FPS)) / FPS
    pos = np.zeros((len(t), 2, 3))
    pos[:, 0, 0] = 0.2 * np.sin(2 * np.pi * t / 0.8)          # speed period 0.4 s
    pos[:, 1, 1] = 0.1 * np.sin(2 * np.pi * t / 2.1) ** 2      # period 1.05 s
    pos[:, 1, 0] = 0.3 * t                                     # steady travel
    p = motion_periods(pos, FPS)
    assert abs(p[0] - 0.4) < 0.02
    # every reported period is a multiple of one of the two
    assert np.all(np.minimum(np.abs(p / 0.4 - np.round(p / 0.4)),
                             np.abs(p / 1.05 - np.round(p / 1.05))) < 0.06)


def load_tang(name):
    """positions (F, 23, 3) metres, onset envelope, onset rate, start seconds."""
    from tests.datapaths import data_dir

    from dancekit.audio import load_audio
    from dancekit.beat import onset_envelope

    take = data_dir("tang2018", name)
    sk = json.loads((take / "skeletons.json").read_text())
    cfg = json.loads((take / "config.json").read_text())
    pos = (np.asarray(sk["skeletons"]) + np.asarray(sk["center"])[:, None]) / 100.0
    audio = load_audio(take / "audio.mp3")
    env, rate = onset_envelope(audio.samples, audio.sample_rate)
    return pos, env, rate, cfg["start_position"] / 25.0


@pytest.mark.parametrize("name", ["DANCE_W_1", "DANCE_R_2", "DANCE_C_2"])
def test_real_tang_takes_run_slow_against_their_music(name):
    """The first take of each genre: scale in 1.0-1.03 (README: motion at
    25 fps runs 1.1-1.5 % fast, i.e. scale ~1.013), better than identity."""
    pos, env, rate, start = load_tang(name)
    r = estimate_sync(kinetic_envelope(pos, FPS), FPS, env, rate, initial_offset=start)
    assert 1.0 <= r.scale <= 1.03
    assert abs(r.offset - start) <= 1.0
    assert r.score > r.score_identity


@pytest.mark.parametrize("phase", [0, 2])
def test_motion_bar_phase_finds_the_long_step(phase):
    from dancekit.sync import motion_bar_phase

    fps, beat = 30.0, 0.7
    n_beats = 40
    f = np.arange(int(n_beats * beat * fps))
    beat_frames = np.arange(n_beats) * beat * fps
    pos = np.zeros((len(f), 2, 3))
    x = 0.0
    rng = np.random.default_rng(phase)
    for i in range(n_beats - 1):
        a, b = int(beat_frames[i]), int(beat_frames[i + 1])
        step = (0.6 if i % 3 == phase else 0.2) + 0.02 * rng.standard_normal()
        pos[a:b, 0, 0] = x + step * (f[a:b] - a) / (b - a)
        x += step
    pos[int(beat_frames[-1]):, 0, 0] = x
    p, t = motion_bar_phase(pos, fps, beat_frames, 3)
    assert p == phase and t > 5
    assert motion_bar_phase(pos, fps, beat_frames[:8], 3)[0] is None  # too few bars
