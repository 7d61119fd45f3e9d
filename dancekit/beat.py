"""Beat tracking: onset envelope, beats, tempo octave and downbeats.

The beat tracker is Ellis' dynamic-programming tracker (the paper's [9],
``librosa.beat.beat_track``; :func:`ellis_beats`) run on librosa's onset-strength
envelope (computed by :mod:`dancekit.spectral`, which follows librosa). Two
things are added on top of it:

* **Tempo octave.** librosa's global tempo estimate is often doubled or halved
  (or off by 3/2) on ballroom music. :func:`track_beats` scores a set of
  candidate tempos and hands the winner to the tracker as its tempo (the
  tracker still places every beat on the music itself). See
  :func:`choose_tempo` for the rule.
* **Downbeats.** The bar phase and meter (2, 3 or 4 beats per bar) are read
  from accent patterns at the beats. See :func:`estimate_downbeats`.

Everything here is a pure function of the samples, so results can be cached
by a hash of the audio.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .audio import quiet_frames
from .errors import ArgumentError, AudioError
from .spectral import segment_means, tempo_peak

#: Tempo range (BPM) preferred when nothing else decides the tempo octave.
PREFERRED_TEMPO_BPM = (70.0, 180.0)
#: Ratios to librosa's tempo estimate that are considered as candidates.
TEMPO_RATIOS = (0.5, 2.0 / 3.0, 0.75, 1.0, 4.0 / 3.0, 1.5, 2.0)
#: Motion period = k beats, with these prior weights (dancers' figures
#: repeat mostly every 2 or 3 beats: cha-cha and rumba feet every 2 beats,
#: waltz every bar of 3; two-bar figures of 6 or 8 beats also occur).
BEATS_PER_MOTION_PERIOD = {1: 0.6, 2: 1.0, 3: 1.0, 4: 0.7, 6: 0.5, 8: 0.5}
#: Motion periods must agree with some candidate at least this much
#: (0.3 ~ a 7.8 % mismatch for the strongest period at k = 2 or 3) to decide
#: the tempo octave.
MIN_MOTION_AGREEMENT = 0.3
#: Below this pulse clarity (:func:`pulse_clarity`, a signal-to-noise ratio
#: of the onset autocorrelation) the signal is said to have no pulse. White
#: noise gives 1.7-5.0, the tang2018 songs 6.2-127.
MIN_PULSE_CLARITY = 5.5
#: Music shorter than this (seconds) that shows no clear pulse is told it is too short: cuts of
#: hacienda 2-4 s long read a clarity of 0.0-4.6, 5 s and longer dance.
SHORT_MUSIC_S = 5.0
#: librosa's onset-strength peak trails a sharp attack by about
#: ``ONSET_LATENCY_SECONDS + 0.5 * hop_length / sample_rate`` (measured on
#: click tracks at 22.05 kHz: 24 ms mean lag at hop 512, 19.5 ms at hop 256,
#: spread +-3 ms after sub-frame peak interpolation); beat times are moved
#: earlier by it.
ONSET_LATENCY_SECONDS = 0.013
#: Leading / trailing beats weaker than this fraction of the median beat
#: strength are dropped.
TRIM_FRACTION = 0.2
#: Mean Welch t statistic an accent pattern must reach to be reported as
#: downbeats. Measured on the tang2018 songs, beats tracked at librosa's tempo:
#: with t >= 2.5, 21 of the 22 meters found at a beat level were the genre's
#: (waltz 3 on 12, rumba, cha-cha and tango 4 on 9; a 4 on DANCE_W_10, tracked at
#: 4/3 of its beat, was wrong); between 2.0 and 2.5 one of two was wrong. Waltzes
#: tracked in eighths show 2 (the eighths), which is why the meter is read at the
#: dance level.
MIN_DOWNBEAT_T = 2.5
#: A 2-beat bar is reported only when its t exceeds the best 4-beat bar's t
#: by more than 1 / TWO_OVER_FOUR.
TWO_OVER_FOUR = 0.75
#: Signs of the accent cues (onset, low band, chroma change; :func:`accent_cues`) when
#: they place the downbeat of a 4-beat bar (:func:`backbeat_phase`): the broadband onset
#: is loudest on the backbeat (the snare on 2 and 4), the low band and the harmony change
#: mark the bar line. Against madmom's downbeats on the 9 files in 4/4 where its beats and
#: ours agree (6 rumba and cha-cha songs, tango, kart_grand_prix, subsea), read at half
#: tempo: the dance beats on beats 1 and 3 on 9 and the downbeats on madmom's on 8 (the
#: half-level rule before it: 6 and 5). Used for the parity and bar of half-tempo dance
#: beats only. Tried for every 4-beat bar read at the music's own beats too (the metre
#: still chosen by the plain cues): tang2018 leave-one-song-out cha-cha G 0.142 -> 0.122
#: and its takes' bar agreement with the dancers 3/4 -> 2/4, rumba G 0.157 -> 0.169 but
#: agreement 3/6 -> 2/6; not kept.
BACKBEAT_SIGNS = (-1.0, 1.0, 1.0)


@dataclass(frozen=True, eq=False)
class Beats:
    """Beats of a piece of music.

    Parameters
    ----------
    times : ndarray, (B,) seconds, increasing
    tempo_bpm : float, beats per minute used by the tracker
    downbeats : ndarray, (D,) int, indices into ``times`` of the first beat
        of each bar; empty when the bar phase could not be estimated
    beats_per_bar : int or None, 2, 3 or 4; None with empty ``downbeats``
    strength : ndarray, (B,) onset strength at each beat, divided by its
        maximum over the beats so it lies in [0, 1]
    info : dict
        Diagnostics: ``tempo_candidates`` (BPM), ``tempo_scores``,
        ``librosa_tempo_bpm``, ``pulse_clarity``, ``downbeat_t``; ``level``
        (dance tempo / music tempo: 0.5, 1 or 2, or None for a 2/3, 3/4, 4/3
        or 3/2 level tracked on its own), ``music_beat_times`` (the music's
        own tracked beats, seconds), ``music_tempo_bpm`` and ``music_beats``
        (their count), ``downbeat_level`` (``dance``: the bar read at the
        dance beats; ``music``: at half level, read as a 4-beat bar of the
        music's own beats where the dance beats show none; ``pairs``: at the
        music's own level, a 4-beat bar read as a 2-beat bar of every other
        beat where the beats show none; ``prior``: a 2-beat reading made the
        4-beat bar of a known metre, ``track_beats(meter_prior=4)``; None: no bar),
        ``tempo_map`` (None for one tempo; where the music changes tempo, its spans
        ``[{"start_s", "bpm"}]`` at the dance level, tracked span by span, see
        :func:`tempo_map`).
    """

    times: np.ndarray
    tempo_bpm: float
    downbeats: np.ndarray
    beats_per_bar: int | None
    strength: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def downbeat_times(self) -> np.ndarray:
        """(D,) seconds."""
        return self.times[self.downbeats]


def onset_envelope(samples: np.ndarray, sample_rate: int, hop_length: int = 512, aggregate: str = "mean",
                   spectrum=None):
    """Onset-strength envelope (``librosa.onset.onset_strength``, computed by
    :mod:`dancekit.spectral`).

    Parameters
    ----------
    samples : ndarray, (N,) mono audio, full scale +-1
    sample_rate : int, Hz
    hop_length : int, samples between envelope frames
    aggregate : ``mean`` (librosa's default) or ``median`` over frequency
        bands (what ``librosa.beat.beat_track`` tracks, less swayed by one
        loud band)
    spectrum : :class:`dancekit.spectral.Spectrum`, optional, the song's analysis at
        ``hop_length`` when the caller has it

    Returns
    -------
    env : ndarray, (T,) float, onset strength per frame (>= 0)
    frame_rate : float, Hz; frame ``t`` is at ``t / frame_rate`` seconds
    """
    from . import spectral

    spec = spectral.analysis(samples, sample_rate, hop_length, spectrum)
    env = spectral.onset_strength(spec.mel_db, spec.n_fft, hop_length, aggregate)
    return env.astype(np.float64), sample_rate / hop_length


def onset_autocorrelation(env: np.ndarray) -> np.ndarray:
    """Normalised autocorrelation of an onset envelope, lag 0 = 1.

    The envelope is high-passed (its 1.5 s moving average removed, at the
    usual ~43 Hz frame rate ~65 frames) so that slow loudness changes do not
    count as periodicity.

    Parameters
    ----------
    env : ndarray, (T,)

    Returns
    -------
    ac : ndarray, (T,), ``ac[l]`` = correlation at lag ``l`` frames
    """
    from .filters import uniform_filter1d

    x = np.asarray(env, dtype=np.float64)
    x = x - uniform_filter1d(x, 65)
    n = len(x)
    spec = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(np.abs(spec) ** 2)[:n]
    if ac[0] <= 0:
        return np.zeros(n)
    # unbiased: divide by the number of overlapping frames
    ac = ac / np.maximum(n - np.arange(n), 1) * n
    return ac / ac[0]


def pulse_clarity(env: np.ndarray, frame_rate: float) -> float:
    """How clearly an onset envelope pulses, as a signal-to-noise ratio.

    The normalised onset autocorrelation at lag ``l`` of a pulse-less
    envelope of ``T`` frames scatters around 0 with a standard deviation of
    about ``1 / sqrt(T - l)``; ``z(l) = ac(l) sqrt(T - l)`` is in units of
    that noise. A pulse of period ``l`` also shows at ``2l, 3l, 4l``, so the
    clarity is the best, over periods 0.25-2 s, of
    ``sum_k z(k l) / sqrt(K)`` over the K <= 4 multiples that leave at least
    2 s of overlap (each multiple the best of +-1 frame).

    Measured: 0 for silence, 1.7-5.0 for white noise of 5-200 s, 6.2 for
    the weakest tang2018 song (DANCE_W_14), 25-127 for the other 35,
    hundreds for a metronome.
    """
    ac = onset_autocorrelation(env)
    n = len(ac)
    z = ac * np.sqrt(np.maximum(n - np.arange(n), 1))
    lags = np.arange(max(int(0.25 * frame_rate), 1), int(2.0 * frame_rate) + 1)
    idx = lags[:, None, None] * np.arange(1, 5)[None, :, None] + np.array([-1, 0, 1])[None, None, :]
    valid = idx[:, :, 1] < n - 2.0 * frame_rate
    count = valid.sum(axis=1)
    if not count.any():
        return 0.0
    v = np.where(valid, z[np.clip(idx, 0, n - 1)].max(axis=2), 0.0)
    return float(np.max(v.sum(axis=1) / np.sqrt(np.maximum(count, 1))))


def _support(ac: np.ndarray, frame_rate: float, tempi: np.ndarray) -> np.ndarray:
    """Onset autocorrelation at the beat lag of each tempo (best of +-1 frame)."""
    lag = 60.0 * frame_rate / np.asarray(tempi, dtype=np.float64)
    lag = np.clip(lag, 1, len(ac) - 2)
    idx = np.round(lag).astype(int)[:, None] + np.array([-1, 0, 1])[None, :]
    idx = np.clip(idx, 0, len(ac) - 1)
    return np.maximum(ac[idx].max(axis=1), 0.0)


def triple_subdivision(ac: np.ndarray, frame_rate: float, tempo_bpm: float, margin: float = 1.2) -> bool:
    """Whether the beat at ``tempo_bpm`` divides in three rather than two.

    True when the onset autocorrelation ``ac`` at a third of the beat period
    is more than ``margin`` times its value at half the period.
    """
    third, half = _support(ac, frame_rate, np.array([3.0 * tempo_bpm, 2.0 * tempo_bpm]))
    return bool(third > margin * max(half, 1e-6))


def choose_tempo(env: np.ndarray, frame_rate: float, librosa_tempo_bpm: float,
                 tempo_hint_bpm: float | None = None,
                 prefer_periods_seconds=None):
    """Pick the tempo octave.

    Candidates are ``librosa_tempo_bpm`` times each of :data:`TEMPO_RATIOS`
    (1/2, 2/3, 3/4, 1, 4/3, 3/2, 2), kept between 40 and 240 BPM. Each
    candidate's *support* is the music's normalised onset autocorrelation at
    its beat period.

    * ``tempo_hint_bpm`` given (a pack's tempo, for new music): among the
      music's own metrical levels only (1/2, 1, 2 times librosa's tempo, and
      2/3, 3/2 where :func:`triple_subdivision` holds), the one nearest to
      the hint in log ratio, so every step falls on a music beat.
    * ``prefer_periods_seconds`` given (the dancer's own dominant periods,
      strongest first, from :func:`dancekit.sync.motion_periods`): score =
      support x agreement x range, where agreement is the best, over periods
      ``P`` (weights 1, 0.8, 0.6, ...) and k beats per period (k in 1, 2, 3, 4, 6, 8, weights
      :data:`BEATS_PER_MOTION_PERIOD`), of ``exp(-0.5 (ln(P / (k b)) /
      0.05)^2)`` for beat period ``b``; range is 1 inside
      :data:`PREFERRED_TEMPO_BPM` and 0.5 outside. Highest score wins. If no
      candidate's agreement reaches :data:`MIN_MOTION_AGREEMENT` (the motion
      period is no whole number of beats of any candidate), the motion is ignored.
    * otherwise: librosa's estimate if it lies in 70-180 BPM, else the
      in-range candidate with the highest support.

    Returns
    -------
    tempo_bpm : float
    candidates : ndarray, (C,) BPM
    scores : ndarray, (C,)
    """
    t0 = float(librosa_tempo_bpm)
    cands = np.array([t0 * r for r in TEMPO_RATIOS if 40.0 <= t0 * r <= 240.0] or [t0])
    periods = None
    if prefer_periods_seconds is not None:
        periods = np.atleast_1d(np.asarray(prefer_periods_seconds, dtype=np.float64))
        periods = periods[np.isfinite(periods) & (periods > 0)]
        if len(periods) == 0:
            periods = None
    ac = onset_autocorrelation(env)
    support = _support(ac, frame_rate, cands)
    lo, hi = PREFERRED_TEMPO_BPM
    in_range = (cands >= lo) & (cands <= hi)

    if tempo_hint_bpm is not None:
        # only the music's own metrical levels: the beat, half and double (2/3 and 3/2
        # where the beat divides in three); the hint picks among them
        levels = np.array([0.5, 1.0, 2.0] + ([2.0 / 3.0, 1.5] if triple_subdivision(ac, frame_rate, t0) else []))
        own = np.array([any(np.isclose(c, t0 * r) for r in levels) for c in cands])
        scores = np.where(own, -np.abs(np.log(cands / float(tempo_hint_bpm))), -np.inf)
        return float(cands[int(np.argmax(scores))]), cands, scores
    if periods is not None:
        beat = 60.0 / cands
        ks = np.array(list(BEATS_PER_MOTION_PERIOD))
        kw = np.array(list(BEATS_PER_MOTION_PERIOD.values()))
        pw = np.maximum(1.0 - 0.2 * np.arange(len(periods)), 0.2)
        dev = np.log(periods[None, :, None] / (ks[None, None, :] * beat[:, None, None]))
        agree = (np.exp(-0.5 * (dev / 0.05) ** 2) * pw[None, :, None] * kw[None, None, :])
        agree = agree.reshape(len(cands), -1).max(axis=1)
        if agree.max() >= MIN_MOTION_AGREEMENT:
            scores = (support + 1e-3) * agree * np.where(in_range, 1.0, 0.5)
            return float(cands[int(np.argmax(scores))]), cands, scores
        # the dance agrees with no candidate: decide as without motion
    if in_range.any():
        scores = np.where(in_range, support, -1.0)
        if lo <= t0 <= hi:
            scores = np.where(np.isclose(cands, t0), np.inf, scores)
    else:
        scores = -np.abs(np.log(cands / t0))
    return float(cands[int(np.argmax(scores))]), cands, scores


def refine_tempo(env: np.ndarray, sample_rate: int, hop_length: int, tempo_bpm: float, tempogram=None) -> float:
    """The tempogram peak nearest ``tempo_bpm`` (librosa's tempo estimate with
    a narrow prior, 0.1 octave, around it); ``tempo_bpm`` itself if that peak
    is more than 8 % away. ``tempogram``: ``env``'s
    :func:`dancekit.spectral.tempogram`, when the caller has it."""
    from .spectral import tempo

    t = tempo(env, sample_rate, hop_length, start_bpm=tempo_bpm, std_bpm=0.1, tempogram_=tempogram)
    return t if abs(np.log(t / tempo_bpm)) <= 0.08 else float(tempo_bpm)


def _beat_values(x: np.ndarray, frames: np.ndarray, radius: int = 2) -> np.ndarray:
    """Max of ``x`` within +-radius frames of each beat frame."""
    idx = np.clip(frames[:, None] + np.arange(-radius, radius + 1)[None, :], 0, len(x) - 1)
    return x[idx].max(axis=1)


def _peak_offset(env: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Sub-frame position (frames, in [-0.5, 0.5]) of the onset peak at each
    beat frame, by a parabola through the frame and its neighbours; 0 where
    the frame is not a local maximum."""
    f = np.clip(frames, 1, len(env) - 2)
    a, b, c = env[f - 1], env[f], env[f + 1]
    den = a - 2 * b + c
    peak = (b >= a) & (b >= c) & (den < 0)
    delta = np.where(peak, 0.5 * (a - c) / np.where(den < 0, den, -1.0), 0.0)
    return np.clip(delta, -0.5, 0.5)


