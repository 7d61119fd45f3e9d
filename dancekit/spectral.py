"""The audio front end: power spectrogram, mel and chroma filter banks, onset
strength, global tempo, MFCC and Ward segmentation, in numpy only.

Why not librosa here: importing librosa's spectral, onset and beat modules costs
3-4 s in every fresh process (scipy.signal, and numba kernels compiled or loaded
at import), more than the whole analysis of a 3-minute song. These functions
follow librosa 0.11's definitions and defaults (the names say which), so packs,
caches and results stay as they were; ``tests/test_spectral.py`` checks each one
against librosa on real music. librosa stays the reference (tests, benchmarks).

Data flow: samples (N,) -> :func:`analyse` (one STFT) -> :class:`Spectrum`
(power and 128-band mel dB) -> onset strength, tempo, MFCC, chroma. Frames are
centred: frame ``t`` is at ``t * hop / sr`` seconds, ``T = 1 + N // hop``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

#: librosa's defaults for the spectrogram (samples).
N_FFT = 2048
HOP = 512
#: Frames per FFT block (bounds the float64 frame buffer at ~16 MiB).
_BLOCK = 1024


@dataclass(frozen=True, eq=False)
class Spectrum:
    """One song's short-time analysis, computed once and read by every feature.

    Parameters
    ----------
    power : ndarray, (1 + n_fft // 2, T) float32, |STFT|^2 (periodic Hann window,
        zero padded, centred frames)
    mel_db : ndarray, (128, T) float32, slaney mel bands 0..sr/2 in dB re 1, top 80 dB
    sample_rate : int, Hz
    n_fft, hop : int, samples
    """

    power: np.ndarray
    mel_db: np.ndarray
    sample_rate: int
    n_fft: int = N_FFT
    hop: int = HOP


def hann(n: int) -> np.ndarray:
    """Periodic Hann window of ``n`` samples (float64; ``scipy.signal.get_window('hann', n)``)."""
    return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)


def power_spectrogram(samples: np.ndarray, n_fft: int = N_FFT, hop: int = HOP) -> np.ndarray:
    """``|STFT|^2`` as ``librosa.stft(y, n_fft, hop) -> abs -> **2`` computes it.

    Parameters
    ----------
    samples : (N,) mono audio
    n_fft, hop : int, samples

    Returns
    -------
    ndarray, (1 + n_fft // 2, 1 + N // hop) float32
    """
    y = np.asarray(samples, dtype=np.float32)
    padded = np.pad(y, n_fft // 2, mode="constant")
    frames = np.lib.stride_tricks.sliding_window_view(padded, n_fft)[::hop]
    window = hann(n_fft)
    out = np.empty((n_fft // 2 + 1, len(frames)), dtype=np.float32)
    for s in range(0, len(frames), _BLOCK):
        spec = np.fft.rfft(frames[s:s + _BLOCK] * window, axis=1).astype(np.complex64)
        out[:, s:s + _BLOCK] = (np.abs(spec) ** 2).T
    return out


#: Slaney's mel scale: 200/3 Hz per mel up to 1 kHz (mel 15), then 27 mels per
#: factor 6.4 (the constants written as librosa writes them, so values agree to the bit).
_MEL_HZ = 200.0 / 3
_LOG_HZ = 1000.0
_LOG_MEL = _LOG_HZ / _MEL_HZ
_LOG_STEP = np.log(6.4) / 27.0


def hz_to_mel(hz, htk: bool = False) -> np.ndarray:
    """Slaney's mel scale: linear below 1 kHz, logarithmic above (``htk``:
    ``2595 log10(1 + f / 700)``)."""
    f = np.atleast_1d(np.asarray(hz, dtype=np.float64))
    if htk:
        return 2595.0 * np.log10(1.0 + f / 700.0)
    mel = f / _MEL_HZ
    hi = f >= _LOG_HZ
    mel[hi] = _LOG_MEL + np.log(f[hi] / _LOG_HZ) / _LOG_STEP
    return mel


def mel_to_hz(mel, htk: bool = False) -> np.ndarray:
    """Inverse of :func:`hz_to_mel`."""
    m = np.atleast_1d(np.asarray(mel, dtype=np.float64))
    if htk:
        return 700.0 * (10.0 ** (m / 2595.0) - 1.0)
    hz = _MEL_HZ * m
    hi = m >= _LOG_MEL
    hz[hi] = _LOG_HZ * np.exp(_LOG_STEP * (m[hi] - _LOG_MEL))
    return hz


def mel_frequencies(n_mels: int, fmin: float = 0.0, fmax: float = 11025.0, htk: bool = False) -> np.ndarray:
    """(n_mels,) Hz, evenly spaced on the mel scale from ``fmin`` to ``fmax``."""
    return mel_to_hz(np.linspace(hz_to_mel(fmin, htk)[0], hz_to_mel(fmax, htk)[0], n_mels), htk)


@lru_cache(maxsize=16)
def mel_filters(sample_rate: int, n_fft: int, n_mels: int = 128, fmax: float | None = None,
                htk: bool = False, area_norm: bool = True) -> np.ndarray:
    """(n_mels, 1 + n_fft // 2) float32 triangular mel filters from 0 Hz to
    ``fmax`` (default Nyquist), each scaled to unit area (slaney) unless not
    ``area_norm`` (peak 1) (``librosa.filters.mel``, ``norm="slaney"`` or None). Read-only."""
    fmax = sample_rate / 2.0 if fmax is None else float(fmax)
    freqs = np.fft.rfftfreq(n_fft, 1.0 / sample_rate)
    edges = mel_frequencies(n_mels + 2, 0.0, fmax, htk)
    width = np.diff(edges)
    ramps = edges[:, None] - freqs[None, :]
    rise = -ramps[:-2] / width[:-1, None]
    fall = ramps[2:] / width[1:, None]
    out = np.maximum(0.0, np.minimum(rise, fall)).astype(np.float32)
    if area_norm:
        out = (out * (2.0 / (edges[2:] - edges[:-2]))[:, None]).astype(np.float32)
    out.flags.writeable = False
    return out


@lru_cache(maxsize=16)
def chroma_filters(sample_rate: int, n_fft: int, n_chroma: int = 12) -> np.ndarray:
    """(n_chroma, 1 + n_fft // 2) float32 chroma filters at standard tuning
    (``librosa.filters.chroma``: a Gaussian bump per pitch class, width one bin
    spacing, each FFT bin's weights unit-norm, weighted by a Gaussian over
    octaves centred on octave 5, two octaves wide; C first). Read-only."""
    freqs = np.linspace(0.0, sample_rate, n_fft, endpoint=False)[1:]
    bins = n_chroma * np.log2(freqs / (440.0 / 16.0))
    bins = np.concatenate(([bins[0] - 1.5 * n_chroma], bins))
    widths = np.concatenate((np.maximum(np.diff(bins), 1.0), [1.0]))
    half = np.round(n_chroma / 2.0)
    d = np.remainder(bins[None, :] - np.arange(n_chroma)[:, None] + half + 10 * n_chroma, n_chroma) - half
    w = np.exp(-0.5 * (2.0 * d / widths[None, :]) ** 2)
    norm = np.sqrt(np.sum(w ** 2, axis=0, keepdims=True))
    w = w / np.where(norm < np.finfo(np.float64).tiny, 1.0, norm)
    w = w * np.exp(-0.5 * ((bins / n_chroma - 5.0) / 2.0) ** 2)[None, :]
    w = np.roll(w, -3 * (n_chroma // 12), axis=0)
    out = np.ascontiguousarray(w[:, : 1 + n_fft // 2], dtype=np.float32)
    out.flags.writeable = False
    return out


def power_to_db(power: np.ndarray, ref: float | str = 1.0, amin: float = 1e-10, top_db: float = 80.0):
    """``10 log10(max(amin, S) / ref)``, floored ``top_db`` below its peak;
    ``ref="max"`` is the largest value (``librosa.power_to_db``). Same dtype as ``power``."""
    S = np.asarray(power)
    ref_value = np.max(S) if ref == "max" else abs(float(ref))
    db = 10.0 * np.log10(np.maximum(amin, S))
    db -= 10.0 * np.log10(np.maximum(amin, ref_value))
    return np.maximum(db, db.max() - top_db)


def analyse(samples: np.ndarray, sample_rate: int, n_fft: int = N_FFT, hop: int = HOP) -> Spectrum:
    """The :class:`Spectrum` of a song (one STFT)."""
    power = power_spectrogram(samples, n_fft, hop)
    mel = mel_filters(int(sample_rate), n_fft, 128) @ power
    return Spectrum(power, power_to_db(mel), int(sample_rate), n_fft, hop)


def analysis(samples: np.ndarray, sample_rate: int, hop: int = HOP, spectrum: Spectrum | None = None) -> Spectrum:
    """``spectrum`` when it is this song's analysis at ``hop`` (the caller's, computed
    once), else :func:`analyse` now."""
    if spectrum is not None and spectrum.hop == hop and spectrum.sample_rate == int(sample_rate):
        return spectrum
    return analyse(samples, sample_rate, hop=hop)


def onset_strength(bands_db: np.ndarray, n_fft: int = N_FFT, hop: int = HOP, aggregate: str = "mean"):
    """Onset strength of a (bands, T) dB spectrogram: the positive first
    difference over frames, averaged (or ``median``) over bands, delayed to the
    centred frames (``librosa.onset.onset_strength(S=...)``, lag 1).

    Returns
    -------
    ndarray, (T,) same float type as ``bands_db``
    """
    S = np.atleast_2d(bands_db)
    flux = np.maximum(0.0, S[:, 1:] - S[:, :-1])
    agg = {"mean": np.mean, "median": np.median}[aggregate]
    env = agg(flux, axis=0)
    lead = 1 + n_fft // (2 * hop)
    return np.concatenate([np.zeros(lead, dtype=env.dtype), env])[: S.shape[1]]


def _next_fast_len(n: int) -> int:
    """Smallest 2-3-5-smooth integer >= n (``scipy.fft.next_fast_len(n, real=True)``)."""
    best = 1 << max(0, int(np.ceil(np.log2(max(n, 1)))))
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            m = p35
            while m < n:
                m *= 2
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best


#: Onset frames per block of :func:`tempogram`'s autocorrelations.
TEMPOGRAM_CHUNK = 256


def tempogram(env: np.ndarray, sample_rate: int, hop: int = HOP, ac_seconds: float = 8.0,
              frame_rows: bool = False):
    """Mean autocorrelation tempogram of an onset envelope: 8 s Hann-windowed
    autocorrelations at every frame, each divided by its largest value, averaged
    over the song (``librosa.feature.tempogram`` then its mean).

    Returns
    -------
    bpms : ndarray, (L,) tempo of each lag (lag 0: inf)
    strength : ndarray, (L,) mean normalised autocorrelation per lag
    rows : ndarray, (T, L) float64, every frame's normalised autocorrelation (the
        frame-wise tempogram), only with ``frame_rows=True``
    """
    x = np.asarray(env, dtype=np.float64)
    win = int(int(ac_seconds * sample_rate) // hop)
    n = len(x)
    padded = np.pad(x, win // 2, mode="linear_ramp", end_values=(0, 0))
    frames = np.lib.stride_tricks.sliding_window_view(padded, win)[:n]
    window = hann(win)
    size = _next_fast_len(2 * win - 1)
    ac = np.empty((n, win))
    # TEMPOGRAM_CHUNK frames at a time: the spectra of a whole song at once are ~80 MB of
    # fresh pages (a 3-min song: first call 0.22 -> 0.11 s, warm 0.085 -> 0.047 s), and the
    # normalised rows land in ``ac`` so the mean is the same sum.
    for s in range(0, n, TEMPOGRAM_CHUNK):
        spec = np.fft.rfft(frames[s:s + TEMPOGRAM_CHUNK] * window, n=size, axis=1)
        block = np.fft.irfft(spec.real ** 2 + spec.imag ** 2, n=size, axis=1)[:, :win]
        peak = np.max(np.abs(block), axis=1, keepdims=True)
        ac[s:s + TEMPOGRAM_CHUNK] = block / np.where(peak < np.finfo(np.float64).tiny, 1.0, peak)
    bpms = np.empty(win)
    bpms[0] = np.inf
    bpms[1:] = 60.0 * sample_rate / (hop * np.arange(1.0, win))
    if frame_rows:
        return bpms, ac.mean(axis=0), ac
    return bpms, ac.mean(axis=0)


def tempo(env: np.ndarray, sample_rate: int, hop: int = HOP, start_bpm: float = 120.0,
          std_bpm: float = 1.0, max_bpm: float = 320.0, tempogram_=None) -> float:
    """Global tempo (BPM) of an onset envelope: the peak of its :func:`tempogram`
    weighted by a log-normal prior around ``start_bpm`` (``std_bpm`` octaves)
    (``librosa.feature.tempo``). ``tempogram_``: the envelope's tempogram when the
    caller has it (asking twice with other priors costs one tempogram)."""
    bpms, strength = tempogram(env, sample_rate, hop) if tempogram_ is None else tempogram_
    return tempo_peak(bpms, strength, start_bpm, std_bpm, max_bpm)


def tempo_peak(bpms: np.ndarray, strength: np.ndarray, start_bpm: float = 120.0, std_bpm: float = 1.0,
               max_bpm: float = 320.0) -> float:
    """The peak (BPM) of a tempogram ``strength (L,)`` over the tempi ``bpms (L,)`` under
    :func:`tempo`'s log-normal prior."""
    with np.errstate(divide="ignore", invalid="ignore"):
        prior = -0.5 * ((np.log2(bpms) - np.log2(start_bpm)) / std_bpm) ** 2
    prior[: int(np.argmax(bpms < max_bpm))] = -np.inf
    return float(bpms[int(np.argmax(np.log1p(1e6 * strength) + prior))])


