"""Per-window music and motion features, and their corpus normaliser."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from dancekit.errors import ArgumentError, AudioError, RigError
from dancekit.feature.motion import (
    FEATURE_JOINTS, MOTION_FEATURE_NAMES, feature_joint_indices, frame_signals, motion_features,
)
from dancekit.feature.music import (
    MUSIC_FEATURE_NAMES, curve_statistics, frame_parameters, music_features,
)
from dancekit.feature.normalise import fit_normaliser, normalise
from dancekit.skeleton import CANONICAL_JOINTS

SR = 22050
MI = {n: i for i, n in enumerate(MUSIC_FEATURE_NAMES)}
MO = {n: i for i, n in enumerate(MOTION_FEATURE_NAMES)}


def sine(freq, seconds, amp=0.5, sr=SR):
    t = np.arange(int(round(seconds * sr))) / sr
    return (amp * np.sin(2 * np.pi * freq * t)).astype(np.float32)


def pair_windows(starts, lengths):
    """(P, 6, 2) windows: 6 per pair, each 2/7 long, 50 % overlap."""
    starts = np.asarray(starts, float)[:, None]
    lengths = np.asarray(lengths, float)[:, None]
    a = starts + lengths * np.arange(6)[None, :] / 7.0
    return np.stack([a, a + 2.0 * lengths / 7.0], axis=-1)


# ----------------------------------------------------------------- music

def test_names_and_shape():
    assert len(MUSIC_FEATURE_NAMES) == 38 == len(set(MUSIC_FEATURE_NAMES))
    y = sine(440, 4.0)
    wb = pair_windows([0.5, 1.3, 2.1], [0.7, 0.8, 0.6])
    f = music_features(y, SR, wb)
    assert f.shape == (3, 6, 38) and f.dtype == np.float32
    assert np.all(np.isfinite(f))


def test_pure_tone_spectral_centroid_is_its_frequency():
    hop, n_fft = frame_parameters(SR)
    k = 93                                  # bin-centred tone: Hann leaks into k +- 1 only
    f0 = k * SR / n_fft
    y = sine(f0, 3.0)
    wb = np.array([[[1.0, 1.3], [1.5, 1.6]]])
    f = music_features(y, SR, wb)
    centroid_hz = f[0, :, MI["spectrum_centroid"]] * SR / 2
    np.testing.assert_allclose(centroid_hz, f0, rtol=1e-4)
    # an off-bin tone still lands within 2 % (side-lobe leakage)
    f = music_features(sine(1000.0, 3.0), SR, wb)
    np.testing.assert_allclose(f[0, :, MI["spectrum_centroid"]] * SR / 2, 1000.0, rtol=0.02)
    # a pure tone's spectrum is peaked, white noise's flat: entropy, flatness, kurtosis
    noise = np.random.default_rng(0).standard_normal(3 * SR).astype(np.float32) * 0.1
    g = music_features(noise, SR, wb)
    for stat in ("entropy", "flatness"):
        assert np.all(f[0, :, MI[f"spectrum_{stat}"]] < 0.5 * g[0, :, MI[f"spectrum_{stat}"]])
    assert np.all(f[0, :, MI["spectrum_kurtosis"]] > 10 * g[0, :, MI["spectrum_kurtosis"]])
    np.testing.assert_allclose(g[0, :, MI["spectrum_centroid"]], 0.5, atol=0.03)


def test_rms_of_known_sine():
    amp, f0 = 0.6, 441.0                    # sin^2 repeats every 25 samples
    y = sine(f0, 3.0, amp)
    wb = np.array([[[1.0, 1.5], [0.2, 0.2 + 1000 / SR], [2.0, 2.0 + 5000 / SR]]])
    f = music_features(y, SR, wb)
    np.testing.assert_allclose(f[0, :, MI["rms_energy"]], amp / np.sqrt(2), rtol=1e-3)


def test_low_energy_rate_of_known_quiet_fraction():
    y = sine(441.0, 3.0, 0.01)
    loud = slice(int(1.0 * SR), int(1.3 * SR))
    y[loud] = sine(441.0, 0.3, 0.8)
    f = music_features(y, SR, np.array([[[1.0, 2.0]]]))
    # 30 % of the 1 s window is loud, 70 % quiet; one frame of boundary slack
    hop, _ = frame_parameters(SR)
    n_frames = SR / hop
    assert abs(f[0, 0, MI["low_energy_rate"]] - 0.7) <= 1.5 / n_frames
    np.testing.assert_allclose(f[0, 0, MI["rms_energy"]],
                               np.sqrt(0.3 * 0.8 ** 2 / 2 + 0.7 * 0.01 ** 2 / 2), rtol=1e-3)


def test_silence_gives_zero_features_and_no_nan():
    y = np.zeros(3 * SR, np.float32)
    wb = pair_windows([0.0, 1.0, 2.2], [0.6, 0.9, 0.8])
    f = music_features(y, SR, wb)
    assert np.all(np.isfinite(f))
    np.testing.assert_array_equal(f, 0.0)


@pytest.mark.parametrize("signal", ["dc", "steady_sine", "noise"])
def test_constant_signals_are_finite(signal):
    rng = np.random.default_rng(1)
    y = {"dc": np.full(3 * SR, 0.25, np.float32),
         "steady_sine": sine(441.0, 3.0),
         "noise": (0.1 * rng.standard_normal(3 * SR)).astype(np.float32)}[signal]
    wb = pair_windows([0.0, 1.0, 2.0], [0.9, 0.9, 0.99])
    f = music_features(y, SR, wb)
    assert np.all(np.isfinite(f))
    # flatness and entropy are normalised to [0, 1]
    for c in ("envelope", "spectrum", "cepstrum", "spectrum_histogram",
              "periodicity_histogram", "fluctuation_pattern"):
        for s in ("flatness", "entropy", "zcr"):
            v = f[..., MI[f"{c}_{s}"]]
            assert np.all((v >= 0) & (v <= 1)), (c, s)
    if signal == "dc":
        # constant envelope: flat, no mean crossings, nothing below its mean
        np.testing.assert_allclose(f[1:-1, :, MI["envelope_flatness"]], 1.0, atol=1e-6)
        np.testing.assert_array_equal(f[1:-1, :, MI["envelope_zcr"]], 0.0)
        np.testing.assert_array_equal(f[1:-1, :, MI["low_energy_rate"]], 0.0)
        np.testing.assert_allclose(f[..., MI["rms_energy"]], 0.25, rtol=1e-5)


def test_fluctuation_pattern_follows_modulation_rate():
    rng = np.random.default_rng(2)
    t = np.arange(6 * SR) / SR
    noise = rng.standard_normal(t.size)
    wb = pair_windows([2.5], [0.8])
    cents = []
    for rate in (2.0, 7.0):
        y = (0.3 * noise * (1.0 + 0.9 * np.sin(2 * np.pi * rate * t))).astype(np.float32)
        cents.append(music_features(y, SR, wb)[0, :, MI["fluctuation_pattern_centroid"]].mean())
    assert cents[1] > cents[0] + 0.1


def brute_statistics(y):
    """Reference for one curve, written from the definitions."""
    L = len(y)
    a = np.abs(y)
    x = np.arange(L) / (L - 1)
    p = a / a.sum()
    mu = np.sum(p * x)
    sd = np.sqrt(np.sum(p * (x - mu) ** 2))
    kurt = np.sum(p * (x - mu) ** 4) / sd ** 4
    flat = scipy.stats.gmean(np.maximum(a, 1e-3 * a.max())) / a.mean()
    ent = scipy.stats.entropy(p) / np.log(L)
    d = y - y.mean()
    s = d > 0
    zcr = np.count_nonzero(s[1:] != s[:-1]) / (L - 1)
    return np.array([zcr, mu, sd, kurt, flat, ent])


def test_curve_statistics_match_definitions():
    rng = np.random.default_rng(3)
    y = rng.standard_normal((5, 40))
    y[0, 7] = 1e-6                          # below the flatness floor
    got = curve_statistics(y)
    ref = np.array([brute_statistics(r) for r in y])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)
    # a prefix length treats each row as its first n values
    n = np.array([40, 2, 17, 33, 5])
    got = curve_statistics(y, n)
    ref = np.array([brute_statistics(r[:k]) for r, k in zip(y, n)])
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_curve_statistics_of_degenerate_curves():
    out = curve_statistics(np.array([[0.0, 0.0, 0.0], [2.0, 2.0, 2.0], [0.0, 5.0, 0.0]]))
    np.testing.assert_array_equal(out[0], 0.0)            # silence: all 0
    np.testing.assert_allclose(out[1], [0.0, 0.5, np.sqrt(1 / 6), 1.5, 1.0, 1.0])
    assert out[2][1] == 0.5 and out[2][2] == 0.0 and out[2][3] == 0.0   # a spike: no spread
    assert np.all(np.isfinite(out))


def test_music_bad_input_raises():
    y = sine(440, 2.0)
    with pytest.raises(ArgumentError):
        music_features(y, SR, np.array([[[0.5, 0.4]]]))      # ends before it starts
    with pytest.raises(ArgumentError):
        music_features(y, SR, np.array([[[1.0, 5.0]]]))      # beyond the audio
    with pytest.raises(AudioError):
        music_features(np.zeros(0, np.float32), SR, np.array([[[0.0, 0.1]]]))


# ----------------------------------------------------------------- motion

def canonical_indices():
    return feature_joint_indices(CANONICAL_JOINTS)


def rest_pose(rng):
    return rng.uniform(-0.5, 0.5, (len(CANONICAL_JOINTS), 3)) + np.array([0.0, 1.0, 0.0])


def test_motion_names_and_joints():
    assert len(MOTION_FEATURE_NAMES) == 132 == len(set(MOTION_FEATURE_NAMES))
    assert len(FEATURE_JOINTS) == 11 and set(FEATURE_JOINTS) <= set(CANONICAL_JOINTS)
    with pytest.raises(RigError):
        feature_joint_indices(["Hips", "Spine"])


def test_body_moving_at_constant_speed():
    rng = np.random.default_rng(4)
    fps, F = 60.0, 240
    vel = np.array([0.6, 0.0, 0.8])          # 1.0 m/s
    t = np.arange(F) / fps
    pos = rest_pose(rng)[None] + t[:, None, None] * vel[None, None]
    wb = pair_windows([10.0, 50.5, 120.0], [40.0, 45.5, 50.0])
    f = motion_features(pos, fps, canonical_indices(), wb)
    assert f.shape == (3, 6, 132) and f.dtype == np.float32
    for j in FEATURE_JOINTS:
        np.testing.assert_allclose(f[..., MO[f"{j}_speed_mean"]], 1.0, rtol=1e-6)
        np.testing.assert_allclose(f[..., MO[f"{j}_speed_median"]], 1.0, rtol=1e-6)
        np.testing.assert_allclose(f[..., MO[f"{j}_speed_var"]], 0.0, atol=1e-10)
        for k in ("diff_mean", "diff_median", "diff_var"):
            np.testing.assert_allclose(f[..., MO[f"{j}_speed_{k}"]], 0.0, atol=1e-5)
            np.testing.assert_allclose(f[..., MO[f"{j}_dist_{k}"]], 0.0, atol=1e-5)
        np.testing.assert_allclose(f[..., MO[f"{j}_dist_var"]], 0.0, atol=1e-10)


def test_centroid_distance_of_known_configuration():
    # joint i of 23 at (i, 0, 0): centroid at x = 11, distance |i - 11|
    J = len(CANONICAL_JOINTS)
    pos = np.zeros((5, J, 3))
    pos[:, :, 0] = np.arange(J)
    idx = canonical_indices()
    sig = frame_signals(pos, 30.0, idx)
    np.testing.assert_allclose(sig[:, :, 0], np.abs(idx - (J - 1) / 2.0)[None].repeat(5, 0))
    np.testing.assert_array_equal(sig[:, :, 1], 0.0)
    f = motion_features(pos, 30.0, idx, np.array([[[0.0, 4.0]]]))
    for n, i in zip(FEATURE_JOINTS, idx):
        assert f[0, 0, MO[f"{n}_dist_mean"]] == pytest.approx(abs(i - (J - 1) / 2.0))


def brute_motion(pos, fps, idx, wb, L=16):
    """Per-window loop with numpy.interp, from the definitions."""
    F = pos.shape[0]
    c = pos.mean(axis=1, keepdims=True)
    dist = np.linalg.norm(pos[:, idx] - c, axis=2)
    speed = np.linalg.norm(np.gradient(pos[:, idx], axis=0) * fps, axis=2)
    out = np.zeros(wb.shape[:-1] + (132,))
    for w in np.ndindex(wb.shape[:-1]):
        a, b = wb[w]
        ts = np.linspace(a, b, L)
        row = []
        for j in range(len(idx)):
            for sig in (dist[:, j], speed[:, j]):
                s = np.interp(ts, np.arange(F), sig)
                d = np.diff(s) / ((b - a) / (L - 1) / fps)
                row += [s.mean(), np.median(s), s.var(), d.mean(), np.median(d), d.var()]
        out[w] = row
    return out


def test_motion_features_match_brute_force():
    rng = np.random.default_rng(5)
    F, fps = 200, 50.0
    t = np.arange(F) / fps
    base = rest_pose(rng)
    amp = rng.uniform(0.05, 0.3, base.shape)
    freq = rng.uniform(0.5, 3.0, base.shape)
    pos = base[None] + amp[None] * np.sin(2 * np.pi * freq[None] * t[:, None, None])
    wb = pair_windows([3.3, 60.0, 140.2], [35.0, 41.7, 55.0])
    idx = canonical_indices()
    got = motion_features(pos, fps, idx, wb)
    np.testing.assert_allclose(got, brute_motion(pos, fps, idx, wb), rtol=2e-5, atol=1e-6)


def test_motion_features_are_frame_rate_independent():
    rng = np.random.default_rng(6)
    base, amp = rest_pose(rng), rng.uniform(0.05, 0.2, (len(CANONICAL_JOINTS), 3))

    def at(fps):
        t = np.arange(int(4 * fps)) / fps
        return base[None] + amp[None] * np.sin(2 * np.pi * 1.0 * t[:, None, None])

    sec = pair_windows([1.0], [0.8])
    f60 = motion_features(at(60.0), 60.0, canonical_indices(), sec * 60.0)
    f240 = motion_features(at(240.0), 240.0, canonical_indices(), sec * 240.0)
    np.testing.assert_allclose(f60, f240, rtol=0.02, atol=2e-3)


def test_still_pose_and_zero_length_windows_are_finite():
    rng = np.random.default_rng(7)
    pos = np.repeat(rest_pose(rng)[None], 30, axis=0)
    wb = np.array([[[0.0, 10.0], [5.0, 5.0], [29.0, 29.0]]])
    f = motion_features(pos, 30.0, canonical_indices(), wb)
    assert np.all(np.isfinite(f))
    var_cols = [MO[n] for n in MOTION_FEATURE_NAMES if n.endswith("var") or "speed" in n or "diff" in n]
    np.testing.assert_allclose(f[..., var_cols], 0.0, atol=1e-12)


def test_motion_bad_windows_raise():
    pos = np.zeros((20, len(CANONICAL_JOINTS), 3))
    with pytest.raises(ArgumentError):
        motion_features(pos, 30.0, canonical_indices(), np.array([[[0.0, 50.0]]]))
    with pytest.raises(ArgumentError):
        motion_features(pos, 30.0, canonical_indices()[:5], np.array([[[0.0, 5.0]]]))


# ----------------------------------------------------------------- normaliser

def test_normaliser_maps_corpus_range_to_unit_interval():
    rng = np.random.default_rng(8)
    corpus = rng.normal(size=(40, 6, 5)) * [1, 2, 3, 4, 5] + [0, -3, 10, 1, 0]
    corpus[..., 4] = 7.0                              # constant feature
    nz = fit_normaliser(corpus)
    assert nz.shape == (2, 5)
    np.testing.assert_allclose(nz[0], corpus.reshape(-1, 5).min(0))
    np.testing.assert_allclose(nz[1], corpus.reshape(-1, 5).max(0))
    out = normalise(corpus, nz)
    assert out.shape == corpus.shape and out.dtype == np.float32
    np.testing.assert_allclose(out.reshape(-1, 5)[:, :4].min(0), 0.0, atol=1e-7)
    np.testing.assert_allclose(out.reshape(-1, 5)[:, :4].max(0), 1.0, atol=1e-6)
    np.testing.assert_array_equal(out[..., 4], 0.0)
    # a non-negative feature with corpus minimum 0 is the paper's x / max
    pos = np.abs(corpus[..., :1]); pos[0, 0, 0] = 0.0
    np.testing.assert_allclose(normalise(pos, fit_normaliser(pos))[..., 0], pos[..., 0] / pos.max(), rtol=1e-6)
    # new music beyond the corpus range is clipped (or not)
    new = nz[1] + 1.0
    np.testing.assert_array_equal(normalise(new, nz)[:4], 1.0)
    assert np.all(normalise(new, nz, clip=False)[:4] > 1.0)
    with pytest.raises(ArgumentError):
        normalise(corpus, nz[:, :3])


def test_mean_ranks_match_scipy():
    from scipy.stats import rankdata

    from dancekit.descriptors import mean_ranks

    rng = np.random.default_rng(2)
    for x in (rng.standard_normal(50), rng.integers(0, 5, 40).astype(float), np.ones(7), np.array([3.0]),
              np.array([2.0, -1.0, 2.0, 2.0, -5.0])):
        np.testing.assert_array_equal(mean_ranks(x), rankdata(x))


def test_numpy_filters_and_distances_match_scipy():
    """dancekit.filters (synth does not import scipy.ndimage) and descriptors'
    euclidean_distances (nor scipy.spatial) give scipy's results."""
    import scipy.ndimage as nd
    from scipy.spatial.distance import cdist

    from dancekit import filters
    from dancekit.descriptors import euclidean_distances

    rng = np.random.default_rng(4)
    for n in (1, 2, 7, 64, 301):
        x = np.cumsum(rng.standard_normal(n))
        for size in (1, 2, 3, 4, 65, 100):
            np.testing.assert_allclose(filters.uniform_filter1d(x, size), nd.uniform_filter1d(x, size, mode="nearest"),
                                       rtol=1e-10, atol=1e-10)
            np.testing.assert_array_equal(filters.maximum_filter1d(x, size), nd.maximum_filter1d(x, size, mode="nearest"))
        for sigma in (0.1, 0.7, 2.5, 6.25, 30.0):
            np.testing.assert_allclose(filters.gaussian_filter1d(x, sigma), nd.gaussian_filter1d(x, sigma, mode="nearest"),
                                       rtol=1e-10, atol=1e-10)
    for f in (filters.uniform_filter1d, filters.maximum_filter1d):
        assert f(np.zeros(0), 3).shape == (0,)
    assert filters.gaussian_filter1d(np.zeros(0), 2.0).shape == (0,)
    a, b = rng.standard_normal((40, 38)), rng.standard_normal((300, 38))
    np.testing.assert_allclose(euclidean_distances(a, b, block_bytes=10_000), cdist(a, b), rtol=1e-13)


@pytest.mark.parametrize("block", [1, 3, 7, 4096])
def test_window_means_in_blocks_are_the_whole_songs_running_sums(block):
    # the running sum kept only where the windows need it, block by block, is the whole
    # song's float64 cumsum to the bit, ends of the song included
    from dancekit.feature.music import _window_means

    rng = np.random.default_rng(block)
    frames = rng.random((23, 5)).astype(np.float32)
    t0 = np.array([0, 0, 4, 10, 22, 5, 21])
    count = np.array([1, 23, 6, 13, 1, 3, 2])
    c = np.zeros((24, 5))
    np.cumsum(frames, axis=0, dtype=np.float64, out=c[1:])
    expected = (c[t0 + count] - c[t0]) / count[:, None]
    assert np.array_equal(_window_means(frames, t0, count, block=block), expected)
    with pytest.raises(ArgumentError, match="windows reach frame 24 of 23"):
        _window_means(frames, np.array([20]), np.array([4]), block=block)
