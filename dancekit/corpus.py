"""Per-take analysis for training: beats, sync, pairs, windows and raw features.

The expensive part of building a pack is per take and does not depend on
the other takes, so each take's analysis is cached on disk (``.npz``, no
pickles) under ``DANCEKIT_CACHE`` (default ``~/.cache/dancekit``), keyed by
the source files' sizes and modification times, the dancekit version and the
analysis parameters.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import __version__
from .feature.motion import feature_joint_indices, motion_features
from .feature.music import music_features
from .motion import Motion
from .skeleton import Skeleton
from .take import Take, read_takes

PACK_FPS = 30.0
ANALYSIS_VERSION = 3


@dataclass
class TakeAnalysis:
    """One take, analysed.

    Attributes
    ----------
    name, genre, source : str
    motion : Motion at ``PACK_FPS`` on the canonical rig
    segment_frames : (P, 2) float, start/end motion frames of each segment
    music_raw : (P, 6, 38) float32 or None for motion-only takes
    motion_raw : (P, 6, 132) float32
    beat_times : (B,) seconds of music (or motion-rhythm beats for motion-only)
    info : dict (tempo, sync, beats per bar, reconstruction error, ...)
    """

    name: str
    genre: str | None
    source: str
    motion: Motion
    segment_frames: np.ndarray
    motion_raw: np.ndarray
    music_raw: np.ndarray | None
    beat_times: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def has_music(self) -> bool:
        return self.music_raw is not None


def cache_dir() -> Path:
    return Path(os.environ.get("DANCEKIT_CACHE", Path.home() / ".cache" / "dancekit")) / "takes"


_ANALYSIS_MODULES = ("corpus.py", "beat.py", "sync.py", "pairs.py", "descriptors.py", "retarget.py", "motion.py",
                     "feature/music.py", "feature/motion.py", "audio.py")


@lru_cache(maxsize=1)
def _code_digest() -> str:
    """Hash of the analysis code, so a changed analysis never reads a stale cache."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in _ANALYSIS_MODULES:
        h.update((here / name).read_bytes())
    from .plugins import host

    for imp in host().importers():
        mod = __import__(type(imp).__module__, fromlist=["_"])
        if getattr(mod, "__file__", None):
            h.update(Path(mod.__file__).read_bytes())
    return h.hexdigest()[:16]


def _source_key(path: Path, params: dict) -> str:
    h = hashlib.sha256()
    h.update(_code_digest().encode())
    files = sorted(path.rglob("*")) if path.is_dir() else [path]
    for f in files:
        if f.is_file():
            st = f.stat()
            h.update(f"{f.name}:{st.st_size}:{st.st_mtime_ns};".encode())
    h.update(json.dumps(dict(params, v=__version__, a=ANALYSIS_VERSION), sort_keys=True).encode())
    return h.hexdigest()[:24]




def rhythm_beats(positions: np.ndarray, fps: float) -> tuple[np.ndarray, float]:
    """Beat times (s) of motion without music, from the motion's own rhythm.

    The dominant period of the kinetic envelope sets a grid; its phase is the
    one whose grid points fall on the lowest kinetic energy (dancers slow at
    beats), and each grid point then snaps to the nearest local minimum within
    a quarter period.
    """
    from .sync import kinetic_envelope, motion_periods

    from .errors import MotionFormatError

    if len(positions) < 4 * fps:
        raise MotionFormatError(f"a motion-only take of {len(positions) / fps:.1f} s is too short to find "
                                "its rhythm; give at least 4 s of dance")
    env = kinetic_envelope(positions, fps)
    periods = np.atleast_1d(motion_periods(positions, fps))
    if periods.size == 0:
        raise MotionFormatError("no rhythm found in a motion-only take (no periodic movement); leave it out")
    period = float(next((p for p in periods if 0.33 <= p <= 1.2), periods[0]))
    step = period * fps
    phases = np.arange(0, step, 0.5)
    grid = lambda ph: np.arange(ph, len(env) - 1, step)  # noqa: E731
    best = min(phases, key=lambda ph: env[np.rint(grid(ph)).astype(int)].mean())
    frames = []
    r = max(1, int(step / 4))
    for g in grid(best):
        a, b = max(0, int(g) - r), min(len(env), int(g) + r + 1)
        frames.append(a + int(np.argmin(env[a:b])))
    frames = np.unique(frames)
    if len(frames) < 3:
        raise MotionFormatError("a motion-only take gave fewer than 3 rhythm beats; give a longer take")
    return frames / fps, 60.0 / period


def _finite(x) -> float | None:
    return float(x) if np.isfinite(x) else None


SCALE_PRIOR_DEV = 0.003  # search half-width around a prior scale


SYNC_METHODS = ("beats", "envelope")


