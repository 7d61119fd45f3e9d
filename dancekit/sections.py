"""Music sections: where a song's texture changes (intro, verse, chorus ...).

The song's music segments (beats or bars) are described by their mean MFCC
and chroma; Ward clustering constrained to neighbours (``librosa.segment.agglomerative``,
here :func:`dancekit.spectral.ward_segments`) cuts the sequence into
contiguous sections (one per :data:`SECTION_SECONDS` of music, at least one),
and sections that sound alike share a letter label (A, B, ...), by
unconstrained Ward clustering of their mean descriptions. The markers carry them,
so an engine can cue on a chorus.
"""
from __future__ import annotations

import numpy as np

#: About one section per this many seconds of music.
SECTION_SECONDS = 20.0
#: At most this many sections.
MAX_SECTIONS = 24


def segment_descriptions(samples: np.ndarray, sample_rate: int, bounds: np.ndarray,
                         hop_length: int = 512, spectrum=None) -> np.ndarray:
    """(n, 25) standardised mean MFCC (13) and chroma (12) per music segment.

    Parameters
    ----------
    samples : (N,) mono audio
    sample_rate : Hz
    bounds : (n, 2) seconds, the music segments
    spectrum : :class:`dancekit.spectral.Spectrum`, optional, the song's
        analysis at ``hop_length`` when the caller has it
    """
    from . import spectral

    spectrum = spectral.analysis(samples, sample_rate, hop_length, spectrum)
    X = np.vstack([spectral.mfcc(spectrum, 13), spectral.chroma(spectrum)])
    T = X.shape[1]
    f = np.clip(np.round(np.asarray(bounds, dtype=float) * sample_rate / hop_length).astype(int), 0, T - 1)
    D = np.stack([X[:, a:max(b, a + 1)].mean(axis=1) for a, b in f])
    sd = D.std(axis=0)
    return (D - D.mean(axis=0)) / np.where(sd > 1e-9, sd, 1.0)


def music_sections(samples: np.ndarray, sample_rate: int, bounds: np.ndarray, spectrum=None) -> list[dict]:
    """Sections of a song over its music segments.

    Returns
    -------
    list of dict, in time order, covering ``bounds``: ``start``, ``end``
    (seconds of the music), ``label`` (letter; alike sections share one) and
    ``first_segment`` (index into ``bounds``). ``spectrum``: the song's
    :class:`dancekit.spectral.Spectrum`, when the caller has it.
    """
    from .spectral import ward_segments

    b = np.asarray(bounds, dtype=float)
    n = len(b)
    if n == 0:
        return []
    k = int(np.clip(round((b[-1, 1] - b[0, 0]) / SECTION_SECONDS), 1, min(MAX_SECTIONS, n)))
    if k == 1:
        starts = np.array([0])
        labels = np.array([0])
    else:
        D = segment_descriptions(samples, sample_rate, b, spectrum=spectrum)
        starts = np.flatnonzero(np.diff(ward_segments(D, k), prepend=-1))
        ends = np.append(starts[1:], n)
        means = np.stack([D[s:e].mean(axis=0) for s, e in zip(starts, ends)])
        n_labels = max(2, int(np.ceil(len(starts) / 2))) if len(starts) > 2 else len(starts)
        raw = ward_segments(means, n_labels, contiguous=False) if len(starts) > 1 else np.zeros(1, int)
        order = {c: i for i, c in enumerate(dict.fromkeys(raw.tolist()))}  # letters by first appearance
        labels = np.array([order[c] for c in raw])
    ends = np.append(starts[1:], n)
    return [{"start": float(b[s, 0]), "end": float(b[e - 1, 1]), "label": _letter(int(lab)),
             "first_segment": int(s)} for s, e, lab in zip(starts, ends, labels)]


def _letter(i: int) -> str:
    return chr(ord("A") + i) if i < 26 else f"S{i}"
