"""Motion-to-music clock: per-take time scale and offset.

Capture clocks drift: a take's motion, played at its nominal frame rate, does
not stay on its music. dancekit models the clock as

    music_seconds = offset + scale * motion_seconds

with ``motion_seconds = frame / fps`` at the nominal rate, ``scale`` within
+-3 % of 1 and ``offset`` within +-1 s of a starting guess (for tang2018 the
song position where the dance starts, ``start_position / 25``).

Direction of the drift on tang2018: the data README says that played at
25 fps the motion runs 1.1-1.5 % *fast* against its music, i.e. a movement
that happens ``m`` seconds into the dance (frame ``25 m``) is danced to music
heard a little *later* than ``m`` seconds into the song span, at about
``1.013 m``. So a motion second lasts more than a music second and ``scale``
comes out above 1 (about 1.01-1.02). The motion being 0-2 % shorter than the
config span (``length / 25`` vs ``(end - start) / 25``) says the same.

The estimate aligns a motion *accent envelope* with the music's onset
envelope (:func:`estimate_sync`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from .filters import gaussian_filter1d, uniform_filter1d

from .errors import ArgumentError

#: Accent features tried on the 36 tang2018 takes (fraction of takes whose
#: scale landed in 1.005-1.025, detrend 1.5 s): rise of the summed joint
#: speed 0.78, speed 0.50, negative speed 0.58, fall of the speed 0.44.
MOTION_FEATURES = ("rise", "speed", "-speed", "fall")


@dataclass(frozen=True)
class SyncResult:
    """A motion-to-music clock and how well it aligns.

    Parameters
    ----------
    scale : float, music seconds per motion second
    offset : float, music seconds at motion time 0
    score : float, Pearson correlation of the aligned envelopes at
        (scale, offset)
    score_identity : float, the same at scale 1 and the initial offset
    at_limit : bool, the best grid point lies on the edge of the search
        (scale at ``1 +- max_scale_dev`` or offset at ``+- max_offset``):
        the estimate is suspect; a caller may fall back to a genre median
    confidence : float, how clearly the objective singles out the estimate
        (:func:`estimate_beat_sync`; NaN for the envelope alignment)
    """

    scale: float
    offset: float
    score: float
    score_identity: float
    at_limit: bool = False
    confidence: float = float("nan")

    @property
    def gain(self) -> float:
        """``score - score_identity``."""
        return self.score - self.score_identity

    def music_time(self, motion_seconds):
        """Music seconds for motion seconds (array_like)."""
        return self.offset + self.scale * np.asarray(motion_seconds)

    def motion_time(self, music_seconds):
        """Motion seconds for music seconds (array_like)."""
        return (np.asarray(music_seconds) - self.offset) / self.scale


def kinetic_envelope(positions: np.ndarray, fps: float, smooth_seconds: float = 0.04) -> np.ndarray:
    """Summed joint speed per frame.

    Speeds are central differences of the world positions (root travel
    included), summed over the joints, then Gaussian-smoothed.

    Parameters
    ----------
    positions : ndarray, (F, J, 3) metres
    fps : float, frames per second
    smooth_seconds : float, Gaussian sigma in seconds (0: no smoothing)

    Returns
    -------
    ndarray, (F,) metres per second (sum over joints)
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[-1] != 3:
        raise ArgumentError(f"positions must be (frames, joints, 3), got shape {p.shape}")
    if len(p) < 2:
        return np.zeros(len(p))
    speed = np.linalg.norm(np.gradient(p, axis=0), axis=2).sum(axis=1) * fps
    if smooth_seconds > 0:
        speed = gaussian_filter1d(speed, smooth_seconds * fps)
    return speed


def _highpass(x: np.ndarray, rate: float, seconds: float) -> np.ndarray:
    if seconds <= 0:
        return x - x.mean()
    width = max(int(round(seconds * rate)) | 1, 3)
    return x - uniform_filter1d(x, width)


