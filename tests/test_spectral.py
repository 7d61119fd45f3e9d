"""dancekit's numpy audio front end against librosa, its reference (on real music)."""
from __future__ import annotations

import numpy as np
import pytest

from dancekit import spectral as sp

SR = 22050


@pytest.fixture(scope="module")
def song():
    from tests.datapaths import data_dir

    from dancekit.audio import load_audio

    audio = load_audio(data_dir("music", "supertuxkart-data", "hacienda.ogg"), sample_rate=SR)
    return audio.samples[: 60 * SR]


def _close(ours, ref, rtol=2e-5, atol_frac=1e-6):
    ref = np.asarray(ref)
    assert ours.shape == ref.shape
    np.testing.assert_allclose(ours, ref, rtol=rtol, atol=atol_frac * float(np.abs(ref).max()))


def test_filter_banks_match_librosa():
    import librosa

    for n_mels, fmax in ((128, None), (64, 8000.0), (24, None)):
        ours = sp.mel_filters(SR, 2048, n_mels, fmax)
        ref = librosa.filters.mel(sr=SR, n_fft=2048, n_mels=n_mels, fmax=fmax)
        assert ours.dtype == ref.dtype
        np.testing.assert_array_equal(ours, ref)
    np.testing.assert_array_equal(sp.mel_filters(SR, 1024, 24, SR / 2, htk=True, area_norm=False),
                                  librosa.filters.mel(sr=SR, n_fft=1024, n_mels=24, fmax=SR / 2, norm=None, htk=True))
    np.testing.assert_allclose(sp.chroma_filters(SR, 2048), librosa.filters.chroma(sr=SR, n_fft=2048, tuning=0.0),
                               rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(sp.mel_frequencies(64, fmax=8000.0), librosa.mel_frequencies(n_mels=64, fmax=8000.0))


def test_spectrogram_onsets_and_features_match_librosa(song):
    import librosa

    power = sp.power_spectrogram(song)
    ref = np.abs(librosa.stft(song, n_fft=2048, hop_length=512)) ** 2
    assert power.dtype == np.float32
    _close(power, ref, rtol=1e-4, atol_frac=1e-6)
    spec = sp.analyse(song, SR)
    for agg, fn in (("mean", np.mean), ("median", np.median)):
        ours = sp.onset_strength(spec.mel_db, aggregate=agg)
        _close(ours, librosa.onset.onset_strength(y=song, sr=SR, aggregate=fn), rtol=1e-3, atol_frac=1e-4)
    _close(sp.mfcc(spec, 13), librosa.feature.mfcc(y=song, sr=SR, n_mfcc=13), rtol=1e-3, atol_frac=1e-4)
    _close(sp.chroma(spec), librosa.feature.chroma_stft(y=song, sr=SR, tuning=0.0), rtol=1e-3, atol_frac=1e-4)
    low = sp.power_to_db(sp.mel_filters(SR, 2048, 64, 8000.0) @ spec.power, ref="max")
    ref_low = librosa.power_to_db(librosa.feature.melspectrogram(y=song, sr=SR, n_mels=64, fmax=8000.0), ref=np.max)
    _close(low, ref_low, rtol=1e-4, atol_frac=1e-4)


def test_tempo_matches_librosa(song):
    import librosa

    env = librosa.onset.onset_strength(y=song, sr=SR, aggregate=np.median).astype(np.float64)
    for start, std in ((120.0, 1.0), (90.0, 0.1), (170.0, 0.1), (60.0, 1.0)):
        ref = float(librosa.feature.tempo(onset_envelope=env, sr=SR, start_bpm=start, std_bpm=std)[0])
        assert sp.tempo(env, SR, start_bpm=start, std_bpm=std) == pytest.approx(ref, rel=1e-12)


def test_next_fast_len_matches_scipy():
    import scipy.fft

    for n in list(range(1, 400)) + [687, 1023, 4097, 12345]:
        assert sp._next_fast_len(n) == scipy.fft.next_fast_len(n, real=True), n


def test_ward_segments_match_librosa_and_sklearn():
    import librosa
    from sklearn.cluster import AgglomerativeClustering

    rng = np.random.default_rng(3)
    for trial in range(6):
        n, d = int(rng.integers(20, 120)), int(rng.integers(2, 26))
        X = np.cumsum(rng.standard_normal((n, d)), axis=0)  # a drifting sequence, like music segments
        k = int(rng.integers(2, 12))
        labels = sp.ward_segments(X, k)
        starts = np.flatnonzero(np.diff(labels, prepend=-1))
        np.testing.assert_array_equal(starts, librosa.segment.agglomerative(X.T, k))
        free = sp.ward_segments(X[:12], 4, contiguous=False)
        raw = AgglomerativeClustering(n_clusters=4).fit_predict(X[:12])
        # the same partition (label numbers aside)
        assert len({(a, b) for a, b in zip(free, raw)}) == 4


def test_segment_means_and_resample_match_librosa(song):
    import librosa

    X = np.random.default_rng(0).standard_normal((5, 300)).astype(np.float32)
    for starts in ([40, 90, 90, 200, 299], [0, 10, 400], [1, 2, 3]):
        np.testing.assert_array_equal(sp.segment_means(X, np.array(starts)),
                                      librosa.util.sync(X, np.array(starts), aggregate=np.mean))
    y = song[: 5 * SR]
    np.testing.assert_array_equal(sp.resample(y, SR, 44100), librosa.resample(y, orig_sr=SR, target_sr=44100))
    np.testing.assert_array_equal(sp.resample(y, 44100, 16000), librosa.resample(y, orig_sr=44100, target_sr=16000))