def _trim_weak_ends(strength: np.ndarray, fraction: float = TRIM_FRACTION) -> np.ndarray:
    """Mask dropping the leading and trailing runs of beats whose onset
    strength is below ``fraction`` of the median beat strength (the tracker
    extrapolates beats into silence before the music starts or after it
    ends)."""
    strong = strength >= fraction * np.median(strength)
    if not strong.any():
        return np.ones(len(strength), dtype=bool)
    first, last = np.argmax(strong), len(strong) - 1 - np.argmax(strong[::-1])
    keep = np.zeros(len(strength), dtype=bool)
    keep[first:last + 1] = True
    return keep


def _welch_t(a: np.ndarray, b: np.ndarray) -> float:
    va = a.var(ddof=1) / len(a) if len(a) > 1 else 0.0
    vb = b.var(ddof=1) / len(b) if len(b) > 1 else 0.0
    return float((a.mean() - b.mean()) / np.sqrt(va + vb + 1e-12))


def phase_t(cues: np.ndarray, m: int, signs=None) -> np.ndarray:
    """``(m,)`` the mean over the cues ``(K, B)`` of the Welch t of the beats at each bar
    phase ``p < m`` (``index % m == p``) against the other beats, each cue's t times its
    entry of ``signs (K,)`` when given."""
    i = np.arange(cues.shape[1]) % m
    signs = (1.0,) * len(cues) if signs is None else signs
    return np.array([np.mean([s * _welch_t(c[i == p], c[i != p]) for s, c in zip(signs, cues)])
                     for p in range(m)])