def motion_accent(kinetic: np.ndarray, fps: float, feature: str = "rise",
                  detrend_seconds: float = 1.5) -> np.ndarray:
    """Accent envelope of a kinetic envelope, high-passed.

    ``rise``: half-wave-rectified derivative (speed increases: the push off
    into each step, the motion's "onset"); ``fall``: rectified decrease;
    ``speed`` / ``-speed``: the envelope itself or its negative (speed
    minima on the beat). Then the ``detrend_seconds`` moving average is
    removed.

    Parameters
    ----------
    kinetic : ndarray, (F,)
    fps : float

    Returns
    -------
    ndarray, (F,)
    """
    k = np.asarray(kinetic, dtype=np.float64)
    if feature == "rise":
        x = np.maximum(np.gradient(k), 0.0) if len(k) > 1 else np.zeros_like(k)
    elif feature == "fall":
        x = np.maximum(-np.gradient(k), 0.0) if len(k) > 1 else np.zeros_like(k)
    elif feature == "speed":
        x = k
    elif feature == "-speed":
        x = -k
    else:
        raise ArgumentError(f"unknown motion feature {feature!r}; use one of {MOTION_FEATURES}")
    return _highpass(x, fps, detrend_seconds)


def motion_periods(positions: np.ndarray, fps: float, max_period_seconds: float = 4.0,
                   min_period_seconds: float = 0.25, n_periods: int = 3) -> np.ndarray:
    """Dominant periods of a dance, strongest first.

    Peaks of the normalised autocorrelation of the (mean-removed) kinetic
    envelope between ``min_period_seconds`` and ``max_period_seconds``, with
    parabolic sub-frame interpolation; only positive peaks count.

    Parameters
    ----------
    positions : ndarray, (F, J, 3) metres
    fps : float

    Returns
    -------
    ndarray, (<= n_periods,) motion seconds
    """
    from scipy.signal import find_peaks

    k = _highpass(kinetic_envelope(positions, fps), fps, 0.0)
    n = len(k)
    if n < 4 or not np.any(k):
        return np.zeros(0)
    spec = np.fft.rfft(k, 2 * n)
    ac = np.fft.irfft(np.abs(spec) ** 2)[:n]
    ac = ac / ac[0]
    hi = min(int(max_period_seconds * fps) + 2, n - 1)
    peaks, _ = find_peaks(ac[:hi])
    peaks = peaks[(peaks >= min_period_seconds * fps) & (ac[peaks] > 0)]
    if len(peaks) == 0:
        return np.zeros(0)
    order = peaks[np.argsort(-ac[peaks])][:n_periods]
    a, b, c = ac[order - 1], ac[order], ac[order + 1]
    den = a - 2 * b + c
    delta = np.where(den < 0, 0.5 * (a - c) / np.where(den < 0, den, -1.0), 0.0)
    return (order + np.clip(delta, -0.5, 0.5)) / fps


def _parabola(y_minus, y0, y_plus) -> float:
    den = y_minus - 2 * y0 + y_plus
    return float(np.clip(0.5 * (y_minus - y_plus) / den, -0.5, 0.5)) if den < 0 else 0.0