def analyse_take(take: Take, unit: str = "beat", fps: float = PACK_FPS,
                 scale_prior: float | None = None, sync_method: str = "beats") -> TakeAnalysis:
    """Beats, sync, pairs, windows and raw features of one take.

    ``sync_method``: ``beats`` (default) puts the music's beats on the
    dancer's kinetic minima (:func:`dancekit.sync.estimate_beat_sync`);
    ``envelope`` is the earlier onset/motion-accent cross-correlation
    (:func:`dancekit.sync.estimate_sync`).
    ``scale_prior``: search the motion-to-music time scale only within
    ``SCALE_PRIOR_DEV`` of this value (the genre's median, for takes whose own
    estimate was not trusted; the offset is still searched +-1 s).
    """
    from .beat import onset_envelope, track_beats
    from .pairs import motion_frames_for, pairs_from_beats, windows
    from .sync import (SyncResult, beat_speed_profile, capture_beat_alignment, estimate_beat_sync,
                       estimate_sync, kinetic_envelope, motion_periods)

    if sync_method not in SYNC_METHODS:
        from .errors import ArgumentError

        raise ArgumentError(f"unknown sync method {sync_method!r}; use one of {', '.join(SYNC_METHODS)}")
    motion = take.motion.resampled(fps) if abs(take.motion.fps - fps) > 1e-6 else take.motion
    pos = motion.positions
    jidx = feature_joint_indices(motion.skeleton.names)
    info = {"reconstruction": take.report.get("reconstruction")}
    if take.audio is None:
        beat_times, tempo = rhythm_beats(pos, fps)
        seg = np.stack([beat_times[:-1], beat_times[1:]], axis=1) * fps
        info.update(tempo_bpm=float(tempo), beats=int(len(beat_times)), sync=None)
        motion_raw = motion_features(pos, fps, jidx, windows(seg))
        return TakeAnalysis(take.name, take.genre, str(take.motion.source.get("file", take.name)), motion,
                            seg, motion_raw, None, beat_times, info)
    audio = take.audio
    periods = motion_periods(pos, fps)
    beats = track_beats(audio.samples, audio.sample_rate, prefer_periods_seconds=periods,
                        name=str(audio.path))
    prior = {} if scale_prior is None else {"scale_centre": float(scale_prior),
                                            "max_scale_dev": SCALE_PRIOR_DEV}
    if take.report.get("time_mapping_known"):
        # Motion made to its music (the starter material): the clock is exact.
        sync = SyncResult(scale=take.time_scale, offset=take.time_offset, score=float("nan"),
                          score_identity=float("nan"), at_limit=False)
    elif sync_method == "beats":
        sync = estimate_beat_sync(beat_speed_profile(pos, fps), fps, beats.times,
                                  initial_offset=take.time_offset, **prior)
    else:
        env, rate = onset_envelope(audio.samples, audio.sample_rate)
        sync = estimate_sync(kinetic_envelope(pos, fps), fps, env, rate, initial_offset=take.time_offset,
                             **prior)
    offset, scale = float(sync.offset), float(sync.scale)  # the caller's Take is left as it was
    span = (offset, offset + scale * (motion.n_frames - 1) / fps)
    inside = (beats.times >= span[0]) & (beats.times <= span[1])
    bt = beats.times[inside]
    down = None
    if beats.downbeats is not None and len(beats.downbeats):
        idx = np.flatnonzero(inside)
        down = np.searchsorted(idx, np.intersect1d(beats.downbeats, idx))
    bounds = pairs_from_beats(bt, unit=unit, downbeats=down, beats_per_bar=beats.beats_per_bar)
    seg = motion_frames_for(bounds, offset, scale, fps)
    ok = (seg[:, 0] >= 0) & (seg[:, 1] <= motion.n_frames - 1) & (seg[:, 1] - seg[:, 0] >= 3)
    bounds, seg = bounds[ok], seg[ok]
    music_raw = music_features(audio.samples, audio.sample_rate, windows(bounds))
    motion_raw = motion_features(pos, fps, jidx, windows(seg))
    estimated = not take.report.get("time_mapping_known", False)
    from .descriptors import segment_bar_phase

    phase = segment_bar_phase(bounds[:, 0], bt, down, beats.beats_per_bar) if unit == "beat" \
        else np.zeros(len(bounds), dtype=np.int64)
    info.update(tempo_bpm=float(beats.tempo_bpm), beats=int(len(bt)), beats_per_bar=beats.beats_per_bar,
                downbeat_beats=None if down is None else [int(d) for d in down],
                segment_bar_phase=[int(x) for x in phase],
                sync={"scale": float(sync.scale), "offset_s": float(sync.offset),
                      "score": _finite(sync.score), "score_identity": _finite(sync.score_identity),
                      "confidence": _finite(sync.confidence),
                      "at_limit": bool(sync.at_limit), "method": sync_method if estimated else "known",
                      "scale_prior": None if scale_prior is None else float(scale_prior),
                      "fallback": scale_prior is not None,
                      "bas_raw": capture_beat_alignment(pos, fps, beats.times, 1.0, float(take.time_offset)),
                      "bas": capture_beat_alignment(pos, fps, beats.times, scale, offset),
                      "estimated": estimated})
    source = str(audio.path.parent) if audio.path else str(take.motion.source.get("file", take.name))
    return TakeAnalysis(take.name, take.genre, source, motion,
                        seg, motion_raw, music_raw, bt, info)