@lru_cache(maxsize=4)
def _dct_matrix(n: int) -> np.ndarray:
    """(n, n) orthonormal DCT-II matrix: row k is the k-th cosine."""
    k = np.arange(n)[:, None]
    m = np.cos(np.pi * k * (2 * np.arange(n)[None, :] + 1) / (2 * n)) * np.sqrt(2.0 / n)
    m[0] /= np.sqrt(2.0)
    m.flags.writeable = False
    return m


def mfcc(spectrum: Spectrum, n_mfcc: int = 13) -> np.ndarray:
    """(n_mfcc, T) float32 MFCCs: the orthonormal DCT-II of the 128-band mel dB
    spectrogram (``librosa.feature.mfcc``)."""
    S = spectrum.mel_db
    return (_dct_matrix(S.shape[0])[:n_mfcc] @ S.astype(np.float64)).astype(np.float32)


def chroma(spectrum: Spectrum) -> np.ndarray:
    """(12, T) float32 chroma, each frame divided by its largest pitch class
    (``librosa.feature.chroma_stft(tuning=0)``)."""
    raw = chroma_filters(spectrum.sample_rate, spectrum.n_fft) @ spectrum.power
    peak = np.max(np.abs(raw), axis=0, keepdims=True)
    return raw / np.where(peak < np.finfo(np.float32).tiny, 1.0, peak)