def estimate_sync(kinetic: np.ndarray, fps: float, onset_env: np.ndarray, onset_rate: float,
                  initial_offset: float = 0.0, max_scale_dev: float = 0.03, max_offset: float = 1.0,
                  scale_step: float = 0.0005, feature: str = "rise", scale_centre: float = 1.0,
                  detrend_seconds: float = 1.5, smooth_seconds: float = 0.04) -> SyncResult:
    """Estimate ``music_seconds = offset + scale * motion_seconds``.

    The motion accent envelope (:func:`motion_accent`, default ``rise``: the
    half-wave-rectified rise of the summed joint speed, which matched the
    music best on tang2018, see :data:`MOTION_FEATURES`) is laid onto the
    onset-envelope grid at every scale of the grid ``1 +- max_scale_dev`` in
    ``scale_step`` steps at once (one interpolation into an (S, K) array),
    and cross-correlated with the (smoothed, high-passed) onset envelope by
    FFT for all offsets within ``initial_offset +- max_offset``. The score is
    the Pearson correlation over the span the motion covers. The best grid
    point is refined by parabolic interpolation in offset and scale.

    Parameters
    ----------
    kinetic : ndarray, (F,) kinetic envelope (:func:`kinetic_envelope`)
    fps : float, motion frames per second (nominal)
    onset_env : ndarray, (T,) music onset envelope
        (:func:`dancekit.beat.onset_envelope`) of the whole song
    onset_rate : float, onset frames per second
    initial_offset : float, music seconds where the dance is believed to
        start (tang2018: ``start_position / 25``)
    max_scale_dev : float, search ``scale`` in ``1 +- max_scale_dev``
    max_offset : float, seconds, search ``offset`` in
        ``initial_offset +- max_offset``
    scale_centre : float
        Centre of the scale search (1.0; a genre's median scale when a take's
        own estimate fell on the edge of the search).
    scale_step : float
    feature : str, one of :data:`MOTION_FEATURES`
    detrend_seconds : float, moving average removed from both envelopes
    smooth_seconds : float, Gaussian sigma applied to the onset envelope

    Returns
    -------
    SyncResult
    """
    kin = np.asarray(kinetic, dtype=np.float64)
    env = np.asarray(onset_env, dtype=np.float64)
    if len(kin) < 4 or len(env) < 4:
        raise ArgumentError("estimate_sync needs at least 4 motion frames and 4 onset frames")
    if not 0 <= max_scale_dev < 0.5 or max_offset < 0 or scale_step <= 0:
        raise ArgumentError("max_scale_dev must be in [0, 0.5), max_offset >= 0, scale_step > 0")
    g_motion = motion_accent(kin, fps, feature, detrend_seconds)
    f_full = env
    if smooth_seconds > 0:
        f_full = gaussian_filter1d(f_full, smooth_seconds * onset_rate)
    f_full = _highpass(f_full, onset_rate, detrend_seconds)

    n_dev = int(round(max_scale_dev / scale_step))
    scales = scale_centre + scale_step * np.arange(-n_dev, n_dev + 1)
    dur = (len(kin) - 1) / fps
    # crop the music to the span any candidate can touch, padded with zeros
    pad = int(np.ceil(max_offset * onset_rate)) + 2
    first = int(np.floor(initial_offset * onset_rate)) - pad
    kmax = int(np.ceil(dur * scales.max() * onset_rate)) + 1
    last = first + 2 * pad + kmax + 2
    idx = np.arange(first, last)
    f = np.where((idx >= 0) & (idx < len(f_full)), f_full[np.clip(idx, 0, len(f_full) - 1)], 0.0)

    # motion envelope on the music grid for every scale: sample k of row s is
    # at music time k / onset_rate after the offset, motion time k / (rate s)
    k = np.arange(kmax)
    mt = k[None, :] / (onset_rate * scales[:, None])
    mask = mt <= dur
    g = np.interp(mt, np.arange(len(kin)) / fps, g_motion) * mask
    count = mask.sum(axis=1)
    g = np.where(mask, g - (g.sum(axis=1) / count)[:, None], 0.0)
    g_norm = np.sqrt((g ** 2).sum(axis=1))

    nfft = 1 << int(np.ceil(np.log2(len(f) + kmax)))
    corr = np.fft.irfft(np.conj(np.fft.rfft(g, nfft)) * np.fft.rfft(f, nfft), nfft)
    # lag L (index into f) <=> offset = (first + L) / onset_rate
    lag0 = initial_offset * onset_rate - first
    lags = np.arange(int(np.ceil(lag0 - max_offset * onset_rate)),
                     int(np.floor(lag0 + max_offset * onset_rate)) + 1)
    lags = lags[(lags >= 0) & (lags + 1 < len(f))]
    c1 = np.concatenate([[0.0], np.cumsum(f)])
    c2 = np.concatenate([[0.0], np.cumsum(f * f)])
    hi = np.minimum(lags[None, :] + count[:, None], len(f))
    s1 = c1[hi] - c1[lags][None, :]
    s2 = c2[hi] - c2[lags][None, :]
    f_norm = np.sqrt(np.maximum(s2 - s1 ** 2 / count[:, None], 0.0))
    denom = g_norm[:, None] * f_norm
    r = np.where(denom > 1e-12, corr[:, lags] / np.where(denom > 1e-12, denom, 1.0), 0.0)

    i, j = np.unravel_index(int(np.argmax(r)), r.shape)
    dj = _parabola(r[i, j - 1], r[i, j], r[i, j + 1]) if 0 < j < r.shape[1] - 1 else 0.0
    profile = r.max(axis=1)
    di = _parabola(profile[i - 1], profile[i], profile[i + 1]) if 0 < i < len(scales) - 1 else 0.0
    scale = float(scales[i] + di * scale_step)
    offset = float((first + lags[j] + dj) / onset_rate)

    # identity: scale 1, initial offset (nearest lag)
    i1 = n_dev
    j1 = int(np.argmin(np.abs(lags - lag0)))
    at_limit = bool(i in (0, len(scales) - 1) or j in (0, r.shape[1] - 1))
    return SyncResult(scale=scale, offset=offset, score=float(r[i, j]),
                      score_identity=float(r[i1, j1]), at_limit=at_limit)


