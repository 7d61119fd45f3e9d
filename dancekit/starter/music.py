"""Training music synthesised in numpy: drums, bass and chords in sections.

A song is 4/4 at a steady tempo, one chord per bar from a progression, in
sections whose *energy* sets which instruments play and how loud:

============  =====  ==========================================================
section       energy instruments
============  =====  ==========================================================
intro         0.35   kick on every beat, hi-hats on quarters, pad, bass on 1
verse         0.55   + snare on 2 and 4, hats on eighths, bass on quarters,
                     chord stabs on 2 and 4
chorus        0.95   louder; hats on sixteenths, bass on eighths, stabs on
                     every off-beat, extra snare ghost notes, crash on bar 1
breakdown     0.25   kick on 1 and 3 only, hats on quarters, pad, no bass
outro         0.30   as intro, fading
============  =====  ==========================================================

Every bar's first beat is accented (louder kick, chord change), each section
starts with a crash, and the song ends with a final hit one beat after the
last bar, which counts as the last beat. Sounds are one-shots placed by
convolving velocity impulse trains with them; pitched voices are rendered
note by note with vectorised envelopes. Everything is deterministic for a
seed (the noise of the drums and the velocity jitter come from it).

Every bar also carries a *cue*, one of :data:`N_CUES`: a lead voice (a
bright plucked saw, :data:`CUE_LEVEL` in the mix) repeating one of three
fixed notes (:data:`CUE_NOTES`, a low, a middle and a high register, the same
in every key) on the quarters or on the sixteenths (:data:`CUE_NOTES_PER_BEAT`).
The cues are drawn from the seed (no cue twice running) and returned with the
song; the scripted choreographer dances the move the section kind and the cue name
(:data:`dancekit.starter.choreographer.CUE_MOVES`), so the starter material
ties each bar's move to something in its music.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.signal import butter, sosfilt

from ..errors import ArgumentError

#: Energy of each section kind, in [0, 1].
SECTION_ENERGY = {"intro": 0.35, "verse": 0.55, "chorus": 0.95, "breakdown": 0.25, "outro": 0.30}
#: Chord progressions of the training songs: (semitones above the key, quality).
TRAINING_PROGRESSIONS = (
    ((0, "maj"), (7, "maj"), (9, "min"), (5, "maj")),   # I V vi IV
    ((9, "min"), (5, "maj"), (0, "maj"), (7, "maj")),   # vi IV I V
    ((0, "maj"), (9, "min"), (5, "maj"), (7, "maj")),   # I vi IV V
    ((0, "min"), (8, "maj"), (3, "maj"), (10, "maj")),  # i VI III VII
)
#: The demo song's progression, used by no training song: ii V I IV.
DEMO_PROGRESSION = ((2, "min"), (7, "maj"), (0, "maj"), (5, "maj"))
#: Tempo of the demo song, BPM (the training tempos are 80 + 16 k).
DEMO_TEMPO_BPM = 118.0

_TRIAD = {"maj": (0, 4, 7), "min": (0, 3, 7)}
_LOUDNESS = {"intro": 0.7, "verse": 0.85, "chorus": 1.0, "breakdown": 0.6, "outro": 0.65}
TAIL_SECONDS = 0.8
#: MIDI notes of the cue voice by register (330, 880 and 2349 Hz, whatever the song's key).
CUE_NOTES = (64, 81, 98)
#: Notes per beat of the cue voice, by rhythm.
CUE_NOTES_PER_BEAT = (1, 4)
#: Distinct bar cues: a register and a rhythm, cue ``c`` = register ``c % 3``, rhythm ``c // 3``.
N_CUES = len(CUE_NOTES) * len(CUE_NOTES_PER_BEAT)
#: Level of the cue voice in the mix (the drums' kick is 0.9, the bass 0.32).
CUE_LEVEL = 0.5


class Song(NamedTuple):
    """A synthesised song.

    samples : (N,) float32, mono, peak 0.89
    beat_times : (B,) seconds, every beat including the final hit
    downbeats : (D,) int, indices into ``beat_times`` of each bar's first beat
    section_spans : list of (name, start_s, end_s, energy)
    bar_cues : (D - 1,) int in [0, N_CUES), the cue of each bar (the final hit has none)
    """

    samples: np.ndarray
    beat_times: np.ndarray
    downbeats: np.ndarray
    section_spans: list
    bar_cues: np.ndarray


def _hz(midi):
    return 440.0 * 2.0 ** ((np.asarray(midi, dtype=float) - 69.0) / 12.0)


def _filtered(x, sr, kind, cutoff, order=2):
    sos = butter(order, cutoff, btype=kind, fs=sr, output="sos")
    return sosfilt(sos, x)


def drum_sounds(sample_rate: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """One-shot drum samples (float64, peak about 1): kick, snare, hat, crash."""
    sr = sample_rate

    def t(seconds):
        return np.arange(int(seconds * sr)) / sr

    tk = t(0.4)
    f = 48.0 + 110.0 * np.exp(-tk / 0.035)
    kick = np.sin(2 * np.pi * np.cumsum(f) / sr) * np.exp(-tk / 0.2)
    kick += 0.35 * rng.standard_normal(len(tk)) * np.exp(-tk / 0.004)
    ts = t(0.25)
    snare = 0.8 * _filtered(rng.standard_normal(len(ts)), sr, "bandpass", (1200.0, 7000.0)) * np.exp(-ts / 0.08)
    snare += 0.6 * np.sin(2 * np.pi * 185.0 * ts) * np.exp(-ts / 0.045)
    th = t(0.08)
    hat = _filtered(rng.standard_normal(len(th)), sr, "highpass", 7000.0) * np.exp(-th / 0.018)
    tc = t(1.6)
    crash = _filtered(rng.standard_normal(len(tc)), sr, "highpass", 4500.0) * np.exp(-tc / 0.55)
    out = {"kick": kick, "snare": snare, "hat": hat, "crash": crash}
    return {k: v / np.max(np.abs(v)) for k, v in out.items()}


def _place(n_samples, sr, times_s, velocities, sound):
    """Sum of ``sound`` started at ``times_s`` scaled by ``velocities``."""
    idx = np.round(np.asarray(times_s) * sr).astype(int)[:, None] + np.arange(len(sound))[None, :]
    w = np.asarray(velocities, dtype=float)[:, None] * sound[None, :]
    keep = (idx >= 0) & (idx < n_samples)
    return np.bincount(idx[keep], weights=w[keep], minlength=n_samples)[:n_samples]


def _saw_table(harmonics: int, size: int = 4096) -> np.ndarray:
    """One cycle of a saw with ``harmonics`` partials, (size,)."""
    ph = np.arange(size) / size
    h = np.arange(1, harmonics + 1)[:, None]
    return np.sum(np.sin(2 * np.pi * h * ph[None, :]) / h, axis=0)


def render_voice(n_samples: int, sample_rate: int, starts_s, durations_s, midi, velocities,
                 attack_s: float = 0.005, release_s: float = 0.05, decay_s: float | None = None,
                 harmonics: int = 6) -> np.ndarray:
    """A monophonic voice: non-overlapping notes of a band-limited saw.

    Parameters
    ----------
    n_samples : int, length of the output
    sample_rate : int, Hz
    starts_s, durations_s : (K,) seconds, sorted, notes do not overlap
    midi : (K,) MIDI note numbers, or (K, V) for V-note chords
    velocities : (K,) amplitudes
    attack_s, release_s : envelope ramps, seconds
    decay_s : float, optional, exponential decay while held (plucked)
    harmonics : int, partials of the saw

    Returns
    -------
    (n_samples,) float64
    """
    starts = np.round(np.asarray(starts_s) * sample_rate).astype(int)
    out = np.zeros(n_samples)
    if len(starts) == 0:
        return out
    dur = np.asarray(durations_s, dtype=float)
    ends = np.minimum(starts + np.ceil((dur + 6 * release_s) * sample_rate).astype(int), n_samples)
    ends = np.minimum(ends, np.r_[starts[1:], n_samples])  # the next note cuts this one off
    lengths = np.maximum(ends - starts, 0)
    k = np.repeat(np.arange(len(starts)), lengths)  # note of each sounding sample
    n = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths) + starts[k]
    tn = (n - starts[k]) / sample_rate
    env = np.minimum(tn / attack_s, 1.0)
    env *= np.where(tn < dur[k], 1.0, np.exp(-(tn - dur[k]) / release_s))
    if decay_s is not None:
        env *= np.exp(-tn / decay_s)
    env *= np.asarray(velocities, dtype=float)[k]
    hz = _hz(np.asarray(midi, dtype=float).reshape(len(starts), -1))  # (K, V)
    table = _saw_table(max(1, min(harmonics, int(0.45 * sample_rate / hz.max()))))
    size = len(table)
    wave = np.zeros(len(n))
    for v in range(hz.shape[1]):
        wave += table[((hz[k, v] * size) * tn).astype(np.int64) % size]
    out[n] = wave * env
    return out


def section_bars(seconds: float, tempo_bpm: float, sections: list[str]) -> list[int]:
    """Bars per section so the song lasts about ``seconds``: the total is
    shared out in proportion to weights (intro and outro half a share),
    every section at least one bar."""
    bar = 4 * 60.0 / tempo_bpm
    total = max(len(sections), int(round((seconds - TAIL_SECONDS) / bar)))
    w = np.array([0.5 if s in ("intro", "outro") else 1.0 for s in sections])
    raw = w / w.sum() * total
    bars = np.maximum(np.floor(raw).astype(int), 1)
    order = np.argsort(-(raw - np.floor(raw)))
    i = 0
    while bars.sum() < total:
        bars[order[i % len(bars)]] += 1
        i += 1
    while bars.sum() > total:
        j = int(np.argmax(bars))
        bars[j] -= 1
    return bars.tolist()


def make_song(tempo_bpm: float, sections: list[str], seed: int, sample_rate: int = 22050,
              bars_per_section: int | list[int] = 8, progression=None, key_midi: int | None = None) -> Song:
    """Synthesise a song.

    Parameters
    ----------
    tempo_bpm : float, 40-240
    sections : list of str, kinds from :data:`SECTION_ENERGY`
    seed : int, decides key, progression, drum noise and velocity jitter
    sample_rate : int, Hz
    bars_per_section : int or list of int (one per section)
    progression : sequence of (semitones, "maj"|"min"), optional; default one
        of :data:`TRAINING_PROGRESSIONS` chosen by the seed
    key_midi : int, optional, MIDI note of the key (default 45-52 by seed)

    Returns
    -------
    Song (samples, beat_times, downbeats, section_spans, bar_cues)
    """
    if not 40.0 <= float(tempo_bpm) <= 240.0:
        raise ArgumentError(f"tempo {tempo_bpm} BPM is outside 40-240; give a dance tempo")
    unknown = [s for s in sections if s not in SECTION_ENERGY]
    if not sections or unknown:
        raise ArgumentError(f"unknown or no sections {unknown or sections}; use {sorted(SECTION_ENERGY)}")
    bars = [int(bars_per_section)] * len(sections) if np.isscalar(bars_per_section) else list(bars_per_section)
    if len(bars) != len(sections) or min(bars) < 1:
        raise ArgumentError("bars_per_section must be one positive count or one per section")
    rng = np.random.default_rng(seed)
    sr = int(sample_rate)
    beat = 60.0 / float(tempo_bpm)
    if progression is None:
        progression = TRAINING_PROGRESSIONS[int(rng.integers(len(TRAINING_PROGRESSIONS)))]
    key = int(rng.integers(45, 53)) if key_midi is None else int(key_midi)

    n_beats = 4 * sum(bars)
    beat_times = np.arange(n_beats + 1) * beat
    n_samples = int(np.ceil((n_beats * beat + TAIL_SECONDS) * sr))
    # per-beat section label
    sec_of_beat = np.repeat(np.arange(len(sections)), 4 * np.asarray(bars))
    kinds = [sections[i] for i in sec_of_beat]
    pos = np.arange(n_beats) % 4  # beat in bar
    loud = np.array([_LOUDNESS[k] for k in kinds])
    jitter = lambda n: 1.0 + 0.08 * rng.uniform(-1, 1, n)  # noqa: E731

    sounds = drum_sounds(sr, rng)
    mix = np.zeros(n_samples)
    # kick: every beat (breakdown: 1 and 3), downbeat accent
    kick_on = np.array([k != "breakdown" or p in (0, 2) for k, p in zip(kinds, pos)])
    kick_v = loud * np.where(pos == 0, 1.0, 0.8) * jitter(n_beats)
    kt = np.r_[beat_times[:-1][kick_on], beat_times[-1]]
    mix += 0.9 * _place(n_samples, sr, kt, np.r_[kick_v[kick_on], 1.0], sounds["kick"])
    # snare on 2 and 4 (verse, chorus), ghost notes before 1 in the chorus
    sn = np.array([k in ("verse", "chorus") and p in (1, 3) for k, p in zip(kinds, pos)])
    ghost = np.array([k == "chorus" and p == 3 for k, p in zip(kinds, pos)])
    st = np.r_[beat_times[:-1][sn], beat_times[:-1][ghost] + 0.75 * beat]
    sv = np.r_[loud[sn] * jitter(sn.sum()), 0.25 * loud[ghost]]
    mix += 0.5 * _place(n_samples, sr, st, sv, sounds["snare"])
    # hats: quarters / eighths / sixteenths by section
    per_beat = {"intro": 1, "breakdown": 1, "outro": 1, "verse": 2, "chorus": 4}
    ht, hv = [], []
    for b in range(n_beats):
        m = per_beat[kinds[b]]
        sub = np.arange(m)
        ht.append(beat_times[b] + sub * beat / m)
        hv.append(loud[b] * np.where(sub == 0, 1.0, np.where(sub * 2 == m, 0.65, 0.4)))
    ht, hv = np.concatenate(ht), np.concatenate(hv)
    mix += 0.22 * _place(n_samples, sr, ht, hv * jitter(len(hv)), sounds["hat"])
    # crash at each section start and at the final hit
    starts_bar = np.r_[0, np.cumsum(bars)[:-1]]
    ct = np.r_[beat_times[4 * starts_bar], beat_times[-1]]
    cv = np.r_[[loud[4 * s] for s in starts_bar], 1.0]
    mix += 0.25 * _place(n_samples, sr, ct, cv, sounds["crash"])

    # harmony: one chord per bar
    n_bars = sum(bars)
    chord = [progression[i % len(progression)] for i in range(n_bars)]
    bar_t = beat_times[0:-1:4]
    bar_kind = [kinds[4 * i] for i in range(n_bars)]
    bar_loud = np.array([_LOUDNESS[k] for k in bar_kind])
    # pad: held triad in every bar except the chorus (stabs there)
    triads = np.array([[key + 12 + c[0] + iv for iv in _TRIAD[c[1]]] for c in chord])
    triads = np.where(triads > key + 24, triads - 12, triads)  # (bars, 3)
    pad_on = np.array([k != "chorus" for k in bar_kind])
    mix += 0.06 * _filtered(render_voice(
        n_samples, sr, bar_t[pad_on], np.full(pad_on.sum(), 4 * beat - 0.05), triads[pad_on],
        bar_loud[pad_on], attack_s=0.12, release_s=0.25), sr, "lowpass", 1800.0)
    # stabs: verse on 2 and 4, chorus on every off-beat
    offs = {"verse": (1.0, 3.0), "chorus": (0.5, 1.5, 2.5, 3.5)}
    stab = [(bar_t[i] + o * beat, i) for i in range(n_bars) for o in offs.get(bar_kind[i], ())]
    if stab:
        s_t = np.array([x[0] for x in stab])
        s_i = np.array([x[1] for x in stab])
        mix += 0.09 * render_voice(n_samples, sr, s_t, np.full(len(s_t), min(0.14, 0.4 * beat)), triads[s_i],
                                   bar_loud[s_i], attack_s=0.003, release_s=0.04, decay_s=0.12, harmonics=5)
    # bass: root note, on 1 (intro, outro), quarters (verse), eighths (chorus)
    b_t, b_n, b_v, b_d = [], [], [], []
    bass_per_bar = {"intro": 1, "outro": 1, "verse": 4, "chorus": 8, "breakdown": 0}
    for i in range(n_bars):
        m = bass_per_bar[bar_kind[i]]
        if m == 0:
            continue
        step = 4 * beat / m
        root = key - 12 + chord[i][0]
        root = root - 12 if root > key - 3 else root
        for j in range(m):
            b_t.append(bar_t[i] + j * step)
            b_n.append(root + (12 if (m == 8 and j % 2 == 1) else 0))
            b_v.append(bar_loud[i] * (1.0 if j == 0 else 0.8))
            b_d.append(0.85 * step)
    mix += 0.32 * _filtered(render_voice(n_samples, sr, b_t, b_d, b_n, b_v, attack_s=0.004, release_s=0.03,
                                         decay_s=0.6, harmonics=8), sr, "lowpass", 500.0)

    # cue: the bar's fixed note (register), on its quarters or sixteenths (rhythm)
    cues = bar_cues(n_bars, seed)
    c_t, c_n, c_v, c_d = [], [], [], []
    for i in range(n_bars):
        per = CUE_NOTES_PER_BEAT[cues[i] // len(CUE_NOTES)]
        step = beat / per
        for j in range(4 * per):
            c_t.append(bar_t[i] + j * step)
            c_n.append(CUE_NOTES[cues[i] % len(CUE_NOTES)])
            c_v.append(bar_loud[i] * (1.0 if j % per == 0 else 0.7))
            c_d.append(0.6 * step)
    mix += CUE_LEVEL * render_voice(n_samples, sr, c_t, c_d, c_n, c_v,
                                    attack_s=0.003, release_s=0.03, decay_s=0.15, harmonics=8)

    mix *= 0.89 / max(np.max(np.abs(mix)), 1e-9)
    down = np.arange(0, n_beats + 1, 4)
    ends = np.cumsum(bars) * 4 * beat
    spans = [(s, float(e - 4 * b * beat), float(e), SECTION_ENERGY[s]) for s, b, e in zip(sections, bars, ends)]
    return Song(mix.astype(np.float32), beat_times, down, spans, cues)


def bar_cues(n_bars: int, seed: int) -> np.ndarray:
    """``(n_bars,)`` int cues in [0, :data:`N_CUES`), none twice running, from a generator of its
    own (``seed`` and 1) so the song's other sounds do not depend on them."""
    rng = np.random.default_rng([int(seed), 1])
    cues = np.empty(n_bars, dtype=int)
    for i in range(n_bars):
        c = int(rng.integers(N_CUES - (i > 0)))
        cues[i] = c + (i > 0 and c >= cues[i - 1])
    return cues


def demo_song(seconds: float = 30.0, seed: int = 2012, sample_rate: int = 22050) -> Song:
    """The demo song: :data:`DEMO_TEMPO_BPM`, :data:`DEMO_PROGRESSION`, about
    ``seconds`` long, intro-verse-chorus-breakdown-chorus; no training song
    shares its tempo or progression."""
    if seconds < 8:
        raise ArgumentError(f"demo song of {seconds} s is too short; give at least 8 s")
    sections = ["intro", "verse", "chorus", "breakdown", "chorus"]
    bars = section_bars(seconds, DEMO_TEMPO_BPM, sections)
    return make_song(DEMO_TEMPO_BPM, sections, seed, sample_rate, bars, progression=DEMO_PROGRESSION)