def estimate_downbeats(cues: np.ndarray, min_t: float = MIN_DOWNBEAT_T, half_level: bool = False,
                       meters: tuple = (2, 3, 4)):
    """Meter and bar phase from accent cues at the beats.

    For each meter m in ``meters`` and phase p < m, the beats with
    ``index % m == p`` are compared with the others by a Welch t statistic,
    per cue; the cues' t values are averaged. The (m, p) with the largest mean
    t wins. (A true 4 beat accent pattern scores higher at m = 4 than at m = 2,
    and a 2 beat pattern higher at m = 2, because the wrong meter mixes
    accented and plain beats in one group.) A 2-beat winner gives way to the
    best 4-beat bar when that reaches :data:`TWO_OVER_FOUR` of its t (a 4/4
    bar with an accented third beat, as in most popular music, scores
    nearly as well at m = 2). With ``half_level`` (the beats are every other
    music beat, so a 4/4 bar is 2 of them) it is the other way round: a
    4-beat winner gives way to the best 2-beat bar.

    Confidence criterion: the winner is reported only if its mean t is at
    least ``min_t`` and there are at least 4 bars' worth of beats (4 m);
    otherwise no downbeats are returned.

    Parameters
    ----------
    cues : ndarray, (K, B) accent cues per beat (larger = more accented)
    min_t : float, confidence threshold
    half_level : bool, the beats are at half the music's tempo
    meters : the bar lengths (beats) tried

    Returns
    -------
    beats_per_bar : int or None
    phase : int or None, index of the first downbeat
    best_t : float, mean t of the winner (nan with too few beats)
    """
    cues = np.atleast_2d(np.asarray(cues, dtype=np.float64))
    n = cues.shape[1]
    fits = {}
    for m in meters:
        if n < 4 * m:
            continue
        ts = phase_t(cues, m)
        fits[m] = (int(np.argmax(ts)), float(np.max(ts)))
    if not fits:
        return None, None, float("nan")
    m = max(fits, key=lambda k: fits[k][1])
    short, long_ = (4, 2) if half_level else (2, 4)
    if m == short and long_ in fits and fits[long_][1] >= TWO_OVER_FOUR * fits[short][1]:
        m = long_
    p, t = fits[m]
    if t < min_t:
        return None, None, float(t)
    return int(m), int(p), float(t)