# -- beat-level clock --------------------------------------------------------------
#: Gaussian smoothing of the kinetic velocity before its minima are taken
#: (Bailando: 5 frames at 60 fps).
BEAT_SMOOTH_S = 5.0 / 60.0
#: Moving average removed from the kinetic velocity before it is sampled at
#: the beats, seconds (slow changes of effort are not beats).
BEAT_DETREND_S = 2.0
#: Soft prior on the offset: the objective is raised by
#: ``OFFSET_PRIOR_WEIGHT * ((offset - initial_offset) / OFFSET_PRIOR_S)^2``,
#: so of the near-equal optima one beat apart the one nearest to the
#: capture's own start wins.
OFFSET_PRIOR_S = 0.5
OFFSET_PRIOR_WEIGHT = 0.02
#: Below this confidence (depth of the optimum in standard deviations of the
#: objective over the search grid) a take's clock is not trusted and a
#: caller falls back to the genre's median scale (:func:`dancekit.corpus.resync_outliers`).
MIN_SYNC_CONFIDENCE = 2.0


def beat_speed_profile(positions: np.ndarray, fps: float, smooth_seconds: float = BEAT_SMOOTH_S,
                       detrend_seconds: float = BEAT_DETREND_S) -> np.ndarray:
    """Standardised, detrended kinetic velocity: low where the dancer marks a beat.

    Mean joint speed per frame (the velocity whose minima are the motion
    beats of the beat alignment score), Gaussian-smoothed, minus its
    ``detrend_seconds`` moving average, divided by its standard deviation.

    Parameters
    ----------
    positions : ndarray, (F, J, 3) metres
    fps : float, frames per second

    Returns
    -------
    ndarray, (F,) dimensionless (zero mean, unit variance)
    """
    if np.ndim(positions) == 3 and len(positions) < 3:
        return np.zeros(len(positions))
    # summed over the joints (kinetic_envelope): the scale goes with the standardisation
    v = _highpass(kinetic_envelope(positions, fps, smooth_seconds), fps, detrend_seconds)
    sd = v.std()
    return v / sd if sd > 1e-12 else np.zeros_like(v)


def _beat_objective(profile: np.ndarray, fps: float, beat_times: np.ndarray, scales: np.ndarray,
                    offsets: np.ndarray) -> np.ndarray:
    """Mean of ``profile`` at the music beats mapped into motion time, ``(S, O)``.

    Beats outside the motion are left out; a clock that keeps fewer than
    half of the beats the best clock keeps counts as +inf.
    """
    dur = (len(profile) - 1) / fps
    grid = np.arange(len(profile)) / fps
    out = np.empty((len(scales), len(offsets)))
    counts = np.empty_like(out)
    for i, sc in enumerate(scales):
        mt = (beat_times[None, :] - offsets[:, None]) / sc
        ok = (mt >= 0) & (mt <= dur)
        val = np.interp(mt, grid, profile)
        counts[i] = ok.sum(axis=1)
        out[i] = np.where(ok, val, 0.0).sum(axis=1) / np.maximum(counts[i], 1)
    out[counts < 0.5 * counts.max()] = np.inf
    return out