def ward_segments(X: np.ndarray, k: int, contiguous: bool = True) -> np.ndarray:
    """Ward clustering of the rows of ``X`` into ``k`` clusters: repeatedly merge
    the two clusters whose merge adds least within-cluster variance,
    ``n_a n_b / (n_a + n_b) |mean_a - mean_b|^2`` (ties to the first pair); with
    ``contiguous``, only neighbouring runs of rows merge (a time segmentation, as
    ``librosa.segment.agglomerative`` does through scikit-learn).

    Parameters
    ----------
    X : (n, d) float
    k : int, 1 <= k <= n

    Returns
    -------
    labels : ndarray, (n,) int, cluster of each row; with ``contiguous`` the
        clusters are runs numbered in time order
    """
    X = np.asarray(X, dtype=np.float64)
    n = len(X)
    k = int(np.clip(k, 1, max(n, 1)))
    members = [[i] for i in range(n)]
    size = np.ones(n)
    total = X.copy()  # feature sums per cluster (means = total / size)
    while len(members) > k:
        mean = total / size[:, None]
        if contiguous:
            costs = size[:-1] * size[1:] / (size[:-1] + size[1:]) * np.sum((mean[:-1] - mean[1:]) ** 2, axis=1)
            a = int(np.argmin(costs))
            b = a + 1
        else:
            pair = size[:, None] * size[None, :] / (size[:, None] + size[None, :])
            costs = pair * np.sum((mean[:, None, :] - mean[None, :, :]) ** 2, axis=2)
            costs[np.tril_indices(len(size))] = np.inf
            a, b = np.unravel_index(int(np.argmin(costs)), costs.shape)
        total[a] += total[b]
        size[a] += size[b]
        members[a] += members.pop(b)
        total, size = np.delete(total, b, axis=0), np.delete(size, b)
    labels = np.empty(n, dtype=int)
    for c, rows in enumerate(sorted(members, key=min)):
        labels[rows] = c
    return labels


