"""Per-window music features, 38 per window (paper 3.2, METHOD.md step 2).

Eight basic features, as in MIRtoolbox (the paper's [30]) and Pampalk's
music-similarity features (the paper's [19]). The first six are *curves* over
an axis; each is summarised by six statistics of the curve (below). RMS
energy and low-energy rate are one scalar each. 6 x 6 + 2 = 38.

Frame analysis (done once per song, never per window)
-----------------------------------------------------
- hop ``h = round(0.01161 * sr)`` samples (256 at 22050 Hz, ~11.6 ms), frame
  ``t`` centred at ``t * h / sr`` seconds, ``T = 1 + N // h`` frames.
- STFT: periodic Hann window of ``n_fft`` = the power of two >= ``4 h``
  samples (1024 at 22050 Hz), zero padded at both ends (centred frames),
  magnitudes scaled by ``2 / sum(window)`` so that a bin-centred sine of
  amplitude A reads A in its bin.
- Frame RMS: root mean square of the samples in ``[t h - h, t h + h)`` (zero
  outside the song).
- Mel bands: 24 triangular bands (peak weight 1) over 0..Nyquist; band power
  in dB re full scale, floored at -100 dB.

A window ``[a, b)`` seconds owns the frames whose centre lies in it (at least
one frame). The window's mean spectrum and spectrum histogram are means over
those frames, computed for all windows at once from running sums over the
frames; the context curves (5, 6) are computed only at the windows' centres. Cost: one STFT of the song plus O(windows) work.

The six curves of a window
--------------------------
1. ``envelope``: the frame RMS over the window's frames (axis: time in the
   window, 0 at the first frame, 1 at the last).
2. ``spectrum``: mean magnitude spectrum of the window's frames, bins
   0..n_fft/2 (axis: frequency / Nyquist, so the spectral centroid times
   ``sr / 2`` is in Hz).
3. ``cepstrum``: real cepstrum of the window's mean magnitude spectrum (the
   inverse FFT of its natural log, magnitudes floored at 1e-5, -100 dB);
   quefrencies 1..n_fft/2 samples (c0, the log level, is dropped; axis:
   quefrency / (n_fft / 2)).
4. ``spectrum_histogram`` (Pampalk): the fraction of the window's (frame,
   band) mel cells whose level falls in each 3 dB bin from -90 to 0 dB (30
   bins; above 0 dB counts in the top bin, below -90 dB in none; axis: level).
5. ``periodicity_histogram``: local periodicity of the onset envelope (mean
   positive dB mel flux per frame): the autocorrelation of the Hann-windowed
   onset envelope over a 3 s context centred on the window's centre,
   normalised by its lag-0 value, lags 1 frame .. 3 s (a window is shorter
   than a beat, so its periodicity needs context; axis: lag).
6. ``fluctuation_pattern`` (Pampalk): the amplitude modulation spectrum of the
   loudness (mean mel level above -90 dB) over the same 3 s centred context
   (mean removed, Hann window, the song's first/last value held beyond its
   ends), modulation frequencies up to 10 Hz, weighted by Fastl's
   fluctuation strength ``1 / (f/4 + 4/f)`` (axis: modulation frequency).

Six statistics of a curve ``y_i`` on axis ``x_i`` in [0, 1] (``i`` = 0..L-1)
--------------------------------------------------------------------------
With ``p_i = |y_i| / sum |y|`` (the curve as a distribution):
``zcr``: fraction of the L-1 neighbour pairs where ``y - mean(y)`` changes
sign (a mean-crossing rate, since most curves are non-negative; a value
counts as above the mean only when it exceeds it by more than 1e-7 max|y|,
so rounding noise on a constant curve crosses nothing);
``centroid`` = sum p x; ``spread`` = sqrt(sum p (x - centroid)^2);
``kurtosis`` = sum p (x - centroid)^4 / spread^4 (0 when spread < 1e-6);
``flatness`` = geometric mean of ``max(|y|, 1e-3 max|y|)`` / arithmetic mean
of |y| (in [0, 1]; the floor keeps empty histogram bins and spectral nulls
from pinning it to 0);
``entropy`` = -sum p ln p / ln L (in [0, 1]; 0 when L = 1).

The paper takes the six statistics "over all frames in a window"; dancekit
reads that as statistics of the window's curve, with the frequency-domain
curves averaged over the window's frames first (the envelope is itself the
sequence over the frames).

Silence and constant windows
----------------------------
A curve whose largest |y| is below 1e-10 (silence) gets all six statistics 0.
A one-frame envelope has x = 0. ``rms_energy`` is the RMS of the window's
samples; ``low_energy_rate`` is the fraction of the window's frames whose RMS
is below (1 - 1e-6) times their mean (0 for silent or constant windows). No
feature is NaN or infinite for finite input.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy import fft as _fft

from dancekit.errors import ArgumentError, AudioError
from dancekit.spectral import hann
from dancekit.feature.normalise import fit_normaliser, normalise

__all__ = [
    "MUSIC_FEATURE_NAMES", "BASIC_CURVES", "STATISTICS", "music_features",
    "frame_parameters", "curve_statistics", "fit_normaliser", "normalise",
]

BASIC_CURVES: tuple[str, ...] = (
    "envelope", "spectrum", "cepstrum", "spectrum_histogram",
    "periodicity_histogram", "fluctuation_pattern",
)
STATISTICS: tuple[str, ...] = ("zcr", "centroid", "spread", "kurtosis", "flatness", "entropy")
MUSIC_FEATURE_NAMES: tuple[str, ...] = tuple(
    f"{c}_{s}" for c in BASIC_CURVES for s in STATISTICS) + ("rms_energy", "low_energy_rate")

_N_MELS = 24
_DB_FLOOR = -100.0
_SH_LOW, _SH_STEP, _SH_BINS = -90.0, 3.0, 30
_CONTEXT_SECONDS = 3.0
_FP_MAX_HZ = 10.0
_LOG_FLOOR = 1e-5
_SILENT = 1e-10
_FLAT_FLOOR = 1e-3  # flatness: |y| floored at 1e-3 of the curve's max (60 dB range)
_BLOCK = 4096  # frames per FFT block and per running-sum block (bounds memory)


def frame_parameters(sample_rate: int) -> tuple[int, int]:
    """Hop and FFT size (samples) used at ``sample_rate`` Hz: ``(hop, n_fft)``."""
    hop = max(1, int(round(0.01161 * sample_rate)))
    n_fft = 1 << int(np.ceil(np.log2(4 * hop)))
    return hop, n_fft


@lru_cache(maxsize=8)
def _mel_filters(sample_rate: int, n_fft: int) -> np.ndarray:
    from dancekit.spectral import mel_filters

    fb = mel_filters(sample_rate, n_fft, _N_MELS, sample_rate / 2.0, htk=True, area_norm=False)
    return np.ascontiguousarray(fb.T.astype(np.float32))  # (bins, mels)


def curve_statistics(y: np.ndarray, lengths: np.ndarray | None = None) -> np.ndarray:
    """The six statistics of each row's curve (see the module docstring).

    Parameters
    ----------
    y : np.ndarray, shape (M, L)
        One curve per row on the axis ``x_i = i / (n - 1)``.
    lengths : np.ndarray of int, shape (M,), optional
        Valid length ``n`` of each row (a prefix of it); default all L.

    Returns
    -------
    np.ndarray, shape (M, 6), float64
        zcr, centroid, spread, kurtosis, flatness, entropy.

    Notes
    -----
    The moments come from one matrix product of ``|y|`` with the powers
    ``i^0..i^4`` of the index, then central moments from raw ones (float64;
    the axis is in [0, 1], so the cancellation costs little precision).
    """
    y = np.asarray(y, dtype=np.float64)
    M, L = y.shape
    if lengths is None:
        n = np.full(M, L, dtype=np.int64)
        valid = None
        a = np.abs(y)
    else:
        n = np.clip(np.asarray(lengths, dtype=np.int64), 1, L)
        valid = np.arange(L)[None, :] < n[:, None]
        a = np.where(valid, np.abs(y), 0.0)
    nf = n.astype(np.float64)
    scale = a.max(axis=1)
    live = scale >= _SILENT
    idx = np.arange(L, dtype=np.float64)
    raw = a @ np.stack([np.ones(L), idx, idx ** 2, idx ** 3, idx ** 4], axis=1)  # (M, 5)
    total = raw[:, 0]
    safe_total = np.where(live, total, 1.0)
    step = 1.0 / np.maximum(nf - 1.0, 1.0)
    e1 = raw[:, 1] / safe_total * step
    e2 = raw[:, 2] / safe_total * step ** 2
    e3 = raw[:, 3] / safe_total * step ** 3
    e4 = raw[:, 4] / safe_total * step ** 4
    centroid = e1
    var = np.maximum(e2 - e1 * e1, 0.0)
    spread = np.sqrt(var)
    m4 = np.maximum(e4 - 4 * e1 * e3 + 6 * e1 * e1 * e2 - 3 * e1 ** 4, 0.0)
    kurt = np.where(spread >= 1e-6, m4 / np.maximum(var * var, 1e-300), 0.0)

    la = np.log(np.maximum(a, 1e-300))
    lf = np.maximum(la, np.log(np.maximum(_FLAT_FLOOR * scale, 1e-300))[:, None])
    if valid is not None:
        la = np.where(valid, la, 0.0)
        lf = np.where(valid, lf, 0.0)
    geo = np.exp(lf.sum(axis=1) / nf)
    flat = geo / np.where(live, total / nf, 1.0)
    # sum p ln p = (sum a ln a) / S - ln S
    alna = (a * la).sum(axis=1)
    plogp = alna / safe_total - np.log(safe_total)
    ent = np.where(n > 1, -plogp / np.log(np.maximum(nf, 2.0)), 0.0)

    ysum = y.sum(axis=1) if valid is None else np.where(valid, y, 0.0).sum(axis=1)
    above = (y - (ysum / nf)[:, None]) > 1e-7 * scale[:, None]
    flips = above[:, 1:] != above[:, :-1]
    if valid is not None:
        flips &= valid[:, 1:]
    zcr = np.where(n > 1, flips.sum(axis=1) / np.maximum(nf - 1.0, 1.0), 0.0)

    out = np.stack([zcr, centroid, spread, kurt, np.clip(flat, 0.0, 1.0), np.clip(ent, 0.0, 1.0)], axis=1)
    out[~live] = 0.0
    return out


def _window_frames(bounds_s: np.ndarray, sample_rate: int, hop: int, n_frames: int):
    """First frame and frame count of each window (centres in [a, b))."""
    fr = sample_rate / hop
    t0 = np.ceil(bounds_s[:, 0] * fr - 1e-9).astype(np.int64)
    t1 = np.ceil(bounds_s[:, 1] * fr - 1e-9).astype(np.int64)
    t0 = np.clip(t0, 0, n_frames - 1)
    t1 = np.clip(np.maximum(t1, t0 + 1), 1, n_frames)
    return t0, t1 - t0


def _window_means(frames: np.ndarray, t0: np.ndarray, count: np.ndarray, block: int = _BLOCK) -> np.ndarray:
    """``(M, ...)`` float64 mean of ``frames (T, ...)`` over each window's frames
    ``t0 .. t0 + count - 1``, from running sums in float64 (one pass over the song).

    The running sum ``c[k] = frames[:k].sum()`` is accumulated ``block`` frames at a time,
    each block's accumulation starting from the sum so far, so its additions are the
    whole song's in the same order; only the rows the windows need are kept (a 462 s
    song's full running sum of the spectrum is 160 MB)."""
    need = np.unique(np.concatenate([t0, t0 + count]))  # rows of c, ascending
    if need.size and (need[0] < 0 or need[-1] > len(frames)):
        raise ArgumentError(f"windows reach frame {int(need[-1])} of {len(frames)}; cut them inside the song")
    rows = np.empty((len(need),) + frames.shape[1:])
    carry = np.zeros((1,) + frames.shape[1:])
    rows[need == 0] = 0.0
    for s in range(0, len(frames), block):
        e = min(len(frames), s + block)
        lo, hi = np.searchsorted(need, [s + 1, e + 1])  # needed rows c[s+1 .. e]
        part = np.cumsum(np.concatenate([carry, frames[s:e]], dtype=np.float64), axis=0)
        rows[lo:hi] = part[need[lo:hi] - s]
        carry = part[-1:]
    shape = (-1,) + (1,) * (frames.ndim - 1)
    at = np.searchsorted(need, np.stack([t0 + count, t0]))
    return (rows[at[0]] - rows[at[1]]) / count.reshape(shape)