def _music_bar(feats: dict, frames: np.ndarray, level, meter_prior):
    """``(beats_per_bar, phase, t, source)`` of dance beats at ``frames`` (B,) at the music's
    own level or twice it (``level`` 1 or 2): :func:`estimate_downbeats` on their accents;
    with none there, every other beat read as half tempo reads it (``pairs``); a 2-beat bar
    made the 4-beat one of a known metre ``meter_prior`` (``prior``). See :func:`track_beats`."""
    cues = accent_cues(feats, frames)
    m, phase, t_best = estimate_downbeats(cues)
    source = "dance" if m is not None else None
    if m is None and level == 1.0 and len(frames) >= 32:
        # no bar on the beats themselves: read every other beat as half tempo does; a
        # clear 2-beat bar there, at the parity of the backbeat reading's downbeat, is
        # the music's 4/4 bar
        down, _ = backbeat_phase(cues)
        m_d, _, t_d = _every_other_beat_bar(feats, frames, down % 2)
        if m_d == 2 and t_d >= MIN_DOWNBEAT_T:
            m, phase, t_best, source = 4, down, t_d, "pairs"
    if m == 2 and meter_prior == 4 and level == 1.0 and len(frames) >= 16:
        # a 2-beat bar where the metre is known to be 4: the 4-beat bar starting on the
        # one of its two downbeats where the harmony changes more (the chroma cue, beats
        # at that phase against those at the other), where that is clear; an even pair
        # (a drum loop) keeps its 2-beat bar
        i, chroma_change = np.arange(cues.shape[1]) % 4, cues[2]  # accent_cues' third row
        a, b = phase % 2, phase % 2 + 2
        t_ab = _welch_t(chroma_change[i == a], chroma_change[i == b])
        if abs(t_ab) >= MIN_DOWNBEAT_T:
            phase = a if t_ab > 0 else b
            m, t_best, source = 4, float(abs(t_ab)), "prior"
    return m, phase, t_best, source


def span_downbeats(feats: dict, frames: np.ndarray, times: np.ndarray, starts_s, level, meter_prior) -> tuple:
    """Metre and downbeats of a song that changes tempo, its bar read span by span.

    Each span's beats (``frames (B,)``, at ``times (B,)`` seconds, spans from ``starts_s``)
    are read alone, as a song's are (:func:`_music_bar`); the song's metre is the one read on
    the most beats, and
    each span where it was read has its own bar phase (a change off a bar line moves the
    bar: hacienda joined at a beat to the music of DANCE_R_2, both 4/4 alone, showed no
    metre read whole). A span that shows no bar of that metre continues the one before it.

    Parameters
    ----------
    feats : dict, :func:`accent_features` of the song
    frames : ndarray, (B,) onset frames of the dance beats
    times : ndarray, (B,) their seconds
    starts_s : array_like, (S,) seconds each tempo span starts (the first <= 0)
    level, meter_prior : as :func:`_music_bar` takes them

    Returns
    -------
    beats_per_bar : int or None
    downbeats : ndarray, (D,) int, indices into ``times`` (empty without a metre)
    t : float, the beat-weighted mean Welch t of the spans read in that metre (nan without)
    source : str or None, how the longest such span's bar was read (:func:`_music_bar`)
    """
    edges = np.searchsorted(np.asarray(times, dtype=float), np.asarray(starts_s, dtype=float)[1:])
    bounds = list(zip(np.concatenate([[0], edges]), np.concatenate([edges, [len(times)]])))
    reads = [_music_bar(feats, frames[a:b], level, meter_prior) if b - a >= 2 else (None, None, float("nan"), None)
             for a, b in bounds]
    weight: dict = {}
    for (a, b), (m, _, _, _) in zip(bounds, reads):
        if m is not None:
            weight[m] = weight.get(m, 0) + (b - a)
    if not weight:
        return None, np.zeros(0, dtype=int), float("nan"), None
    m = max(weight, key=lambda k: (weight[k], -k))
    down, ts, ws, sources = [], [], [], []
    for (a, b), (mk, pk, tk, src) in zip(bounds, reads):
        if mk == m:
            start = a + int(pk)
            ts.append(tk)
            ws.append(b - a)
            sources.append((b - a, src))
        elif down:  # no bar of its own: the one before runs on
            start = down[-1] + m * int(np.ceil((a - down[-1]) / m))
        else:
            continue
        down += list(range(start, b, m))
    return m, np.asarray(down, dtype=int), float(np.average(ts, weights=ws)), max(sources)[1]


def backbeat_phase(cues: np.ndarray) -> tuple[int, float]:
    """The downbeat of a 4-beat bar: ``(phase, t)``, the beat index ``< 4`` whose mean of
    the cues' Welch t statistics (that beat of the bar against the others), signed by
    :data:`BACKBEAT_SIGNS`, is largest, and that mean. ``cues``: ``(3, B)`` from
    :func:`accent_cues` at the music's own beats."""
    ts = phase_t(np.atleast_2d(np.asarray(cues, dtype=np.float64)), 4, BACKBEAT_SIGNS)
    return int(np.argmax(ts)), float(np.max(ts))


def _every_other_beat_bar(feats: dict, frames: np.ndarray, parity: int):
    """:func:`estimate_downbeats` (no confidence floor, ``half_level``) of the music beats
    ``frames[parity::2]``: the bar as half tempo reads it."""
    return estimate_downbeats(accent_cues(feats, np.asarray(frames)[parity::2]), min_t=-np.inf, half_level=True)


def _held_through_silence(chroma: np.ndarray, quiet: np.ndarray) -> np.ndarray:
    """``chroma (12, T)`` with each quiet frame (``quiet (<=T,)`` bool,
    :func:`dancekit.audio.quiet_frames` at the hop) holding the last sounding frame's
    chroma (a quiet start holds the first frame's): silence has no harmony, and its
    normalised noise read as harmony changes (a 12 s break in hacienda, 104 s, at the
    waltz pack's tempo took the bar's t from 3.0 to 1.7, under the 2.5 needed)."""
    q = np.zeros(chroma.shape[1], dtype=bool)
    q[:min(len(quiet), len(q))] = quiet[:len(q)]
    if not q.any():
        return chroma
    src = np.where(~q, np.arange(len(q)), 0)
    np.maximum.accumulate(src, out=src)  # the last sounding frame at or before each frame
    return chroma[:, src]


