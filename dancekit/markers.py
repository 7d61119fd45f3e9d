"""Beat markers: the object a rhythm game reads beside (or inside) a clip.

The markers object is plain JSON (see ``dancekit/schemas/beat-markers.schema.json``).
Exporters store it as ``animations[0].extras.dancekit`` of a glTF clip and
as ``<clip>.beats.json`` beside it. Times are seconds on the clip's timeline;
clip time 0 is audio time ``audio.offset``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .storage import sha256_of
from .errors import DancekitError, require_file

MARKERS_VERSION = 1


class MarkersError(DancekitError):
    """A beat-markers object that breaks the schema or contradicts itself."""


#: The shipped schema of the beat markers (``dancekit/schemas/``).
SCHEMA_NAME = "beat-markers.schema.json"


def schema_path() -> Path:
    """Path of the shipped ``dancekit/schemas/beat-markers.schema.json``."""
    from .resources import schema_path as shipped

    return shipped(SCHEMA_NAME)


def _downbeat_indices(downbeats, beat_times: np.ndarray, beats_per_bar: int | None) -> np.ndarray:
    B = len(beat_times)
    if downbeats is None:
        if beats_per_bar:
            return np.arange(0, B, int(beats_per_bar))
        return np.zeros(0, dtype=int)
    d = np.asarray(downbeats)
    if d.dtype == bool:
        if d.shape != (B,):
            raise MarkersError(f"downbeat mask has shape {d.shape}, expected ({B},); give one flag per beat")
        return np.flatnonzero(d)
    if np.issubdtype(d.dtype, np.integer):
        idx = np.unique(d.astype(int))
    else:  # times in seconds: snap to the nearest beat
        if B == 0:
            raise MarkersError("downbeat times given but there are no beats")
        d = d.astype(float)
        pos = np.clip(np.searchsorted(beat_times, d), 1, max(B - 1, 1))
        left = beat_times[np.maximum(pos - 1, 0)]
        right = beat_times[np.minimum(pos, B - 1)]
        idx = np.unique(np.where(np.abs(d - left) <= np.abs(right - d), pos - 1, pos).clip(0, B - 1))
    if idx.size and (idx[0] < 0 or idx[-1] >= B):
        raise MarkersError(f"downbeat indices must lie in 0..{B - 1}, got {idx.min()}..{idx.max()}")
    return idx


def build_markers(beat_times, downbeats=None, tempo_bpm: float | None = None,
                  beats_per_bar: int | None = None, strength=None, segments=None,
                  audio_path=None, audio_offset: float = 0.0, fps: float = 30, spans=None,
                  sections=None, tempo_map=None) -> dict:
    """The beat-markers object of a clip.

    Parameters
    ----------
    beat_times : array_like, (B,), seconds
        Beat onsets on the clip timeline, strictly increasing, >= 0.
    downbeats : array_like or None
        First beats of bars: a boolean mask (B,), integer indices into
        ``beat_times``, or float times in seconds (snapped to the nearest
        beat). None: every ``beats_per_bar``-th beat from the first when the
        metre is known, else no downbeats.
    tempo_bpm : float or None
        Tempo in beats per minute; None derives it from the median beat
        interval (null with fewer than two beats).
    beats_per_bar : int or None
        Metre numerator; when given the object carries ``time_signature``
        ``{beats_per_bar, beat_unit: 4}``.
    strength : array_like, (B,), or None
        Non-negative accent per beat, scaled so its maximum is 1; None gives 1
        for every beat.
    segments : sequence of dict or None
        Source pieces in clip order: ``start``, ``end`` (clip seconds),
        ``take`` (str) and optionally ``take_start``, ``take_end`` (seconds in
        the take), ``section`` (str), ``mirrored`` (bool).
    audio_path : path or None
        The music file; its name and sha256 are recorded.
    audio_offset : float, seconds
        Audio time at clip time 0.
    fps : float
        Frame rate of the clip (``beat_frames = round(beat_times * fps)``).
    spans : sequence of dict or None
        ``start``, ``end`` (clip seconds), ``kind`` (``dance`` or ``idle``).
    sections : sequence of dict or None
        Music sections: ``start``, ``end`` (clip seconds), ``label``.
    tempo_map : sequence of dict or None
        Where the music changes tempo: its spans, ``start`` (clip seconds, the
        first 0) and ``bpm``; None (the field left out) for one tempo.

    Returns
    -------
    dict
        Valid against ``dancekit/schemas/beat-markers.schema.json`` (checked).
    """
    t = np.asarray(beat_times, dtype=float).reshape(-1)
    if not np.all(np.isfinite(t)):
        raise MarkersError("beat times contain NaN or infinity")
    if t.size and (t[0] < 0 or np.any(np.diff(t) <= 0)):
        raise MarkersError("beat times must be >= 0 and strictly increasing; sort them and drop duplicates")
    if not (np.isfinite(fps) and fps > 0):
        raise MarkersError(f"fps must be positive, got {fps}")
    if tempo_bpm is None and t.size >= 2:
        tempo_bpm = 60.0 / float(np.median(np.diff(t)))
    if strength is None:
        s = np.ones_like(t)
    else:
        s = np.asarray(strength, dtype=float).reshape(-1)
        if s.shape != t.shape:
            raise MarkersError(f"beat strength has {s.size} values for {t.size} beats; give one per beat")
        if np.any(s < 0) or not np.all(np.isfinite(s)):
            raise MarkersError("beat strength must be finite and non-negative")
        s = s / s.max() if s.size and s.max() > 0 else s
    obj = {
        "version": MARKERS_VERSION,
        "fps": float(fps),
        "bpm": None if tempo_bpm is None else float(tempo_bpm),
        "beat_times": t.tolist(),
        "beat_frames": np.rint(t * fps).astype(int).tolist(),
        "downbeat_indices": _downbeat_indices(downbeats, t, beats_per_bar).tolist(),
        "beat_strength": s.tolist(),
        "segments": [_segment(seg) for seg in (segments or [])],
    }
    if spans is not None:
        obj["spans"] = [{"start": float(x["start"]), "end": float(x["end"]), "kind": str(x["kind"])} for x in spans]
    if sections is not None:
        obj["sections"] = [{"start": float(x["start"]), "end": float(x["end"]), "label": str(x["label"])}
                           for x in sections]
    if tempo_map is not None:
        obj["tempo_map"] = [{"start": float(x["start"]), "bpm": float(x["bpm"])} for x in tempo_map]
    if beats_per_bar:
        obj["time_signature"] = {"beats_per_bar": int(beats_per_bar), "beat_unit": 4}
    if audio_path is not None:
        p = require_file(audio_path, "audio file")
        obj["audio"] = {"file": p.name, "offset": float(audio_offset), "sha256": sha256_of(p)}
    validate_markers(obj)
    return obj


def _segment(seg: dict) -> dict:
    out = {}
    for key, value in dict(seg).items():
        if key in ("take", "section"):
            out[key] = str(value)
        elif key == "mirrored":
            out[key] = bool(value)
        elif isinstance(value, (int, float, np.number)):
            out[key] = float(value)
        else:
            out[key] = value  # left for the schema to judge
    return out


def validate_markers(obj: dict) -> dict:
    """Check a markers object against the schema and its own consistency.

    Raises
    ------
    MarkersError
        Naming the first problem (its JSON path) and what the schema expects.

    Returns
    -------
    dict
        ``obj`` unchanged, for chaining.
    """
    from .resources import schema_problem

    problem = schema_problem(SCHEMA_NAME, obj)
    if problem is not None:
        where, message, count = problem
        raise MarkersError(f"beat markers invalid at {where}: {message}"
                           f" ({count} problem(s); see dancekit/schemas/beat-markers.schema.json)")
    t = np.asarray(obj["beat_times"], dtype=float)
    B = t.size
    if np.any(np.diff(t) <= 0):
        raise MarkersError("beat markers invalid: beat_times must be strictly increasing")
    for key in ("beat_frames", "beat_strength"):
        if len(obj[key]) != B:
            raise MarkersError(f"beat markers invalid: {key} has {len(obj[key])} entries for {B} beats")
    d = np.asarray(obj["downbeat_indices"], dtype=int)
    if d.size and (np.any(np.diff(d) <= 0) or d[-1] >= B):
        raise MarkersError(f"beat markers invalid: downbeat_indices must increase and stay below {B}")
    for key in ("segments", "spans", "sections"):
        for i, seg in enumerate(obj.get(key, [])):
            if seg["end"] <= seg["start"]:
                raise MarkersError(f"beat markers invalid: {key} {i} ends ({seg['end']}) before it starts "
                                   f"({seg['start']})")
    return obj