def _save(path: Path, a: TakeAnalysis):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
    # Full precision: a pack built from the cache must equal one built fresh.
    arrays = dict(a.motion.to_npz_dict(), rotations=a.motion.rotations, root_translation=a.motion.root_translation,
                  skeleton_offsets=a.motion.skeleton.offsets,
                  segment_frames=a.segment_frames, motion_raw=a.motion_raw,
                  beat_times=a.beat_times,
                  meta=np.array(json.dumps({"name": a.name, "genre": a.genre, "source": a.source,
                                            "info": a.info})))
    if a.music_raw is not None:
        arrays["music_raw"] = a.music_raw
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def _load(path: Path) -> TakeAnalysis:
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    meta = json.loads(str(d["meta"]))
    motion = Motion.from_npz_dict(d)
    motion = motion.replace(skeleton=motion.skeleton.with_offsets(d["skeleton_offsets"]))
    return TakeAnalysis(meta["name"], meta["genre"], meta["source"], motion,
                        d["segment_frames"], d["motion_raw"], d.get("music_raw"), d["beat_times"], meta["info"])


def analyse_path(path, unit: str = "beat", fps: float = PACK_FPS, genre: str | None = None,
                 use_cache: bool = True, scale_prior: float | None = None,
                 sync_method: str = "beats") -> list[TakeAnalysis]:
    """Import ``path`` and analyse each of its takes, through the cache."""
    path = Path(path)
    key = _source_key(path, {"unit": unit, "fps": fps, "scale_prior": scale_prior, "sync": sync_method})
    cached = cache_dir() / f"{path.name}-{key}.npz"
    if use_cache and cached.exists():
        try:
            a = _load(cached)
            a.genre = genre or a.genre
            return [a]
        except Exception:  # a stale or broken cache entry is recomputed
            cached.unlink(missing_ok=True)
    takes = read_takes(path)
    out = []
    for take in takes:
        if genre:
            take.genre = genre
        a = analyse_take(take, unit=unit, fps=fps, scale_prior=scale_prior, sync_method=sync_method)
        out.append(a)
    if use_cache and len(out) == 1:
        _save(cached, out[0])
    return out


def pack_skeleton(analyses: list[TakeAnalysis]) -> Skeleton:
    """One skeleton for the library: the median of the takes' bone offsets."""
    offsets = np.median(np.stack([a.motion.skeleton.offsets for a in analyses]), axis=0)
    return analyses[0].motion.skeleton.with_offsets(offsets)




def trusted_sync(sync: dict | None) -> bool:
    """Whether a take's estimated clock can be used as it is.

    Not when the estimate fell on the edge of its search, nor (for the beat
    clock) when its confidence is below :data:`dancekit.sync.MIN_SYNC_CONFIDENCE`.
    """
    from .sync import MIN_SYNC_CONFIDENCE

    if not sync or not sync.get("estimated"):
        return True
    if sync.get("at_limit"):
        return False
    c = sync.get("confidence")
    return not (sync.get("method") == "beats" and c is not None and c < MIN_SYNC_CONFIDENCE)


def resync_outliers(analyses: list[TakeAnalysis], paths: list, unit: str, genre: str | None,
                    use_cache: bool = True, sync_method: str = "beats") -> tuple[list[TakeAnalysis], list[str]]:
    """Re-analyse takes whose clock is not trusted (:func:`trusted_sync`).

    Such an estimate is a failure of the alignment, not a clock (the captures
    drift by 1-1.5 %); the take is re-synced with its scale held near the
    median scale of the takes whose clocks are trusted (the offset is still
    searched), and its sync is flagged ``fallback``.
    Returns the analyses and the names of the takes that were re-synced.
    """
    good = [a.info["sync"]["scale"] for a in analyses
            if a.info.get("sync") and a.info["sync"].get("estimated") and trusted_sync(a.info["sync"])]
    if len(good) < 2:
        return analyses, []
    # rounded, so that builds over slightly different sets of takes (evaluation folds)
    # ask for the same prior and share the cached analysis
    median = round(float(np.median(good)), 3)
    out, redone = [], []
    for a, p in zip(analyses, paths):
        s = a.info.get("sync")
        if s and s.get("estimated") and not trusted_sync(s) and isinstance(p, (str, Path)):
            a = analyse_path(p, unit=unit, genre=genre, use_cache=use_cache, scale_prior=median,
                             sync_method=sync_method)[0]
            redone.append(a.name)
        out.append(a)
    return out, redone