def music_features(samples: np.ndarray, sample_rate: int, window_bounds: np.ndarray) -> np.ndarray:
    """Raw (un-normalised) music features of every window.

    Parameters
    ----------
    samples : np.ndarray, shape (N,), float
        Mono audio in [-1, 1].
    sample_rate : int
        Hz.
    window_bounds : np.ndarray, shape (P, 6, 2) (any ``(..., 2)``)
        Start and end of each window, seconds from the start of ``samples``.

    Returns
    -------
    np.ndarray, shape (P, 6, 38), float32
        In the order of :data:`MUSIC_FEATURE_NAMES`. Normalise with
        :func:`fit_normaliser` / :func:`normalise`.

    Raises
    ------
    AudioError
        No samples, or non-finite samples.
    ArgumentError
        Windows that are not ``(..., 2)``, end before they start, or lie
        outside the audio.
    """
    y = np.asarray(samples, dtype=np.float32).reshape(-1)
    sr = int(sample_rate)
    if y.size == 0:
        raise AudioError("music_features got no audio samples; load a non-empty audio file")
    if sr <= 0:
        raise ArgumentError(f"sample_rate {sample_rate} must be a positive number of Hz")
    if not np.all(np.isfinite(y)):
        raise AudioError("audio holds NaN or infinite samples; re-decode or re-export the file")
    wb = np.asarray(window_bounds, dtype=np.float64)
    if wb.ndim < 1 or wb.shape[-1] != 2:
        raise ArgumentError(f"window_bounds has shape {wb.shape}; expected (P, 6, 2) seconds")
    lead = wb.shape[:-1]
    wb = wb.reshape(-1, 2)
    hop, n_fft = frame_parameters(sr)
    duration = y.size / sr
    if wb.shape[0] == 0:
        return np.zeros(lead + (len(MUSIC_FEATURE_NAMES),), dtype=np.float32)
    if not np.all(np.isfinite(wb)) or np.any(wb[:, 1] < wb[:, 0]):
        raise ArgumentError("window_bounds must be finite with end >= start (seconds)")
    tol = hop / sr
    if wb.min() < -tol or wb.max() > duration + tol:
        raise ArgumentError(
            f"windows span {wb.min():.3f}..{wb.max():.3f} s but the audio lasts {duration:.3f} s; "
            "cut windows from this audio's own beats")

    T = 1 + y.size // hop
    M = wb.shape[0]
    t0, cnt = _window_frames(wb, sr, hop, T)

    # --- sample-domain energy: window RMS and frame RMS envelope ----------
    c2 = np.empty(y.size + 1)
    c2[0] = 0.0
    np.cumsum(np.square(y, dtype=np.float64), out=c2[1:])
    s0 = np.clip(np.round(wb[:, 0] * sr).astype(np.int64), 0, y.size)
    s1 = np.clip(np.round(wb[:, 1] * sr).astype(np.int64), 0, y.size)
    s1 = np.maximum(s1, np.minimum(s0 + 1, y.size))
    s0 = np.minimum(s0, s1 - 1)
    rms_energy = np.sqrt(np.maximum(c2[s1] - c2[s0], 0.0) / (s1 - s0))
    centres = np.arange(T, dtype=np.int64) * hop
    lo = np.clip(centres - hop, 0, y.size)
    hi = np.clip(centres + hop, 0, y.size)
    frame_rms = np.sqrt(np.maximum(c2[hi] - c2[lo], 0.0) / (2 * hop))

    # --- STFT, once for the song ------------------------------------------
    win = hann(n_fft)
    win = (win * (2.0 / win.sum())).astype(np.float32)         # amplitude-calibrated Hann
    pad = n_fft // 2
    yp = np.zeros(y.size + 2 * pad + n_fft, dtype=np.float32)
    yp[pad:pad + y.size] = y
    frames_all = np.lib.stride_tricks.sliding_window_view(yp, n_fft)[::hop][:T]
    nb = n_fft // 2 + 1
    mag = np.empty((T, nb), dtype=np.float32)
    for s in range(0, T, _BLOCK):
        e = min(T, s + _BLOCK)
        mag[s:e] = np.abs(_fft.rfft(frames_all[s:e] * win, axis=1))
    spec_mean = _window_means(mag, t0, cnt)                                     # (M, nb)
    mel_power = (mag * mag) @ _mel_filters(sr, n_fft)         # (T, mels)
    del mag
    mel_db = 10.0 * np.log10(np.maximum(mel_power, np.float32(10.0 ** (_DB_FLOOR / 10.0))))

    # --- cepstrum of the window's mean spectrum ----------------------------
    cep = _fft.irfft(np.log(np.maximum(spec_mean, _LOG_FLOOR)), n=n_fft, axis=1)[:, 1:n_fft // 2 + 1]

    # --- spectrum histogram ----------------------------------------------
    level = np.floor((mel_db - _SH_LOW) / _SH_STEP).astype(np.int64)
    keep = level >= 0
    level = np.minimum(level, _SH_BINS - 1)
    fidx = np.broadcast_to(np.arange(T)[:, None], level.shape)
    sh_frames = np.bincount((fidx * _SH_BINS + level)[keep], minlength=T * _SH_BINS)
    sh = _window_means(sh_frames.reshape(T, _SH_BINS) / float(_N_MELS), t0, cnt)

    # --- local periodicity and fluctuation, 3 s centred on each window -----
    flux = np.maximum(np.diff(mel_db, axis=0), 0.0).mean(axis=1)
    onset = np.concatenate([[0.0], flux]).astype(np.float64)
    loud = np.maximum(mel_db - _SH_LOW, 0.0).mean(axis=1).astype(np.float64)
    frame_rate = sr / hop
    ctx = max(8, int(round(_CONTEXT_SECONDS * frame_rate)))
    half = ctx // 2
    ctx_win = hann(ctx)
    centre = np.clip(np.round(wb.mean(axis=1) * frame_rate).astype(np.int64), 0, T - 1)
    onset_p = np.concatenate([np.zeros(half), onset, np.zeros(ctx)])
    loud_p = np.concatenate([np.full(half, loud[0]), loud, np.full(ctx, loud[-1])])
    ob = np.lib.stride_tricks.sliding_window_view(onset_p, ctx)[centre] * ctx_win
    spec = _fft.rfft(ob, n=2 * ctx, axis=1)
    ac = _fft.irfft(spec.real ** 2 + spec.imag ** 2, n=2 * ctx, axis=1)[:, :ctx]
    a0 = ac[:, :1]
    ph = np.where(a0 > 1e-12, ac / np.where(a0 > 1e-12, a0, 1.0), 0.0)[:, 1:]
    mod_f = np.arange(ctx // 2 + 1) * frame_rate / ctx
    kmax = max(1, int(np.searchsorted(mod_f, _FP_MAX_HZ, side="right")) - 1)
    fm = mod_f[1:kmax + 1]
    lb = np.lib.stride_tricks.sliding_window_view(loud_p, ctx)[centre]
    lb = (lb - lb.mean(axis=1, keepdims=True)) * ctx_win
    fp = np.abs(_fft.rfft(lb, axis=1)[:, 1:kmax + 1]) / (fm / 4.0 + 4.0 / fm)

    # --- envelope gather (masked) and low-energy rate ---------------------
    lmax = int(cnt.max())
    gi = t0[:, None] + np.arange(lmax)[None, :]
    env_valid = np.arange(lmax)[None, :] < cnt[:, None]
    env = np.where(env_valid, frame_rms[np.minimum(gi, T - 1)], 0.0)
    env_mean = env.sum(axis=1) / cnt
    below = (env < (1.0 - 1e-6) * env_mean[:, None]) & env_valid
    low_energy = np.where(env_mean > _SILENT, below.sum(axis=1) / cnt, 0.0)

    out = np.empty((M, len(MUSIC_FEATURE_NAMES)), dtype=np.float64)
    for i, (curve, lengths) in enumerate(
            [(env, cnt), (spec_mean, None), (cep, None), (sh, None), (ph, None), (fp, None)]):
        out[:, 6 * i:6 * i + 6] = curve_statistics(curve, lengths)
    out[:, 36] = rms_energy
    out[:, 37] = low_energy
    return out.astype(np.float32).reshape(lead + (len(MUSIC_FEATURE_NAMES),))