def estimate_beat_sync(profile: np.ndarray, fps: float, beat_times, initial_offset: float = 0.0,
                       scale_centre: float = 1.0, max_scale_dev: float = 0.03, max_offset: float = 1.0,
                       scale_step: float = 0.0005, offset_step: float = 0.01,
                       prior_weight: float = OFFSET_PRIOR_WEIGHT, prior_s: float = OFFSET_PRIOR_S) -> SyncResult:
    """Estimate ``music_seconds = offset + scale * motion_seconds`` from the beats.

    Dancers slow down on the beat: the clock is the one that puts the music's
    beats where the dancer's kinetic velocity is lowest. Over a grid of
    ``scale`` in ``scale_centre +- max_scale_dev`` and ``offset`` in
    ``initial_offset +- max_offset``, the objective is the mean of the
    standardised velocity (:func:`beat_speed_profile`) at the music beats
    mapped into motion time, plus a soft prior on the offset
    (:data:`OFFSET_PRIOR_WEIGHT`); the best point is refined on a grid ten
    times finer around it.

    Parameters
    ----------
    profile : ndarray, (F,) :func:`beat_speed_profile` of the motion
    fps : float, motion frames per second (nominal)
    beat_times : array_like, (B,) music seconds of the song's beats
    initial_offset : float, music seconds where the dance is believed to start
    scale_centre, max_scale_dev, max_offset, scale_step, offset_step : the search grid
    prior_weight, prior_s : the offset prior

    Returns
    -------
    SyncResult
        ``score`` is minus the objective at the estimate (higher is better),
        ``score_identity`` the same at scale 1 and the initial offset, and
        ``confidence`` the depth of the optimum: (median - best) / standard
        deviation of the objective over the grid (:data:`MIN_SYNC_CONFIDENCE`).
    """
    v = np.asarray(profile, dtype=np.float64)
    bt = np.sort(np.asarray(beat_times, dtype=np.float64).ravel())
    if len(v) < 4 or len(bt) < 4:
        raise ArgumentError("estimate_beat_sync needs at least 4 motion frames and 4 music beats")
    if not 0 <= max_scale_dev < 0.5 or max_offset < 0 or scale_step <= 0 or offset_step <= 0:
        raise ArgumentError("max_scale_dev must be in [0, 0.5), max_offset >= 0, steps > 0")
    n_s = int(round(max_scale_dev / scale_step))
    n_o = int(round(max_offset / offset_step))
    scales = scale_centre + scale_step * np.arange(-n_s, n_s + 1)
    offsets = initial_offset + offset_step * np.arange(-n_o, n_o + 1)
    prior = lambda o: prior_weight * ((o - initial_offset) / prior_s) ** 2  # noqa: E731
    obj = _beat_objective(v, fps, bt, scales, offsets)
    total = obj + prior(offsets)[None, :]
    i, j = np.unravel_index(int(np.argmin(total)), total.shape)
    at_limit = bool((n_s > 0 and i in (0, len(scales) - 1)) or (n_o > 0 and j in (0, len(offsets) - 1)))
    finite = obj[np.isfinite(obj)]
    sd = finite.std() if finite.size > 1 else 0.0
    confidence = float((np.median(finite) - obj[i, j]) / sd) if sd > 1e-12 else 0.0
    # refine around the best point
    fs = scales[i] + scale_step / 10 * np.arange(-10, 11)
    fo = offsets[j] + offset_step / 10 * np.arange(-10, 11)
    fs = fs[np.abs(fs - scale_centre) <= max_scale_dev + 1e-12]
    fo = fo[np.abs(fo - initial_offset) <= max_offset + 1e-12]
    fine = _beat_objective(v, fps, bt, fs, fo) + prior(fo)[None, :]
    a, b = np.unravel_index(int(np.argmin(fine)), fine.shape)
    scale, offset = float(fs[a]), float(fo[b])
    best = float(_beat_objective(v, fps, bt, np.array([scale]), np.array([offset]))[0, 0])
    ident = float(_beat_objective(v, fps, bt, np.array([1.0]), np.array([float(initial_offset)]))[0, 0])
    return SyncResult(scale=scale, offset=offset, score=-best, score_identity=-ident, at_limit=at_limit,
                      confidence=confidence)


def motion_bar_phase(positions: np.ndarray, fps: float, beat_frames: np.ndarray, beats_per_bar: int):
    """Which beat of the bar the dancer's own motion marks.

    The dancer's step length per beat (root travel on the floor between beat
    ``i`` and ``i + 1``) is folded on the bar: for each phase ``p <
    beats_per_bar`` the beats with ``i % beats_per_bar == p`` are compared
    with the others by a Welch t statistic. The phase with the largest t is
    the motion's accented beat (a waltz's long first step).

    Parameters
    ----------
    positions : ndarray, (F, J, 3) metres, y up, joint 0 the root
    fps : float, frames per second
    beat_frames : ndarray, (B,) motion frames (float) of the music's beats
    beats_per_bar : int

    Returns
    -------
    phase : int or None, index (into the beats) of the first accented beat;
        None with fewer than 4 bars of beats
    t : float, Welch t of that phase (nan when phase is None)
    """
    from .beat import _welch_t

    f = np.clip(np.round(np.asarray(beat_frames, dtype=float)).astype(int), 0, len(positions) - 1)
    m = int(beats_per_bar)
    if len(f) < 4 * m + 1:
        return None, float("nan")
    root = np.asarray(positions)[:, 0, :][:, [0, 2]]
    step = np.array([np.abs(np.diff(root[a:b + 1], axis=0)).sum() if b > a else 0.0
                     for a, b in zip(f[:-1], f[1:])])
    idx = np.arange(len(step))
    ts = [_welch_t(step[idx % m == p], step[idx % m != p]) for p in range(m)]
    p = int(np.argmax(ts))
    return p, float(ts[p])