def segment_means(X: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Column means of ``X`` (d, T) over the spans ``[0, s_0), [s_0, s_1), ...,
    [s_last, T)`` (``librosa.util.sync(X, starts)``; repeated or out-of-range
    starts are dropped). Returns (d, spans)."""
    X = np.asarray(X)
    T = X.shape[1]
    cuts = np.unique(np.clip(np.asarray(starts, dtype=int), 0, T))
    cuts = np.concatenate(([0], cuts[(cuts > 0) & (cuts < T)], [T]))
    return np.stack([X[:, a:b].mean(axis=1) for a, b in zip(cuts[:-1], cuts[1:])], axis=1).astype(X.dtype)


def resample(samples: np.ndarray, source_rate: int, target_rate: int) -> np.ndarray:
    """Resample with soxr's high-quality filter to ``ceil(N * target / source)``
    samples (``librosa.resample(res_type="soxr_hq")``)."""
    import soxr

    y = np.asarray(samples)
    if source_rate == target_rate:
        return y
    n = int(np.ceil(len(y) * float(target_rate) / source_rate))
    out = soxr.resample(y, source_rate, target_rate, quality="soxr_hq")
    out = out[:n] if len(out) >= n else np.pad(out, (0, n - len(out)))
    return np.asarray(out, dtype=y.dtype)