def accent_features(samples, sample_rate, hop_length, env, spectrum=None):
    """Frame-level features the accent cues are read from: the onset
    envelope ``env`` (T,), a low-band (< ~150 Hz) onset envelope (T,) and
    chroma (12, T). Computed once per song (from ``spectrum``, the song's
    :class:`dancekit.spectral.Spectrum`, when given), read at any beat frames by
    :func:`accent_cues`."""
    from . import spectral

    spec = spectral.analysis(samples, sample_rate, hop_length, spectrum)
    fmax = min(8000.0, sample_rate / 2)
    mel = spectral.mel_filters(int(sample_rate), spec.n_fft, 64, fmax) @ spec.power
    logmel = spectral.power_to_db(mel, ref="max")
    low = max(int(np.sum(spectral.mel_frequencies(64, fmax=fmax) < 150.0)), 2)
    low_env = spectral.onset_strength(logmel[:low], spec.n_fft, hop_length)
    # standard tuning: a beat-to-beat harmony change needs no tuning estimate (which costs ~1 s)
    chroma = spectral.chroma(spec)
    n = min(len(env), len(low_env), chroma.shape[1])
    chroma = _held_through_silence(chroma[:, :n], quiet_frames(samples, hop_length))
    return {"onset": np.asarray(env)[:n], "low": low_env[:n], "chroma": chroma[:, :n]}


def accent_cues(features: dict, frames: np.ndarray) -> np.ndarray:
    """(3, B) standardised accent cues at beat ``frames`` (B,): onset
    strength, low-band onset strength and the chroma change from the previous
    beat interval (harmonies change at bar lines)."""
    frames = np.asarray(frames, dtype=int)
    on = _beat_values(features["onset"], frames)
    lo = _beat_values(features["low"], frames)
    # boundaries >= 1, so sync keeps the interval before the first beat (it drops a repeated 0)
    seg = segment_means(features["chroma"], np.clip(frames, 1, features["chroma"].shape[1] - 1))
    seg = seg / (np.linalg.norm(seg, axis=0, keepdims=True) + 1e-9)
    # segment i (i>=1) starts at beat i-1; change at beat b = 1 - cos(seg[b], seg[b+1])
    change = 1.0 - np.sum(seg[:, :-1] * seg[:, 1:], axis=0)
    change = change[: len(frames)]
    if len(change) < len(frames):
        change = np.pad(change, (0, len(frames) - len(change)))
    cues = np.stack([on, lo, change])
    sd = cues.std(axis=1, keepdims=True)
    return (cues - cues.mean(axis=1, keepdims=True)) / np.where(sd > 0, sd, 1.0)


def track_beats(samples: np.ndarray, sample_rate: int, tempo_hint_bpm: float | None = None,
                prefer_periods_seconds=None, hop_length: int = 512, tightness: float = 100.0,
                downbeats: bool = True, name: str | None = None, spectrum=None,
                meter_prior: int | None = None, tempo_changes: bool = True) -> Beats:
    """Beat-track music with Ellis' DP tracker and a tempo-octave rule.

    Parameters
    ----------
    samples : ndarray, (N,) mono audio, full scale +-1
    sample_rate : int, Hz
    tempo_hint_bpm : float, optional
        Pick the candidate tempo nearest to this.
    prefer_periods_seconds : array_like, optional
        The dancer's dominant motion periods (seconds, strongest first, see
        :func:`dancekit.sync.motion_periods`); the tempo whose beat period
        (or a 2-4 beat bar) agrees with them wins. See :func:`choose_tempo`.
    hop_length : int, samples per onset frame
    tightness : float, the DP tracker's tightness
    downbeats : bool, estimate meter and bar phase (costs a chroma and mel
        analysis)
    name : str, optional, the file name for error messages
    spectrum : :class:`dancekit.spectral.Spectrum`, optional, the song's
        analysis when the caller has it (else it is computed here)
    meter_prior : int, optional, beats per bar (2, 3 or 4) the caller knows the
        music is in (a pack's metre). Where the music's own beats read a 2-beat
        bar and the prior is 4, the bar is the 4-beat one starting on whichever
        of the two 2-beat downbeats the harmony changes on more, when their
        chroma-change cues differ by a Welch t of at least
        :data:`MIN_DOWNBEAT_T` (``info["downbeat_level"]`` ``"prior"``,
        ``info["downbeat_t"]`` that t); else the 2-beat bar stands. A bar the
        cues do not show is not made up from it: on the six tang2018 takes whose
        music shows none, the best phase at the genre's metre fell on madmom's
        downbeats no more often than chance. Only at the music's own level
        (``level`` 1).
    tempo_changes : bool, follow a change of tempo (:func:`tempo_map`; one metrical
        level for the whole song); False tracks one tempo throughout

    Returns
    -------
    Beats

    Raises
    ------
    AudioError
        When the music has no steady pulse (see :data:`MIN_PULSE_CLARITY`)
        or fewer than 2 beats are found.
    """
    from . import spectral
    from .spectral import tempo as global_tempo
    from .spectral import tempogram

    where = name if name is not None else "the audio"
    no_beats = f"no beats found in {where}; give music with a steady pulse"
    if meter_prior is not None and meter_prior not in (2, 3, 4):
        raise ArgumentError(f"meter_prior must be 2, 3 or 4 beats per bar, got {meter_prior!r}")
    y = np.asarray(samples, dtype=np.float32)
    if y.ndim != 1 or len(y) < 2 * hop_length:
        raise AudioError(no_beats)
    spec = spectral.analysis(y, sample_rate, hop_length, spectrum)
    env, rate = onset_envelope(y, sample_rate, hop_length, spectrum=spec)
    if not np.isfinite(env).all() or env.max() <= 1e-8:
        raise AudioError(no_beats)
    clarity = pulse_clarity(env, rate)
    if clarity < MIN_PULSE_CLARITY:
        seconds = len(y) / float(sample_rate)
        short = (f"; it is only {seconds:.1f} s long, and a pulse takes about {SHORT_MUSIC_S:g} s of music to "
                 "find") if seconds < SHORT_MUSIC_S else ""
        raise AudioError(f"{no_beats} (pulse clarity {clarity:.1f} < {MIN_PULSE_CLARITY}){short}")
    # tempo and beats from the median-aggregated envelope, as librosa.beat.beat_track does
    env_b, _ = onset_envelope(y, sample_rate, hop_length, aggregate="median", spectrum=spec)
    bpms, mean_strength, rows = tempogram(env_b, sample_rate, hop_length, frame_rows=True)
    tg = (bpms, mean_strength)
    t0 = global_tempo(env_b, sample_rate, hop_length, tempogram_=tg)
    tempo, cands, scores = choose_tempo(env, rate, t0, tempo_hint_bpm, prefer_periods_seconds)
    level = metrical_level(tempo / t0)
    # the tracker runs at the music's own beat (where it is most reliable) whenever the
    # dance tempo is a metrical level of it; the dance beats are then every other music
    # beat (level 1/2), the music beats (1), or those plus the onset peak between them (2)
    track_bpm = refine_tempo(env_b, sample_rate, hop_length, t0 if level else tempo, tempogram=tg)
    tmap = tempo_map(rows, bpms, rate, track_bpm) if tempo_changes else None  # None: one tempo
    del rows
    frames, times, strength = _tracked(env_b, rate, sample_rate, hop_length, track_bpm, tightness, tmap)
    if len(frames) < 2:
        raise AudioError(no_beats)
    info = {"librosa_tempo_bpm": t0, "tempo_candidates": cands, "tempo_scores": scores,
            "pulse_clarity": clarity, "level": level, "music_beat_times": times,
            "music_tempo_bpm": track_bpm if level else None,
            "music_beats": int(len(frames)),
            "tempo_map": None if tmap is None else [dict(x, bpm=round(x["bpm"] * (level or 1.0), 3))
                                                    for x in tmap.spans()]}
    feats = accent_features(y, sample_rate, hop_length, env, spec) if (downbeats or level == 0.5) else None
    if level == 0.5:
        # the dance beats are every other music beat: those on the 4-beat bar's downbeat and
        # third beat (:func:`backbeat_phase`, read at the music's own beats), not the backbeat
        options = [np.asarray(frames[p::2]) for p in (0, 1)]
        fits = [_every_other_beat_bar(feats, frames, p) for p in (0, 1)]
        ts = np.nan_to_num([f[2] for f in fits], nan=-np.inf)  # too few beats for any metre: nan
        music_cues = accent_cues(feats, frames)
        bar = (None, None, float(ts.max()) if np.isfinite(ts.max()) else float("nan"), None)
        best = int(np.argmax(ts))
        if ts[best] >= MIN_DOWNBEAT_T and fits[best][0] == 3:
            # a 3-beat bar of the dance beats: a waltz the tracker followed in eighths
            pick, bar = best, (*fits[best], "dance")
        elif len(frames) >= 16:
            down, _ = backbeat_phase(music_cues)
            pick = down % 2
            m_d, p_d, t_d = fits[pick]
            if t_d >= MIN_DOWNBEAT_T and m_d == 4:
                # the dance beats show a 4-beat bar of their own: the music was tracked in
                # eighths (rumba takes at 161 and 129 BPM, 80 and 65 by madmom), that bar stands
                bar = (m_d, p_d, t_d, "dance")
            elif t_d >= MIN_DOWNBEAT_T:  # a 4/4 bar is 2 dance beats, from the music's downbeat
                bar = (2, down // 2, t_d, "dance")
            elif (bar4 := estimate_downbeats(music_cues, meters=(4,)))[0] is not None:
                bar = (2, down // 2, bar4[2], "music")  # none at the dance level: the music's own 4-beat bar
        else:
            acc = [float(np.mean(_beat_values(feats["onset"], f))) for f in options]
            pick = int(np.argmin(acc))  # too few beats for a bar: the less accented (not the backbeat)
        frames, times, strength = frames[pick::2], times[pick::2], strength[pick::2]
    elif level == 2.0:
        frames, times, strength = _double_level(env_b, rate, frames, times, strength)
    m = phase = None
    down = None  # downbeat indices, where they are not every m-th beat from ``phase``
    t_best = float("nan")
    info["downbeat_level"] = None
    if downbeats and len(frames) >= 2:
        if level == 0.5:
            m, phase, t_best, info["downbeat_level"] = bar
        elif tmap is not None:  # the bar read span by span: a change need not fall on a bar line
            m, down, t_best, info["downbeat_level"] = span_downbeats(
                feats, frames, times, np.asarray(tmap.starts_s) - (ONSET_LATENCY_SECONDS + 0.5 / rate),
                level, meter_prior)
        else:
            m, phase, t_best, info["downbeat_level"] = _music_bar(feats, frames, level, meter_prior)
    info["downbeat_t"] = t_best
    if down is None:
        down = np.arange(phase, len(frames), m) if m is not None else np.zeros(0, dtype=int)
    if len(times) < 2:
        raise AudioError(no_beats)
    strength = strength / strength.max() if strength.max() > 0 else np.zeros_like(strength)
    return Beats(times=np.asarray(times, dtype=np.float64), tempo_bpm=float(track_bpm * (level or 1.0)),
                 downbeats=np.asarray(down, dtype=int), beats_per_bar=m, strength=strength, info=info)


#: A tempo change is looked for in blocks of ``TEMPO_BLOCK_S`` seconds every ``TEMPO_STEP_S``
#: (the song's frame-wise tempogram averaged over each block, librosa's tempo prior around the
#: song's tempo): where at least ``TEMPO_CHANGE_BLOCKS`` blocks in a row (30 s of music)
#: agree within ``TEMPO_RUN_SPREAD`` (log ratio) on a tempo more than ``TEMPO_CHANGE_MIN``
#: (log ratio, 6 %) from the song's and not its half or double (within
#: ``TEMPO_OCTAVE_SPREAD``: a half-time passage keeps the beat), that tempo is a candidate,
#: and the frame-wise Viterbi path (:func:`tempo_map`) decides whether and where the song
#: changes to it. Measured on the 40 shared files (36 tang2018 songs, 4 game tracks): single
#: blocks stray by 2/3, 3/4, 4/3 and 3/2 (DANCE_W_10, W_11: two blocks in a row at 3/2),
#: subcities has 7 blocks in a row at half its tempo; the path keeps every one at one tempo
#: (their beats are unchanged). With 3 blocks (40 s) the three joins of real music in
#: ``bench/bench_tempo_change.py``, 50 s a part, were missed twice.
TEMPO_BLOCK_S = 20.0
TEMPO_STEP_S = 10.0
TEMPO_CHANGE_BLOCKS = 2
TEMPO_CHANGE_MIN = float(np.log(1.06))
TEMPO_RUN_SPREAD = 0.04
TEMPO_OCTAVE_SPREAD = 0.05
#: Where a tempo change was found, the frame-wise tempogram is read at each of the tempi and
#: a Viterbi path over them pays this many seconds of full autocorrelation to switch.
TEMPO_SWITCH_S = 4.0


@dataclass(frozen=True, eq=False)
class TempoMap:
    """A song's tempo, span by span.

    Parameters
    ----------
    starts_s : ndarray, (K,) seconds each span starts (the first 0; onset-frame times)
    bpm : ndarray, (K,) its tempo, beats per minute
    """

    starts_s: np.ndarray
    bpm: np.ndarray

    def spans(self) -> list[dict]:
        """``[{"start_s", "bpm"}]``, rounded for a report."""
        return [{"start_s": round(float(s), 3), "bpm": round(float(b), 3)} for s, b in zip(self.starts_s, self.bpm)]


def tempo_map(rows: np.ndarray, bpms: np.ndarray, frame_rate: float, bpm: float) -> TempoMap | None:
    """The song's tempo spans where its tempo changes, else None.

    1. Block tempi (:data:`TEMPO_BLOCK_S`, :data:`TEMPO_STEP_S`) against ``bpm``; a run of
       :data:`TEMPO_CHANGE_BLOCKS` blocks at one other tempo (not ``bpm``'s half or double)
       is a change. None when there is no such run.
    2. The tempi (``bpm`` and each run's) are read off every frame's autocorrelation (at
       their lags, interpolated) and a Viterbi path over them, paying
       :data:`TEMPO_SWITCH_S` seconds of autocorrelation per switch, gives the spans.
    3. Each span's tempo is its own beat, the peak of its mean tempogram under librosa's
       default prior (as the song's is read when it holds one tempo; a span read near the
       song's tempo instead came out at half its beat where the song's was a compromise of
       its parts: 120 -> 80 BPM tracked at 60 then 81); tempi within
       :data:`TEMPO_CHANGE_MIN` of each other are one.

    Parameters
    ----------
    rows : ndarray, (T, L) the frame-wise tempogram
        (:func:`dancekit.spectral.tempogram` with ``frame_rows=True``)
    bpms : ndarray, (L,) tempo of each lag
    frame_rate : float, onset frames per second
    bpm : float, the song's tempo (the tracker's)
    """
    n, L = rows.shape
    step = int(round(TEMPO_STEP_S * frame_rate))
    per_block = int(round(TEMPO_BLOCK_S / TEMPO_STEP_S))  # steps in a block
    chunks = n // step
    if chunks < per_block + TEMPO_CHANGE_BLOCKS - 1:
        return None
    part = np.add.reduceat(rows[:chunks * step], np.arange(0, chunks * step, step), axis=0)  # (chunks, L)
    c = np.concatenate([np.zeros((1, L)), np.cumsum(part, axis=0)])
    blocks = (c[per_block:] - c[:-per_block]) / (per_block * step)
    lr = np.array([np.log(tempo_peak(bpms, b, bpm, 1.0) / bpm) for b in blocks])
    other = ((np.abs(lr) > TEMPO_CHANGE_MIN) & (np.abs(lr - np.log(0.5)) > TEMPO_OCTAVE_SPREAD)
             & (np.abs(lr - np.log(2.0)) > TEMPO_OCTAVE_SPREAD))
    states = [0.0]
    i = 0
    while i < len(lr):
        if not other[i]:
            i += 1
            continue
        j = i + 1
        while j < len(lr) and other[j] and abs(lr[j] - np.median(lr[i:j])) <= TEMPO_RUN_SPREAD:
            j += 1
        r = float(np.median(lr[i:j]))
        if j - i >= TEMPO_CHANGE_BLOCKS and all(abs(r - q) > TEMPO_RUN_SPREAD for q in states):
            states.append(r)
        i = j
    if len(states) == 1:
        return None
    S = len(states)
    lags = np.clip(60.0 * frame_rate / (bpm * np.exp(states)), 1.0, L - 2.0)
    lo = np.floor(lags).astype(int)
    fr = lags - lo
    score = rows[:, lo] * (1.0 - fr) + rows[:, lo + 1] * fr  # (T, S)
    switch = TEMPO_SWITCH_S * frame_rate
    V = score[0].copy()
    back = np.zeros((n, S), dtype=np.int8)
    idx = np.arange(S)
    for t in range(1, n):
        k = int(np.argmax(V))
        stay = V >= V[k] - switch
        back[t] = np.where(stay, idx, k)
        V = np.where(stay, V, V[k] - switch) + score[t]
    path = np.empty(n, dtype=np.int64)
    path[-1] = int(np.argmax(V))
    for t in range(n - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    if (path == path[0]).all():
        return None
    # each span at its own beat, read as librosa reads a song's (its default prior): as a
    # song of its own, so every span stands at the same level to its music
    tempo_of = np.array([tempo_peak(bpms, rows[path == s].mean(axis=0)) if (path == s).any() else np.inf
                         for s in range(S)])
    order = np.argsort(tempo_of)
    merged = np.empty(S, dtype=np.int64)  # tempi within TEMPO_CHANGE_MIN of the one below are one
    for k, s in enumerate(order):
        merged[s] = merged[order[k - 1]] if k and np.log(tempo_of[s] / tempo_of[order[k - 1]]) <= TEMPO_CHANGE_MIN \
            else s
    path = merged[path]
    if (path == path[0]).all():
        return None
    starts = np.concatenate([[0], np.flatnonzero(np.diff(path)) + 1])
    return TempoMap(starts_s=starts / frame_rate, bpm=tempo_of[path[starts]])


#: Dance-to-music tempo ratios taken from the music's own tracked beats.
METRICAL_LEVELS = (0.5, 1.0, 2.0)


def metrical_level(ratio: float, tolerance: float = 0.02) -> float | None:
    """The entry of :data:`METRICAL_LEVELS` within ``tolerance`` (log ratio)
    of ``ratio``, else None (a 2/3, 3/4, 4/3 or 3/2 level, tracked on its own)."""
    for lv in METRICAL_LEVELS:
        if abs(np.log(ratio / lv)) <= tolerance:
            return lv
    return None


def _onset_times(env, rate, frames):
    """Seconds of the onset peaks at ``frames``: sub-frame peak position, minus the
    envelope's latency (:data:`ONSET_LATENCY_SECONDS` and half a frame)."""
    return (frames + _peak_offset(env, frames)) / rate - (ONSET_LATENCY_SECONDS + 0.5 / rate)


def ellis_beats(env: np.ndarray, frame_rate: float, bpm: float, tightness: float = 100.0) -> np.ndarray:
    """Ellis' dynamic-programming beat tracker (Ellis 2007, the paper's [9]).

    The same algorithm, parameters and edge rules as ``librosa.beat.beat_track(...,
    trim=False)``, written here so that synth need not import ``librosa.beat``
    (whose uncached numba kernel costs about 5 s in every fresh process); the test
    suite checks the two agree frame for frame.

    1. The local score is the envelope divided by its standard deviation and
       smoothed by a Gaussian of standard deviation ``period / 32`` frames,
       ``period = round(frame_rate * 60 / bpm)`` (the first frame left out).
    2. ``C(t) = local(t) + max_p [C(p) - tightness * log((t - p) / period)^2]``
       over predecessors ``p`` from ``2 period`` to ``period / 2`` frames back
       (ties to the nearer). Leading frames below 1 % of the peak local score
       start no chain.
    3. The path is read back from the last local maximum of ``C`` that reaches
       half the median of its local maxima; frames at the ends whose local
       score is not positive are dropped.

    Parameters
    ----------
    env : ndarray, (T,) onset strength per frame
    frame_rate : float, Hz
    bpm : float, the tempo to track, > 0
    tightness : float, > 0

    Returns
    -------
    frames : ndarray, (B,) int, increasing
    """
    x = np.asarray(env, dtype=np.float64)
    n = len(x)
    if n == 0 or not x.any():
        return np.zeros(0, dtype=int)
    period = float(np.round(frame_rate * 60.0 / bpm))
    if not (period >= 1.0):
        raise AudioError(f"tempo {bpm:.1f} BPM is too fast to track at {frame_rate:.1f} frames per second")
    x = x / (x.std(ddof=1) + np.finfo(np.float64).tiny)
    x[0] = 0.0
    half = int(period)
    window = np.exp(-0.5 * (np.arange(-half, half + 1) * 32.0 / period) ** 2)
    local = np.convolve(x, window, mode="full")[half:half + n]
    near, far = int(np.round(period / 2)), int(2 * period)
    gaps = np.arange(near, far + 1)  # predecessors t - near, ..., t - far: nearest first
    penalty = tightness * (np.log(gaps) - np.log(period)) ** 2
    cum = np.empty(n)
    back = np.full(n, -1, dtype=np.int64)
    threshold = 0.01 * local.max()
    started = False
    for t in range(n):
        k = min(far, t) - near + 1  # predecessors that exist
        if k > 0:
            scores = cum[t - near - np.arange(k)] - penalty[:k]
            j = int(np.argmax(scores))
            cum[t] = local[t] + scores[j]
            best = t - near - j
        else:
            cum[t] = local[t]
            best = -1
        if started or local[t] >= threshold:
            back[t] = best
            started = True
    peaks = np.zeros(n, dtype=bool)
    peaks[1:-1] = (cum[1:-1] > cum[:-2]) & (cum[1:-1] >= cum[2:])
    if n > 1:
        peaks[-1] = cum[-1] > cum[-2]
    tail = n - 1
    if peaks.any():
        ok = np.flatnonzero(peaks & (cum >= 0.5 * np.median(cum[peaks])))
        if len(ok):
            tail = int(ok[-1])
    beats = np.zeros(n, dtype=bool)
    t = tail
    while t >= 0:
        beats[t] = True
        t = back[t]
    positive = np.flatnonzero(local > 0)
    if len(positive) == 0:
        return np.zeros(0, dtype=int)
    beats[: positive[0]] = False
    beats[positive[-1] + 1:] = False
    return np.flatnonzero(beats)


def _tracked(env, rate, sample_rate, hop_length, bpm, tightness, tmap: TempoMap | None = None):
    """Ellis' tracker at ``bpm`` (:func:`ellis_beats`), then the weak leading and
    trailing beats dropped (:func:`_trim_weak_ends`). Returns frames (B,),
    latency-corrected times (B,) s and onset strength (B,).

    With a tempo map, each span is tracked on its own at its tempo (:func:`_span_beats`)."""
    frames = ellis_beats(env, rate, bpm, tightness) if tmap is None else _span_beats(env, rate, tmap, tightness)
    if len(frames) < 2:
        return frames, np.zeros(len(frames)), np.zeros(len(frames))
    times = np.maximum(_onset_times(env, rate, frames), 0.0)
    strength = _beat_values(env, frames, radius=1)
    keep = _trim_weak_ends(strength)
    return frames[keep], times[keep], strength[keep]


#: Seconds either side of a tempo change that the trackers of the two spans leave out
#: (the beats there are continued at the span's period): the tracker reads a beat path
#: back from its piece's last beat, and a piece ending in the next span's music can take
#: the other of two phases a syncopated part offers (hacienda's first 48.6 s tracked at
#: 129 BPM up to 44-49.0 s: 0.92-1.0 of the beats on librosa's, up to 49.3 s: 0.68). The
#: change itself is found within about 0.8 s.
TEMPO_SEAM_S = 2.0


def _span_beats(env: np.ndarray, rate: float, tmap: TempoMap, tightness: float) -> np.ndarray:
    """``(B,)`` beat frames of a song that changes tempo: each span of ``tmap`` tracked
    on its own at its tempo (:func:`ellis_beats`, as if it were a song of its own: its
    envelope scaled by its own spread, its path read back from its own last beat), short
    of :data:`TEMPO_SEAM_S` at each change, less its beats within a period of that cut;
    the beats continued from there to the change at the span's period, each on the
    strongest onset frame within 2 frames; where two spans meet, of two beats closer than
    half the shorter period the weaker is dropped, and a gap of about two or more periods
    (each side's beats stop short of the change) is split evenly, on onsets."""
    edges = np.concatenate([[0], np.round(np.asarray(tmap.starts_s[1:]) * rate).astype(int), [len(env)]])
    seam = int(round(TEMPO_SEAM_S * rate))
    last = len(edges) - 2
    out: list[int] = []
    prev_period = 0.0  # the last span with beats; read only once ``out`` holds some
    for k, (a, b, span_bpm) in enumerate(zip(edges[:-1], edges[1:], tmap.bpm)):
        period = rate * 60.0 / float(span_bpm)
        cut_a, cut_b = (seam if k > 0 else 0), (seam if k < last else 0)
        if b - a - cut_a - cut_b < 4 * period:
            cut_a = cut_b = 0
        f = ellis_beats(env[a + cut_a:b - cut_b], rate, float(span_bpm), tightness) + a + cut_a
        # a piece's first and last beat can fall off the beat (its path is read back from
        # whichever frame ends it): those within a period of a cut are continued instead
        f = f[(f >= a + cut_a + (period if cut_a else 0)) & (f <= b - cut_b - (period if cut_b else 0))].tolist()
        if not f:
            continue
        if cut_a:  # back to the change
            while f[0] - period > a:
                f.insert(0, _snap(env, f[0] - period))
        if cut_b:  # on to the change
            while f[-1] + period < b:
                f.append(_snap(env, f[-1] + period))
        while out and f and f[0] - out[-1] < 0.5 * min(period, prev_period):
            if env[f[0]] > env[out[-1]]:
                out.pop()
            else:
                f.pop(0)
        if out and f:  # a gap of about two beats at the change (each side stops short of it): split it
            gap = f[0] - out[-1]
            missing = int(round(gap / (0.5 * (period + prev_period)))) - 1
            out += [_snap(env, out[-1] + gap * i / (missing + 1)) for i in range(1, missing + 1)]
        out += f
        prev_period = period
    return np.unique(np.asarray(out, dtype=int))


def _peak_near(env: np.ndarray, frames) -> np.ndarray:
    """``(K,)`` int: for each of ``frames (K,)`` (rounded), the frame of the largest ``env``
    within 2 frames of it (the earliest of equals)."""
    at = np.round(np.atleast_1d(np.asarray(frames, dtype=float))).astype(int)
    win = np.clip(at[:, None] + np.arange(-2, 3)[None, :], 0, len(env) - 1)
    return win[np.arange(len(at)), np.argmax(env[win], axis=1)]


def _snap(env: np.ndarray, frame: float) -> int:
    """:func:`_peak_near` of one frame."""
    return int(_peak_near(env, [frame])[0])

def _double_level(env, rate, frames, times, strength):
    """The music beats plus, between each two, the onset peak within +-2
    frames of the midpoint (the midpoint itself where there is no peak).
    Returns frames, times (s) and strength, each (2B - 1,)."""
    peak = _peak_near(env, 0.5 * (frames[:-1] + frames[1:]))
    has_peak = env[peak] > 0
    mid_t = np.where(has_peak, _onset_times(env, rate, peak), 0.5 * (times[:-1] + times[1:]))
    mid_t = np.clip(mid_t, times[:-1] + 1e-3, times[1:] - 1e-3)
    out_t = np.empty(2 * len(times) - 1)
    out_t[0::2], out_t[1::2] = times, mid_t
    out_s = np.empty_like(out_t)
    out_s[0::2], out_s[1::2] = strength, _beat_values(env, peak, radius=0)
    out_f = np.empty(len(out_t), dtype=int)
    out_f[0::2], out_f[1::2] = frames, peak
    return out_f, out_t, out_s
